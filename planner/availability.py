"""Weekly calibrator availability of a scanning strategy (docs/science.md §6).

Each passage of a source under the detector row (see :mod:`planner.crossings`) contributes
``P_use(SNR, psi, rho)`` of the usability model to the week of its ring of closest
approach: one contribution per passage, since the model's own scan-pair search already
chooses among the rings of that passage.  Expected counts are fractional.  The SNR is
the planned channel's (:func:`planner.channels.source_snr`: ``s545_jy`` over the 545 GHz
noise for ``planck-hfi-545``; the inverse-quadrature mean over the detectors for a
mixed-channel row).

Weeks are 7-day bins from mission start; a trailing partial week (e.g. the last 1.25 days
of a 365.25-day year) is kept in the table (``days < 7``, ``complete = False``) and counted
in the totals, but left out of the weekly minimum / maximum / mean and of
``weeks_below_one``, which describe complete weeks.

``galactic_spread="paper"`` reproduces the original study's placement of galactic
sources: within each 10-deg galactic-longitude bin the bin's galactic sources are redrawn
uniformly over the bin's area with ``|b| <= 5 deg`` (longitude uniform in the bin,
``sin b`` uniform), seeded; extragalactic sources keep their positions.
"""

from __future__ import annotations

import collections
import dataclasses
import os
import threading
from pathlib import Path

import numpy as np
import pandas as pd

from catalog.atomic import atomic_path, atomic_write_text, ensure_writable_dir
from catalog.errors import InputError
from catalog.jsonutil import dumps_json
from planner import channels as _channels
from planner import crossings as _crossings
from planner import labels as _labels
from planner import scanning

#: Phase-bin edges (deg) of the weekly table.
PHASE_EDGES_DEG = np.arange(0.0, 91.0, 10.0)
PHASE_COLUMNS = [
    f"phase_{int(a):02d}_{int(b):02d}"
    for a, b in zip(PHASE_EDGES_DEG[:-1], PHASE_EDGES_DEG[1:], strict=True)
]
WEEK_DAYS = 7.0
GALACTIC_SPREAD_MODES = ("positions", "paper")
#: What a roll angle must be (plan_weekly, and each of a sweep's rolls).
ROLL_EXPECTED = "a roll angle in degrees, |rho| <= 90"
#: |b| limit (deg) and longitude bin (deg) of the "paper" galactic spread.
PAPER_B_MAX_DEG = 5.0
PAPER_L_BIN_DEG = 10.0


@dataclasses.dataclass
class WeeklyResult:
    """Result of :func:`plan_weekly`.

    Attributes
    ----------
    weekly : DataFrame
        ``week, start_day, days, complete, n_passages, galactic, extragalactic, total,
        phase_00_10 ... phase_80_90``.
    crossings : DataFrame
        One row per passage (:func:`planner.crossings.compute_crossings`) plus ``p_use``.
    summary : dict
        The ``summary.json`` content, exactly :data:`SUMMARY_KEYS`.
    provenance : dict
        Inputs: sky, channel, catalogue path, instrument name and hash, strategy, usability
        settings hash, settings.
    """

    weekly: pd.DataFrame
    crossings: pd.DataFrame
    summary: dict
    provenance: dict


def n_weeks_for(mission_days: float) -> int:
    """Number of (possibly partial) weeks in a mission: ``ceil(mission_days / 7)``."""
    return max(1, int(np.ceil(float(mission_days) / WEEK_DAYS - 1e-9)))


def _week_table(n_weeks: int, mission_days: float) -> pd.DataFrame:
    start = np.arange(n_weeks) * WEEK_DAYS
    # (rounded: 7.1 - 7 is 0.1 days, not 0.09999999999999964)
    days = np.round(np.minimum(WEEK_DAYS, float(mission_days) - start), 9)
    return pd.DataFrame(
        {
            "week": np.arange(n_weeks, dtype=np.int64),
            "start_day": start,
            "days": days,
            "complete": days >= WEEK_DAYS - 1e-9,
        }
    )


def evaluate_p_use(crossings: pd.DataFrame, model, *, rho_deg: float, requirement_arcmin=None):
    """``P_use`` of each passage from the usability model (clipped to [0, 1]).

    Calls ``model(snr, psi_deg, rho_deg, requirement_arcmin=..., step_arcmin=...)`` with the
    passage's SNR (column ``snr``; ``snr_857`` in tables written before plans were per
    channel), folded phase and actual spin-axis step.
    """
    if len(crossings) == 0:
        return np.zeros(0)
    snr = crossings[snr_column(crossings)].to_numpy(float)
    psi = crossings["phase_deg"].to_numpy(float)
    step = crossings["step_arcmin"].to_numpy(float)
    rho = np.full_like(snr, float(rho_deg))
    p = np.asarray(
        model(snr, psi, rho, requirement_arcmin=requirement_arcmin, step_arcmin=step),
        dtype=np.float64,
    )
    p = np.broadcast_to(p, snr.shape)
    if not np.all(np.isfinite(p)):
        bad = int(np.flatnonzero(~np.isfinite(p))[0])
        raise InputError(
            f"usability model returned a non-finite P_use for passage {bad} "
            f"(snr={snr[bad]:.3g}, phase={psi[bad]:.3g} deg, step={step[bad]:.3g}'); "
            "expected values in [0, 1]"
        )
    return np.clip(p, 0.0, 1.0)


def snr_column(crossings: pd.DataFrame) -> str:
    """Name of the SNR column of a crossings table (``snr``, or the older ``snr_857``)."""
    return "snr" if "snr" in crossings.columns or "snr_857" not in crossings.columns else "snr_857"


def weekly_from_crossings(
    crossings: pd.DataFrame,
    model,
    *,
    rho_deg: float,
    requirement_arcmin: float | None = None,
    n_weeks: int | None = None,
    mission_days: float | None = None,
):
    """Weekly expected usable calibrators from the passages.

    Parameters
    ----------
    crossings : DataFrame
        From :func:`planner.crossings.compute_crossings` (needs ``class, week, phase_deg,
        step_arcmin, snr``).
    model : callable
        Usability model ``model(snr, psi_deg, rho_deg, *, requirement_arcmin, step_arcmin)``.
    rho_deg : float
        Roll angle.
    requirement_arcmin : float, optional
        Roll-error requirement (None: the model's default).
    n_weeks : int, optional
        Weeks in the table (default from ``mission_days`` or ``crossings.attrs``).
    mission_days : float, optional
        Mission length (default ``crossings.attrs["mission_days"]`` or 365.25).

    Returns
    -------
    (weekly, crossings_with_p_use) : (DataFrame, DataFrame)

    Examples
    --------
    >>> x = pd.DataFrame({"class": ["galactic"], "week": [0], "phase_deg": [5.0],
    ...                   "step_arcmin": [2.5], "snr": [100.0]})
    >>> w, _ = weekly_from_crossings(x, lambda s, p, r, **k: np.full(np.shape(s), 0.5),
    ...                              rho_deg=0.0, n_weeks=1, mission_days=7)
    >>> float(w["total"].iloc[0]), float(w["phase_00_10"].iloc[0])
    (0.5, 0.5)
    """
    if mission_days is None:
        mission_days = float(crossings.attrs.get("mission_days", scanning.MISSION_DAYS))
    if n_weeks is None:
        n_weeks = n_weeks_for(mission_days)
    p_use = evaluate_p_use(crossings, model, rho_deg=rho_deg, requirement_arcmin=requirement_arcmin)
    xc = crossings.copy()
    xc["p_use"] = p_use
    week = xc["week"].to_numpy(np.int64) if len(xc) else np.zeros(0, np.int64)
    if len(week) and (week.min() < 0 or week.max() >= n_weeks):
        raise InputError(
            f"crossings: week {int(week.max())} outside 0..{n_weeks - 1}; expected crossings "
            f"of a {mission_days}-day mission"
        )
    cls = xc["class"].astype(str).to_numpy() if len(xc) else np.zeros(0, str)
    weekly = _week_table(n_weeks, mission_days)
    weekly["n_passages"] = np.bincount(week, minlength=n_weeks).astype(np.int64)
    for name in ("galactic", "extragalactic"):
        weekly[name] = np.bincount(week, weights=p_use * (cls == name), minlength=n_weeks)
    weekly["total"] = np.bincount(week, weights=p_use, minlength=n_weeks)
    psi = xc["phase_deg"].to_numpy(float) if len(xc) else np.zeros(0)
    b = np.clip(np.searchsorted(PHASE_EDGES_DEG, psi, side="right") - 1, 0, len(PHASE_COLUMNS) - 1)
    flat = np.bincount(
        week * len(PHASE_COLUMNS) + b, weights=p_use, minlength=n_weeks * len(PHASE_COLUMNS)
    ).reshape(n_weeks, len(PHASE_COLUMNS))
    for i, col in enumerate(PHASE_COLUMNS):
        weekly[col] = flat[:, i]
    xc.attrs = dict(crossings.attrs)
    return weekly, xc


def _stats(weekly: pd.DataFrame, col: str) -> dict:
    full = weekly[weekly["complete"]] if weekly["complete"].any() else weekly
    v = full[col].to_numpy(float)
    return {
        "total": float(weekly[col].sum()),
        "weekly_min": float(v.min()),
        "weekly_max": float(v.max()),
        "weekly_mean": float(v.mean()),
    }


#: The keys of summary.json, in order.
SUMMARY_KEYS = (
    "strategy",
    "instrument",
    "channel",
    "rho_deg",
    "requirement_arcmin",
    "total",
    "weekly_min",
    "weekly_max",
    "weekly_mean",
    "galactic",
    "extragalactic",
    "weeks_below_one",
    "sky",
)


def summarise(
    weekly: pd.DataFrame,
    *,
    strategy: dict,
    rho_deg,
    requirement_arcmin,
    sky,
    instrument: str | None = None,
    channel: str | None = None,
) -> dict:
    """The ``summary.json`` dict (without provenance) from a weekly table."""
    full = weekly[weekly["complete"]] if weekly["complete"].any() else weekly
    out = {"strategy": strategy, "instrument": instrument, "channel": channel}
    out["rho_deg"] = float(rho_deg)
    out["requirement_arcmin"] = None if requirement_arcmin is None else float(requirement_arcmin)
    out.update(_stats(weekly, "total"))
    out["galactic"] = _stats(weekly, "galactic")
    out["extragalactic"] = _stats(weekly, "extragalactic")
    out["weeks_below_one"] = int((full["total"].to_numpy(float) < 1.0).sum())
    out["sky"] = sky
    return out


# -- inputs ---------------------------------------------------------------------------------
def catalog_frame(catalog, name: str = "catalog") -> tuple[pd.DataFrame, str | None]:
    """A catalogue argument as a checked DataFrame, and the file it came from.

    ``catalog`` is a file path (:func:`load_catalog`), a pandas DataFrame or an astropy
    Table; a frame or table gets the checks a file gets
    (:func:`catalog.checks.check_calibrator_values`: classes, unique names, coordinate
    ranges, ``elon/elat`` and ``glon/glat`` consistent with ``ra/dec``, fluxes), on a copy
    (the caller's frame is not changed, and its rows keep the caller's numbering).
    ``name`` is the parameter named when ``catalog`` is neither.

    The checks cost ~50 ms on a 7,859-row catalogue (mostly the coordinate transform); a
    frame whose content (every column) is that of a frame already checked in this process
    is not checked again, so a catalogue used for one strategy after another pays them once.
    """
    if isinstance(catalog, str | os.PathLike):
        return load_catalog(catalog), str(catalog)
    from catalog.checks import as_frame, check_calibrator_values  # noqa: PLC0415

    given = as_frame(catalog, name, path_ok=True)
    path = given.attrs.get("path")
    try:
        key = _content_key(given)
    except Exception:  # noqa: BLE001 - a dtype the digest cannot read: checked in full
        key = None
    with _CHECKED_LOCK:  # (plans may run in threads: the record is shared)
        seen = key is not None and key in _CHECKED
        if seen:
            _CHECKED.move_to_end(key)
    if seen:
        out = given.copy(deep=False)
        out.attrs = dict(given.attrs)
        return out, path
    out = given.copy()
    out.attrs = dict(given.attrs)
    check_calibrator_values(out, f"catalogue DataFrame{f' (from {path})' if path else ''}")
    remember_checked(out)
    return out, path


#: Content keys of the frames checked in this process (most recent last), at most
#: _CHECKED_MAX: see :func:`catalog_frame`.
_CHECKED: collections.OrderedDict[bytes, None] = collections.OrderedDict()
_CHECKED_MAX = 32
_CHECKED_LOCK = threading.Lock()


def remember_checked(df: pd.DataFrame) -> None:
    """Record ``df`` as a checked catalogue: :func:`catalog_frame` then takes a frame of
    the same content without checking it again.

    For frames made from a checked one in ways that keep every check true (a subset of
    its rows, coordinate columns computed from its ``ra/dec``).
    """
    try:
        key = _content_key(df)
    except Exception:  # noqa: BLE001 - not recorded: checked again next time
        return
    with _CHECKED_LOCK:
        _CHECKED[key] = None
        _CHECKED.move_to_end(key)
        while len(_CHECKED) > _CHECKED_MAX:
            _CHECKED.popitem(last=False)


def _content_key(df: pd.DataFrame) -> bytes:
    """A digest of a frame's content: its length, column names and types, and the values
    of every column (equal digests: the same checks pass)."""
    import hashlib  # noqa: PLC0415

    h = hashlib.sha256(str(len(df)).encode())
    # a frame without attrs: df[c] deep-copies attrs (a catalogue's provenance), per column
    view = pd.DataFrame(df, copy=False)
    view.attrs = {}
    for name, col in view.items():
        dtype = col.dtype
        h.update(f"|{name!r}:{dtype}|".encode())
        if isinstance(dtype, np.dtype) and dtype.kind in "biufcmM":
            h.update(np.ascontiguousarray(col.to_numpy()).view(np.uint8).data)
            continue
        arrow = getattr(col.array, "__arrow_array__", None)
        arrow = arrow() if isinstance(col.array, pd.arrays.ArrowExtensionArray) else None
        if arrow is not None:  # Arrow strings: their buffers, no conversion
            for chunk in getattr(arrow, "chunks", [arrow]):
                h.update(f"{chunk.offset},{len(chunk)}".encode())
                for buf in chunk.buffers():
                    h.update(b"-" if buf is None else memoryview(buf))
            continue
        h.update(pd.util.hash_pandas_object(col, index=False).to_numpy().view(np.uint8).data)
    return h.digest()


def load_catalog(path) -> pd.DataFrame:
    """Read a calibrator catalogue file (Parquet, CSV, FITS, VOTable).

    pointcal catalogues (with recorded provenance) go through
    :func:`catalog.export.read_catalog`; other files are read as plain tables with
    ``attrs["sky"] = "local"``.  ``attrs["path"]`` is the file path.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(
            f"{p}: catalogue not found; expected a file written by 'pointcal catalog build' "
            "(e.g. catalogs/calibrators.parquet)"
        )
    prov = None
    try:
        from catalog import export

        prov = export.read_provenance(p)
    except ImportError:  # pragma: no cover - export is part of the package
        export = None
    if prov is not None:
        df = export.read_catalog(p)
    else:
        suf = p.suffix.lower()
        try:
            if suf == ".parquet":
                df = pd.read_parquet(p)
            elif suf == ".csv":
                from catalog.checks import sniff_text_table

                sniff_text_table(p)
                df = pd.read_csv(p, comment="#")
            elif suf in (".fits", ".fit", ".fts", ".vot", ".xml", ".ecsv"):
                from astropy.table import Table

                df = Table.read(p).to_pandas()
            else:
                raise InputError(
                    f"{p}: unknown catalogue format {suf!r}; expected .parquet, .csv, .fits or .vot"
                )
        except InputError:
            raise
        except Exception as exc:  # noqa: BLE001 - any reader failure is bad input
            raise InputError(f"{p}: cannot be read as a catalogue ({exc})") from None
        df.attrs["sky"] = str(df.attrs.get("sky", "local"))
    df.attrs["path"] = str(p)
    from catalog.checks import check_calibrator_values

    # the same value checks wherever a catalogue file enters (plan weekly, sweep, run)
    check_calibrator_values(df, str(p))
    remember_checked(df)  # (the frame handed on to plan_weekly or a sweep: not checked again)
    return df


def _catalog_sky(df: pd.DataFrame) -> str:
    sky = df.attrs.get("sky")
    if sky is None and isinstance(df.attrs.get("provenance"), dict):
        sky = df.attrs["provenance"].get("sky")
    return str(sky) if sky is not None else "unknown"


def spread_galactic_paper(df: pd.DataFrame, seed: int = 0) -> pd.DataFrame:
    """The original study's galactic placement: uniform over ``|b| <= 5`` per 10-deg l bin.

    Each galactic source keeps its 10-deg longitude bin; its position is redrawn uniformly
    over the bin's area with ``|b| <= 5 deg`` (``l`` uniform in the bin, ``sin b``
    uniform).  ``ra_deg, dec_deg, elon_deg, elat_deg, glon_deg, glat_deg`` are replaced for
    those rows; draws use ``numpy.random.default_rng(seed)`` in catalogue order.

    Examples
    --------
    >>> df = pd.DataFrame({"class": ["galactic"], "glon_deg": [123.0], "glat_deg": [40.0],
    ...                    "ra_deg": [0.0], "dec_deg": [0.0]})
    >>> out = spread_galactic_paper(df, seed=1)
    >>> bool(120 <= out["glon_deg"][0] < 130 and abs(out["glat_deg"][0]) <= 5)
    True
    """
    import astropy.units as u
    from astropy.coordinates import FK5, BarycentricTrueEcliptic, SkyCoord

    out = df.copy()
    coords = _crossings.source_coordinates(df)
    for c in coords.columns:
        out[c] = coords[c].to_numpy(float)
    gal = out["class"].astype(str).to_numpy() == "galactic"
    n = int(gal.sum())
    rng = np.random.default_rng(seed)
    lbin = np.floor(np.mod(out.loc[gal, "glon_deg"].to_numpy(float), 360.0) / PAPER_L_BIN_DEG)
    lon = (lbin + rng.uniform(0.0, 1.0, n)) * PAPER_L_BIN_DEG
    smax = np.sin(np.deg2rad(PAPER_B_MAX_DEG))
    lat = np.rad2deg(np.arcsin(rng.uniform(-smax, smax, n)))
    if n:
        c = SkyCoord(l=lon * u.deg, b=lat * u.deg, frame="galactic")
        eq = c.transform_to(FK5(equinox="J2000"))
        ecl = c.transform_to(BarycentricTrueEcliptic(equinox="J2000"))
        out.loc[gal, "glon_deg"] = lon
        out.loc[gal, "glat_deg"] = lat
        out.loc[gal, "ra_deg"] = eq.ra.deg
        out.loc[gal, "dec_deg"] = eq.dec.deg
        out.loc[gal, "elon_deg"] = ecl.lon.deg
        out.loc[gal, "elat_deg"] = ecl.lat.deg
    out.attrs = dict(df.attrs)
    return out


def resolve_model(
    model,
    instrument,
    progress=None,
    *,
    rho_deg=None,
    requirement_arcmin=None,
    callable_model: bool = True,
):
    """The usability model a plan uses: ``model`` itself, the file it names, or (None) the
    instrument's cached model.

    Parameters
    ----------
    model : UsabilityModel, callable, path or None
        A model (checked against the instrument's hash when it records one), a ``.npz``
        file, or None: :func:`planner.usability.load_model` takes the instrument's cached
        model with default settings, widened to cover ``rho_deg`` and
        ``requirement_arcmin`` (simulated on first use: minutes; cached afterwards).
    instrument : Instrument
    progress : rich Progress or (Progress, task id), optional
        Shows a model being built.
    rho_deg, requirement_arcmin : float or list of float, optional
        The rolls and requirements the plan evaluates.
    callable_model : bool
        Refuse a model that cannot be evaluated (neither callable nor ``evaluate_many``);
        False where a user's weekly counter takes the model instead.

    Raises
    ------
    InputError
        A missing model file, a model of another instrument, or (``callable_model``) an
        object that is not a model, naming ``model``.
    """
    if model is None:
        from planner import usability

        # the cached model of the instrument with default settings (simulated once),
        # widened to cover the roll and requirement asked for
        if isinstance(progress, tuple):
            progress = progress[0]
        return usability.load_model(
            instrument,
            progress=progress,
            rho_deg=None if rho_deg is None else np.atleast_1d(rho_deg).tolist(),
            requirement_arcmin=(
                None if requirement_arcmin is None else np.atleast_1d(requirement_arcmin).tolist()
            ),
        )
    if isinstance(model, str | os.PathLike):
        from planner.usability import UsabilityModel

        p = Path(model)
        if not p.is_file():
            raise InputError(f"{p}: usability model file not found; expected a .npz model")
        model = UsabilityModel.load(p)
    if callable_model and not (callable(model) or hasattr(model, "evaluate_many")):
        raise InputError(
            f"model: got {model!r:.60} ({type(model).__name__}); expected a UsabilityModel, "
            "a callable model(snr, psi_deg, rho_deg, *, requirement_arcmin, step_arcmin), "
            "a .npz model file, or None (the instrument's cached model)"
        )
    check_model(model, instrument)
    return model


def check_model(model, instrument) -> None:
    """Refuse a usability model built for another instrument (hash mismatch).

    Models without an ``instrument_hash`` (closed-form stand-ins) are accepted.
    """
    if hasattr(model, "instrument_hash"):
        from planner.usability import check_compatible

        check_compatible(model, instrument)


def plan_weekly(
    catalog,
    strategy,
    instrument,
    model=None,
    *,
    rho_deg: float = 0.0,
    requirement_arcmin: float | None = None,
    mission_days: float = scanning.MISSION_DAYS,
    start=None,
    snr_min: float | None = None,
    galactic_spread: str = "positions",
    seed: int = 0,
    progress=None,
) -> WeeklyResult:
    """Week-by-week expected usable calibrators of a scanning strategy.

    Parameters
    ----------
    catalog : DataFrame, astropy Table or path
        Calibrator catalogue (``name, class, ra_deg, dec_deg`` and the predicted flux of
        the instrument's channel(s): ``s857_jy``, ``s545_jy``...), checked by
        :func:`catalog_frame`.
    strategy : ScanningStrategy or str
        Strategy object, preset name, TOML file or ``module:Class``.
    instrument : Instrument or str
        Instrument (or preset name/TOML path); its channel sets the flux column and noise.
    model : UsabilityModel, callable or path, optional
        Usability model (``.npz`` path loaded with ``UsabilityModel.load``); must have been
        built for ``instrument`` (hash checked when the model records it).  None (default):
        :func:`planner.usability.load_model` takes the instrument's cached model with
        default settings, simulating it on first use (minutes; cached afterwards).
    rho_deg : float
        Roll angle (deg, ``|rho| <= 90``).
    requirement_arcmin : float, optional
        Roll-error requirement (arcmin, > 0; None: the model's default, 4.4').
    mission_days : float
        Mission length (days, > 0).
    start : str or astropy Time, optional
        Mission start date (anti-Sun longitude at start).
    snr_min : float, optional
        Drop sources whose SNR in the planned channel is below this (>= 0).
    galactic_spread : {"positions", "paper"}
        Galactic sources at catalogue positions, or spread as in the original study.
    seed : int
        Seed of the ``paper`` spread (an integer in ``[0, 2**63)``).
    progress : (rich Progress, task id), optional
        Crossings progress (the Progress also shows a model being built).

    Returns
    -------
    WeeklyResult

    Raises
    ------
    InputError
        A bad catalogue, strategy, instrument, model or value, naming the parameter.

    Notes
    -----
    The number parameters (``rho_deg``, ``requirement_arcmin``, ``mission_days``,
    ``snr_min``) take one number each: a plain number, a numpy scalar or 0-d array, or an
    astropy Quantity in a compatible unit.  A list or array, even of one value, is refused
    (:func:`planner.params.number`): several rolls are planned with
    :func:`planner.sweep.run_sweep` or a loop.

    Examples
    --------
    >>> res = plan_weekly("catalogs/calibrators.parquet", "ecliptic",
    ...                   "planck-hfi-545")  # doctest: +SKIP
    >>> res.summary["weekly_min"]  # doctest: +SKIP
    """
    if not isinstance(galactic_spread, str) or galactic_spread not in GALACTIC_SPREAD_MODES:
        raise InputError(
            f"galactic_spread: got {galactic_spread!r}; expected one of "
            f"{', '.join(GALACTIC_SPREAD_MODES)}"
        )
    from planner import params  # noqa: PLC0415

    rho_deg = params.number(rho_deg, "rho_deg", unit="deg", lo=-90, hi=90, expected=ROLL_EXPECTED)
    rho_deg += 0.0  # (-0 is 0: no "rho = -0 deg" label)
    requirement_arcmin = params.number(
        requirement_arcmin,
        "requirement_arcmin",
        unit="arcmin",
        lo=0,
        lo_open=True,
        optional=True,
        expected="a positive number of arcmin",
    )
    mission_days = params.mission_days(mission_days)
    snr_min = params.number(
        snr_min, "snr_min", lo=0, optional=True, expected="a signal-to-noise ratio >= 0"
    )
    seed = params.seed(seed, "seed")
    from planner.instrument import PLANNING_ATTRIBUTES, as_instrument  # noqa: PLC0415

    instrument = as_instrument(instrument, "instrument", needs=PLANNING_ATTRIBUTES)
    if not isinstance(strategy, scanning.ScanningStrategy):
        strategy = scanning.load_strategy(strategy)
    strategy = strategy.at_start(start)

    catalog, path = catalog_frame(catalog, "catalog")
    # every cheap check before a model is loaded or built
    _channels.require_flux_columns(catalog, instrument, where=path, positions=True)
    model = resolve_model(
        model, instrument, progress, rho_deg=rho_deg, requirement_arcmin=requirement_arcmin
    )
    sky = _catalog_sky(catalog)
    channel = _channels.channel_label(instrument)
    n_in = len(catalog)
    snr = _channels.source_snr(catalog, instrument, where=path)
    has_flux = np.isfinite(snr)
    keep = has_flux.copy()
    if snr_min is not None:
        keep &= snr >= snr_min
    cat = catalog.loc[keep].reset_index(drop=True)
    cat.attrs = dict(catalog.attrs)
    if galactic_spread == "paper":
        cat = spread_galactic_paper(cat, seed=seed)

    # (the catalogue, strategy and instrument are checked above: not again)
    xc = _crossings.crossings_table(
        cat, strategy, instrument, mission_days=mission_days, progress=progress
    )
    # source_index points at the rows of the catalogue given, not of its usable subset
    xc["source_index"] = np.flatnonzero(keep)[xc["source_index"].to_numpy(np.int64)]
    req = requirement_arcmin
    if req is None:
        req = getattr(model, "requirement_arcmin", None)
    weekly, xc = weekly_from_crossings(
        xc, model, rho_deg=rho_deg, requirement_arcmin=requirement_arcmin, mission_days=mission_days
    )
    model_settings_hash = getattr(model, "settings_hash", None)
    beyond, widest_arcmin = _beyond_simulated_gap(xc, model)
    above, top_snr = _above_top_snr(xc, model)
    from catalog.provenance import galaxy_sed_model, version_info  # noqa: PLC0415

    provenance = {
        "sky": sky,
        **version_info(),
        "label": _labels.sky_label(sky),
        "channel": channel,
        "flux_columns": list(_channels.flux_columns(instrument)),
        "catalog": path if path is not None else "<DataFrame>",
        "catalog_source": catalog.attrs.get("source", ""),
        "galaxy_sed_model": galaxy_sed_model(catalog.attrs),
        "instrument": {
            "name": getattr(instrument, "name", str(instrument)),
            "hash": instrument.hash() if hasattr(instrument, "hash") else None,
        },
        "strategy": strategy.to_dict(),
        "usability_settings_hash": model_settings_hash,
        # (a model of unknown code, e.g. a file written before it was recorded: None)
        "usability_code_version": getattr(model, "code_version", None) or None,
        "usability_instrument": getattr(model, "instrument_name", None),
        "settings": {
            "rho_deg": rho_deg,
            "requirement_arcmin": req,
            "mission_days": float(mission_days),
            "start": None if start is None else str(start),
            "snr_min": snr_min,
            "galactic_spread": galactic_spread,
            "seed": int(seed),
            "n_sources_in": int(n_in),
            "n_sources_used": int(len(cat)),
            "n_dropped_no_flux": int((~has_flux).sum()),
            "n_passages": int(len(xc)),
            # passages whose scan gap is wider than the model simulated (P_use extrapolated)
            "n_passages_beyond_simulated_gap": beyond,
            "widest_simulated_gap_arcmin": widest_arcmin,
            # passages brighter than the model's top SNR node (P_use held there)
            "n_passages_above_top_snr": above,
            "top_simulated_snr": top_snr,
            "n_rings": int(xc.attrs.get("n_rings", 0)),
            "n_weeks": int(len(weekly)),
            "reach_arcmin": xc.attrs.get("reach_arcmin"),
            "row_centre_arcmin": xc.attrs.get("row_centre_arcmin"),
            "noise_jy": float(instrument.noise_jy),
            "noise_jy_per_channel": _channel_noise(instrument),
        },
    }
    # summary.json has exactly SUMMARY_KEYS; the provenance goes to its own file
    # (provenance.json), the crossings' Parquet metadata and the report.
    summary = summarise(
        weekly,
        strategy=strategy.to_dict(),
        rho_deg=rho_deg,
        requirement_arcmin=req,
        sky=sky,
        instrument=getattr(instrument, "name", str(instrument)),
        channel=channel,
    )
    result = WeeklyResult(weekly=weekly, crossings=xc, summary=summary, provenance=provenance)
    import warnings  # noqa: PLC0415

    # (the CLI prints these itself, as "warning:" lines)
    for text in model_range_warnings(result):
        warnings.warn(text, ModelRangeWarning, stacklevel=2)
    return result


class ModelRangeWarning(UserWarning):
    """Some passages of a plan lie where the usability model was not simulated (a scan
    gap wider than its widest, an SNR above its top node): their ``P_use`` is
    extrapolated or held, and the plan's totals are less certain there."""


def _above_top_snr(xc: pd.DataFrame, model) -> tuple[int | None, float | None]:
    """How many passages have an SNR above the model's top node, and that node;
    ``(None, None)`` for a model without an SNR axis (e.g. a test double)."""
    snr_axis = getattr(model, "snr", None)
    if snr_axis is None or not np.size(snr_axis):
        return None, None
    top = float(np.max(snr_axis))
    if not len(xc):
        return 0, top
    snr = xc[snr_column(xc)].to_numpy(float)
    return int(np.count_nonzero(snr > top * (1 + 1e-9))), top


def above_top_snr_warning(result) -> str | None:
    """A warning line when any passage of a plan is brighter than its usability model's
    top SNR node, else None: their ``P_use`` is held at the top node's value, a lower bound
    that at large roll can be far below the bright sources' real usability."""
    st = result.provenance.get("settings", {})
    n, total = st.get("n_passages_above_top_snr"), st.get("n_passages") or 0
    if not n:
        return None
    return (
        f"{n:,} of {total:,} passages are brighter than the usability model's top SNR "
        f"({st['top_simulated_snr']:g}): their P_use is held at its value there (a lower "
        "bound; at large roll the bright sources' usability still rises with SNR); "
        "simulate a model whose SNR grid reaches them (`pointcal simulate --snr ...`)"
    )


def model_range_warnings(result) -> list[str]:
    """The plan's warnings about passages outside its usability model's range: scan gaps
    wider than simulated (:func:`beyond_gap_warning`), SNRs above the top node
    (:func:`above_top_snr_warning`)."""
    return [w for w in (beyond_gap_warning(result), above_top_snr_warning(result)) if w]


def _beyond_simulated_gap(xc: pd.DataFrame, model) -> tuple[int | None, float | None]:
    """How many passages have a cross-scan gap ``step |cos psi|`` wider than the model's
    widest simulated one, and that gap (arcmin); ``(None, None)`` for a model without
    a gap axis (e.g. a test double)."""
    ratio = getattr(model, "widest_gap_ratio", None)
    s0 = getattr(model, "step_arcmin", None)
    if ratio is None or s0 is None or not len(xc):
        return (None, None) if ratio is None or s0 is None else (0, float(ratio) * float(s0))
    g = model.gap_ratio(xc["phase_deg"].to_numpy(float), xc["step_arcmin"].to_numpy(float))
    return int(np.count_nonzero(g > float(ratio) * (1 + 1e-9))), float(ratio) * float(s0)


def beyond_gap_warning(result) -> str | None:
    """A warning line when more than 1 % of a plan's passages have a scan gap wider than
    its usability model simulated, else None."""
    st = result.provenance.get("settings", {})
    n, total = st.get("n_passages_beyond_simulated_gap"), st.get("n_passages") or 0
    if not n or n <= 0.01 * total:
        return None
    return (
        f"{n:,} of {total:,} passages ({100 * n / total:.0f} %) have a scan gap wider than "
        f"the usability model simulated ({st['widest_simulated_gap_arcmin']:.2f}'): their "
        "P_use is extrapolated (towards 0); check the strategy's step (ring_hours x drift "
        "rate) against the instrument's step_arcmin"
    )


def _channel_noise(instrument) -> dict:
    freq, noise = _channels._freqs_and_noise(instrument)
    return {
        f"{f} GHz": float(np.sqrt(np.mean(noise[np.round(freq).astype(int) == f] ** 2)))
        for f in _channels.channels_ghz(instrument)
    }


CROSSINGS_FILE_COLUMNS = [
    "name",
    "class",
    "ring",
    "time_days",
    "week",
    "phase_deg",
    "cross_scan_arcmin",
    "step_arcmin",
    "snr",
    "p_use",
]


def write_weekly_outputs(result: WeeklyResult, out_dir, *, report: bool = True) -> dict[str, Path]:
    """Write ``weekly.csv``, ``crossings.parquet``, ``summary.json``, ``provenance.json``
    and ``report.html``.

    Every file is written atomically; the report comes from
    :func:`planner.report.render_weekly_report`.  ``provenance.json`` holds
    ``result.provenance`` (also stored in the crossings' Parquet metadata under
    ``pointcal``).  ``weekly.csv`` carries ``sky`` and ``channel`` columns and
    ``crossings.parquet`` the same labels in its schema metadata (:mod:`planner.labels`).

    Returns
    -------
    dict
        ``{"weekly": path, "crossings": path, "summary": path, "provenance": path,
        "report": path}``.
    """

    html = None
    if report:
        from planner.report import render_weekly_report

        # rendered before any file is written: a failing figure leaves no partial output
        html = render_weekly_report(result)
    out = Path(out_dir)
    ensure_writable_dir(out)
    paths = {
        "weekly": out / "weekly.csv",
        "crossings": out / "crossings.parquet",
        "summary": out / "summary.json",
        "provenance": out / "provenance.json",
    }
    sky = result.provenance.get("sky", result.summary.get("sky", "unknown"))
    channel = result.provenance.get("channel", result.summary.get("channel"))
    with atomic_path(paths["weekly"]) as tmp:
        _labels.with_label_columns(result.weekly, sky, channel).to_csv(tmp, index=False)
    cols = [c for c in CROSSINGS_FILE_COLUMNS if c in result.crossings.columns]
    cols += [c for c in result.crossings.columns if c not in cols]
    with atomic_path(paths["crossings"]) as tmp:
        _labels.write_labelled_parquet(
            result.crossings[cols],
            tmp,
            _labels.labels(sky, channel),
            extra={"pointcal": result.provenance},
        )
    atomic_write_text(paths["summary"], dumps_json(result.summary) + "\n")
    atomic_write_text(paths["provenance"], dumps_json(result.provenance) + "\n")
    if html is not None:
        paths["report"] = Path(atomic_write_text(out / "report.html", html))
    return paths


__all__ = [
    "GALACTIC_SPREAD_MODES",
    "PHASE_COLUMNS",
    "SUMMARY_KEYS",
    "ModelRangeWarning",
    "WeeklyResult",
    "above_top_snr_warning",
    "beyond_gap_warning",
    "catalog_frame",
    "check_model",
    "evaluate_p_use",
    "load_catalog",
    "model_range_warnings",
    "n_weeks_for",
    "plan_weekly",
    "remember_checked",
    "resolve_model",
    "snr_column",
    "spread_galactic_paper",
    "summarise",
    "weekly_from_crossings",
    "write_weekly_outputs",
]
