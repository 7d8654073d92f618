"""One strategy of a sweep: its weekly expected usable counts at every (rho, requirement).

Only weekly sums reach the sweep's tables, and a strategy is evaluated at several roll
angles and requirements, so the sweep does not build a crossings table per strategy:

- the catalogue is reduced once, before it is sent to the workers, to what the sums need
  (:class:`SweepSky`: unit vectors, SNR and class of the sources that can be detected,
  and the row's target and reach);
- a strategy's passages (:func:`planner.crossings.find_passages`) are reduced to their
  week, source, phase and step (:func:`passage_arrays`), with the same pair of rings,
  phase and step as :func:`planner.crossings.compute_crossings` gives them;
- ``P_use`` of every passage at every (rho, requirement) comes from one call of the
  model's ``evaluate_many``, summed per week and class (:func:`weekly_counts`).

The result of a strategy is one array ``(3, R, Q, n_weeks)``: galactic, extragalactic and
total expected usable calibrators per week. The same numbers as
:func:`planner.availability.plan_weekly` for that strategy (to float rounding).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from catalog.errors import InputError

if TYPE_CHECKING:
    import pandas as pd

# pandas is imported only where a table is made: a sweep's workers run the table-free
# path (strategy_counts), and pandas with pyarrow cost each worker ~0.9 s of CPU.

ARCMIN = np.pi / (180.0 * 60.0)

#: Weekly quantities carried per strategy x rho x requirement x week, in this order.
WEEKLY_COLUMNS = ("galactic", "extragalactic", "total")


def n_weeks_for(mission_days: float) -> int:
    """Number of mission weeks: ``ceil(mission_days / 7)`` (a partial last week counts)."""
    return max(1, int(math.ceil(float(mission_days) / 7.0 - 1e-9)))


def complete_weeks(mission_days: float) -> np.ndarray:
    """Which weeks are whole 7-day weeks (365.25 d: 52 of 53; the last has 1.25 d)."""
    week_start = 7.0 * np.arange(n_weeks_for(mission_days))
    return np.minimum(7.0, float(mission_days) - week_start) >= 7.0 - 1e-9


def usable_sources(catalog: pd.DataFrame, instrument, model=None) -> pd.DataFrame:
    """The catalogue rows that can contribute: a finite positive flux in the instrument's
    channel(s) and, when the model has a detection threshold ``detect_sigma``, SNR above it.

    plan_weekly keeps the sources with a flux; of those, a source whose SNR
    (:func:`planner.channels.source_snr`, as in the crossings) is at or below the model's
    ``detect_sigma`` has ``P_use = 0`` at every crossing, so dropping it changes no count.
    On the synthetic sky that is ~60 % of the crossings: dropping them once, before the
    catalogue is scattered, makes every strategy's crossings and P_use cheaper.
    """
    from planner.channels import flux_columns, source_snr

    if getattr(instrument, "noise_jy", None) is None or any(
        c not in catalog.columns for c in flux_columns(instrument)
    ):
        return catalog
    snr = source_snr(catalog, instrument)
    keep = np.isfinite(snr)
    detect = getattr(model, "detect_sigma", None)
    if detect is not None:
        with np.errstate(invalid="ignore"):
            keep &= snr > float(detect)
    if keep.all():
        return catalog
    out = catalog.loc[keep].reset_index(drop=True)
    out.attrs = dict(catalog.attrs)
    return out


# --------------------------------------------------------------------------------------
# the reduced catalogue
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepSky:
    """What a strategy's weekly sums need from the catalogue and the instrument.

    Attributes
    ----------
    p_ecl : ndarray (N, 3)
        Ecliptic unit vectors of the sources with a usable flux.
    snr : ndarray (N,)
        Their SNR (:func:`planner.channels.source_snr`).
    galactic, extragalactic : ndarray of bool (N,)
        Their class.
    target_rad, reach_rad : float
        Boresight angle plus row-centre offset, and the crossing reach
        (:func:`planner.crossings.row_geometry_rad`).
    """

    p_ecl: np.ndarray
    snr: np.ndarray
    galactic: np.ndarray
    extragalactic: np.ndarray
    target_rad: float
    reach_rad: float

    def __len__(self) -> int:
        return len(self.snr)


def prepare_sky(catalog: pd.DataFrame, instrument) -> SweepSky:
    """The :class:`SweepSky` of a catalogue (the checks of ``compute_crossings``, once).

    Raises
    ------
    InputError
        Missing columns, a non-positive instrument noise or a non-finite position (the
        row is named).
    """
    from planner import channels
    from planner.crossings import row_geometry_rad, source_coordinates
    from planner.scanning import lonlat_to_vec

    channels.require_flux_columns(catalog, instrument, positions=True)
    noise = float(instrument.noise_jy)
    if not np.isfinite(noise) or noise <= 0:
        raise InputError(f"instrument {instrument.name}: noise_jy={noise}; expected > 0")
    coords = source_coordinates(catalog)
    p = lonlat_to_vec(
        np.deg2rad(coords["elon_deg"].to_numpy(float)),
        np.deg2rad(coords["elat_deg"].to_numpy(float)),
    )
    bad = ~np.all(np.isfinite(p), axis=1)
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise InputError(
            f"{catalog.attrs.get('path', 'catalogue')}: row {row + 1}: non-finite position; "
            "expected finite ra_deg/dec_deg"
        )
    snr = channels.source_snr(catalog, instrument)
    keep = np.flatnonzero(np.isfinite(snr))
    cls = catalog["class"].astype(str).to_numpy()[keep]
    yc, reach = row_geometry_rad(instrument)
    return SweepSky(
        p_ecl=np.ascontiguousarray(p[keep]),
        snr=snr[keep],
        galactic=cls == "galactic",
        extragalactic=cls == "extragalactic",
        target_rad=float(np.deg2rad(float(instrument.boresight_deg)) + yc),
        reach_rad=float(reach),
    )


# --------------------------------------------------------------------------------------
# passages of one strategy, reduced to what the weekly sums need
# --------------------------------------------------------------------------------------
def passage_arrays(sky: SweepSky, strategy, mission_days: float, start=None) -> dict:
    """Week, source, phase and step of every passage of ``strategy`` over ``sky``.

    Returns ``{"week", "source", "phase_deg", "step_arcmin"}`` (one entry per passage, in
    the order of ``compute_crossings``: by source, then ring). The columns come from
    :func:`planner.crossings.passage_columns`, the function that makes the crossings
    table's, so the pair of rings, the phase and the step of a passage are the same
    floats; the catalogue columns and the table are skipped.
    """
    from planner import scanning
    from planner.crossings import SOURCES_PER_CHUNK_YEAR, mission_rings, passage_columns

    strategy = strategy.at_start(start)
    t = strategy.ring_times_days(mission_days)
    Z = strategy.ring_axes(mission_days)
    rings = mission_rings(t, Z)
    # the chunks of compute_crossings: every work array stays small
    chunk = max(4096, int(SOURCES_PER_CHUNK_YEAR * scanning.MISSION_DAYS / float(mission_days)))
    rows = np.arange(len(sky), dtype=np.int64)
    keys = ("week", "source_index", "phase_deg", "step_arcmin")
    parts = [
        passage_columns(
            sky.p_ecl,
            rows[c0 : c0 + chunk],
            Z,
            sky.target_rad,
            sky.reach_rad,
            strategy,
            None,
            rings,
            0.0,
        )
        for c0 in range(0, max(len(sky), 1), chunk)
    ]
    cols = {
        k: parts[0][k] if len(parts) == 1 else np.concatenate([x[k] for x in parts]) for k in keys
    }
    return {
        "week": cols["week"],
        "source": cols["source_index"],
        "phase_deg": cols["phase_deg"],
        "step_arcmin": cols["step_arcmin"],
    }


# --------------------------------------------------------------------------------------
# weekly sums
# --------------------------------------------------------------------------------------
def weekly_counts(
    week: np.ndarray,
    snr: np.ndarray,
    phase_deg: np.ndarray,
    step_arcmin: np.ndarray,
    galactic: np.ndarray,
    extragalactic: np.ndarray,
    model,
    rho_deg_list: Sequence[float],
    requirement_list: Sequence[float],
    n_weeks: int,
    p_use_fn: Callable | None = None,
) -> np.ndarray:
    """Weekly galactic / extragalactic / total expected usable counts: ``(3, R, Q, W)``.

    With a model that has ``evaluate_many`` (:class:`planner.usability.UsabilityModel`),
    the P_use of every (rho, requirement) pair comes from one vectorised evaluation;
    otherwise ``p_use_fn(rho, requirement)`` (one call per pair) gives them.

    Raises
    ------
    InputError
        A passage outside the mission's weeks, or a non-finite P_use (the passage named).
    """
    n_r, n_q = len(rho_deg_list), len(requirement_list)
    out = np.zeros((3, n_r, n_q, n_weeks))
    if len(week) == 0 or n_r == 0 or n_q == 0:
        return out
    if week.min() < 0 or week.max() >= n_weeks:
        raise InputError(
            f"crossings: week {int(week.max())} outside 0..{n_weeks - 1}; expected crossings "
            "of the swept mission length"
        )
    if hasattr(model, "evaluate_many"):
        p = np.asarray(
            model.evaluate_many(
                snr, phase_deg, rho_deg_list, requirement_list, step_arcmin=step_arcmin
            ),
            dtype=np.float64,
        ).reshape(n_r * n_q, snr.size)
        if not np.all(np.isfinite(p)):
            bad = int(np.flatnonzero(~np.isfinite(p).all(axis=0))[0])
            raise InputError(
                f"usability model returned a non-finite P_use for passage {bad} "
                f"(snr={snr[bad]:.3g}); expected values in [0, 1]"
            )
        p = np.clip(p, 0.0, 1.0)
    else:
        p = np.stack([p_use_fn(r, q) for r in rho_deg_list for q in requirement_list])
    # one bincount per class over (pair, week) cells
    n = n_r * n_q
    cell = (np.arange(n)[:, None] * n_weeks + week[None, :]).reshape(-1)
    for i, w in enumerate((p * galactic, p * extragalactic, p)):
        out[i] = np.bincount(cell, weights=w.reshape(-1), minlength=n * n_weeks).reshape(
            n_r, n_q, n_weeks
        )
    return out


def strategy_counts(
    sky: SweepSky,
    strategy,
    model,
    rho_deg_list: Sequence[float],
    requirement_list: Sequence[float],
    mission_days: float = 365.25,
    start=None,
) -> np.ndarray:
    """Weekly counts ``(3, R, Q, W)`` of one strategy (galactic, extragalactic, total).

    The sweep's per-strategy path: passages reduced to what the sums need
    (:func:`passage_arrays`), P_use of every pair at once (:func:`weekly_counts`).

    Examples
    --------
    >>> sky = prepare_sky(usable_sources(cat, inst, model), inst)  # doctest: +SKIP
    >>> strategy_counts(sky, Sinusoidal(5, 1, 0), model, [0.0], [4.4]).shape  # doctest: +SKIP
    (3, 1, 1, 53)
    """
    x = passage_arrays(sky, strategy, mission_days, start)
    s = x["source"]
    snr = np.take(sky.snr, s)

    def p_use_fn(rho, req):
        # a model without evaluate_many only (planner.availability imports pandas)
        import pandas as pd

        from planner.availability import evaluate_p_use

        frame = pd.DataFrame(
            {"snr": snr, "phase_deg": x["phase_deg"], "step_arcmin": x["step_arcmin"]}
        )
        return evaluate_p_use(frame, model, rho_deg=rho, requirement_arcmin=req)

    return weekly_counts(
        x["week"],
        snr,
        x["phase_deg"],
        x["step_arcmin"],
        np.take(sky.galactic, s),
        np.take(sky.extragalactic, s),
        model,
        [float(r) for r in rho_deg_list],
        [float(q) for q in requirement_list],
        n_weeks_for(mission_days),
        p_use_fn,
    )


# --------------------------------------------------------------------------------------
# the same from a crossings table (user-supplied crossing finder or weekly counter)
# --------------------------------------------------------------------------------------
def _weekly_counts(
    crossings: pd.DataFrame, model, rho_deg: float, requirement_arcmin: float, n_weeks: int
):
    """Weekly galactic / extragalactic / total expected usable counts of a crossings table
    at one (rho, requirement): the sums of
    :func:`planner.availability.weekly_from_crossings` without its copies."""
    from planner.availability import evaluate_p_use

    p = evaluate_p_use(crossings, model, rho_deg=rho_deg, requirement_arcmin=requirement_arcmin)
    if len(crossings) == 0:
        z = np.zeros(n_weeks)
        return z, z.copy(), z.copy()
    week = crossings["week"].to_numpy(np.int64)
    if week.min() < 0 or week.max() >= n_weeks:
        raise InputError(
            f"crossings: week {int(week.max())} outside 0..{n_weeks - 1}; expected crossings "
            "of the swept mission length"
        )
    cls = crossings["class"].astype(str).to_numpy()
    gal = np.bincount(week, weights=p * (cls == "galactic"), minlength=n_weeks)
    ext = np.bincount(week, weights=p * (cls == "extragalactic"), minlength=n_weeks)
    tot = np.bincount(week, weights=p, minlength=n_weeks)
    return gal, ext, tot


def _weekly_counts_many(
    crossings: pd.DataFrame, model, rho_deg_list, requirement_list, n_weeks: int
):
    """:func:`weekly_counts` of a crossings table: 3 arrays (R, Q, n_weeks)."""
    from planner.availability import evaluate_p_use, snr_column

    if len(crossings) == 0:
        z = np.zeros((len(rho_deg_list), len(requirement_list), n_weeks))
        return z, z.copy(), z.copy()
    cls = crossings["class"].astype(str).to_numpy()
    counts = weekly_counts(
        crossings["week"].to_numpy(np.int64),
        crossings[snr_column(crossings)].to_numpy(float),
        crossings["phase_deg"].to_numpy(float),
        crossings["step_arcmin"].to_numpy(float),
        cls == "galactic",
        cls == "extragalactic",
        model,
        rho_deg_list,
        requirement_list,
        n_weeks,
        lambda r, q: evaluate_p_use(crossings, model, rho_deg=r, requirement_arcmin=q),
    )
    return counts[0], counts[1], counts[2]


def table_counts(
    catalog: pd.DataFrame,
    strategy,
    instrument,
    model,
    rho_deg_list: Sequence[float],
    requirement_list: Sequence[float],
    mission_days: float = 365.25,
    start=None,
    crossings_fn: Callable | None = None,
    weekly_fn: Callable | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """``(counts (3, R, Q, W), complete (R, Q, W) or None)`` through a crossings table.

    ``crossings_fn`` (default :func:`planner.crossings.compute_crossings`) makes the
    table; ``weekly_fn`` (signature of :func:`planner.availability.weekly_from_crossings`;
    default the copy-free sums of :func:`weekly_counts`) sums it. ``complete`` is None
    when the weekly counter does not say which weeks are whole (the mission's weeks then).
    """
    if crossings_fn is None:
        from planner.crossings import compute_crossings as crossings_fn

    crossings = crossings_fn(catalog, strategy, instrument, mission_days=mission_days, start=start)
    n_weeks = n_weeks_for(mission_days)
    rhos = [float(r) for r in rho_deg_list]
    reqs = [float(q) for q in requirement_list]
    if weekly_fn is None:
        return np.stack(_weekly_counts_many(crossings, model, rhos, reqs, n_weeks)), None
    counts = np.zeros((3, len(rhos), len(reqs), n_weeks))
    complete = np.ones((len(rhos), len(reqs), n_weeks), bool)
    for i_r, rho in enumerate(rhos):
        for i_q, req in enumerate(reqs):
            weekly, _ = weekly_fn(
                crossings,
                model,
                rho_deg=rho,
                requirement_arcmin=req,
                n_weeks=n_weeks,
                mission_days=float(mission_days),
            )
            for i, c in enumerate(WEEKLY_COLUMNS):
                counts[i, i_r, i_q] = weekly[c].to_numpy(float)
            if "complete" in weekly:
                complete[i_r, i_q] = weekly["complete"].to_numpy(bool)
    return counts, complete


def evaluate_batch(
    data,
    strategies: Sequence,
    model,
    rho_deg_list: Sequence[float],
    requirement_list: Sequence[float],
    mission_days: float = 365.25,
    start=None,
    crossings_fn: Callable | None = None,
    weekly_fn: Callable | None = None,
) -> list[tuple[np.ndarray, np.ndarray | None]]:
    """``(counts, complete)`` of each strategy of a batch (one Dask task runs one batch).

    ``data`` is a :class:`SweepSky` (the sweep's own path, :func:`strategy_counts`) or a
    ``(catalog, instrument)`` pair (a crossings table per strategy, :func:`table_counts`).
    """
    if isinstance(data, SweepSky):
        return [
            (
                strategy_counts(
                    data, s, model, rho_deg_list, requirement_list, mission_days, start
                ),
                None,
            )
            for s in strategies
        ]
    catalog, instrument = data
    return [
        table_counts(
            catalog,
            s,
            instrument,
            model,
            rho_deg_list,
            requirement_list,
            mission_days,
            start,
            crossings_fn,
            weekly_fn,
        )
        for s in strategies
    ]
