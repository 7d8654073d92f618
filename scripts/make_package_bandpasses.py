"""Write the run-time bandpasses shipped in ``catalog/data/bandpasses/`` from their sources.

Run once by a developer who has the validation data (``POINTCAL_SHARED_DATA`` or the
folder beside the checkout); the package reads only the files this writes. The copy is
lossless: every row and every number of the source files is kept as written; only columns
the tool does not read (the row index and the all-zero R3.00 ``uncertainty``) are dropped,
and only the bands the tool uses are extracted from ``Transmissions.dat``.

    python scripts/make_package_bandpasses.py
"""

from __future__ import annotations

import sys
from pathlib import Path

from catalog.paths import development_shared_data, shared_data_dir

OUT = Path(__file__).resolve().parent.parent / "catalog" / "data" / "bandpasses"
#: Bands taken from ChrisFit's Transmissions.dat: IRAS for the colour correction of the
#: input fluxes, SPIRE for the comparison with measured submm fluxes.
TRANSMISSION_BANDS = ("IRAS_12", "IRAS_25", "IRAS_60", "IRAS_100",
                      "SPIRE_250", "SPIRE_350", "SPIRE_500")  # fmt: skip


def main() -> int:
    root = shared_data_dir() or development_shared_data()
    if root is None:
        print("validation data not found: set POINTCAL_SHARED_DATA", file=sys.stderr)
        return 1
    OUT.mkdir(parents=True, exist_ok=True)
    for f in (353, 545, 857):
        src = root / "planck_rimo_insdb" / "bandpasses" / f"bandpass{f}__planck2018.csv"
        lines = src.read_text(encoding="utf-8").splitlines()
        header = lines[0].split(",")
        ik, it = header.index("wavenumber_invcm"), header.index("transmission")
        rows = ["wavenumber_invcm,transmission"]
        rows += [",".join((p[ik], p[it])) for p in (ln.split(",") for ln in lines[1:] if ln)]
        (OUT / f"planck_hfi_{f}.csv").write_text("\n".join(rows) + "\n", encoding="utf-8")
    src = root / "dustpedia_chrisfit" / "Transmissions.dat"
    blocks: dict[str, list[str]] = {}
    current = None
    for line in src.read_text(encoding="utf-8").splitlines():
        if line.startswith("band,"):
            current = line.split(",", 1)[1].strip()
            if current in TRANSMISSION_BANDS:
                blocks[current] = [line]
            continue
        if current in blocks:
            blocks[current].append(line)
    missing = [b for b in TRANSMISSION_BANDS if b not in blocks]
    if missing:
        print(f"{src}: no block for {', '.join(missing)}", file=sys.stderr)
        return 1
    text = "\n".join(ln for b in TRANSMISSION_BANDS for ln in blocks[b]) + "\n"
    (OUT / "transmissions.dat").write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
