"""Benchmark of catalog.ingest / catalog.crossmatch at full PSC size (245,889 rows).

    .venv/bin/python benchmarks/bench_ingest.py

Tiles the constructed test rows (tests/data/vizier) to 245,889 rows, writes them as
Parquet, CSV and CDS ReadMe+dat in a temporary folder, and times ``load_psc`` on each,
the cache write/read of a download, and ``match_pscz`` against 15,000 PSCz rows.
Prints wall times and the peak resident memory of the process.
"""

from __future__ import annotations

import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
from astropy.table import Table

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from catalog.crossmatch import match_pscz  # noqa: E402
from catalog.ingest import load_psc  # noqa: E402
from catalog.vizier import _read_cache, _write_cache  # noqa: E402

FIX = ROOT / "tests" / "data" / "vizier"
N = 245_889


def _timed(label, fn, *a, **k):
    t0 = time.perf_counter()
    out = fn(*a, **k)
    print(f"{label:<42s} {time.perf_counter() - t0:7.2f} s")
    return out


def main() -> None:
    import os

    tmp = Path(tempfile.mkdtemp(prefix="bench_ingest_"))
    os.environ["POINTCAL_CACHE_DIR"] = str(tmp / "cache")
    vot = Table.read(FIX / "ii_125_main.vot").to_pandas()
    reps = -(-N // len(vot))
    big = pd.concat([vot] * reps, ignore_index=True).iloc[:N]
    # each source once (the loader refuses repeated names): HHMMm+DDMM-shaped, unique
    names = [f"{i % 100_000:05d}+{i // 100_000:04d}" for i in range(N)]
    big["IRAS"] = names
    big.to_parquet(tmp / "psc.parquet")
    big.to_csv(tmp / "psc.csv", index=False)
    lines = (FIX / "psc_cds" / "main.dat").read_text().splitlines()
    (tmp / "cds").mkdir()
    rows = [f"{n:<11s}{line[11:]}" for n, line in zip(names, (lines * reps)[:N], strict=True)]
    (tmp / "cds" / "main.dat").write_text("\n".join(rows) + "\n")
    readme = (FIX / "psc_cds" / "ReadMe").read_text()
    readme = readme.replace("main.dat      157         5", f"main.dat      157    {N}")
    (tmp / "cds" / "ReadMe").write_text(readme)

    load_psc(FIX / "ii_125_main.vot")  # imports out of the way
    df = _timed("load_psc parquet (VizieR names, J2000)", load_psc, tmp / "psc.parquet")
    _timed("load_psc csv", load_psc, tmp / "psc.csv")
    _timed("load_psc CDS ReadMe+dat (B1950 -> J2000)", load_psc, tmp / "cds" / "ReadMe")
    _timed("cache write (parquet + sha256)", _write_cache, "psc", df, "bench")
    _timed("cache read (verify sha256 + parquet)", _read_cache, "psc")

    rng = np.random.default_rng(0)
    psc = df.copy()
    psc["ra_deg"] = rng.uniform(0, 360, N)
    psc["dec_deg"] = np.degrees(np.arcsin(rng.uniform(-1, 1, N)))
    pick = rng.choice(N, 15_000, replace=False)
    pscz = pd.DataFrame(
        {
            "pscz_id": [f"Z{i}" for i in range(15_000)],
            "iras_name": [""] * 15_000,  # worst case: all positional
            "ra_deg": psc["ra_deg"].to_numpy()[pick],
            "dec_deg": psc["dec_deg"].to_numpy()[pick],
        }
    )
    _timed("match_pscz 245,889 x 15,000 (all positional)", match_pscz, psc, pscz)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"{'peak resident memory':<42s} {peak_mb:7.0f} MB")


if __name__ == "__main__":
    main()
