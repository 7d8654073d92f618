"""End-to-end catalogue build (docs/science.md §1): PSC -> cuts -> classes -> SEDs -> files.

Stages, in order: resolve the inputs (IRAS download/cache, local files or the synthetic
sky; :func:`catalog.ingest.resolve_inputs`), coordinates (galactic, and ecliptic in
astropy's ``BarycentricTrueEcliptic`` frame with equinox J2000, from the J2000 (FK5)
positions), PSCz match (extragalactic = in PSCz, galactic otherwise), the calibrator cuts,
SED fits and predicted 353/545/857 GHz fluxes for the selected sources
(:func:`catalog.flux.predict_fluxes`), SNR per binned ring, and the output files
(:func:`catalog.export.write_catalog`).

The flagged table keeps every input row: unselected rows have ``sed_model = "none"``,
``sed_flag = "not_selected"`` and NaN SED parameters, fluxes and SNRs.
"""

from __future__ import annotations

import datetime as _dt
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from catalog.errors import InputError
from catalog.provenance import version_info
from catalog.selection import CUT_COLUMNS, apply_cuts, stellar_controls
from catalog.sensitivity import HFI_RING_NOISE_JY, PLANCK_FREQS_GHZ

#: Ecliptic frame used for elon_deg/elat_deg (barycentric: the sources are at infinity, so
#: no aberration or parallax enters; true equinox of J2000).
ECLIPTIC_FRAME = "BarycentricTrueEcliptic(equinox=J2000)"

CUT_DESCRIPTIONS: dict[str, str] = {
    "cut_cc60": "60 um correlation grade A",
    "cut_cc100": "100 um correlation grade A or B",
    "cut_limits": "neither S60 nor S100 an upper limit",
    "cut_colour": "log10(S100/S60) > -0.3",
}

#: Catalogue schema (docs/catalogue.md), in order; band-integrated fluxes only when computed.
SCHEMA_HEAD: tuple[str, ...] = (
    "name", "ra_deg", "dec_deg", "elon_deg", "elat_deg", "glon_deg", "glat_deg",
    "fnu_12", "fnu_25", "fnu_60", "fnu_100",
    "e_fnu_12", "e_fnu_25", "e_fnu_60", "e_fnu_100",
    "q_12", "q_25", "q_60", "q_100", "cc_12", "cc_25", "cc_60", "cc_100",
    "cut_cc60", "cut_cc100", "cut_limits", "cut_colour", "selected",
    "class", "pscz_id", "sed_model", "sed_flag",
    "t_warm_k", "n_warm", "n_cold", "t_k", "n_grey",
    "s353_jy", "s545_jy", "s857_jy", "s353_err_jy", "s545_err_jy", "s857_err_jy",
)  # fmt: skip
BAND_COLUMNS: tuple[str, ...] = ("s353_band_jy", "s545_band_jy", "s857_band_jy")
SNR_COLUMNS: tuple[str, ...] = ("snr_353", "snr_545", "snr_857")
STAGES: tuple[str, ...] = ("inputs", "coordinates", "pscz match", "cuts", "sed", "write")

ProgressFn = Callable[[str, int, int], None]


@dataclass
class BuildResult:
    """Outcome of :func:`build_catalog`."""

    catalog: pd.DataFrame
    flagged: pd.DataFrame
    summary: dict
    paths: dict[str, Path] = field(default_factory=dict)
    provenance: dict = field(default_factory=dict)


def add_coordinates(df: pd.DataFrame) -> pd.DataFrame:
    """Add ``elon_deg, elat_deg, glon_deg, glat_deg`` from J2000 ``ra_deg, dec_deg``.

    Vectorised astropy transforms from FK5 (J2000): galactic, and ecliptic in
    ``BarycentricTrueEcliptic`` (equinox J2000). ``df`` is a DataFrame or an astropy Table
    (converted); the result is a DataFrame.

    Examples
    --------
    >>> import pandas as pd
    >>> out = add_coordinates(pd.DataFrame({"ra_deg": [266.41683], "dec_deg": [-29.00781]}))
    >>> bool(abs(out["glon_deg"].iloc[0] - 359.944) < 0.01)  # Sgr A*
    True
    """
    import astropy.units as u
    from astropy.coordinates import FK5, BarycentricTrueEcliptic, SkyCoord

    from catalog.checks import as_frame

    df = as_frame(df, "add_coordinates(df)", path_ok=False)
    missing = [c for c in ("ra_deg", "dec_deg") if c not in df.columns]
    if missing:
        raise InputError(
            f"add_coordinates: missing column(s) {', '.join(missing)}; expected J2000 "
            "positions ra_deg, dec_deg (degrees)"
        )
    ra = pd.to_numeric(df["ra_deg"], errors="coerce").to_numpy(float)
    dec = pd.to_numeric(df["dec_deg"], errors="coerce").to_numpy(float)
    bad = ~(np.isfinite(ra) & np.isfinite(dec) & (np.abs(dec) <= 90.0))
    if bad.any():
        i = int(np.nonzero(bad)[0][0])
        raise InputError(
            f"PSC row {i + 1} ({df['name'].iloc[i] if 'name' in df else '?'}): position "
            f"ra_deg={ra[i]}, dec_deg={dec[i]}; expected finite J2000 degrees, |dec| <= 90"
        )
    c = SkyCoord(ra=ra * u.deg, dec=dec * u.deg, frame=FK5(equinox="J2000"))
    ecl = c.transform_to(BarycentricTrueEcliptic(equinox="J2000"))
    gal = c.galactic
    out = df.copy()
    out["elon_deg"] = ecl.lon.deg
    out["elat_deg"] = ecl.lat.deg
    out["glon_deg"] = gal.l.deg
    out["glat_deg"] = gal.b.deg
    out.attrs = dict(df.attrs)
    return out


def _resolve_inputs(sky, psc, pscz, seed, n_rows=None):
    from catalog.ingest import resolve_inputs

    if n_rows is None or psc is not None or pscz is not None:
        return resolve_inputs(sky=sky, psc=psc, pscz=pscz, seed=seed)
    if sky == "synthetic":
        return _synthetic_inputs(seed, n_rows, warning=None)
    psc_df, pscz_df, prov = resolve_inputs(sky=sky, psc=psc, pscz=pscz, seed=seed)
    if prov.get("sky") == "synthetic":  # the offline fallback of sky="auto"
        return _synthetic_inputs(seed, n_rows, warning=prov.get("warning"))
    return psc_df, pscz_df, prov


def _synthetic_inputs(seed, n_rows, warning):
    """A synthetic sky of ``n_rows`` PSC rows, labelled as resolve_inputs labels it."""
    from catalog.synthetic import make_synthetic_sky

    psc_df, pscz_df = make_synthetic_sky(n_rows=int(n_rows), seed=int(seed))
    source = f"synthetic seed={seed} n_rows={int(n_rows)}"
    for df in (psc_df, pscz_df):
        df.attrs.update(sky="synthetic", synthetic=True, source=source)
    prov = {
        "sky": "synthetic",
        "psc_source": source,
        "pscz_source": source,
        "warning": warning,
        "psc_rows": len(psc_df),
        "pscz_rows": len(pscz_df),
        "seed": seed,
        "sky_generated": True,
    }
    return psc_df, pscz_df, prov


def _match_pscz(psc_df, pscz_df):
    from catalog.crossmatch import match_pscz

    return match_pscz(psc_df, pscz_df)


#: The galaxy SED models ``build_catalog(sed=...)`` accepts.
SED_MODELS: tuple[str, ...] = ("paper", "calibrated")
#: The default galaxy SED model: the 2003 two-component one. The data-calibrated model
#: has medians far closer to the measured fluxes of held-out galaxies, but the rule for
#: the default (better median *and* narrower spread in every band and 25 um subset) fails
#: in one subset (docs/sed.md, section 6); ``sed="calibrated"`` selects it. Galactic
#: sources keep the beta = 2.3 greybody.
DEFAULT_SED = "paper"


def _predict_fluxes(df, n_mc, seed, band, sed=DEFAULT_SED):
    from catalog.flux import predict_fluxes

    return predict_fluxes(df, n_mc=n_mc, seed=seed, band=band, sed_model=sed)


def sed_provenance(sed: str) -> dict:
    """What the catalogue's provenance records about the SED models used.

    Examples
    --------
    >>> sed_provenance("paper")["galaxies"]["model"]
    'paper'
    """
    if sed not in SED_MODELS:
        raise InputError(f"sed: got {sed!r}; expected {' or '.join(SED_MODELS)}")
    galactic = {"model": "greybody", "beta": 2.3, "solve": "exact from S60/S100"}
    if sed == "paper":
        galaxies = {
            "model": "paper",
            "description": "2003 two-component model: warm + cold greybodies, beta = 2, "
            "T_c = 20.9 K, exact solve from S25/S60/S100; warm-only fallback (a lower "
            "bound) for a 25 um upper limit",
        }
    else:
        from catalog.sed_calibrated import load_params

        p = load_params()
        galaxies = {
            "model": "calibrated",
            "description": "data-calibrated model: cold share and temperature following "
            "the IRAS 60/100 um colour and the 60 um luminosity (from the PSCz velocity; "
            "a reference luminosity without one) (catalog.sed_calibrated); central "
            "prediction and uncertainty for 25 um detections and upper limits",
            "params": p.as_dict(),
            "fitted_on": str(p.meta.get("fit", {}).get("sample", "")),
            "source_sha256": str(p.meta.get("fit", {}).get("source_sha256", "")),
        }
    return {"galaxies": galaxies, "galactic": galactic}


#: SED models whose flux uncertainties come from the Monte Carlo (the calibrated galaxy
#: model's are analytic).
MC_SED_MODELS: tuple[str, ...] = ("greybody", "two_component")


def flux_uncertainty_record(pred: pd.DataFrame, n_mc: int) -> dict:
    """How the flux uncertainties ``s*_err_jy`` of a build were obtained, and which are missing.

    A Monte Carlo uncertainty needs at least :data:`catalog.flux.MIN_MC_OK` draws with a
    physical solution: with fewer draws than that in all (``n_mc < MIN_MC_OK``) none is
    estimated; with more, a source whose draws mostly had no solution
    (``mc_ok_frac x n_mc < MIN_MC_OK``) gets none.

    Parameters
    ----------
    pred : pandas.DataFrame
        A :func:`catalog.flux.predict_fluxes` frame (the selected sources).
    n_mc : int
        The Monte Carlo draws it was made with.

    Returns
    -------
    dict
        ``monte_carlo_draws`` (n_mc), ``min_valid_draws`` (MIN_MC_OK),
        ``monte_carlo_estimated`` (False when ``n_mc < MIN_MC_OK``),
        ``monte_carlo_sources`` (sources of the Monte Carlo models),
        ``analytic_sources`` (the calibrated galaxy model's), ``sources_without_uncertainty``
        (a predicted flux but a NaN uncertainty in some channel) and ``note`` (one line
        saying what is missing and why; None when nothing is).

    Examples
    --------
    >>> import pandas as pd
    >>> pred = pd.DataFrame({"sed_model": ["greybody"], "s857_jy": [5.0],
    ...                      "s857_err_jy": [float("nan")]})
    >>> flux_uncertainty_record(pred, 5)["monte_carlo_estimated"]
    False
    """
    from catalog.flux import MIN_MC_OK

    freqs = [f for f in PLANCK_FREQS_GHZ if f"s{f}_jy" in pred.columns]
    nan = np.full(len(pred), np.nan)
    val = np.column_stack([pred[f"s{f}_jy"].to_numpy(float) for f in freqs] or [nan])
    err = np.column_stack(
        [pred[f"s{f}_err_jy"].to_numpy(float) if f"s{f}_err_jy" in pred else nan for f in freqs]
        or [nan]
    )
    without = (np.isfinite(val) & ~np.isfinite(err)).any(axis=1)
    model = pred["sed_model"].to_numpy(dtype=str)
    n_analytic = int((model == "calibrated").sum())
    n_mc_src = int(np.isin(model, MC_SED_MODELS).sum())
    n_without = int(without.sum())
    estimated = n_mc >= MIN_MC_OK
    cols = ", ".join(f"s{f}_err_jy" for f in freqs)
    note = None
    if not estimated and n_without:
        kept = (
            f"; the {n_analytic:,} galaxies of the calibrated model keep their analytic "
            "uncertainties"
            if n_analytic
            else ""
        )
        note = (
            f"flux uncertainties not estimated: {n_mc} Monte Carlo draw(s) are fewer than the "
            f"{MIN_MC_OK} an uncertainty needs, so {cols} are NaN for the {n_without:,} sources "
            f"of the Monte Carlo models{kept}; use at least {MIN_MC_OK} draws (n_mc, --mc; "
            "default 200)"
        )
    elif n_without:
        note = (
            f"{n_without:,} of {n_mc_src:,} Monte Carlo sources have a predicted flux but no "
            f"uncertainty ({cols} NaN): fewer than {MIN_MC_OK} of their {n_mc} draws had a "
            "physical SED solution (see mc_ok_frac); more draws (n_mc, --mc) may give them one"
        )
    return {
        "monte_carlo_draws": int(n_mc),
        "min_valid_draws": int(MIN_MC_OK),
        "monte_carlo_estimated": bool(estimated),
        "monte_carlo_sources": n_mc_src,
        "analytic_sources": n_analytic,
        "sources_without_uncertainty": n_without,
        "note": note,
    }


def _summarise_flags(pred):
    try:
        from catalog.flux import summarise_flags
    except ImportError:  # pragma: no cover - flux.py always ships with the package
        return None
    return summarise_flags(pred)


def _value_counts(values) -> dict[str, int]:
    v, n = np.unique(np.asarray(values, dtype=str), return_counts=True)
    return {str(a): int(b) for a, b in zip(v, n, strict=True)}


def _whole(x) -> bool:
    """A whole number (an int, or a float with no fraction; not a bool or a string)."""
    if isinstance(x, bool | np.bool_) or not isinstance(x, int | float | np.integer | np.floating):
        return False
    if isinstance(x, int | np.integer):
        return True
    return bool(np.isfinite(x)) and int(x) == x


def build_catalog(
    *,
    sky: str = "auto",
    psc: str | os.PathLike | None = None,
    pscz: str | os.PathLike | None = None,
    out_dir: str | os.PathLike | None = "catalogs",
    seed: int = 2003,
    n_mc: int = 200,
    band: bool = False,
    progress: ProgressFn | None = None,
    n_rows: int | None = None,
    sed: str = DEFAULT_SED,
) -> BuildResult:
    """Build the calibrator catalogue end to end and write its files.

    Parameters
    ----------
    sky : {"auto", "iras", "synthetic"}
        Input sky (see :func:`catalog.ingest.resolve_inputs`); ``psc``/``pscz`` read
        local files instead.
    psc, pscz : path, optional
        Local PSC / PSCz files.
    out_dir : path or None
        Output folder; ``None`` builds in memory and writes nothing.
    seed : int
        Seed of the synthetic sky and of the flux Monte Carlo.
    n_mc : int
        Monte Carlo draws for the predicted-flux uncertainties. An uncertainty needs at
        least :data:`catalog.flux.MIN_MC_OK` (10) draws with a physical solution: with
        fewer draws the build still runs (quick tests) but the Monte Carlo uncertainties
        are NaN, as ``provenance["flux_uncertainties"]`` and ``summary["notes"]`` say
        (:func:`flux_uncertainty_record`).
    band : bool
        Also compute colour-corrected band-integrated fluxes (``s*_band_jy``).
    progress : callable, optional
        ``progress(stage, i, n)`` is called as stage ``i`` of ``n`` starts, and with
        ``("done", n, n)`` at the end.
    n_rows : int, optional
        Rows of the synthetic sky (:func:`catalog.synthetic.make_synthetic_sky`) when the
        sky is synthetic (``sky="synthetic"`` or the offline fallback of ``"auto"``);
        default the full 245,889. Recorded as ``provenance["synthetic_n_rows"]``. Ignored
        for IRAS and local inputs (recorded as None). For tests and quick looks.
    sed : {"paper", "calibrated"}
        Galaxy SED model (:data:`DEFAULT_SED`, the 2003 two-component model, by default;
        ``"calibrated"`` is the data-calibrated one). Galactic sources always use the
        beta = 2.3 greybody. Recorded as ``provenance["sed"]``.

    Returns
    -------
    BuildResult
        ``catalog`` (selected rows), ``flagged`` (all rows), ``summary`` (dict; its
        ``notes`` are lines for the user, e.g. uncertainties not estimated), ``paths`` and
        ``provenance``.

    Examples
    --------
    >>> res = build_catalog(sky="synthetic", out_dir=None, n_mc=20)  # doctest: +SKIP
    >>> res.summary["selected"]  # doctest: +SKIP
    """
    from catalog.checks import check_path

    if sky not in ("auto", "iras", "synthetic"):
        raise InputError(f"sky: got {sky!r}; expected 'auto', 'iras' or 'synthetic'")
    if sed not in SED_MODELS:
        raise InputError(f"sed: got {sed!r}; expected {' or '.join(map(repr, SED_MODELS))}")
    if not _whole(n_mc) or int(n_mc) < 1:
        raise InputError(
            f"n_mc: got {n_mc!r}; expected a positive whole number of Monte Carlo draws"
        )
    psc = check_path(psc, "psc", allow_none=True)
    pscz = check_path(pscz, "pscz", allow_none=True)
    out_dir = check_path(out_dir, "out_dir", allow_none=True)
    if not _whole(seed) or not 0 <= int(seed) < 2**63:
        raise InputError(f"seed: got {seed!r}; expected a whole number in [0, 2**63)")
    if not isinstance(band, bool | np.bool_):
        raise InputError(f"band: got {band!r}; expected True or False")
    if progress is not None and not callable(progress):
        raise InputError(f"progress: got {progress!r}; expected None or progress(stage, i, n)")
    if n_rows is not None and (not _whole(n_rows) or int(n_rows) < 1):
        raise InputError(f"n_rows: got {n_rows!r}; expected a positive whole number of rows")
    n_stages = len(STAGES) - (out_dir is None)
    timings: dict[str, float] = {}
    t_all = time.perf_counter()

    def stage(i: int) -> float:
        if progress is not None:
            progress(STAGES[i], i, n_stages)
        return time.perf_counter()

    # 1. inputs -------------------------------------------------------------------------
    t0 = stage(0)
    if out_dir is not None:
        from catalog.atomic import check_out_dir

        check_out_dir(out_dir)  # before the (possibly long) build
    # four arguments when n_rows is not used: the signature the tests' fakes implement
    args = (sky, psc, pscz, seed) if n_rows is None else (sky, psc, pscz, seed, n_rows)
    psc_df, pscz_df, prov_in = _resolve_inputs(*args)
    if len(psc_df) == 0:
        raise InputError(f"PSC input {prov_in.get('psc_source', psc)}: no rows; expected sources")
    provenance = dict(prov_in)
    provenance.update(
        seed=int(seed),
        n_mc=int(n_mc),
        band=bool(band),
        sed=sed_provenance(sed),
        ecliptic_frame=ECLIPTIC_FRAME,
        created_utc=_dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        **version_info(),
        n_rows=len(psc_df),
        synthetic_n_rows=(
            int(n_rows) if n_rows is not None and prov_in.get("sky") == "synthetic" else None
        ),
        # the seed the synthetic sky was generated with in this build (None: read from a
        # file, whose own provenance says how it was made)
        synthetic_seed=(
            int(seed)
            if prov_in.get("sky") == "synthetic" and prov_in.get("sky_generated", True)
            else None
        ),
    )
    timings["inputs"] = time.perf_counter() - t0

    # 2. coordinates --------------------------------------------------------------------
    t0 = stage(1)
    df = add_coordinates(psc_df.reset_index(drop=True))
    timings["coordinates"] = time.perf_counter() - t0

    # 3. PSCz match -> class ------------------------------------------------------------
    t0 = stage(2)
    ids = np.asarray(_match_pscz(df, pscz_df), dtype=object)
    if ids.shape != (len(df),):
        raise InputError(f"PSCz match returned {ids.shape} ids for {len(df)} PSC rows")
    ids = np.where(pd.isna(ids), "", ids).astype(str)
    df["pscz_id"] = ids
    df["class"] = np.where(ids != "", "extragalactic", "galactic")
    if sed == "calibrated" and "cz" in pscz_df.columns:
        # The calibrated galaxy model uses the PSCz velocity (redshift and luminosity).
        cz = pscz_df.drop_duplicates("pscz_id").set_index("pscz_id")["cz"]
        df["cz"] = cz.reindex(ids).to_numpy(dtype=float)
    timings["pscz_match"] = time.perf_counter() - t0

    # 4. cuts ---------------------------------------------------------------------------
    t0 = stage(3)
    df = apply_cuts(df)
    sel = df["selected"].to_numpy()
    timings["cuts"] = time.perf_counter() - t0

    # 5. SEDs on the selected rows only -------------------------------------------------
    t0 = stage(4)
    sel_idx = np.nonzero(sel)[0]
    from catalog.resources import check_flux_mc

    check_flux_mc(sel_idx.size, int(n_mc), option="n_mc (--mc)")
    pred = _predict_fluxes(df.iloc[sel_idx], int(n_mc), int(seed), bool(band), sed=sed)
    if len(pred) != sel_idx.size:
        raise RuntimeError("predict_fluxes returned a frame of the wrong length")
    pred = pred.reset_index(drop=True)
    for col in pred.columns:
        vals = pred[col].to_numpy()
        if vals.dtype.kind in "fiu":
            full = np.full(len(df), np.nan)
        else:
            default = "not_selected" if col == "sed_flag" else "none"
            full = np.full(len(df), default, dtype=object)
        full[sel_idx] = vals
        df[col] = full.astype(str) if full.dtype == object else full
    for f in PLANCK_FREQS_GHZ:
        df[f"snr_{f}"] = df[f"s{f}_jy"].to_numpy(float) / HFI_RING_NOISE_JY[f]
    # recorded in every file: a catalogue without uncertainties says so, and why
    provenance["flux_uncertainties"] = flux_uncertainty_record(pred, int(n_mc))
    timings["sed"] = time.perf_counter() - t0

    # The synthetic sky says how close it comes to the published statistics it stands for
    # (the sky generated here: a file labelled synthetic may be a selection or a part of it).
    if provenance["sky"] == "synthetic" and provenance.get("sky_generated", True):
        provenance["synthetic_calibration"] = _synthetic_calibration(df)

    order = [c for c in SCHEMA_HEAD if c in df.columns]
    order += [c for c in BAND_COLUMNS if c in df.columns] + list(SNR_COLUMNS)
    order += [c for c in df.columns if c not in order]
    flagged = df[order]
    flagged.attrs = {
        "sky": provenance["sky"],
        "synthetic": provenance["sky"] == "synthetic",
        "source": provenance.get("psc_source", ""),
        "provenance": provenance,
    }
    catalog = flagged.iloc[sel_idx].reset_index(drop=True)
    catalog.attrs = dict(flagged.attrs)

    # 6. write --------------------------------------------------------------------------
    paths: dict[str, Path] = {}
    if out_dir is not None:
        t0 = stage(5)
        from catalog.export import write_catalog

        paths = write_catalog(catalog, out_dir, provenance=provenance, flagged=flagged)
        timings["write"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_all
    if progress is not None:
        progress("done", n_stages, n_stages)

    summary = _summary(flagged, catalog, pred, provenance, paths, timings)
    return BuildResult(catalog, flagged, summary, paths, provenance)


def _synthetic_calibration(df: pd.DataFrame) -> dict:
    """Calibration summary of a synthetic-sky build (:mod:`catalog.sky_calibration`)."""
    from catalog.sky_calibration import SED_MODEL, calibration_summary

    rows = calibration_summary(df)
    keep = ("target", "source", "expected", "value", "difference", "tolerance", "rule", "ok")
    return {
        "sed_model": SED_MODEL,
        "n_targets": len(rows),
        "n_ok": int(sum(r["ok"] for r in rows)),
        "rows": [{k: r[k] for k in keep} for r in rows],
    }


def _summary(flagged, catalog, pred, provenance, paths, timings) -> dict:
    cuts = []
    cum = np.ones(len(flagged), dtype=bool)
    for c in CUT_COLUMNS:
        v = flagged[c].to_numpy()
        cum &= v
        cuts.append(
            {
                "cut": c,
                "description": CUT_DESCRIPTIONS[c],
                "passed": int(v.sum()),
                "kept_cumulative": int(cum.sum()),
            }
        )
    cls = catalog["class"].to_numpy(dtype=str)
    is_x = cls == "extragalactic"
    q25 = pd.to_numeric(catalog["q_25"], errors="coerce").to_numpy(float)
    flux_summary = _summarise_flags(pred) if len(pred) else None
    sed = {
        "models": _value_counts(catalog["sed_model"]) if len(catalog) else {},
        "flags": _value_counts(catalog["sed_flag"]) if len(catalog) else {},
        # Selected galaxies whose 25 um flux is only an upper limit, and how many of them
        # got catalog.flux's upper-limit treatment (sed_flag "s25_upper_limit"; the others
        # had no physical solution or bad input, see sed_flag).
        "extragalactic_q25_upper_limit": int((is_x & (q25 == 1)).sum()),
        "s25_upper_limit_treated": int((flux_summary or {}).get("s25_upper_limit", 0)),
        "no_physical_solution": int((flux_summary or {}).get("no_physical_solution", 0)),
    }
    return {
        "sky": provenance["sky"],
        "synthetic": provenance["sky"] == "synthetic",
        "warning": provenance.get("warning"),
        "psc_source": provenance.get("psc_source"),
        "pscz_source": provenance.get("pscz_source"),
        "rows_read": int(len(flagged)),
        "pscz_matched": int((flagged["pscz_id"].to_numpy(dtype=str) != "").sum()),
        "cuts": cuts,
        "selected": int(len(catalog)),
        "galactic": int((cls == "galactic").sum()),
        "stellar_controls": stellar_controls(flagged),
        "extragalactic": int(is_x.sum()),
        "sed": sed,
        "n_mc": provenance.get("n_mc"),
        "flux_uncertainties": provenance.get("flux_uncertainties"),
        # what the build wants its user to know (the CLI prints each as a "note:" line)
        "notes": [n for n in [(provenance.get("flux_uncertainties") or {}).get("note")] if n],
        "band": provenance.get("band"),
        "sed_model": provenance.get("sed", {}).get("galaxies", {}).get("model"),
        "ecliptic_frame": ECLIPTIC_FRAME,
        "synthetic_calibration": provenance.get("synthetic_calibration"),
        "paths": {k: str(v) for k, v in paths.items()},
        "timings_s": {k: round(v, 3) for k, v in timings.items()},
    }
