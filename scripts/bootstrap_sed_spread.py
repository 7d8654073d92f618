"""How certain is the one spread the calibrated galaxy model loses? A paired bootstrap.

The default-model rule of ``docs/sed.md`` (section 6) asks the calibrated model for a
narrower p16-p84 spread of predicted / measured than the 2003 model in every cell; it
loses one, the RIFSCz x H-ATLAS galaxies with a 25 um detection (56 galaxies, 350 um).
This resamples those galaxies with replacement (both models on the same draw, so the
comparison is paired) and prints how often the calibrated model's spread is the narrower
one, and the distribution of the ratio of the two spreads. The 25 um-limit galaxies of
the same set are done the same way for comparison.

    .venv/bin/python scripts/bootstrap_sed_spread.py [--data PATH] [--draws N] [--seed S]

The data is the validation sample ``iras_sample_data.csv`` (MCIRSED's IRAS x H-ATLAS
sample); by default it is looked for where the validation step finds it
(``POINTCAL_SHARED_DATA`` or the development checkout's shared data folder). The
calibrated model is the shipped one (its parameters were fitted on DustPedia only, so
every H-ATLAS galaxy is held out).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from catalog import sed_calibrated as cal  # noqa: E402
from catalog import validate as V  # noqa: E402
from catalog import validation_data  # noqa: E402


def spread(ratio, axis=-1):
    """p84 / p16 of predicted / measured (the spread in log is what matters)."""
    p16, p84 = np.percentile(ratio, [16, 84], axis=axis)
    return p84 / p16


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=None, help="iras_sample_data.csv")
    ap.add_argument("--draws", type=int, default=20000)
    ap.add_argument("--seed", type=int, default=12)
    args = ap.parse_args(argv)
    if args.data is None and not os.environ.get("POINTCAL_SHARED_DATA"):
        from catalog.paths import development_shared_data

        dev = development_shared_data()  # (a developer's checkout: the data beside it)
        if dev is not None:
            os.environ["POINTCAL_SHARED_DATA"] = str(dev)
    path, _ = validation_data.resolve("hatlas", args.data, download=False)
    ha = V.load_hatlas(path)
    _, paper_plots = V._paper_rows(ha, band=False)
    sample, idx = ha.fit_sample()
    pred = cal.predict_jy(
        cal.load_params(), sample.nu_hz, sample.s60, sample.s100, sample.s25_limit,
        sample.z, sample.log_lum,
    )  # fmt: skip
    _, cal_plots = V._calibrated_rows(ha, pred, idx, "independent test")
    _, p_pred, p_meas, p_lim = paper_plots[0]
    _, c_pred, c_meas, c_lim = cal_plots[0]
    if not (np.array_equal(p_meas, c_meas) and np.array_equal(p_lim, c_lim)):
        raise SystemExit("the two models were scored on different galaxies: no pairing")
    rng = np.random.default_rng(args.seed)
    for name, sel in (("25 um detected", ~p_lim), ("25 um upper limit", p_lim)):
        rp, rc = (p_pred / p_meas)[sel], (c_pred / c_meas)[sel]
        n = len(rp)
        draw = rng.integers(0, n, (args.draws, n))
        wp, wc = spread(rp[draw], axis=1), spread(rc[draw], axis=1)
        q = np.percentile(wc / wp, [2.5, 16, 50, 84, 97.5])
        print(
            f"H-ATLAS, {name} (n = {n}): spread 2003 {spread(rp):.3f}, calibrated "
            f"{spread(rc):.3f}; calibrated narrower in {np.mean(wc < wp):.0%} of "
            f"{args.draws:,} paired draws; calibrated / 2003 spread: median {q[2]:.3f}, "
            f"68 % {q[1]:.2f}-{q[3]:.2f}, 95 % {q[0]:.2f}-{q[4]:.2f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
