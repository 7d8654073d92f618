"""Strategy sweeps on Dask: many scanning strategies x roll angles x requirements.

The expensive step per strategy is finding its passages; the roll angle ``rho`` and the
roll-error requirement only change ``P_use``. So each strategy's passages are found once
and every (rho, requirement) combination is evaluated on them
(:func:`planner.sweep_eval.strategy_counts`); strategies are sent to the workers in
batches, with the reduced catalogue and the usability model scattered to every worker
once (:mod:`planner.sweep_dask`).

Results are written as each batch of strategies finishes: ``<out>/parts/<key>.parquet``
(atomically, :mod:`planner.sweep_parts`), by the worker that computed it when the workers
share this machine (:func:`planner.sweep_dask.workers_are_local`), else by the client as
the batch comes back, so an interrupted sweep loses no finished work and ``resume=True``
skips the strategies whose part file exists. ``<out>/parts/manifest.json`` records a
fingerprint of the inputs (catalogue, instrument, model, rho and requirement lists, mission
length); a resume with different inputs is refused rather than mixing two sweeps.

Outputs in ``out_dir`` (:mod:`planner.sweep_tables`):

- ``sweep.parquet``: one row per strategy x rho x requirement (see :data:`STAT_COLUMNS`);
- ``sweep_weekly.parquet``: the weekly curves (long table, one row per week of each row);
- ``sweep.json``: per (rho, requirement), the min / max / average over strategies of the
  weekly minimum and of the weekly average, plus the best and worst strategy;
- ``report.html``: :func:`planner.report.write_sweep_report`.

The public names of :mod:`planner.sweep_grid` (strategy keys, the sinusoidal grid),
:mod:`planner.sweep_eval` (one strategy), :mod:`planner.sweep_parts` (part files),
:mod:`planner.sweep_tables` (tables) and :mod:`planner.sweep_dask` (the cluster) are
importable from here.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from catalog.atomic import atomic_path, atomic_write_text, ensure_writable_dir
from catalog.errors import InputError
from catalog.jsonutil import dumps_json
from catalog.provenance import galaxy_sed_model
from planner.sweep_dask import (
    CONNECT_TIMEOUT_S,
    WORKER_ENV,
    batch_size,
    connect,
    run_batches,
)
from planner.sweep_eval import (
    WEEKLY_COLUMNS,
    SweepSky,
    complete_weeks,
    evaluate_batch,
    n_weeks_for,
    passage_arrays,
    prepare_sky,
    strategy_counts,
    table_counts,
    usable_sources,
    weekly_counts,
)
from planner.sweep_grid import (
    canonical_key,
    sinusoidal_grid,
    strategy_key,
    strategy_labels,
    strategy_name,
    strategy_params,
)
from planner.sweep_parts import (
    PartSpec,
    expand_batch,
    finished_strategies,
    label_table,
    part_name,
    read_part,
    write_batch_part,
    write_part,
)
from planner.sweep_tables import (
    STAT_COLUMNS,
    WeeklyCurves,
    aggregate,
    inputs_fingerprint,
    safe_call,
    summarise_weekly,
    summary_table,
    weekly_frame,
)


@dataclass
class SweepResult:
    """What :func:`run_sweep` produced.

    Attributes
    ----------
    table : DataFrame
        sweep.parquet rows (one per strategy x rho x requirement).
    weekly : DataFrame
        Weekly curves: ``strategy_key, strategy, <params>, rho_deg, requirement_arcmin,
        week, complete, galactic, extragalactic, total``.
    summary : dict
        sweep.json content.
    paths : dict
        ``{"sweep": ..., "weekly": ..., "json": ..., "report": ..., "parts": ...}``.
    n_computed, n_reused : int
        Strategies computed in this call / taken from existing part files (resume).
    timings : dict
        ``compute_s`` (wall) and ``compute_client_cpu_s`` (this process's CPU) of the
        compute stage; ``tables_thread_cpu_s``: CPU of the thread that built and wrote
        the two tables while the report was drawn; ``tail_main_thread_cpu_s``: CPU of
        the calling thread after the compute stage (tables, sweep.json, the report).
        For benchmarks.
    """

    table: pd.DataFrame
    weekly: pd.DataFrame
    summary: dict
    paths: dict = field(default_factory=dict)
    n_computed: int = 0
    n_reused: int = 0
    timings: dict = field(default_factory=dict)


def evaluate_strategy(
    catalog,
    strategy,
    instrument,
    model,
    rho_deg_list: Sequence[float],
    requirement_list: Sequence[float],
    mission_days: float = 365.25,
    start=None,
    crossings_fn: Callable | None = None,
    weekly_fn: Callable | None = None,
) -> pd.DataFrame:
    """Weekly curves of one strategy for every (rho, requirement): passages found once.

    Without ``crossings_fn`` and ``weekly_fn``: the sweep's own path
    (:func:`planner.sweep_eval.strategy_counts`, no crossings table). ``crossings_fn``
    (signature of :func:`planner.crossings.compute_crossings`) and ``weekly_fn``
    (signature of :func:`planner.availability.weekly_from_crossings`) replace the crossing
    finder and the weekly counter (:func:`planner.sweep_eval.table_counts`); they must be
    importable top-level functions when the sweep runs on a cluster.

    Parameters
    ----------
    catalog : DataFrame, astropy Table or path
        The calibrator catalogue, checked as :func:`planner.availability.plan_weekly`
        checks it.
    strategy : ScanningStrategy or str
        A strategy object, preset name, TOML file or ``module:Class``.
    instrument : Instrument or str
        An instrument, preset name or TOML file.
    model : UsabilityModel, callable, path or None
        As for :func:`planner.availability.plan_weekly`; None: the instrument's cached
        model covering the rolls and requirements (simulated on first use).
    rho_deg_list, requirement_list : sequence of float, array or Quantity
        Roll angles (deg, ``|rho| <= 90``) and roll-error requirements (arcmin, > 0); a
        single number is a list of one, a value given twice is evaluated once.
    mission_days, start
        Mission length (days) and start date, as for ``compute_crossings``.
    crossings_fn, weekly_fn : callable, optional
        See above.

    Returns
    -------
    DataFrame
        The long table ``strategy_key, strategy, <params>, rho_deg, requirement_arcmin,
        week, complete, galactic, extragalactic, total``.

    Raises
    ------
    InputError
        A bad catalogue, strategy, instrument, model or list, naming the parameter.

    Examples
    --------
    >>> evaluate_strategy(cat, Sinusoidal(5, 1, 0), inst, model, [0.0], [4.4])  # doctest: +SKIP
    """
    rhos, reqs = _checked_lists(rho_deg_list, requirement_list)
    mission_days = _checked_mission_days(mission_days)
    from planner.scanning import ScanningStrategy, load_strategy

    if not isinstance(strategy, ScanningStrategy):
        strategy = load_strategy(strategy)
    custom = crossings_fn is not None or weekly_fn is not None
    catalog, instrument, model = _checked_inputs(
        catalog, instrument, model, rhos, reqs, custom=custom
    )
    if not custom:
        data = prepare_sky(catalog, instrument)
    else:
        data = (catalog, instrument)
    ((counts, complete),) = evaluate_batch(
        data, [strategy], model, rhos, reqs, mission_days, start, crossings_fn, weekly_fn
    )
    shape = counts.shape[1:]
    if complete is None:
        complete = np.broadcast_to(complete_weeks(mission_days), shape)
    labels = pd.DataFrame([strategy_labels(strategy)])
    return weekly_frame(labels, counts[None], np.asarray(complete)[None], rhos, reqs)


def _checked_inputs(catalog, instrument, model, rhos, reqs, *, custom: bool, progress=None):
    """``(catalog, instrument, model)`` of a sweep, checked as plan_weekly checks them.

    ``custom``: a user's crossing finder or weekly counter takes the catalogue, the
    instrument and the model, so those need only be what it reads (a stand-in instrument
    or model is passed through; None is still refused or loaded).
    """
    from planner import channels as _channels
    from planner.availability import catalog_frame, resolve_model
    from planner.instrument import PLANNING_ATTRIBUTES, as_instrument

    # a path, a DataFrame or an astropy Table, checked as plan_weekly checks it
    catalog, path = catalog_frame(catalog, "catalog")
    instrument = as_instrument(
        instrument, "instrument", needs=() if custom else PLANNING_ATTRIBUTES
    )
    if not custom:
        _channels.require_flux_columns(catalog, instrument, where=path, positions=True)
    model = resolve_model(
        model,
        instrument,
        progress,
        rho_deg=rhos,
        requirement_arcmin=reqs,
        callable_model=not custom,
    )
    return catalog, instrument, model


def _report_progress(progress, total: int):
    """Adapt ``progress`` (rich Progress, callable(done, total) or None) to a step function."""
    if progress is None:
        return lambda n=1: None
    if hasattr(progress, "add_task"):
        task = progress.add_task("sweep: strategies", total=total)
        return lambda n=1: progress.advance(task, n)
    done = [0]

    def step(n=1):
        done[0] += n
        progress(done[0], total)

    return step


# --------------------------------------------------------------------------------------
# the sweep
# --------------------------------------------------------------------------------------
def _checked_lists(rho_deg_list, requirement_list) -> tuple[list[float], list[float]]:
    """The rolls and requirements of a sweep, checked (:func:`planner.params.number_list`),
    each value kept once in the order given."""
    from planner import params

    rhos = params.number_list(
        rho_deg_list, "rho_deg_list", unit="deg", lo=-90, hi=90, what="roll angle"
    )
    reqs = params.number_list(
        requirement_list, "requirement_list", unit="arcmin", lo=0, lo_open=True, what="requirement"
    )
    rhos = [r + 0.0 for r in rhos]  # (-0 is 0)
    return list(dict.fromkeys(rhos)), list(dict.fromkeys(reqs))


def _strategy_list(strategies) -> list:
    """A sweep's strategies as a list of ScanningStrategy: names, TOML files and
    ``module:Class`` strings loaded; one strategy (or one name) is a list of one."""
    import os as _os

    from planner.scanning import ScanningStrategy, load_strategy

    if isinstance(strategies, ScanningStrategy | str | _os.PathLike):
        strategies = [strategies]
    try:
        items = list(strategies)
    except TypeError:
        raise InputError(
            f"strategies: got {strategies!r:.60} ({type(strategies).__name__}); expected a "
            "list of strategies (ScanningStrategy objects, names, TOML files or module:Class)"
        ) from None
    if not items:
        raise InputError("strategies: no strategy to evaluate")
    return [s if isinstance(s, ScanningStrategy) else load_strategy(s) for s in items]


def _checked_mission_days(mission_days) -> float:
    from planner import params

    return params.mission_days(mission_days)


def _reusable_parts(parts_dir, fingerprint: dict, resume: bool, rhos, reqs, n_weeks) -> dict:
    """``{key: (counts, complete)}`` of the part files a resume keeps (none without one)."""
    manifest_path = parts_dir / "manifest.json"
    existing = [
        p
        for p in sorted(parts_dir.glob("*.parquet"))
        if not p.name.startswith(".") and _part_readable(p)
    ]
    if not resume:
        for p in parts_dir.glob("*.parquet"):
            p.unlink()
        existing = []
    elif existing:
        old = None
        if not manifest_path.exists():
            raise InputError(
                f"resume=True (--resume): {parts_dir} holds part files but no manifest.json, "
                "so they cannot be matched to these inputs; expected the folder of an earlier "
                "sweep (its manifest.json beside the parts): run without resume to start "
                "afresh"
            )
        if manifest_path.exists():
            try:
                old = json.loads(manifest_path.read_text())
            except (OSError, ValueError):
                old = None
            if not isinstance(old, dict):
                raise InputError(
                    f"resume=True (--resume): {manifest_path} is unreadable (truncated or not "
                    "pointcal's), so the part files beside it cannot be matched to these "
                    "inputs; expected the manifest a sweep writes: run without resume to "
                    "start afresh"
                )
        if old != fingerprint:
            diff = sorted(k for k in fingerprint if (old or {}).get(k) != fingerprint[k])
            raise InputError(
                f"resume=True (--resume): the part files in {parts_dir} were computed with "
                f"other inputs (differs: {', '.join(diff) or 'manifest missing'}); expected "
                "the same catalogue, instrument, model, rolls, requirements, mission length "
                "and pointcal code, or run without resume to start afresh"
            )
    atomic_write_text(manifest_path, json.dumps(fingerprint, indent=2))
    out = {}
    for p in existing:
        try:
            out.update(read_part(p, rhos, reqs, n_weeks))
        except (OSError, ValueError, KeyError):
            with contextlib.suppress(OSError):
                p.unlink()  # not a part of this sweep after all: recomputed
    return out


def run_sweep(
    catalog,
    strategies,
    instrument,
    model,
    *,
    rho_deg_list: Sequence[float],
    requirement_list: Sequence[float],
    out_dir: str | os.PathLike,
    scheduler=None,
    resume: bool = False,
    progress=None,
    mission_days: float = 365.25,
    start=None,
    n_workers: int | None = None,
    provenance: Mapping | None = None,
    report: bool = True,
    crossings_fn: Callable | None = None,
    weekly_fn: Callable | None = None,
) -> SweepResult:
    """Evaluate every strategy x rho x requirement on Dask; write parts, tables and report.

    Parameters
    ----------
    catalog : DataFrame, astropy Table or path
        The calibrator catalogue (``attrs["sky"]`` or ``provenance["sky"]`` says whether it
        is synthetic; the instrument's channel sets the flux column used); a file is read
        and a frame checked as :func:`planner.availability.plan_weekly` does.
    strategies : sequence of ScanningStrategy or str, or one of them
        E.g. :func:`sinusoidal_grid`; a name, TOML file or ``module:Class`` is loaded
        (:func:`planner.scanning.load_strategy`), and a single strategy or name is a list
        of one. Keys (:func:`strategy_key`) must be unique.
    instrument : Instrument or str
        An instrument, preset name or TOML file.
    model : UsabilityModel, callable, path or None
        As for :func:`planner.availability.plan_weekly`; None: the instrument's cached
        model covering ``rho_deg_list`` and ``requirement_list`` (simulated on first use:
        minutes; cached afterwards).
    rho_deg_list, requirement_list : sequence of float, array or Quantity
        Roll angles (deg, ``|rho| <= 90``) and roll-error requirements (arcmin, > 0) to
        evaluate; a single number is a list of one, a value given twice is evaluated once.
    out_dir : path-like
        Output folder (``parts/``, ``sweep.parquet``, ``sweep_weekly.parquet``,
        ``sweep.json``, ``report.html``).
    scheduler : None, "synchronous", "tcp://HOST:PORT" or distributed.Client
        Where to run (see :func:`connect`); ``"synchronous"`` runs in this process without
        Dask (debugging, tiny tests).
    resume : bool
        Keep the part files of an earlier run with the same inputs and compute only the
        missing strategies. Without it, earlier part files are removed first.
    progress : rich Progress or callable(done, total), optional
        Advanced once per finished strategy.
    mission_days, start
        Mission length (days) and start date, as for ``compute_crossings``.
    n_workers : int, optional
        LocalCluster size (default ``os.cpu_count()``).
    provenance : dict, optional
        Extra provenance (sky, catalogue path...) recorded in sweep.json.
    report : bool
        Write report.html (default True).
    crossings_fn, weekly_fn : callable, optional
        Replacements for the crossing finder and the weekly counter (see
        :func:`evaluate_strategy`).

    Returns
    -------
    SweepResult

    Raises
    ------
    InputError
        A bad catalogue, strategy, instrument, model or list (naming the parameter),
        duplicate strategies, or a resume over parts made with other inputs.
    ServiceError
        Scheduler unreachable.

    Notes
    -----
    With ``scheduler=None`` the sweep starts a Dask ``LocalCluster``, whose worker
    processes are started by re-importing the calling script (the ``spawn`` start
    method): as for any LocalCluster user, a script must guard its call with
    ``if __name__ == "__main__":``, or each worker runs the script's top level again (a
    sweep per worker, or an error about bootstrapping).  Notebooks and the CLI need
    nothing.

    Examples
    --------
    >>> res = run_sweep(cat, sinusoidal_grid([0, 5], [1], [0, 90]), inst, model,
    ...                 rho_deg_list=[0.0], requirement_list=[4.4],
    ...                 out_dir="reports/sweep")  # doctest: +SKIP
    >>> res.summary["by_rho_requirement"][0]["weekly_min"]  # doctest: +SKIP

    In a script::

        if __name__ == "__main__":
            run_sweep(cat, strategies, inst, model, rho_deg_list=[0.0],
                      requirement_list=[4.4], out_dir="reports/sweep")
    """
    t0 = time.perf_counter()
    rho_deg_list, requirement_list = _checked_lists(rho_deg_list, requirement_list)
    mission_days = _checked_mission_days(mission_days)
    if n_workers is not None:
        from planner import params

        n_workers = int(params.number(n_workers, "n_workers", lo=1, integer=True))
    strategies = _strategy_list(strategies)
    keys = [strategy_key(s) for s in strategies]
    dup = sorted(k for k, n in Counter(keys).items() if n > 1)
    if dup:
        raise InputError(f"strategies: duplicated strategy {dup[0]!r}; expected each once")
    from catalog.resources import check_sweep

    check_sweep(len(strategies), len(rho_deg_list), len(requirement_list), mission_days)
    if out_dir is None:
        raise InputError("out_dir: got None; expected a folder for the sweep's part files")
    n_weeks = n_weeks_for(mission_days)
    default_complete = np.broadcast_to(
        complete_weeks(mission_days), (len(rho_deg_list), len(requirement_list), n_weeks)
    )

    custom = crossings_fn is not None or weekly_fn is not None
    catalog, instrument, model = _checked_inputs(
        catalog,
        instrument,
        model,
        rho_deg_list,
        requirement_list,
        custom=custom,
        # a rich display shows a model being built; a callable counts strategies only
        progress=progress if hasattr(progress, "add_task") else None,
    )
    catalog = usable_sources(catalog, instrument, model)
    out = ensure_writable_dir(out_dir)
    parts_dir = ensure_writable_dir(out / "parts")
    fingerprint = inputs_fingerprint(
        catalog, instrument, model, rho_deg_list, requirement_list, mission_days, start
    )
    results = _reusable_parts(
        parts_dir, fingerprint, resume, rho_deg_list, requirement_list, n_weeks
    )
    results = {k: results[k] for k in keys if k in results}
    reused = list(results)
    missing = [(k, s) for k, s in zip(keys, strategies, strict=True) if k not in results]
    # Strategies with identical crossings (sinusoidal A = 0) are computed once.
    groups: dict[str, list] = {}
    for k, s in missing:
        groups.setdefault(canonical_key(s), []).append((k, s))
    todo = [(ck, members[0][1]) for ck, members in groups.items()]
    step = _report_progress(progress, len(strategies))
    if reused:
        step(len(reused))
    label_of = {k: strategy_labels(s, k) for k, s in zip(keys, strategies, strict=True)}
    # the label columns of every part, made once (the parts are row subsets): each column
    # has one type in every part, and a part costs a row selection instead of a DataFrame
    label_row = {k: i for i, k in enumerate(keys)}
    all_labels = label_table([label_of[k] for k in keys]) if todo else None

    def part_spec(batch_keys) -> PartSpec:
        members = [[(k, label_of[k]) for k, _ in groups[ck]] for ck in batch_keys]
        names = [k for m in members for k, _ in m]
        rows = np.array([label_row[k] for k in names], dtype=np.int64)
        return PartSpec(
            parts_dir / part_name(names),
            members,
            rho_deg_list,
            requirement_list,
            np.asarray(default_complete),
            all_labels.take(rows),
        )

    def save(batch, written: bool = False) -> None:
        """Keep a finished batch ``[(canonical key, result), ...]``; write its part file
        unless a worker has (``written``)."""
        spec = part_spec([ck for ck, _ in batch])
        batch_results = [r for _, r in batch]
        if not written:
            write_batch_part(spec, batch_results)
        for key, counts, complete in expand_batch(spec, batch_results):
            results[key] = (counts, complete)
            step(1)

    if crossings_fn is None and weekly_fn is None:
        # what the weekly sums need of the catalogue, once, before it is scattered
        data = prepare_sky(catalog, instrument) if todo else None
    else:
        from planner.crossings import with_coordinates

        # ecliptic and galactic coordinates once, not once per strategy on the workers
        data = (with_coordinates(catalog), instrument) if todo else None
        if data is not None and crossings_fn is None:
            from planner.availability import remember_checked

            # rows of a checked catalogue and coordinates computed from its ra/dec: checked
            # (compute_crossings skips its checks in this process; each worker pays once)
            remember_checked(data[0])
    args = (rho_deg_list, requirement_list, float(mission_days), start, crossings_fn, weekly_fn)
    t_start, c_start = time.perf_counter(), time.process_time()
    if todo and scheduler == "synchronous":
        for ck, s in todo:
            save([(ck, evaluate_batch(data, [s], model, *args)[0])])
    elif todo:
        # the workers get the model's nodes around these rolls and requirements only: the
        # same P_use bit for bit, ~40x less to scatter (UsabilityModel.for_pairs)
        sent = model
        if crossings_fn is None and weekly_fn is None and hasattr(model, "for_pairs"):
            sent = model.for_pairs(rho_deg_list, requirement_list)
        run_batches(todo, data, sent, args, scheduler, n_workers, save, part_spec)
    # strategies evaluated (and their parts written) per second of this stage, cluster
    # start included: the rate a user sees
    t_compute = time.perf_counter() - t_start
    c_compute = time.process_time() - c_start
    c_main = time.thread_time()  # this thread's share of what follows (threads beside it)

    counts = np.stack([results[k][0] for k in keys])
    complete = np.stack([np.broadcast_to(results[k][1], default_complete.shape) for k in keys])
    labels = pd.DataFrame([label_of[k] for k in keys])
    table = summary_table(labels, counts, complete, rho_deg_list, requirement_list)

    prov = dict(provenance or {})
    from catalog.provenance import version_info  # noqa: PLC0415

    prov.update(version_info())
    sky = prov.get("sky") or getattr(catalog, "attrs", {}).get("sky") or "unknown"
    prov.setdefault("sky", sky)
    from planner.channels import channel_label
    from planner.labels import labels as output_labels
    from planner.labels import sky_label, write_labelled_parquet

    channel = channel_label(instrument) if hasattr(instrument, "noise_jy") else "unknown"
    prov.setdefault("channel", channel)
    summary = {
        "n_strategies": len(strategies),
        "n_rows": int(len(table)),
        "rho_deg": rho_deg_list,
        "requirement_arcmin": requirement_list,
        "mission_days": float(mission_days),
        "sky": sky,
        "label": sky_label(sky),
        "channel": channel,
        "instrument": {
            "name": str(getattr(instrument, "name", "")),
            "hash": safe_call(instrument, "hash"),
        },
        "usability_settings_hash": str(getattr(model, "settings_hash", "")),
        "usability_code_version": str(getattr(model, "code_version", "")),
        "by_rho_requirement": aggregate(table),
        # strategies whose ring steps are wider than the model's widest simulated gap
        "beyond_simulated_gap": steps_beyond_simulated_gap(strategies, model, mission_days),
        "provenance": prov,
        "n_computed": len(missing),
        "n_crossing_computations": len(todo),
        "n_reused": len(reused),
        "elapsed_s": round(time.perf_counter() - t0, 3),
        "compute_s": round(t_compute, 3),
        # CPU of this process in that stage (the workers' is on top, unless synchronous)
        "compute_client_cpu_s": round(c_compute, 3),
        # distinct strategies computed per second: the A = 0 aliases copy one computation
        # and would inflate the rate a user sizes a sweep by (none computed, as on a
        # resume of a finished sweep: no rate to report)
        "strategies_per_s": (round(len(todo) / t_compute, 2) if todo and t_compute > 0 else None),
    }

    paths = {"parts": parts_dir}
    lab = output_labels(sky, channel)

    def write_tables() -> tuple[pd.DataFrame, float]:
        # pyarrow encodes and writes without the GIL: this runs on the second core while
        # the report draws (the weekly table is ~0.8 M rows)
        c = time.thread_time()
        weekly = weekly_frame(labels, counts, complete, rho_deg_list, requirement_list)
        with atomic_path(out / "sweep.parquet") as tmp:
            write_labelled_parquet(table, tmp, lab, use_dictionary="strings")
        with atomic_path(out / "sweep_weekly.parquet") as tmp:
            write_labelled_parquet(weekly, tmp, lab, use_dictionary="strings")
        return weekly, time.thread_time() - c

    with ThreadPoolExecutor(1, thread_name_prefix="pointcal-sweep-tables") as pool:
        tables = pool.submit(write_tables)
        paths["json"] = atomic_write_text(out / "sweep.json", dumps_json(summary) + "\n")
        if report:
            from planner.report import write_sweep_report

            curves = WeeklyCurves(keys, counts, complete, rho_deg_list, requirement_list)
            paths["report"] = write_sweep_report(table, summary, curves, out / "report.html")
        weekly, c_tables = tables.result()
    paths["sweep"] = out / "sweep.parquet"
    paths["weekly"] = out / "sweep_weekly.parquet"
    return SweepResult(
        table=table,
        weekly=weekly,
        summary=summary,
        paths=paths,
        n_computed=len(missing),
        n_reused=len(reused),
        timings={
            "compute_s": t_compute,
            "compute_client_cpu_s": c_compute,
            "tables_thread_cpu_s": c_tables,
            "tail_main_thread_cpu_s": time.thread_time() - c_main,
        },
    )


def steps_beyond_simulated_gap(strategies: Sequence, model, mission_days: float) -> dict:
    """Which strategies step wider than the usability model's widest simulated scan gap.

    A passage's gap is its ring step times ``|cos psi|``, so only a strategy whose widest
    step (:meth:`~planner.scanning.ScanningStrategy.widest_step_arcmin`) exceeds the
    model's widest gap can have passages whose ``P_use`` is extrapolated (towards 0).

    Returns
    -------
    dict
        ``n_strategies`` (those that step wider), ``strategies`` (their keys, the first
        20), ``widest_step_arcmin`` (over them; None when there are none) and
        ``widest_simulated_gap_arcmin`` (None for a model without a gap axis, when nothing
        is checked).
    """
    ratio = getattr(model, "widest_gap_ratio", None)
    s0 = getattr(model, "step_arcmin", None)
    out = {"n_strategies": 0, "strategies": [], "widest_step_arcmin": None}
    if ratio is None or s0 is None:
        return {**out, "widest_simulated_gap_arcmin": None}
    limit = float(ratio) * float(s0)
    wide = {}
    for s in strategies:
        if _steps_within(s, limit):
            continue
        step = s.widest_step_arcmin(mission_days)
        if step > limit * (1 + 1e-9):
            wide[strategy_key(s)] = step
    return {
        "n_strategies": len(wide),
        "strategies": list(wide)[:20],
        "widest_step_arcmin": max(wide.values()) if wide else None,
        "widest_simulated_gap_arcmin": limit,
    }


def _steps_within(strategy, limit_arcmin: float) -> bool:
    """True when a built-in strategy's steps provably stay within ``limit_arcmin``: the
    sinusoid's largest speed is its drift rate times ``sqrt(1 + (A n)^2)`` (at ``beta = 0``,
    where ``d beta / d lambda = A n``), with a margin for the rings' finite length."""
    from planner.scanning import Ecliptic, Sinusoidal

    if type(strategy) not in (Ecliptic, Sinusoidal):
        return False  # a user's trajectory: measured from its ring axes
    p = strategy.params
    drift_arcmin = abs(float(p["rate_deg_per_day"])) * strategy.ring_hours / 24.0 * 60.0
    a_n = np.radians(float(p.get("amplitude_deg", 0.0))) * float(p.get("periods", 0.0))
    return drift_arcmin * np.sqrt(1.0 + a_n**2) * 1.001 <= limit_arcmin


def sweep_gap_warning(summary: Mapping) -> str | None:
    """A warning line when some of a sweep's strategies step wider than its usability
    model simulated, else None."""
    b = summary.get("beyond_simulated_gap") or {}
    n = b.get("n_strategies") or 0
    if not n:
        return None
    first = ", ".join(b["strategies"][:3]) + (", ..." if n > 3 else "")
    return (
        f"{n:,} of {summary.get('n_strategies', 0):,} strategies step up to "
        f"{b['widest_step_arcmin']:.2f}' between rings, wider than the widest scan gap the "
        f"usability model simulated ({b['widest_simulated_gap_arcmin']:.2f}') ({first}): "
        "their passages across those steps get an extrapolated P_use (towards 0); "
        "compare them with care, or simulate an instrument whose step_arcmin is closer"
    )


def _part_readable(path: os.PathLike) -> bool:
    """Whether a part file is whole (a truncated or damaged one is removed: recomputed)."""
    import pyarrow.parquet as pq

    try:
        pq.read_metadata(path)
        return True
    except Exception:  # noqa: BLE001 - any unreadable part is simply recomputed
        with contextlib.suppress(OSError):
            path.unlink()
        return False


# --------------------------------------------------------------------------------------
# inputs from files (CLI)
# --------------------------------------------------------------------------------------
def load_inputs(
    catalog_path: str | os.PathLike,
    *,
    instrument: str = "planck-hfi-857",
    usability: str | os.PathLike | None = None,
    progress=None,
    build_model: bool = True,
):
    """Read the catalogue, load the instrument and the usability model; gather provenance.

    Returns ``(catalog_df, instrument, model, provenance)``. The usability model is read
    from ``usability`` (checked against the instrument's hash) or taken from the cache /
    built with default settings (:func:`planner.usability.load_model`). With ``build_model=False`` and
    no ``usability`` file the model is returned as None (the caller gets it with
    :func:`planner.usability.load_model`, e.g. once a progress display is up): every cheap check has
    then been done.

    Raises
    ------
    InputError
        Missing/unreadable catalogue or required columns, unknown instrument, model built
        for another instrument.

    Examples
    --------
    >>> cat, inst, model, prov = load_inputs("catalogs/calibrators.parquet")  # doctest: +SKIP
    """
    from planner.availability import load_catalog
    from planner.channels import channel_label, require_flux_columns
    from planner.instrument import Instrument

    cat = load_catalog(catalog_path)
    inst = Instrument.load(instrument)
    require_flux_columns(cat, inst, where=str(catalog_path), positions=True)
    from planner import usability as us

    model = (
        us.load_model(inst, usability, progress=progress)
        if usability is not None or build_model
        else None
    )
    prov = {
        "sky": cat.attrs.get("sky", "unknown"),
        "catalog": str(catalog_path),
        "catalog_source": cat.attrs.get("source", ""),
        "galaxy_sed_model": galaxy_sed_model(cat.attrs),
        "instrument": {"name": inst.name, "hash": inst.hash()},
        "channel": channel_label(inst),
        "usability_settings_hash": str(getattr(model, "settings_hash", "")),
        "usability_code_version": str(getattr(model, "code_version", "")),
        "usability": str(usability) if usability is not None else "cache (default settings)",
    }
    return cat, inst, model, prov


__all__ = [
    "CONNECT_TIMEOUT_S",
    "STAT_COLUMNS",
    "WEEKLY_COLUMNS",
    "WORKER_ENV",
    "SweepResult",
    "SweepSky",
    "WeeklyCurves",
    "aggregate",
    "batch_size",
    "canonical_key",
    "complete_weeks",
    "connect",
    "evaluate_batch",
    "evaluate_strategy",
    "finished_strategies",
    "inputs_fingerprint",
    "load_inputs",
    "n_weeks_for",
    "part_name",
    "passage_arrays",
    "prepare_sky",
    "read_part",
    "run_sweep",
    "sinusoidal_grid",
    "steps_beyond_simulated_gap",
    "strategy_counts",
    "strategy_key",
    "strategy_labels",
    "strategy_name",
    "strategy_params",
    "summarise_weekly",
    "summary_table",
    "sweep_gap_warning",
    "table_counts",
    "usable_sources",
    "weekly_counts",
    "weekly_frame",
    "write_part",
]
