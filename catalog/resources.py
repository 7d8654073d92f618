"""The resource guard: estimate a run's memory from its sizes and refuse beyond a budget.

Every heavy step of pointcal allocates arrays whose sizes follow from a few numbers (rings
of the mission, sources, noise realisations, grid points, Monte Carlo draws). The
estimators here turn those numbers into bytes *before* anything is allocated, and
:func:`check_memory` refuses a run that would not fit with one line giving the estimate,
the budget and what would fit, instead of letting the machine swap or numpy die halfway.

The budget is ``--max-memory-gb`` where a command has it, else ``POINTCAL_MAX_MEMORY_GB``,
else :data:`DEFAULT_SHARE` of the machine's memory (the smaller of the physical memory
and a container limit).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from catalog.errors import InputError, ResourceError, UsageError

#: Share of the machine's memory a run may use by default.
DEFAULT_SHARE = 0.5
GB = 1024**3


def machine_memory_bytes() -> int:
    """Physical memory, or the container's memory limit when that is smaller."""
    total = None
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        total = None
    for cg in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            text = Path(cg).read_text().strip()
        except OSError:
            continue
        if text.isdigit() and int(text) < 2**60:
            total = min(total, int(text)) if total else int(text)
    return int(total) if total else 8 * GB


def memory_budget_bytes(max_memory_gb: float | None = None) -> int:
    """The memory budget in bytes (option, else environment, else a share of the machine).

    Raises
    ------
    UsageError
        When ``max_memory_gb`` (or ``POINTCAL_MAX_MEMORY_GB``) is not a positive number.
    """
    source = "--max-memory-gb"
    if max_memory_gb is None:
        env = os.environ.get("POINTCAL_MAX_MEMORY_GB")
        if env is None or not env.strip():
            return int(DEFAULT_SHARE * machine_memory_bytes())
        source = "POINTCAL_MAX_MEMORY_GB"
        try:
            max_memory_gb = float(env)
        except ValueError:
            raise InputError(f"{source}: got {env!r}; expected a memory size in GB > 0") from None
    x = float(max_memory_gb)
    if not x > 0 or x != x or x == float("inf"):
        # an environment variable is an input; an option value is a usage error
        cls = InputError if source.startswith("POINTCAL") else UsageError
        raise cls(f"{source}: got {max_memory_gb!r}; expected a memory size in GB > 0")
    return int(x * GB)


def check_memory(
    estimate_bytes: float,
    what: str,
    *,
    max_memory_gb: float | None = None,
    fits: str = "",
) -> None:
    """Refuse a run whose estimated memory exceeds the budget.

    Parameters
    ----------
    estimate_bytes : float
        Estimated peak memory of the run.
    what : str
        The run's sizes, for the message (e.g. ``"simulate: 100000 realisations x ..."``).
    max_memory_gb : float, optional
        The budget (default: see :func:`memory_budget_bytes`).
    fits : str
        What would fit (e.g. ``"--realisations <= 2400"``), for the message.

    Raises
    ------
    ResourceError
        Naming the estimate, the budget, the option that would fit and ``--max-memory-gb``.
    """
    budget = memory_budget_bytes(max_memory_gb)
    if estimate_bytes > budget:
        hint = f"; expected {fits}" if fits else ""
        if re.search(r"(<=|at most) 0\b", fits):
            # no size of the run fits (--mc <= 0 is no advice): only a larger budget helps
            raise ResourceError(
                f"{what} needs about {estimate_bytes / GB:.3g} GB of memory, more than the "
                f"budget of {budget / GB:.3g} GB, which is below what even the smallest "
                "such run needs; expected a larger budget ('pointcal --max-memory-gb N "
                "...' or POINTCAL_MAX_MEMORY_GB)"
            )
        raise ResourceError(
            f"{what} needs about {estimate_bytes / GB:.3g} GB of memory, more than the "
            f"budget of {budget / GB:.3g} GB{hint} (or raise the budget with "
            "'pointcal --max-memory-gb N ...' or POINTCAL_MAX_MEMORY_GB if the machine has "
            "the memory)"
        )


def largest_fitting(per_unit_bytes: float, fixed_bytes: float, budget_bytes: int) -> int:
    """How many units of ``per_unit_bytes`` fit in the budget beside ``fixed_bytes``."""
    room = budget_bytes - fixed_bytes
    return max(int(room // max(per_unit_bytes, 1.0)), 0)


# ------------------------------------------------------------------------ estimators
#: Bytes per ring of the pointing history: spin axes (float64 and float32 copies), ring
#: times, steps, cumulative lengths and the strategy's longitude/latitude work arrays.
BYTES_PER_RING = 160
#: Bytes per (source, ring) crossing row: source and ring indices, offset, sort keys.
BYTES_PER_CROSSING = 48
#: Fraction of a mission's rings in which a source lies within reach of the scan circle
#: (two passages a year of ~25 rings each for hourly rings); the fraction does not depend
#: on the ring length, since shorter rings mean more rings per passage. Conservative.
CROSSING_FRACTION = 0.01


def n_rings(mission_days: float, ring_hours: float) -> float:
    """Rings of a mission, computed without allocating them (inf for a nonsense input)."""
    try:
        k = float(mission_days) * 24.0 / float(ring_hours)
    except (TypeError, ValueError, ZeroDivisionError):
        return float("inf")
    return k if k == k else float("inf")


def plan_bytes(n_rings: float, n_sources: int, n_weeks: float | None = None) -> float:
    """Peak memory of planning one strategy: pointing history + crossings + weekly grids."""
    n_weeks = n_weeks if n_weeks is not None else max(n_rings / 168.0, 1.0)
    crossings = float(n_sources) * float(n_rings) * CROSSING_FRACTION * BYTES_PER_CROSSING
    return float(n_rings) * BYTES_PER_RING + crossings + 8.0 * n_weeks * 64 + 50e6


def check_plan(
    mission_days: float,
    ring_hours: float,
    n_sources: int,
    *,
    max_memory_gb: float | None = None,
    what: str = "plan",
) -> None:
    """Refuse a plan whose pointing history and crossings would not fit the budget.

    Raises
    ------
    ResourceError
        With the estimate and the longest mission (``--mission-days``) that would fit.
    """
    k = n_rings(mission_days, ring_hours)
    est = plan_bytes(k, n_sources)
    if est <= memory_budget_bytes(max_memory_gb):
        return
    per_day = plan_bytes(24.0 / float(ring_hours), n_sources) - 50e6
    days = largest_fitting(per_day, 50e6, memory_budget_bytes(max_memory_gb))
    # (called with 0 sources before the catalogue is read: the pointing history alone)
    who = f" x {n_sources:,} sources" if n_sources else ", the pointing history alone"
    check_memory(
        est,
        f"{what}: {k:.3g} rings ({mission_days:g} days of {ring_hours:g} h rings){who}",
        max_memory_gb=max_memory_gb,
        fits=f"--mission-days <= {days:,} at this ring length (ring_hours)",
    )


#: Client memory of a sweep (measured with tracemalloc on a 200-strategy x 3 x 3 sweep of
#: one year, peak 11.9 kB per result row): per strategy object, per result row, and per
#: week of a row's weekly table (with a margin for the tables' copies when written).
SWEEP_BYTES_PER_STRATEGY = 400
SWEEP_BYTES_PER_ROW = 2500
SWEEP_BYTES_PER_ROW_WEEK = 234


def sweep_bytes(n_strategies: float, n_rows: float, n_weeks: float) -> float:
    """Peak client memory of a sweep's strategies and result tables."""
    per_row = SWEEP_BYTES_PER_ROW + SWEEP_BYTES_PER_ROW_WEEK * float(n_weeks)
    return float(n_strategies) * SWEEP_BYTES_PER_STRATEGY + float(n_rows) * per_row + 50e6


def check_sweep(
    n_strategies: float,
    n_rho: int,
    n_requirements: int,
    mission_days: float,
    *,
    max_memory_gb: float | None = None,
) -> None:
    """Refuse a sweep whose grid and result tables would not fit the budget.

    Called before the strategies are built (a grid of millions takes minutes to build).

    Raises
    ------
    ResourceError
        With the estimate and the largest number of strategy x rho x requirement rows
        that would fit.
    """
    n_weeks = max(float(mission_days) / 7.0, 1.0) + 1.0
    n_rows = float(n_strategies) * n_rho * n_requirements
    est = sweep_bytes(n_strategies, n_rows, n_weeks)
    budget = memory_budget_bytes(max_memory_gb)
    if est <= budget:
        return
    per_row = SWEEP_BYTES_PER_STRATEGY / max(n_rho * n_requirements, 1) + (
        SWEEP_BYTES_PER_ROW + SWEEP_BYTES_PER_ROW_WEEK * n_weeks
    )
    check_memory(
        est,
        f"plan sweep: {n_strategies:,.0f} strategies x {n_rho} rho x {n_requirements} "
        f"requirements = {n_rows:,.0f} result rows of {n_weeks:.0f} weeks",
        max_memory_gb=max_memory_gb,
        fits=(
            f"at most {largest_fitting(per_row, 50e6, budget):,} strategy x rho x "
            "requirement rows (a coarser --amplitude-deg/--periods/--phase-deg grid)"
        ),
    )


def simulation_bytes(
    *,
    realisations: int,
    n_positions: int,
    n_phases: int,
    max_repointings: int,
    n_detectors: int,
    n_snr: int = 1,
    n_rho: int = 1,
    workers: int = 1,
) -> float:
    """Peak memory of the two-ring Monte Carlo.

    Samples ``B = realisations x positions x phases``; per sample the simulation keeps the
    noise amplitudes of ``K = 2 max_repointings`` scans x detectors (float32), and each of
    the ``workers`` threads (one roll angle each) its own truth and observed amplitudes and
    a few dozen float64 work vectors per scan (the pair searches).
    """
    b = float(realisations) * n_positions * n_phases
    k = 2.0 * max_repointings
    w = max(int(workers), 1)
    per_sample = (1 + 2 * w) * 4 * k * n_detectors + w * (12 * 8 * k + 40 * 8)
    grids = 8.0 * n_snr * n_rho * n_phases * (16 + max_repointings)
    return b * per_sample + grids + 50e6


def flux_mc_bytes(n_sources: int, n_mc: int, n_freq: int = 3) -> float:
    """Peak memory of the flux Monte Carlo: draws x (bands + SED parameters) for one chunk
    of sources at a time (``catalog.flux.CHUNK_SOURCES``; it counted every source at
    once, 10x the memory measured at 7,859 sources), plus the per-source outputs."""
    from catalog.flux import CHUNK_SOURCES  # noqa: PLC0415

    in_flight = min(int(n_sources), CHUNK_SOURCES)
    return float(in_flight) * n_mc * (n_freq + 6) * 8 * 2 + float(n_sources) * 64 * 8 + 50e6


def check_simulation(
    settings, n_detectors: int, *, workers: int | None = None, max_memory_gb: float | None = None
) -> None:
    """Refuse a two-ring Monte Carlo (``planner.simulation.SimulationSettings``) too large.

    The main run and the wide-gap extension run one after the other, so the peak is the
    larger of the two.

    Raises
    ------
    ResourceError
        With the estimate and the largest ``--realisations`` that would fit.
    """
    n_phases = max(len(settings.phase_deg), len(getattr(settings, "gap_ext_ratios", ()) or ()))
    if workers is None:  # the simulation's default: up to two threads over the roll angles
        workers = min(2, os.cpu_count() or 1)
    sizes = dict(
        workers=max(1, min(int(workers), len(settings.rho_deg))),
        n_positions=int(settings.n_positions),
        n_phases=n_phases,
        max_repointings=int(settings.max_repointings),
        n_detectors=int(n_detectors),
        n_snr=len(settings.snr),
        n_rho=len(settings.rho_deg),
    )
    est = simulation_bytes(realisations=int(settings.realisations), **sizes)
    budget = memory_budget_bytes(max_memory_gb)
    if est <= budget:
        return
    fixed = simulation_bytes(realisations=0, **sizes)
    per_r = simulation_bytes(realisations=1, **sizes) - fixed
    check_memory(
        est,
        f"simulate: {int(settings.realisations):,} realisations x {sizes['n_positions']} "
        f"positions x {n_phases} phases x {2 * sizes['max_repointings']} scans x "
        f"{n_detectors} detectors",
        max_memory_gb=max_memory_gb,
        fits=f"--realisations <= {largest_fitting(per_r, fixed, budget):,}",
    )


#: Fewer calibrators than any whole sky (IRAS or synthetic) selects: a lower bound for an
#: early refusal before the sky is read.
TYPICAL_MIN_SELECTED = 1000
#: More calibrators than a whole sky selects (7,874 from the IRAS PSC, 7,859 from the
#: synthetic sky): the early refusal's hint is computed for this many, so that a ``--mc``
#: following it also passes the exact check made once the sources are selected.
TYPICAL_MAX_SELECTED = 8000


def check_flux_mc(
    n_sources: int,
    n_mc: int,
    *,
    max_memory_gb: float | None = None,
    hint_sources: int | None = None,
    option: str = "--mc",
) -> None:
    """Refuse a flux Monte Carlo of ``n_mc`` draws for ``n_sources`` that would not fit.

    ``hint_sources`` (default ``n_sources``): the number of sources the suggested largest
    ``--mc`` is computed for (an early check on a lower bound of ``n_sources`` suggests a
    value that fits the real number). ``option``: how the message names the number of
    draws (the CLI's ``--mc``; a Python caller names its parameter).

    Raises
    ------
    ResourceError
        With the estimate and the largest ``--mc`` that would fit.
    """
    est = flux_mc_bytes(n_sources, n_mc)
    budget = memory_budget_bytes(max_memory_gb)
    if est <= budget:
        return
    n_hint = int(n_sources if hint_sources is None else max(hint_sources, n_sources))
    per = flux_mc_bytes(n_hint, 1) - flux_mc_bytes(n_hint, 0)
    fixed = flux_mc_bytes(n_hint, 0)
    who = (
        f"{int(n_sources):,} sources"
        if n_hint == n_sources
        else f"at least {int(n_sources):,} sources"
    )
    fits = f"{option} <= {largest_fitting(per, fixed, budget):,}"
    if n_hint != n_sources:
        fits += f" (for the up to {n_hint:,} calibrators a whole sky selects)"
    check_memory(
        est,
        f"catalog build: {int(n_mc):,} Monte Carlo draws x {who}",
        max_memory_gb=max_memory_gb,
        fits=fits,
    )
