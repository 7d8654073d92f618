#!/usr/bin/env python
"""Refit the calibrated galaxy SED and rewrite ``catalog/data/sed_calibrated.toml``.

Maximum-likelihood fit (:func:`catalog.sed_calibrated.fit_params`) of the calibrated
model to the DustPedia galaxies with IRAS 60 and 100 um detections and measured Planck
857/545/353 GHz fluxes (DustPedia combined photometry 2.2, Clark et al. 2018). The
H-ATLAS sample is not used here: it is the independent test of ``pointcal catalog
validate --sed calibrated``. Build time only; the tool reads the TOML at run time.

Usage::

    python scripts/fit_sed_calibrated.py                      # cached / downloaded file
    python scripts/fit_sed_calibrated.py --dustpedia FILE.csv --out OTHER.toml
"""

from __future__ import annotations

import argparse
import datetime as dt
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from catalog import sed_calibrated as cal  # noqa: E402
from catalog import validate, validation_data  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dustpedia", type=Path, default=None, help="DustPedia combined CSV")
    ap.add_argument("--out", type=Path, default=ROOT / "catalog" / "data" / "sed_calibrated.toml")
    args = ap.parse_args(argv)
    path, note = validation_data.resolve("dustpedia", args.dustpedia)
    ds = validate.load_dustpedia(path)
    sample, _ = ds.fit_sample()
    params = cal.fit_params(sample)
    spec = validation_data.FILES["dustpedia"]
    meta = {
        "sample": "DustPedia combined photometry 2.2 (Clark et al. 2018, A&A 609, A37): "
        "galaxies with IRAS 60 and 100 um at S/N >= 3; measured Planck 857/545/353 GHz "
        "(columns Planck_350/550/850 and their errors); distances (dist) for the 60 um "
        "luminosity, aperture semi-major axes (semimaj_arcsec) for the IRAS aperture term; "
        "galaxies with non-thermal 143 GHz emission (Planck_2100) not fitted",
        "source_url": spec.url,
        "source_sha256": spec.sha256,
        "method": "maximum likelihood (BFGS from a fixed start, then Nelder-Mead restarts until ln L improves by < 1e-3); per "
        "galaxy ln(measured/predicted) Gaussian with measurement errors, IRAS 60/100 um "
        "errors propagated through the model, intrinsic scatter (amplitude + per band); "
        "held at 0: " + ", ".join(cal.DEFAULT_FIXED),
        "script": "scripts/fit_sed_calibrated.py",
        "fitted_utc": dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        **params.meta,
    }
    text = cal.params_toml(params, meta)
    cal.load_params(text)  # the file reads back
    args.out.write_text(text, encoding="utf-8")
    print(f"{note}\n{len(sample)} galaxies; parameters written to {args.out}")
    for k, v in params.as_dict().items():
        print(f"  {k} = {v:.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
