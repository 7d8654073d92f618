"""Benchmark: the full synthetic catalogue build (245,889 rows), wall time and peak memory.

Runs each measurement in a fresh Python process (so peak RSS is that of one build, and
import time is counted for the CLI case):

- library: ``catalog.build.build_catalog(sky="synthetic", out_dir=tmp)`` with the default
  Monte Carlo (n_mc=200), stage by stage;
- CLI: ``pointcal catalog build --sky synthetic --out tmp --json`` end to end.

Usage: ``python benchmarks/bench_catalog.py [--repeat N] [--mc N]``. Not part of the tests.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent


def _child(mc: int) -> None:
    t0 = time.perf_counter()
    from catalog.build import build_catalog
    from catalog.synthetic import make_synthetic_sky

    t_import = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as d:
        t2, c2 = time.perf_counter(), time.process_time()
        res = build_catalog(sky="synthetic", out_dir=d, n_mc=mc)
        wall, cpu = time.perf_counter() - t2, time.process_time() - c2
        sizes = {k: os.path.getsize(p) for k, p in res.paths.items()}
    # peak of the build alone (before the stand-alone sky below adds its own arrays)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    t1, c1 = time.perf_counter(), time.process_time()
    make_synthetic_sky()
    t_sky, cpu_sky = time.perf_counter() - t1, time.process_time() - c1
    s = res.summary
    print(
        json.dumps(
            {
                "import_s": t_import,
                "synthetic_sky_s": t_sky,
                "synthetic_sky_cpu_s": cpu_sky,
                "build_wall_s": wall,
                "build_cpu_s": cpu,
                "stages_s": s["timings_s"],
                "rows": s["rows_read"],
                "selected": s["selected"],
                "sed_us_per_source": 1e6 * s["timings_s"]["sed"] / max(s["selected"], 1),
                "peak_rss_mb": peak_mb,
                "file_sizes_mb": {k: v / 1e6 for k, v in sizes.items()},
            }
        )
    )


def _run_cli(mc: int) -> tuple[float, float]:
    exe = Path(sys.executable).with_name("pointcal")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "planner.cli"]
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
        subprocess.run(
            [*cmd, "catalog", "build", "--sky", "synthetic", "--out", d, "--mc", str(mc), "--json"],
            check=True, stdout=subprocess.DEVNULL, cwd=REPO,
        )  # fmt: skip
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return wall, max(before, after) / 1024.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--mc", type=int, default=200)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        _child(args.mc)
        return 0
    print(f"machine: {platform.platform()}, {os.cpu_count()} cpus, "
          f"load average {os.getloadavg()[0]:.1f}")  # fmt: skip
    print(f"catalogue build, synthetic sky, n_mc={args.mc}, {args.repeat} run(s)")
    for i in range(args.repeat):
        out = subprocess.run(
            [sys.executable, __file__, "--child", "--mc", str(args.mc)],
            check=True, capture_output=True, text=True, cwd=REPO,
        ).stdout  # fmt: skip
        r = json.loads(out.strip().splitlines()[-1])
        stages = ", ".join(f"{k} {v:.2f}" for k, v in r["stages_s"].items())
        print(
            f"[{i + 1}] library build: {r['build_wall_s']:.2f} s wall, "
            f"{r['build_cpu_s']:.2f} s CPU ({stages}); synthetic sky alone "
            f"{r['synthetic_sky_s']:.2f} s wall, {r['synthetic_sky_cpu_s']:.2f} s CPU; "
            f"imports {r['import_s']:.2f} s; "
            f"SED {r['sed_us_per_source']:.0f} us/source over {r['selected']:,} selected; "
            f"peak RSS {r['peak_rss_mb']:.0f} MB"
        )
    wall, rss = _run_cli(args.mc)
    print(f"CLI 'pointcal catalog build --sky synthetic': {wall:.2f} s wall, peak RSS {rss:.0f} MB")
    sizes = ", ".join(f"{k} {v:.1f} MB" for k, v in r["file_sizes_mb"].items())
    print(f"outputs: {sizes}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
