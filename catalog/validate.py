"""Validation of the SED extrapolation against measured submm fluxes.

Two public sets of measured fluxes (:mod:`catalog.validation_data` finds, caches or
downloads them when no file is given):

- **DustPedia** (``DustPedia_Combined_Photometry_2.2.csv``, Jy): IRAS 25/60/100 um ->
  predicted Planck 857/545/353 GHz versus the measured ``Planck_350/550/850`` (350/550/850
  um) fluxes. Nearby (< 40 Mpc): no redshift correction.
- **RIFSCz x H-ATLAS** (``iras_sample_data.csv``, mJy): IRAS 25/60/100 -> predicted 350 um
  versus measured ``HAT_S350`` (SPIRE). 0.025 < z < 0.19: the models are evaluated in the
  observed frame with every temperature divided by ``1 + z`` (a greybody redshifts into a
  greybody of temperature T / (1 + z)), so the temperatures are rest-frame ones.

Models: ``paper`` (the 2003 two-component model, beta = 2, T_c = 20.9 K, exact solve from
S25/S60/S100, warm-only fallback for a 25 um limit) and ``calibrated``
(:mod:`catalog.sed_calibrated`). The calibrated model is scored honestly: on DustPedia by
k-fold cross-validation (every galaxy predicted by a model fitted without it), on H-ATLAS
by a model fitted on all of DustPedia (H-ATLAS takes no part in any fit). Its inputs
beyond the IRAS fluxes: the luminosity distance (DustPedia ``dist``; H-ATLAS from ``z``),
the DustPedia aperture semi-major axis (``semimaj_arcsec``; the H-ATLAS galaxies are point
sources to IRAS), and, for the fit only, the DustPedia 143 GHz flux (``Planck_2100``):
a galaxy with more 143 GHz emission than any dust spectrum through its 353 GHz flux is
radio-loud and is not fitted (:func:`non_thermal_143`).

Usable galaxy: S60 and S100 positive with S/N >= 3 (like the catalogue's "not an upper
limit" rule); S25 positive with S/N >= 3 is a detection, anything else is a 25 um upper
limit; a physical solution of the model; a finite, positive measurement in the band.
Everything dropped is counted with the reason.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from catalog import censored, sed
from catalog import sed_calibrated as cal
from catalog.errors import InputError
from catalog.flux import FLAG_NO_SOLUTION, FLAG_S25_LIMIT, fit_galaxies

SNR_MIN = 3.0
SED_CHOICES = ("paper", "calibrated")
#: Folds of the DustPedia cross-validation and the seed of their partition.
K_FOLDS = 5
CV_SEED = 0

#: DustPedia Planck columns (named by wavelength in um) -> HFI channel (GHz).
DUSTPEDIA_PLANCK = {"857": "Planck_350", "545": "Planck_550", "353": "Planck_850"}
SPIRE_350_NU_HZ = sed.C_LIGHT / 350e-6


def _read_csv(path: Path, needed: list[str], what: str) -> pd.DataFrame:
    if not path.exists():
        raise InputError(f"{what} file {path}: not found")
    try:
        df = pd.read_csv(path, low_memory=False)  # (no DtypeWarning on a mixed file)
    except (pd.errors.ParserError, UnicodeDecodeError, pd.errors.EmptyDataError) as exc:
        raise InputError(f"{what} file {path}: not a readable CSV ({exc})") from None
    missing = [c for c in needed if c not in df.columns]
    if missing:
        raise InputError(f"{what} file {path}: missing column(s) {', '.join(missing)}")
    for c in needed:
        try:
            df[c] = pd.to_numeric(df[c], errors="raise").astype(float)
        except (ValueError, TypeError):
            raise InputError(f"{what} file {path}: column {c} is not numeric") from None
    return df


def _detected(v, e):
    return np.isfinite(v) & np.isfinite(e) & (v > 0) & (e >= 0) & (v >= SNR_MIN * e)


def _percentiles(ratio):
    if ratio.size == 0:
        return None, None, None
    p16, med, p84 = np.percentile(ratio, [16, 50, 84])
    return float(med), float(p16), float(p84)


def _models(s25, e25, s60, e60, s100, e100, t_cold_k, iras_colour=False):
    """Galaxy fits of a validation set, with drop reasons (before any band)."""
    det25 = _detected(s25, e25)
    ok60 = _detected(s60, e60)
    ok100 = _detected(s100, e100)
    usable = ok60 & ok100
    gm = fit_galaxies(
        np.where(det25, s25, np.nan),
        s60,
        s100,
        ~det25,
        t_cold_k=np.asarray(t_cold_k),
        iras_colour=iras_colour,
    )
    fitted = usable & gm.fit.ok
    reasons = np.where(
        ~(np.isfinite(s60) & np.isfinite(s100)),
        "no_iras_60_100",
        np.where(
            ~usable,
            "iras_60_or_100_below_snr_3",
            np.where(gm.flag == FLAG_NO_SOLUTION, "no_physical_solution", ""),
        ),
    )
    return gm, fitted, reasons, gm.flag == FLAG_S25_LIMIT


def _split_keys(prefix, ratio):
    med, p16, p84 = _percentiles(ratio)
    return {
        f"n_{prefix}": int(ratio.size),
        f"median_ratio_{prefix}": med,
        f"p16_{prefix}": p16,
        f"p84_{prefix}": p84,
    }


def _censored_keys(pred, meas, fitted, s25_limit, selection) -> dict:
    """Censored statistics (:func:`catalog.censored.censored_ratio`), overall and per subset.

    Every fitted galaxy is scored: those with a value by their ratio, those without as
    below the catalogue's limit (``selection``).
    """
    has = np.isfinite(meas)
    selection, note = selection
    keys = {"selection": {**selection.as_dict(), **note}}
    for suf, sub in (("", fitted), ("_s25_detected", fitted & ~s25_limit),
                     ("_s25_upper_limit", fitted & s25_limit)):  # fmt: skip
        c = censored.censored_ratio(pred[sub], meas[sub], has[sub], selection)
        keys.update({
            f"median_ratio_cens{suf}": c["median"], f"p16_cens{suf}": c["p16"],
            f"p84_cens{suf}": c["p84"], f"median_lo_cens{suf}": c["median_lo"],
            f"median_hi_cens{suf}": c["median_hi"],
            f"n_cens{suf}": c["n_entries"] + c["n_censored"], f"n_missing{suf}": c["n_censored"],
        })  # fmt: skip
    return keys


def _spire_keys(pred_spire, spire, fitted, s25_limit, has_value) -> dict:
    """Predicted / measured at the nearest SPIRE band, over every galaxy SPIRE measured.

    SPIRE's aperture fluxes are not flux-limited (a faint galaxy has a small or negative
    value, not none), so this score is not conditioned on the measured flux. The ratio's
    percentiles are those of ``measured / predicted`` inverted (``1 / median``, ``1 / p84``,
    ``1 / p16``): identical to predicted / measured where every value is positive, and
    defined where some are not. ``*_with_value`` / ``*_without_value``: the galaxies with /
    without a value in the Planck band (what the Planck scoring keeps / cannot see).
    """
    pred_spire, (col, _nu, flux, _err) = pred_spire, spire
    ok = fitted & np.isfinite(flux) & np.isfinite(pred_spire) & (pred_spire > 0)
    keys = {"spire_column": col}
    for suf, sub in (("", ok), ("_s25_detected", ok & ~s25_limit),
                     ("_s25_upper_limit", ok & s25_limit)):  # fmt: skip
        for part, m in (("", sub), ("_with_value", sub & has_value),
                        ("_without_value", sub & ~has_value)):  # fmt: skip
            q = flux[m] / pred_spire[m]
            med = p16 = p84 = None
            if q.size:
                q16, q50, q84 = np.percentile(q, [16, 50, 84])
                med = float(1 / q50) if q50 > 0 else None
                p16 = float(1 / q84) if q84 > 0 else None
                p84 = float(1 / q16) if q16 > 0 else None
            keys.update({f"median_ratio_spire{part}{suf}": med, f"p16_spire{part}{suf}": p16,
                         f"p84_spire{part}{suf}": p84, f"n_spire{part}{suf}": int(m.sum())})  # fmt: skip
    return keys


def _row(set_name, band, pred, pred_band, meas, fitted, reasons, s25_limit, extra=None,
         selection=None):  # fmt: skip
    good_meas = np.isfinite(meas) & (meas > 0)
    use = fitted & good_meas
    dropped = {}
    for r in np.unique(reasons[reasons != ""]):
        dropped[str(r)] = int(np.sum(reasons == r))
    no_meas = fitted & ~np.isfinite(meas)
    neg_meas = fitted & np.isfinite(meas) & ~(meas > 0)
    if no_meas.any():
        dropped["no_measurement"] = int(no_meas.sum())
    if neg_meas.any():
        dropped["measurement_non_positive"] = int(neg_meas.sum())
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = pred[use] / meas[use]
    med, p16, p84 = _percentiles(ratio)
    lim = s25_limit[use]
    row = {
        "set": set_name,
        "band": band,
        "model": "paper",
        "n": int(use.sum()),
        "median_ratio": med,
        "p16": p16,
        "p84": p84,
        "prediction": "monochromatic",
        "n_input": int(len(meas)),
        "n_s25_upper_limit": int(lim.sum()),
        **_split_keys("s25_detected", ratio[~lim]),
        **_split_keys("s25_upper_limit", ratio[lim]),
        "dropped": dropped,
    }
    if pred_band is not None:
        rb = pred_band[use] / meas[use]
        mb, b16, b84 = _percentiles(rb)
        row.update(
            {
                "median_ratio_band": mb,
                "p16_band": b16,
                "p84_band": b84,
                "median_band_over_mono": _percentiles(pred_band[use] / pred[use])[0],
            }
        )
    if selection is not None:
        row.update(_censored_keys(pred, meas, fitted, s25_limit, selection))
    if extra:
        row.update(extra)
    return row, use, ratio


def _two_comp_band(bp, fit):
    return bp.greybody_band_jy(fit.n_warm, fit.t_warm_k, fit.beta) + bp.greybody_band_jy(
        fit.n_cold, fit.t_cold_k, fit.beta
    )


def _iras_cc_keys(fluxes, t_cold_k, pred_fn, meas) -> dict:
    """Predicted/measured when the IRAS inputs are colour-corrected with the model itself."""
    try:
        gm, fitted, _, _ = _models(*fluxes, t_cold_k, iras_colour=True)
    except InputError as exc:  # transmission curves absent: say so, keep the baseline
        return {"iras_cc_note": str(exc)}
    use = fitted & np.isfinite(meas) & (meas > 0)
    med, p16, p84 = _percentiles(pred_fn(gm.fit)[use] / meas[use])
    return {"n_iras_cc": int(use.sum()), "median_ratio_iras_cc": med, "p16_iras_cc": p16,
            "p84_iras_cc": p84}  # fmt: skip


# ------------------------------------------------------------------ the measured sets
class _Set:
    """One measured set: IRAS fluxes and errors (Jy), redshift, measured bands (Jy)."""

    def __init__(self, name, path, ids, v, e, z, meas, err, columns, nu_hz, dist_mpc,
                 size_arcmin=None):  # fmt: skip
        self.name, self.path, self.ids = name, path, ids
        self.v, self.e, self.z = v, e, z
        self.dist_mpc = dist_mpc
        self.size_arcmin = np.full(len(z), np.nan) if size_arcmin is None else size_arcmin
        self.non_thermal = np.zeros(len(z), bool)
        #: band -> (catalogue selection, how its flux was estimated) where the measured
        #: values are a flux-limited catalogue's (:func:`catalogue_selection`).
        self.selection: dict = {}
        #: band -> (column, nu_hz, flux, err): the nearest SPIRE band, measured for nearly
        #: every galaxy (not flux-limited), for :func:`_spire_keys`.
        self.spire: dict = {}
        self.meas, self.err, self.columns, self.nu_hz = meas, err, columns, nu_hz

    @property
    def fluxes(self):
        v, e = self.v, self.e
        return (v[25], e[25], v[60], e[60], v[100], e[100])

    def fit_sample(self) -> tuple[cal.FitSample, np.ndarray]:
        """Galaxies usable by the calibrated model (60/100 um detected), and their rows."""
        v, e = self.v, self.e
        usable = _detected(v[60], e[60]) & _detected(v[100], e[100])
        with np.errstate(divide="ignore", invalid="ignore"):
            _, ok_star = sed.temperature_from_ratio(v[60] / v[100], sed.IRAS_NU_HZ[60],
                                                    sed.IRAS_NU_HZ[100], 2.0)  # fmt: skip
        idx = np.flatnonzero(usable & ok_star)
        meas = np.stack([self.meas[b][idx] for b in self.meas])
        err = np.stack([self.err[b][idx] for b in self.err])
        sample = cal.FitSample(
            ids=np.asarray(self.ids)[idx], nu_hz=np.asarray(self.nu_hz, float),
            s60=v[60][idx], s100=v[100][idx], e60=e[60][idx], e100=e[100][idx],
            s25_limit=~_detected(v[25], e[25])[idx], z=self.z[idx], meas_jy=meas, err_jy=err,
            log_lum=cal.log_lum60(v[60][idx], self.dist_mpc[idx]),
            size_arcmin=self.size_arcmin[idx], non_thermal=self.non_thermal[idx],
        )  # fmt: skip
        return sample, idx


def load_dustpedia(path) -> _Set:
    """Read the DustPedia combined photometry (Jy) into a measured set."""
    path = Path(path)
    iras = [f"IRAS_{b}" for b in (25, 60, 100)]
    cols = list(DUSTPEDIA_PLANCK.values())
    needed = iras + [f"{c}_err" for c in iras] + cols
    df = _read_csv(path, needed, "DustPedia")
    n = len(df)
    err_of = {}
    for freq, col in DUSTPEDIA_PLANCK.items():
        ec = f"{col}_err"
        err_of[freq] = (
            pd.to_numeric(df[ec], errors="coerce").to_numpy(float)
            if ec in df.columns
            else np.full(n, np.nan)
        )
    ids = df["name"].astype(str).to_numpy() if "name" in df.columns else np.arange(n).astype(str)
    # Distances (Mpc) give the luminosity descriptor of the calibrated model; without the
    # column it takes its reference value.
    dist, size = (
        pd.to_numeric(df[c], errors="coerce").to_numpy(float) / scale
        if c in df.columns
        else np.full(n, np.nan)
        for c, scale in (("dist", 1.0), ("semimaj_arcsec", 60.0))
    )
    ds = _Set(
        "dustpedia", path, ids,
        {b: df[f"IRAS_{b}"].to_numpy() for b in (25, 60, 100)},
        {b: df[f"IRAS_{b}_err"].to_numpy() for b in (25, 60, 100)},
        np.zeros(n),
        {f: df[c].to_numpy() for f, c in DUSTPEDIA_PLANCK.items()},
        err_of, dict(DUSTPEDIA_PLANCK), [int(f) * 1e9 for f in DUSTPEDIA_PLANCK], dist, size,
    )  # fmt: skip
    for freq in DUSTPEDIA_PLANCK:
        ref = SPIRE_REFERENCE[freq]
        if {ref, f"{ref}_err"} <= set(df.columns) and np.isfinite(err_of[freq]).any():
            spire, spire_err = (pd.to_numeric(df[c], errors="coerce").to_numpy(float)
                                for c in (ref, f"{ref}_err"))  # fmt: skip
            ds.spire[freq] = (ref, SPIRE_NU_HZ[ref], spire, spire_err)
            try:
                ds.selection[freq] = catalogue_selection(
                    ds.meas[freq], err_of[freq], spire, spire_err, ref
                )
            except InputError:  # too few galaxies to tell: plain statistics only
                pass
    if {"Planck_2100", "Planck_2100_err"} <= set(df.columns):
        s143, e143 = (pd.to_numeric(df[c], errors="coerce").to_numpy(float)
                      for c in ("Planck_2100", "Planck_2100_err"))  # fmt: skip
        ds.non_thermal = non_thermal_143(s143, e143, ds.meas["353"])
    return ds


#: The DustPedia Planck fluxes are compact-source catalogue entries (a galaxy has a value
#: only where the catalogue detected it); the Herschel SPIRE aperture fluxes exist for
#: nearly every galaxy (negative values included): the catalogue's detection probability
#: is measured against the nearest SPIRE band (350 um for 857 GHz, 500 um for 545 and
#: 353 GHz), scaled to the Planck band by the median Planck / SPIRE ratio of the galaxies
#: measured at S/N >= BRIGHT_SNR in both.
SPIRE_REFERENCE = {"857": "SPIRE_350", "545": "SPIRE_500", "353": "SPIRE_500"}
SPIRE_NU_HZ = {"SPIRE_350": sed.C_LIGHT / 350e-6, "SPIRE_500": sed.C_LIGHT / 500e-6}
BRIGHT_SNR = 10.0


def catalogue_selection(planck, planck_err, spire, spire_err, spire_name="SPIRE"):
    """Detection probability of the Planck catalogue in one band, and how it was measured.

    Parameters
    ----------
    planck, planck_err : array_like
        The band's values (NaN: no catalogue entry) and errors (Jy).
    spire, spire_err : array_like
        A SPIRE band measured for (nearly) every galaxy (Jy).
    spire_name : str
        Its name, for the note.

    Returns
    -------
    (Selection, dict)
        The selection (:func:`catalog.censored.fit_selection` against
        ``colour * spire``) and ``{"flux_from", "colour", "n_colour"}``.

    Raises
    ------
    InputError
        Fewer than ``censored.MIN_ENTRIES`` bright galaxies to set the colour, or too few
        galaxies with / without an entry.
    """
    pl, pe, sp, se = (np.asarray(a, float) for a in (planck, planck_err, spire, spire_err))
    with np.errstate(divide="ignore", invalid="ignore"):
        bright = _detected(pl, pe) & (pl >= BRIGHT_SNR * pe) & _detected(sp, se) & (
            sp >= BRIGHT_SNR * se)  # fmt: skip
    if bright.sum() < censored.MIN_ENTRIES:
        raise InputError(
            f"catalogue selection: got {int(bright.sum())} galaxies bright in both the "
            f"Planck band and {spire_name}; expected at least {censored.MIN_ENTRIES}"
        )
    colour = float(np.median(pl[bright] / sp[bright]))
    sel = censored.fit_selection(colour * sp, np.isfinite(pl))
    return sel, {"flux_from": f"{spire_name} x {colour:.3f}", "colour": colour,
                 "n_colour": int(bright.sum())}  # fmt: skip


#: Flattest dust spectrum allowed from 353 to 143 GHz: a beta = 1 greybody at 10 K (colder
#: or flatter than any galaxy's dust); more 143 GHz flux than that is synchrotron or free-free.
R143_353_DUST_MAX = float(
    sed.greybody_jy(143e9, 1.0, 10.0, 1.0) / sed.greybody_jy(353e9, 1.0, 10.0, 1.0)
)


def non_thermal_143(s143, e143, s353):
    """True where the 143 GHz flux exceeds any dust spectrum through S353 by > 2 sigma.

    Such galaxies (radio-loud AGN: Cen A, M87, ...) have submm fluxes that a dust model
    cannot predict; the calibrated model is not fitted on them (they are still scored).
    """
    with np.errstate(invalid="ignore"):
        return np.asarray(
            _detected(s143, e143) & np.isfinite(s353)
            & (s143 - 2.0 * e143 > R143_353_DUST_MAX * s353)
        )  # fmt: skip


def load_hatlas(path) -> _Set:
    """Read the RIFSCz x H-ATLAS sample (mJy) into a measured set (Jy)."""
    path = Path(path)
    needed = ["z", "IRAS_S25", "IRAS_S60", "IRAS_S100", "IRAS_E25", "IRAS_E60", "IRAS_E100"]
    needed += ["HAT_S350"]
    df = _read_csv(path, needed, "H-ATLAS")
    mjy = 1e-3  # the file is in mJy
    n = len(df)
    e350 = (
        pd.to_numeric(df["HAT_E350"], errors="coerce").to_numpy(float) * mjy
        if "HAT_E350" in df.columns
        else np.full(n, np.nan)
    )
    z = df["z"].to_numpy()
    return _Set(
        "hatlas", path, np.array([f"row{i + 1}" for i in range(n)]),
        {b: df[f"IRAS_S{b}"].to_numpy() * mjy for b in (25, 60, 100)},
        {b: df[f"IRAS_E{b}"].to_numpy() * mjy for b in (25, 60, 100)},
        np.where(np.isfinite(z), z, 0.0),
        {"857": df["HAT_S350"].to_numpy() * mjy}, {"857": e350}, {"857": "HAT_S350"},
        [SPIRE_350_NU_HZ], cal.luminosity_distance_mpc(np.where(np.isfinite(z), z, np.nan)),
    )  # fmt: skip


# ------------------------------------------------------------------ the 2003 model
def _paper_rows(ds: _Set, band: bool):
    tc = sed.T_COLD_K / (1.0 + ds.z)
    gm, fitted, reasons, s25_limit = _models(*ds.fluxes, tc)
    rows, plots = [], []
    for (freq, col), nu in zip(ds.columns.items(), ds.nu_hz, strict=True):
        pred = gm.fit.predict_jy(nu)
        pred_band = None
        if band:
            from catalog.bandpass import load_planck_bandpass, load_transmission_dat

            bp = load_planck_bandpass(int(freq)) if ds.name == "dustpedia" else (
                load_transmission_dat("SPIRE_350"))  # fmt: skip
            pred_band = _two_comp_band(bp, gm.fit)
        meas = ds.meas[freq]
        extra = {"measured_column": col}
        if ds.name == "hatlas":
            extra["wavelength_um"] = 350
        row, use, _ = _row(ds.name, freq, pred, pred_band, meas, fitted, reasons, s25_limit,
                           extra=extra, selection=ds.selection.get(freq))  # fmt: skip
        row.update(_iras_cc_keys(ds.fluxes, tc, lambda fit, nu=nu: fit.predict_jy(nu), meas))
        if freq in ds.spire:
            row.update(_spire_keys(gm.fit.predict_jy(ds.spire[freq][1]), ds.spire[freq], fitted,
                                   s25_limit, np.isfinite(meas)))  # fmt: skip
        rows.append(row)
        title = f"Planck {freq} GHz" if ds.name == "dustpedia" else "SPIRE 350 um"
        plots.append((title, pred[use], meas[use], s25_limit[use]))
    return rows, plots


def validate_dustpedia(path, *, band=True):
    """DustPedia rows of the 2003 model, plus plotting data."""
    ds = load_dustpedia(path)
    return (*_paper_rows(ds, band), str(ds.path))


def validate_hatlas(path, *, band=True):
    """RIFSCz x H-ATLAS rows (350 um) of the 2003 model, plus plotting data."""
    ds = load_hatlas(path)
    return (*_paper_rows(ds, band), str(ds.path))


# ------------------------------------------------------------------ the calibrated model
def _calibrated_rows(ds: _Set, pred_sample, idx, evaluation: str, pred_spire=None):
    """Rows of the calibrated model from its (held-out) predictions of ``ds``'s galaxies."""
    n = len(ds.z)
    v, e = ds.v, ds.e
    usable = _detected(v[60], e[60]) & _detected(v[100], e[100])
    s25_limit = ~_detected(v[25], e[25])
    rows, plots = [], []
    for j, ((freq, col), _nu) in enumerate(zip(ds.columns.items(), ds.nu_hz, strict=True)):
        pred = np.full(n, np.nan)
        pred[idx] = pred_sample[j]
        fitted = usable & np.isfinite(pred)
        reasons = np.where(
            ~(np.isfinite(v[60]) & np.isfinite(v[100])),
            "no_iras_60_100",
            np.where(~usable, "iras_60_or_100_below_snr_3",
                     np.where(~np.isfinite(pred), "no_physical_solution", "")),
        )  # fmt: skip
        extra = {"measured_column": col, "model": "calibrated", "evaluation": evaluation}
        if ds.name == "hatlas":
            extra["wavelength_um"] = 350
        row, use, _ = _row(ds.name, freq, pred, None, ds.meas[freq], fitted, reasons, s25_limit,
                           extra=extra, selection=ds.selection.get(freq))  # fmt: skip
        if pred_spire is not None and freq in pred_spire:
            ps = np.full(n, np.nan)
            ps[idx] = pred_spire[freq]
            row.update(_spire_keys(ps, ds.spire[freq], fitted, s25_limit,
                                   np.isfinite(ds.meas[freq])))  # fmt: skip
        rows.append(row)
        title = f"Planck {freq} GHz" if ds.name == "dustpedia" else "SPIRE 350 um"
        plots.append((title, pred[use], ds.meas[freq][use], s25_limit[use]))
    return rows, plots


def _cv_predict(cv, sample, nu_hz):
    """Out-of-fold predictions at ``nu_hz`` (each galaxy by its fold's model, aperture term
    included, as :func:`catalog.sed_calibrated.cross_validate` predicts its bands)."""
    out = np.full(len(sample), np.nan)
    size = np.where(np.isfinite(sample.size_arcmin), sample.size_arcmin, 0.0)
    for j, p in enumerate(cv.params):
        t = np.flatnonzero(cv.fold == j)
        te = sample.subset(t)
        out[t] = cal.predict_jy(p, [nu_hz], te.s60, te.s100, te.s25_limit, te.z,
                                te.log_lum)[0] * np.exp(p.theta[11] * size[t])  # fmt: skip
    return out


def validate_calibrated(
    dp: _Set, ha: _Set, *, k_folds=K_FOLDS, seed=CV_SEED, fit=None, processes=1
):
    """Calibrated-model rows: DustPedia cross-validated, H-ATLAS independent.

    With the default fitter, the ``k_folds + 1`` fits (the folds and all of DustPedia) run
    side by side in up to ``processes`` processes (None: one per core; the default 1 fits
    them here, one by one); a ``fit`` given here runs in this process.

    Returns
    -------
    rows, plots_dustpedia, plots_hatlas, info
        ``info`` holds the parameters fitted on all of DustPedia (used for H-ATLAS), the
        fold sizes and the evaluation scheme.
    """
    sample, idx = dp.fit_sample()
    pool = cal.fit_executor(int(k_folds) + 1, processes) if fit is None else None
    fit = cal.fit_params if fit is None else fit
    if pool is None:
        cv = cal.cross_validate(sample, k=k_folds, seed=seed, fit=fit)
        full = fit(sample)
    else:
        with pool:
            full_f = pool.submit(fit, sample)
            cv = cal.cross_validate(sample, k=k_folds, seed=seed, fit=fit, executor=pool)
            full = full_f.result()
    spire = {f: _cv_predict(cv, sample, nu) for f, (_c, nu, _v, _e) in dp.spire.items()}
    d_rows, d_plots = _calibrated_rows(
        dp, cv.pred_jy, idx, f"{k_folds}-fold cross-validation (seed {seed})", spire
    )
    hs, hidx = ha.fit_sample()
    pred_h = cal.predict_jy(full, hs.nu_hz, hs.s60, hs.s100, hs.s25_limit, hs.z, hs.log_lum)
    h_rows, h_plots = _calibrated_rows(
        ha, pred_h, hidx, "independent test: model fitted on all DustPedia galaxies"
    )
    info = {
        "k_folds": int(k_folds),
        "cv_seed": int(seed),
        "fold_sizes": [int(np.sum(cv.fold == j)) for j in range(int(k_folds))],
        "params_all_dustpedia": full.as_dict(),
        "n_fit_galaxies": len(sample),
    }
    return d_rows + h_rows, d_plots, h_plots, info


#: The accuracy targets on held-out galaxies (median predicted / measured, per set).
TARGET_MEDIAN = {"dustpedia": (0.9, 1.1), "hatlas": (0.8, 1.25)}


def decide(rows) -> dict:
    """Does the calibrated model beat the 2003 model on held-out galaxies everywhere?

    For each (set, band) and each 25 um subset (detected / upper limit), two questions:

    - **beats the 2003 model**: its median predicted/measured is closer to 1 (in log,
      ``|ln median|`` smaller) *and* its p16-p84 spread (``p84 / p16``) is narrower;
    - **meets the targets**: its median lies in ``TARGET_MEDIAN[set]`` and its spread is
      narrower.

    ``calibrated_wins`` (every cell beats the 2003 model) is the rule for the default
    galaxy model; ``meets_targets`` (every cell meets the targets) says whether the
    model is as accurate as asked of it. Returns both verdicts and the checks.

    Examples
    --------
    >>> row = lambda m, med, a, b: {"set": "hatlas", "band": "857", "model": m,
    ...     **{f"{k}_{s}": v for s in ("s25_detected", "s25_upper_limit")
    ...        for k, v in (("median_ratio", med), ("p16", a), ("p84", b), ("n", 9))}}
    >>> d = decide([row("paper", 2.0, 1.0, 3.0), row("calibrated", 1.3, 1.0, 2.0)])
    >>> d["calibrated_wins"], d["meets_targets"]
    (True, False)
    """
    by = {(r["set"], r["band"], r["model"]): r for r in rows}
    checks = []
    for (set_name, band, model), c in by.items():
        if model != "calibrated" or (set_name, band, "paper") not in by:
            continue
        p = by[(set_name, band, "paper")]
        lo, hi = TARGET_MEDIAN[set_name]
        for sub in ("s25_detected", "s25_upper_limit"):
            med = c[f"median_ratio_{sub}"]
            med_p = p[f"median_ratio_{sub}"]
            width_c = _width(c, sub)
            width_p = _width(p, sub)
            ok_med = med is not None and lo <= med <= hi
            closer = (
                med is not None and med > 0 and med_p is not None and med_p > 0
                and abs(np.log(med)) < abs(np.log(med_p))
            )  # fmt: skip
            ok_w = width_c is not None and width_p is not None and width_c < width_p
            checks.append({
                "set": set_name, "band": band, "subset": sub, "n": c[f"n_{sub}"],
                "median_calibrated": med, "median_paper": med_p,
                "median_range": [lo, hi], "width_calibrated": width_c, "width_paper": width_p,
                "median_closer": bool(closer), "median_ok": bool(ok_med),
                "narrower": bool(ok_w),
            })  # fmt: skip
    wins = bool(checks) and all(ch["median_closer"] and ch["narrower"] for ch in checks)
    meets = bool(checks) and all(ch["median_ok"] and ch["narrower"] for ch in checks)
    return {"calibrated_wins": wins, "meets_targets": meets, "checks": checks}


def _width(row, sub):
    """p84/p16 of a subset (a ratio of ratios: the spread in log is what matters)."""
    a, b = row.get(f"p16_{sub}"), row.get(f"p84_{sub}")
    return None if a is None or b is None or a <= 0 else float(b / a)


# ------------------------------------------------------------------ plots and report
def _plot(set_name, panels, plot_dir: Path, model: str = "paper") -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from catalog.atomic import atomic_path

    label = MODEL_LABELS[model]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 4.2), squeeze=False)
    for ax, (title, pred, meas, lim) in zip(axes[0], panels, strict=True):
        if pred.size:
            ax.loglog(meas[~lim], pred[~lim], "o", ms=3, alpha=0.7, label="S25 detected")
            ax.loglog(meas[lim], pred[lim], "s", ms=3, alpha=0.7, label="S25 upper limit")
            lo = min(pred.min(), meas.min()) / 1.5
            hi = max(pred.max(), meas.max()) * 1.5
            ax.plot([lo, hi], [lo, hi], "k-", lw=1, label="1:1")
            ax.set_xlim(lo, hi)
            ax.set_ylim(lo, hi)
            med = np.median(pred / meas)
            ax.set_title(f"{set_name}: {title}\nn={pred.size}, median pred/meas={med:.2f}",
                         fontsize=9)  # fmt: skip
        else:
            ax.set_title(f"{set_name}: {title}\n(no usable galaxies)", fontsize=9)
        ax.set_xlabel("measured flux density (Jy)")
        ax.set_ylabel(f"predicted, {label} (Jy)")
        ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    suffix = "" if model == "paper" else f"_{model}"
    target = plot_dir / f"validation_{set_name}{suffix}.png"
    with atomic_path(target) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return str(target)


MODEL_LABELS = {
    "paper": "2003 two-component",
    "calibrated": "calibrated (held out)",
}


def run_validation(
    dustpedia=None,
    hatlas=None,
    *,
    plot_dir=None,
    band=True,
    progress=None,
    sed_model: str = "paper",
    k_folds: int = K_FOLDS,
    cv_seed: int = CV_SEED,
    download: bool = True,
    processes: int | None = 1,
) -> dict:
    """Predicted / measured submm fluxes of real galaxies.

    Parameters
    ----------
    dustpedia, hatlas : path, optional
        The DustPedia combined photometry CSV (Jy) and the RIFSCz x H-ATLAS CSV (mJy);
        default: a cached copy, else downloaded (:func:`catalog.validation_data.resolve`).
    plot_dir : path, optional
        Folder for the scatter plots ``validation_<set>[_calibrated].png`` (not written
        when None).
    band : bool
        Also give the 2003 model's colour-corrected band-integrated predictions (Planck
        HFI bandpasses for DustPedia, SPIRE 350 um for H-ATLAS): keys
        ``median_ratio_band``, ``p16_band``, ``p84_band``, ``median_band_over_mono``. Every
        2003-model row also has ``median_ratio_iras_cc`` (``p16_iras_cc``,
        ``p84_iras_cc``, ``n_iras_cc``): the prediction when the IRAS inputs are
        colour-corrected with the model.
    progress : callable, optional
        ``progress(stage, i, n)`` is called as the stages (sets, fits, plots) complete.
    sed_model : {"paper", "calibrated"}
        ``"calibrated"`` adds the calibrated model's rows (``model = "calibrated"``) beside
        the 2003 model's, scored on held-out galaxies, and the ``decision`` block.
    k_folds, cv_seed : int
        Folds and partition seed of the DustPedia cross-validation.
    download : bool
        Allow downloading a file that is neither given nor cached.
    processes : int or None
        Processes for the calibrated model's fits: 1 (default) fits them one by one in
        this process; N runs them side by side in up to N processes, None in one per core
        (about 3x faster on 2 cores; the result is the same to the bit). The processes are
        started afresh (``spawn``), so a script that asks for them needs the usual
        ``if __name__ == "__main__":`` guard.

    Returns
    -------
    dict
        ``{"sets": [{"set", "band", "model", "n", "median_ratio", "p16", "p84", ...}],
        "files": {...}, "plots": [...], "criteria": {...}}``, plus ``calibrated`` and
        ``decision`` with ``sed_model="calibrated"``.

    Raises
    ------
    InputError
        A file is missing (named) or lacks the needed columns (named).
    ServiceError
        No file given, none cached, and the download failed.

    Examples
    --------
    >>> rep = run_validation(plot_dir="reports/validation")  # doctest: +SKIP
    >>> [(r["set"], r["band"], r["median_ratio"]) for r in rep["sets"]]  # doctest: +SKIP
    """
    from catalog import validation_data
    from catalog.atomic import ensure_writable_dir

    if sed_model not in SED_CHOICES:
        raise InputError(
            f"sed_model: got {sed_model!r}; expected {' or '.join(map(repr, SED_CHOICES))}"
        )
    n_stages = 3 if sed_model == "paper" else 4

    def tick(stage, i):
        if progress is not None:
            progress(stage, i, n_stages)

    tick("DustPedia", 0)
    dp_path, dp_note = validation_data.resolve("dustpedia", dustpedia, download=download)
    dp = load_dustpedia(dp_path)
    d_rows, d_plots = _paper_rows(dp, band)
    tick("H-ATLAS", 1)
    ha_path, ha_note = validation_data.resolve("hatlas", hatlas, download=download)
    ha = load_hatlas(ha_path)
    h_rows, h_plots = _paper_rows(ha, band)
    report = {
        "sets": d_rows + h_rows,
        "files": {"dustpedia": str(dp_path), "hatlas": str(ha_path)},
        "file_sources": {"dustpedia": dp_note, "hatlas": ha_note},
        "criteria": {
            "iras_60_100": f"positive with S/N >= {SNR_MIN:g}",
            "iras_25": f"detection if positive with S/N >= {SNR_MIN:g}, else upper limit",
            "model": "paper: two-component, beta=2, T_c=20.9 K (rest frame), exact 25/60/100 "
            "solve, warm-only beta=2 fallback for a 25 um upper limit",
            "measurement": "finite and > 0",
            "ratio": "predicted / measured; median and 16/84 percentiles, overall and per "
            "25 um subset (*_s25_detected, *_s25_upper_limit)",
            "iras_inputs": "as quoted (nu^-1 convention); *_iras_cc keys: colour-corrected "
            "with each galaxy's own model",
        },
        "plots": [],
    }
    c_plots = None
    if sed_model == "calibrated":
        tick("calibrated fits", 2)
        c_rows, cd_plots, ch_plots, info = validate_calibrated(
            dp, ha, k_folds=k_folds, seed=cv_seed, processes=processes
        )
        report["sets"] += c_rows
        report["calibrated"] = info
        report["criteria"]["calibrated"] = (
            "calibrated: cold share and temperature following the IRAS colour and the 60 um "
            "luminosity, maximum likelihood; DustPedia scored by "
            f"{k_folds}-fold cross-validation, H-ATLAS by the model fitted on all DustPedia "
            "galaxies (no H-ATLAS galaxy in any fit; galaxies with non-thermal 143 GHz "
            "emission scored but not fitted)"
        )
        report["decision"] = decide(report["sets"])
        c_plots = (cd_plots, ch_plots)
    tick("plots", n_stages - 1)
    if plot_dir is not None:
        pdir = ensure_writable_dir(plot_dir)
        report["plots"].append(_plot("dustpedia", d_plots, pdir))
        report["plots"].append(_plot("hatlas", h_plots, pdir))
        if c_plots is not None:
            report["plots"].append(_plot("dustpedia", c_plots[0], pdir, "calibrated"))
            report["plots"].append(_plot("hatlas", c_plots[1], pdir, "calibrated"))
    tick("done", n_stages)
    return report
