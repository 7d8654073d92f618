"""Benchmark: a sweep of sinusoidal strategies on a Dask LocalCluster, 1 vs 2 workers.

Target: 1,000 strategies in under 15 s on 2 workers, and 2 workers >= 1.8x faster than 1.

    .venv/bin/python benchmarks/bench_sweep.py                 # 1,000 strategies, 1 and 2 workers
    .venv/bin/python benchmarks/bench_sweep.py --n 100 --workers 2

The catalogue is ``catalogs/calibrators.parquet`` when present, else the synthetic sky built
once into a temporary folder (20 flux draws). The usability model has the default settings
(``--quick-model``: the quick grid), from the cache (``POINTCAL_CACHE_DIR``) when
built. Each strategy is evaluated at 3 roll angles x 5 requirements; the sweep writes its
part files, tables and report (``--no-report``: without the report).

Printed per worker count: the sweep's wall time (cluster start apart), split into the
compute stage (strategies evaluated, parts written) and the tables + report; strategies
per second; the CPU seconds the workers and this process (the client) spent; and the
time the same CPU work would take on idle cores (``projected``: the compute stage cannot
be shorter than its busiest worker nor than all its CPU seconds spread over the cores,
and the tables and report run in this process after it: the tables in a thread beside
the report's drawing). The cluster's start is not in the sweep's time (``pointcal plan
sweep`` starts its cluster inside the sweep). The load average is printed at
the start and the end: on a shared machine the wall times say little, the CPU seconds
and the projection more. First, the CPU time of one strategy in one process (no Dask).
With ``--n`` below 1,000 the time for 1,000 is extrapolated from the rate (said so).
Then the machine's own ceiling: the same per-strategy work on 200 strategies in 1 and in 2
plain processes started together (no Dask; ``--no-ceiling`` skips it): what 2 workers can
gain at most on this machine and at this load.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

RHOS = [-1.0, 0.0, 2.0]
REQS = [4.4, 4.0, 3.7, 3.4, 3.0]


def grid_1000():
    """1,000 distinct strategies: A in 0.5..10 (20 values) x n in {1,2} x phi (25 values)."""
    from planner.scanning import Sinusoidal

    out = []
    for a in np.linspace(0.5, 10.0, 20):
        for n in (1.0, 2.0):
            for phi in np.arange(0.0, 360.0, 360.0 / 25):
                out.append(Sinusoidal(float(a), n, float(phi)))
    return out


def load_catalog(tmp: Path):
    from planner.availability import load_catalog as load

    path = ROOT / "catalogs" / "calibrators.parquet"
    if not path.exists():
        from catalog.build import build_catalog

        print("building the synthetic catalogue once (20 flux draws)...", flush=True)
        res = build_catalog(sky="synthetic", out_dir=tmp / "catalogs", n_mc=20)
        path = Path(res.paths["parquet"])
    return load(path)


def _rss_now() -> int:
    import psutil

    return psutil.Process().memory_info().rss


def _cpu_now() -> float:
    return time.process_time()


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def one_process_cpu(cat, strategies, inst, model, mission_days: float, n: int = 40) -> dict:
    """CPU seconds per strategy of the sweep's per-strategy path in this process."""
    from planner import sweep

    sky = sweep.prepare_sky(sweep.usable_sources(cat, inst, model), inst)
    pick = [strategies[i] for i in np.linspace(0, len(strategies) - 1, n).astype(int)]
    sweep.strategy_counts(sky, pick[0], model, RHOS, REQS, mission_days)  # warm
    c0 = time.process_time()
    for s in pick:
        sweep.passage_arrays(sky, s, mission_days)
    c1 = time.process_time()
    for s in pick:
        sweep.strategy_counts(sky, s, model, RHOS, REQS, mission_days)
    c2 = time.process_time()
    return {
        "sources": len(sky),
        "passages_ms": (c1 - c0) / n * 1e3,
        "strategy_ms": (c2 - c1) / n * 1e3,
    }


def _plain_worker(payload, barrier, out) -> None:
    """One plain process of :func:`plain_processes`: warm, wait for the others, time."""
    from planner import sweep

    sky, strategies, model, mission_days = payload
    sweep.strategy_counts(sky, strategies[0], model, RHOS, REQS, mission_days)  # warm
    barrier.wait()  # the processes time their loops side by side
    t0, c0 = time.perf_counter(), time.process_time()
    for s in strategies:
        sweep.strategy_counts(sky, s, model, RHOS, REQS, mission_days)
    out.put((time.perf_counter() - t0, time.process_time() - c0))


def plain_processes(cat, strategies, inst, model, mission_days: float, n: int = 200) -> dict:
    """The sweep's kernel in 1 and in 2 plain processes (no Dask) side by side.

    ``n`` strategies spread over the grid; with 2 processes each takes every other one.
    Returns ``{k: (wall s, CPU s)}``: the wall time is the slowest process's loop (they
    start it together). What two processes of the same numpy work gain on this machine is
    the ceiling of what two workers can.
    """
    import multiprocessing as mp

    from planner import sweep

    sky = sweep.prepare_sky(sweep.usable_sources(cat, inst, model), inst)
    sent = model.for_pairs(RHOS, REQS)
    pick = [strategies[i] for i in np.linspace(0, len(strategies) - 1, n).astype(int)]
    ctx = mp.get_context("spawn")
    res = {}
    for k in (1, 2):
        barrier, out = ctx.Barrier(k), ctx.Queue()
        procs = [
            ctx.Process(
                target=_plain_worker, args=((sky, pick[i::k], sent, mission_days), barrier, out)
            )
            for i in range(k)
        ]
        for p in procs:
            p.start()
        got = [out.get() for _ in procs]
        for p in procs:
            p.join()
        res[k] = (max(w for w, _ in got), sum(c for _, c in got))
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000, help="strategies (<= 1000)")
    ap.add_argument("--workers", default="1,2", help="worker counts to compare")
    ap.add_argument("--mission-days", type=float, default=365.25)
    ap.add_argument("--no-report", action="store_true", help="do not write report.html")
    ap.add_argument(
        "--quick-model",
        action="store_true",
        help="use the quick usability grid instead of the default settings",
    )
    ap.add_argument(
        "--no-ceiling",
        action="store_true",
        help="skip timing the kernel in 1 and 2 plain processes (no Dask)",
    )
    args = ap.parse_args()

    from planner import sweep, usability
    from planner.instrument import Instrument

    n_cores = os.cpu_count() or 1
    print(f"machine: {n_cores} cores; load average at start: {_load()}")
    inst = Instrument.load("planck-hfi-857")
    tmp = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    cat = load_catalog(tmp)
    t0 = time.perf_counter()
    settings = usability.quick_settings() if args.quick_model else None
    model = usability.get_or_build(inst, settings)
    which = "quick grid" if args.quick_model else "default settings"
    print(
        f"usability model ({which}, cached after the first build): {time.perf_counter() - t0:.1f} s"
    )
    strategies = grid_1000()[: args.n]
    print(
        f"catalogue: {len(cat):,} calibrators ({cat.attrs.get('sky')} sky); "
        f"{len(strategies)} strategies x {len(RHOS)} rho x {len(REQS)} requirements; "
        f"mission {args.mission_days:g} days"
    )
    one = one_process_cpu(cat, strategies, inst, model, args.mission_days)
    print(
        f"one strategy in one process (no Dask), {one['sources']:,} detectable sources: "
        f"{one['strategy_ms']:.1f} ms CPU ({one['passages_ms']:.1f} ms passages, "
        f"{one['strategy_ms'] - one['passages_ms']:.1f} ms P_use and weekly sums); "
        f"1,000 strategies = {one['strategy_ms']:.1f} CPU-s, "
        f"{one['strategy_ms'] / 2:.1f} s on 2 idle cores"
    )

    if not args.no_ceiling:
        plain = plain_processes(cat, strategies, inst, model, args.mission_days)
        (w1, c1), (w2, c2) = plain[1], plain[2]
        print(
            f"the same kernel in plain processes (no Dask), 200 strategies: 1 process "
            f"{w1:.2f} s ({c1 / 200 * 1e3:.1f} ms CPU/strategy), 2 side by side {w2:.2f} s "
            f"({c2 / 200 * 1e3:.1f} ms): {w1 / w2:.2f}x, the most 2 workers can gain here; "
            f"load average {_load()}"
        )
    results = {}
    for w in [int(x) for x in args.workers.split(",")]:
        t_start = time.perf_counter()
        # the cluster `pointcal plan sweep` starts (sweep.connect: the workers' environment)
        client, cluster = sweep.connect(n_workers=w)
        startup = time.perf_counter() - t_start
        load0 = _load()
        wcpu0 = client.run(_cpu_now)
        c0, t1 = time.process_time(), time.perf_counter()
        res = sweep.run_sweep(
            cat,
            strategies,
            inst,
            model,
            rho_deg_list=RHOS,
            requirement_list=REQS,
            out_dir=tmp / f"sweep_{w}",
            scheduler=client,
            mission_days=args.mission_days,
            report=not args.no_report,
        )
        wall = time.perf_counter() - t1
        client_cpu = time.process_time() - c0
        wcpu1 = client.run(_cpu_now)
        worker_cpu = {k: wcpu1[k] - wcpu0[k] for k in wcpu1}
        mem = client.run(lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
        # ru_maxrss of a worker started after this process has grown also counts the
        # parent's high-water mark (the fork before exec), so give the current RSS too
        rss_now = client.run(_rss_now)
        client.close()
        cluster.close()
        compute = res.summary["compute_s"]
        tail = wall - compute
        # the tail (tables, report) runs in this process alone, after the compute stage
        tail_cpu = client_cpu - res.timings["compute_client_cpu_s"]
        stage_cpu = sum(worker_cpu.values()) + (client_cpu - tail_cpu)
        # the tables are built and written in a thread beside the report's drawing: on
        # idle cores the tail lasts as long as the main thread's share, or its CPU spread
        # over the cores
        tables_cpu = res.timings["tables_thread_cpu_s"]
        main_cpu = res.timings["tail_main_thread_cpu_s"]
        tail_proj = max(main_cpu, tail_cpu / n_cores)
        projected = max(max(worker_cpu.values()), stage_cpu / n_cores) + tail_proj
        results[w] = (wall, projected)
        extra = ""
        if len(strategies) < 1000:
            extra = f" (extrapolated to 1,000 strategies: {wall / len(strategies) * 1000:.1f} s)"
        print(
            f"workers={w}: cluster start {startup:.1f} s; sweep {wall:.2f} s{extra} = compute "
            f"{compute:.2f} s ({res.summary['strategies_per_s']:g} strategies/s) + tables "
            f"and report {tail:.2f} s; load average {load0} -> {_load()}"
        )
        print(
            f"  CPU: workers {sum(worker_cpu.values()):.2f} s "
            f"({sum(worker_cpu.values()) / len(strategies) * 1e3:.1f} ms/strategy), client "
            f"{client_cpu:.2f} s ({client_cpu - tail_cpu:.2f} s while computing, "
            f"{tail_cpu:.2f} s after, {main_cpu:.2f} s of it in the main thread and "
            f"{tables_cpu:.2f} s writing the tables beside it); projected "
            f"on {n_cores} idle cores: {projected:.1f} s; rows {len(res.table)}; peak worker "
            f"RSS {max(mem.values()) / 1024:.0f} MB (at the end "
            f"{max(rss_now.values()) / 2**20:.0f} MB)"
        )
    if len(results) > 1:
        ws = sorted(results)
        a, b = results[ws[0]], results[ws[-1]]
        print(
            f"speed-up {ws[0]} -> {ws[-1]} workers: {a[0] / b[0]:.2f}x measured, "
            f"{a[1] / b[1]:.2f}x projected on idle cores"
        )
    print(f"load average at end: {_load()}")
    shutil.rmtree(tmp, ignore_errors=True)
    print(
        f"peak RSS of this process (includes building the catalogue when it had to): "
        f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
