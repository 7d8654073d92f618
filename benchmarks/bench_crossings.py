"""Benchmark: the crossing step against a brute-force scan and the analytic passage times.

Run::

    .venv/bin/python benchmarks/bench_crossings.py             # all figures, ~1 min
    .venv/bin/python benchmarks/bench_crossings.py --quick     # smaller brute-force sample

Every figure is measured side by side with its references in one run, so the ratios hold
on a shared, loaded machine even when the absolute times do not:

- **pointcal**: :func:`planner.crossings.compute_crossings` (the whole step: passages,
  pairs, phases and the output table), best of ``--repeat`` runs (5, as the analytic
  figure); ``kernel`` is the passage search alone (:func:`planner.crossings.find_passages`).
- **analytic**: the two passage times per source of the ecliptic strategy, vectorised
  numpy (``lambda = lambda_p +- arccos(cos(target) / cos(beta))``), best of 5 runs.  It is
  the floor: no ring is looked at, no table is built.
- **brute force** (the stronger reference): every source x every hourly ring, one BLAS
  matrix product per chunk of 256 sources, ``p . z`` tested against the cosine band
  ``[cos(target + reach), cos(target - reach)]`` and the runs counted.  It is timed on
  ``--brute-sources`` sources and scaled linearly to the full catalogue (the cost is
  exactly linear in sources: one chunk after the other); its passage count is checked
  against pointcal's on the same sources.
- **brute force, angle test** (the literal reading of the scan the targets were first
  measured against: "every source x every hourly ring, numpy"): the same products, then
  the angle ``arccos(p . z)`` of every source-ring pair compared with ``target +- reach``,
  chunks of 256 sources; timed on ``--angle-sources`` sources and scaled the same way,
  passage count checked the same way.  One ``arccos`` per source-ring pair makes it
  several times slower than the cosine test above, so it is the weaker reference: both
  ratios are printed, each labelled.

Targets (2 cores): 245,889 sources, ecliptic, one year within 10x of analytic and >= 100x
faster than brute force (both brute-force references are reported); sinusoidal within 2x of ecliptic; four years <= 4.4x one year;
1,000,000 sources <= 4.4x the 245,889 time.  The load average (``uptime``) is printed at
the start and the end.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from bench_weekly import synthetic_calibrators  # noqa: E402

from planner import crossings  # noqa: E402
from planner.instrument import Instrument  # noqa: E402
from planner.scanning import Ecliptic, Sinusoidal, lonlat_to_vec  # noqa: E402

YEAR = 365.25


def load_average() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:  # pragma: no cover - not on every platform
        return "n/a"


#: "wall" (perf_counter) or "cpu" (process_time: this process's CPU seconds, steadier
#: than the wall clock when other jobs share the cores)
CLOCK = {"wall": time.perf_counter, "cpu": time.process_time}


def best_of(fn, repeat, clock="wall", keep=None):
    """Best time of ``repeat`` calls and ``keep(result)`` of the last one.

    The result is dropped before the next call (``keep`` extracts what is needed), so no
    call runs with the previous output table still held (a 2-million-row table is
    ~300 MB: memory the next call would otherwise compete for).
    """
    tick = CLOCK[clock]
    best, kept = np.inf, None
    for _ in range(repeat):
        kept = None
        t0 = tick()
        out = fn()
        best = min(best, tick() - t0)
        kept = keep(out) if keep is not None else out
        del out
    return best, kept


def source_vectors(cat):
    return lonlat_to_vec(
        np.radians(cat["elon_deg"].to_numpy()), np.radians(cat["elat_deg"].to_numpy())
    )


def analytic_times(P, target_rad, lon0_rad, rate_rad_per_day, mission_days):
    """Times (days) of the row centre's two passages per source, ecliptic strategy."""
    cb = np.hypot(P[:, 0], P[:, 1])
    lam = np.arctan2(P[:, 1], P[:, 0])
    ok = cb > np.cos(target_rad)
    a = np.arccos(np.cos(target_rad) / cb[ok])
    two_pi = 2 * np.pi
    t1 = np.mod(lam[ok] + a - lon0_rad, two_pi) / rate_rad_per_day
    t2 = np.mod(lam[ok] - a - lon0_rad, two_pi) / rate_rad_per_day
    n = int(np.count_nonzero(t1 < mission_days) + np.count_nonzero(t2 < mission_days))
    return n


def brute_force_passages(P, Z, c_lo, c_hi, chunk=256):
    """Passages by testing every ring of every source (one matrix product per chunk).

    Chunks of 256 sources: one BLAS thread per product, as in pointcal (fair under the
    CPU clock, and faster than a threaded product on a shared machine).
    """
    n_pass = 0
    for s0 in range(0, len(P), chunk):
        f = P[s0 : s0 + chunk] @ Z.T
        inside = (f >= c_lo) & (f <= c_hi)
        n_pass += int(np.count_nonzero(inside[:, 1:] & ~inside[:, :-1]) + inside[:, 0].sum())
    return n_pass


def brute_force_angle_passages(P, Z, target_rad, reach_rad, chunk=256):
    """Passages by the angle of every source-ring pair: ``|arccos(p . z) - target| <= reach``.

    The literal ring-by-ring scan: the same products as :func:`brute_force_passages`, then
    one ``arccos`` per source and ring (in place, chunk by chunk) instead of the cosine band.
    """
    n_pass = 0
    for s0 in range(0, len(P), chunk):
        f = P[s0 : s0 + chunk] @ Z.T
        np.clip(f, -1.0, 1.0, out=f)
        np.arccos(f, out=f)
        f -= target_rad
        np.abs(f, out=f)
        inside = f <= reach_rad
        n_pass += int(np.count_nonzero(inside[:, 1:] & ~inside[:, :-1]) + inside[:, 0].sum())
    return n_pass


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sources", type=int, default=245_889)
    ap.add_argument("--large", type=int, default=1_000_000, help="the scaling catalogue")
    ap.add_argument("--brute-sources", type=int, default=30_000)
    ap.add_argument(
        "--angle-sources",
        type=int,
        default=5_000,
        help="sample of the angle-test brute force (one arccos per source and ring)",
    )
    ap.add_argument("--repeat", type=int, default=5, help="best of (as the analytic figure)")
    ap.add_argument("--quick", action="store_true", help="10,000-source brute-force sample")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    ap.add_argument(
        "--clock",
        choices=sorted(CLOCK),
        default="wall",
        help="wall clock (default) or this process's CPU time (steadier on a loaded machine)",
    )
    ap.add_argument("--skip-large", action="store_true", help="leave out the large catalogue")
    args = ap.parse_args(argv)
    if args.quick:
        args.brute_sources = 10_000
        args.angle_sources = 2_000
    fig = {
        "machine": f"{platform.platform()}, {os.cpu_count()} cores, Python {platform.python_version()}",
        "load_start": load_average(),
        "clock": args.clock,
    }
    print(f"machine: {fig['machine']}\nload average at start: {fig['load_start']}", flush=True)
    inst = Instrument.load("planck-hfi-857")
    yc, reach = crossings.row_geometry_rad(inst)
    target = np.radians(inst.boresight_deg) + yc
    c_lo, c_hi = np.cos(target + reach), np.cos(target - reach)
    ecl = Ecliptic()
    sin = Sinusoidal(10.0, 4.0, 0.0)
    cat = synthetic_calibrators(args.sources)
    P = source_vectors(cat)
    lon0 = np.radians(ecl.params["start_lon_deg"])
    rate = np.radians(ecl.params["rate_deg_per_day"])

    def crossing_step(c, strat, days):
        return crossings.compute_crossings(c, strat, inst, mission_days=days)

    def kernel(p, strat, days):
        z = strat.ring_axes(days)
        return crossings.find_passages(p, z, target, reach, strategy=strat)

    rows = {}

    def record(key, seconds, passages, note=""):
        rows[key] = {"seconds": round(seconds, 4), "passages": passages}
        print(f"{key:<50s} {seconds:8.3f} s  {passages:>9,} passages {note}", flush=True)

    # 1. ecliptic one year: pointcal, kernel, analytic, both brute forces
    nb = min(args.brute_sources, len(P))

    def count(x):  # passages, those of the brute-force sample's sources, and the sources
        s = x["source_index"].to_numpy()
        return len(x), int(np.count_nonzero(s < nb)), s[s < nb].copy()

    t, (n_x, n_pc_sub, src_pc) = best_of(
        lambda: crossing_step(cat, ecl, YEAR), args.repeat, args.clock, count
    )
    record("pointcal ecliptic 1 yr", t, n_x)
    t, k = best_of(lambda: kernel(P, ecl, YEAR), args.repeat, args.clock, lambda k: k[:1])
    record("  kernel (find_passages) ecliptic 1 yr", t, len(k[0]))
    # The brute force counts runs of crossing rings, as the kernel does; the crossing step's
    # table then leaves out the runs cut by the mission's edge without their pair: compare
    # the brute force with the kernel's runs.
    src_pc = np.asarray(k[0])
    n_pc_sub = int(np.count_nonzero(src_pc < nb))
    t, n_ana = best_of(lambda: analytic_times(P, target, lon0, rate, YEAR), 5, args.clock)
    record("analytic ecliptic 1 yr", t, n_ana, "(row-centre passage times)")
    Z = ecl.ring_axes(YEAR)
    t_b, n_b = best_of(lambda: brute_force_passages(P[:nb], Z, c_lo, c_hi), 1, args.clock)
    t_bf = t_b * len(P) / nb
    record(
        "brute force, cosine band, ecliptic 1 yr (scaled)",
        t_bf,
        round(n_b * len(P) / nb),
        f"(timed on {nb:,} sources: {t_b:.2f} s, {n_b:,} passages; pointcal {n_pc_sub:,})",
    )
    fig["brute_force_sample"] = {"sources": nb, "seconds": round(t_b, 3), "passages": n_b}
    fig["brute_force_agrees"] = n_b == n_pc_sub
    na = min(args.angle_sources, nb)
    n_pc_ang = int(np.count_nonzero(src_pc < na))
    t_a, n_a = best_of(lambda: brute_force_angle_passages(P[:na], Z, target, reach), 1, args.clock)
    record(
        "brute force, angle test, ecliptic 1 yr (scaled)",
        t_a * len(P) / na,
        round(n_a * len(P) / na),
        f"(timed on {na:,} sources: {t_a:.2f} s, {n_a:,} passages; pointcal {n_pc_ang:,})",
    )
    fig["brute_force_angle_sample"] = {"sources": na, "seconds": round(t_a, 3), "passages": n_a}
    fig["brute_force_angle_agrees"] = n_a == n_pc_ang

    # 2. sinusoidal one year
    t, n_x = best_of(lambda: crossing_step(cat, sin, YEAR), args.repeat, args.clock, len)
    record("pointcal sinusoidal(10, 4, 0) 1 yr", t, n_x)
    t, k = best_of(lambda: kernel(P, sin, YEAR), args.repeat, args.clock, lambda k: k[:1])
    record("  kernel sinusoidal 1 yr", t, len(k[0]))

    # 3. four years
    t, n_x = best_of(lambda: crossing_step(cat, ecl, 4 * YEAR), args.repeat, args.clock, len)
    record("pointcal ecliptic 4 yr", t, n_x)
    t, n_x = best_of(lambda: crossing_step(cat, sin, 4 * YEAR), args.repeat, args.clock, len)
    record("pointcal sinusoidal 4 yr", t, n_x)

    # 4. a million sources
    if args.skip_large:
        args.large = args.sources
    big = synthetic_calibrators(args.large, seed=7)
    t, n_x = best_of(lambda: crossing_step(big, ecl, YEAR), args.repeat, args.clock, len)
    record(f"pointcal ecliptic 1 yr, {args.large:,} sources", t, n_x)
    t, n_x = best_of(lambda: crossing_step(big, sin, YEAR), args.repeat, args.clock, len)
    record(f"pointcal sinusoidal 1 yr, {args.large:,} sources", t, n_x)
    Pb = source_vectors(big)
    t, nb_ana = best_of(lambda: analytic_times(Pb, target, lon0, rate, YEAR), 5, args.clock)
    record(f"analytic ecliptic 1 yr, {args.large:,} sources", t, nb_ana)

    s = {k: v["seconds"] for k, v in rows.items()}
    big_e = f"pointcal ecliptic 1 yr, {args.large:,} sources"
    big_s = f"pointcal sinusoidal 1 yr, {args.large:,} sources"
    ratios = {
        "ecliptic / analytic (target <= 10)": s["pointcal ecliptic 1 yr"]
        / s["analytic ecliptic 1 yr"],
        "brute force (cosine band) / ecliptic (target >= 100)": s[
            "brute force, cosine band, ecliptic 1 yr (scaled)"
        ]
        / s["pointcal ecliptic 1 yr"],
        "brute force (angle test) / ecliptic (target >= 100)": s[
            "brute force, angle test, ecliptic 1 yr (scaled)"
        ]
        / s["pointcal ecliptic 1 yr"],
        "sinusoidal / ecliptic (target <= 2)": s["pointcal sinusoidal(10, 4, 0) 1 yr"]
        / s["pointcal ecliptic 1 yr"],
        "ecliptic 4 yr / 1 yr (target <= 4.4)": s["pointcal ecliptic 4 yr"]
        / s["pointcal ecliptic 1 yr"],
        "sinusoidal 4 yr / 1 yr (target <= 4.4)": s["pointcal sinusoidal 4 yr"]
        / s["pointcal sinusoidal(10, 4, 0) 1 yr"],
        f"ecliptic {args.large:,} / {args.sources:,} sources (target <= 4.4)": s[big_e]
        / s["pointcal ecliptic 1 yr"],
        f"sinusoidal {args.large:,} / {args.sources:,} sources (target <= 4.4)": s[big_s]
        / s["pointcal sinusoidal(10, 4, 0) 1 yr"],
        "kernel ecliptic / analytic": s["  kernel (find_passages) ecliptic 1 yr"]
        / s["analytic ecliptic 1 yr"],
    }
    print("\nratios:")
    for k, v in ratios.items():
        print(f"  {k:<62s} {v:8.2f}")
    fig["rows"] = rows
    fig["ratios"] = {k: round(v, 3) for k, v in ratios.items()}
    fig["load_end"] = load_average()
    print(f"load average at end: {fig['load_end']}")
    if args.json:
        args.json.write_text(json.dumps(fig, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
