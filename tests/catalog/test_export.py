"""write_catalog / read_catalog: round trips, units and provenance per format; atomicity."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from catalog import export
from catalog.errors import InputError, OutputError
from catalog.export import read_catalog, read_provenance, write_catalog

PROV_SYN = {"sky": "synthetic", "psc_source": "synthetic seed=5", "pscz_source": "synthetic seed=5",
            "warning": None, "seed": 5, "n_mc": 20}  # fmt: skip
PROV_IRAS = {"sky": "iras", "psc_source": "VizieR II/125/main (cached 2026-01-01)",
             "pscz_source": "VizieR VII/221", "warning": None}  # fmt: skip


def cat(n=7):
    rng = np.random.default_rng(3)
    df = pd.DataFrame(
        {
            "name": [f"{i:05d}+{i:04d}" for i in range(n)],
            "ra_deg": rng.uniform(0, 360, n),
            "dec_deg": rng.uniform(-90, 90, n),
            "fnu_60": rng.uniform(0.5, 10, n),
            "e_fnu_60": rng.uniform(0.01, 1, n),
            "q_60": rng.integers(1, 4, n).astype(np.int8),
            "cc_60": rng.choice(list("ABCDE"), n),
            "cut_cc60": rng.random(n) < 0.5,
            "selected": np.ones(n, bool),
            "class": rng.choice(["galactic", "extragalactic"], n),
            "pscz_id": ["", "SZ000002", "", "SZ000004", "", "", "SZ000007"][:n],
            "sed_model": rng.choice(["two_component", "greybody", "none"], n),
            "t_k": rng.uniform(15, 50, n),
            "n_grey": rng.uniform(1e-10, 1e-8, n),
            "s857_jy": rng.uniform(1, 100, n),
            "snr_857": rng.uniform(1, 300, n),
        }
    )
    df.loc[2, "s857_jy"] = np.nan
    df.loc[4, "t_k"] = np.nan
    return df


def assert_same(a: pd.DataFrame, b: pd.DataFrame):
    assert list(b.columns) == list(a.columns)
    assert len(a) == len(b)
    for c in a.columns:
        x, y = a[c].to_numpy(), b[c].to_numpy()
        if x.dtype.kind == "f":
            assert np.array_equal(x, y.astype(float), equal_nan=True), c
        elif x.dtype.kind in "biu":
            assert np.array_equal(x, y), c
            assert y.dtype.kind == x.dtype.kind, c
        else:
            assert list(x.astype(str)) == list(pd.Series(y).astype(str)), c


@pytest.mark.parametrize("fmt", ["fits", "parquet", "csv", "vot"])
def test_round_trip_each_format(tmp_path, fmt):
    df = cat()
    paths = write_catalog(df, tmp_path, provenance=PROV_SYN, formats=[fmt])
    assert set(paths) == {fmt}
    back = read_catalog(paths[fmt])
    assert_same(df, back)
    assert back.attrs["sky"] == "synthetic" and back.attrs["synthetic"] is True
    assert back.attrs["provenance"]["psc_source"] == "synthetic seed=5"
    assert back.attrs["provenance"]["n_mc"] == 20


def test_fits_header_and_units(tmp_path):
    from astropy.io import fits
    from astropy.table import Table

    p = write_catalog(cat(), tmp_path, provenance=PROV_SYN, formats=["fits"])["fits"]
    with fits.open(p) as hdul:
        h = hdul["CALIBRATORS"].header
        assert h["SKY"] == "SYNTHETIC"
        assert h["SYNTHETIC"] is True
        assert hdul[0].header["SKY"] == "SYNTHETIC"
        assert json.loads(h["PROVJSON"]) == PROV_SYN
    t = Table.read(p, hdu="CALIBRATORS")
    assert str(t["ra_deg"].unit) == "deg"
    assert str(t["fnu_60"].unit) == "Jy"
    assert str(t["s857_jy"].unit) == "Jy"
    assert str(t["t_k"].unit) == "K"
    assert t["snr_857"].unit is None


def test_fits_real_sky_is_not_synthetic(tmp_path):
    from astropy.io import fits

    p = write_catalog(cat(), tmp_path, provenance=PROV_IRAS, formats=["fits"])["fits"]
    h = fits.getheader(p, "CALIBRATORS")
    assert h["SKY"] == "IRAS" and h["SYNTHETIC"] is False
    assert h["PSCSRC"].startswith("VizieR II/125")


def test_votable_units_and_infos(tmp_path):
    from astropy.io.votable import parse

    p = write_catalog(cat(), tmp_path, provenance=PROV_SYN, formats=["vot"])["vot"]
    vot = parse(str(p))
    infos = {i.name: i.value for i in vot.infos}
    assert infos["sky"] == "synthetic" and infos["synthetic"] == "true"
    assert json.loads(infos["provenance"]) == PROV_SYN
    table = vot.get_first_table()
    assert "SYNTHETIC SKY" in table.description
    units = {f.name: (str(f.unit) if f.unit is not None else None) for f in table.fields}
    assert units["dec_deg"] == "deg" and units["e_fnu_60"] == "Jy" and units["t_k"] == "K"


def test_parquet_metadata(tmp_path):
    import pyarrow.parquet as pq

    p = write_catalog(cat(), tmp_path, provenance=PROV_IRAS, formats=["parquet"])["parquet"]
    meta = pq.read_schema(p).metadata
    assert json.loads(meta[b"pointcal"]) == PROV_IRAS
    units = json.loads(meta[b"pointcal_units"])
    assert units["ra_deg"] == "deg" and units["s857_jy"] == "Jy" and "q_60" not in units


def test_csv_comment_lines(tmp_path):
    p = write_catalog(cat(), tmp_path, provenance=PROV_SYN, formats=["csv"])["csv"]
    lines = p.read_text().splitlines()
    assert lines[0].startswith("# ") and "SYNTHETIC SKY" in lines[0]
    assert "synthetic seed=5" in lines[0]
    assert json.loads(lines[2][len("# units: ") :])["fnu_60"] == "Jy"
    assert lines[3].split(",")[0].strip('"') == "name"
    p2 = write_catalog(cat(), tmp_path / "real", provenance=PROV_IRAS, formats=["csv"])["csv"]
    first = p2.read_text().splitlines()[0]
    assert "SYNTHETIC" not in first and "IRAS" in first


def test_all_files_and_flagged(tmp_path):
    df = cat()
    flagged = pd.concat([df, df.assign(selected=False)], ignore_index=True)
    paths = write_catalog(df, tmp_path, provenance=PROV_SYN, flagged=flagged)
    assert {p.name for p in paths.values()} == {
        "calibrators.fits", "calibrators.parquet", "calibrators.csv", "calibrators.vot",
        "psc_flagged.parquet",
    }  # fmt: skip
    assert_same(flagged, read_catalog(paths["flagged"]))
    assert sorted(x.name for x in tmp_path.iterdir()) == sorted(p.name for p in paths.values())


def test_empty_catalogue_round_trips(tmp_path):
    df = cat().iloc[:0]
    for fmt, p in write_catalog(df, tmp_path, provenance=PROV_SYN).items():
        back = read_catalog(p)
        assert len(back) == 0 and list(back.columns) == list(df.columns), fmt


def test_unwritable_out_dir_leaves_nothing(tmp_path):
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    with pytest.raises(OutputError, match="file.txt"):
        write_catalog(cat(), blocker / "sub", provenance=PROV_SYN)
    with pytest.raises(OutputError, match="file.txt: (cannot be created|exists and is not)"):
        write_catalog(cat(), blocker, provenance=PROV_SYN)
    assert sorted(x.name for x in tmp_path.iterdir()) == ["file.txt"]


def test_failure_midway_leaves_no_file(tmp_path, monkeypatch):
    def boom(df, path, provenance):
        path.write_text("half")
        raise OSError(28, "No space left on device")

    monkeypatch.setitem(export._WRITERS, "vot", boom)
    out = tmp_path / "out"
    with pytest.raises(OutputError, match="No space left"):
        write_catalog(cat(), out, provenance=PROV_SYN)
    # fits/parquet/csv were written but never renamed in, and the folder the call made is gone
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_read_rejects_non_pointcal_files(tmp_path):
    p = tmp_path / "plain.csv"
    pd.DataFrame({"a": [1]}).to_csv(p, index=False)
    with pytest.raises(InputError, match="not a pointcal catalogue"):
        read_catalog(p)
    assert read_provenance(p) is None
    with pytest.raises(InputError, match="no such file"):
        read_catalog(tmp_path / "missing.fits")
    with pytest.raises(InputError, match="formats"):
        write_catalog(cat(), tmp_path, provenance=PROV_SYN, formats=["xlsx"])


def test_units_rule():
    assert export.column_unit("glat_deg") == "deg"
    assert export.column_unit("e_fnu_12") == "Jy"
    assert export.column_unit("s545_band_jy") == "Jy"
    assert export.column_unit("t_warm_k") == "K"
    assert export.column_unit("cc_60") is None and export.column_unit("snr_545") is None
    # the SED normalisations N are fluxes in Jy (catalog.sed: S = N * shape, shape unitless)
    assert export.column_unit("n_warm") == export.column_unit("n_grey") == "Jy"
    assert export.column_unit("n_cold") == "Jy"


@pytest.mark.parametrize("cut", [0.01, 0.5])
def test_a_truncated_fits_catalogue_is_refused_as_truncated(tmp_path, cut, capfd):
    # cut inside the table's header, astropy dropped the extension ("not a pointcal
    # catalogue"); cut in its data, it warned on stderr and failed reshaping
    from catalog.errors import InputError
    from catalog.export import read_catalog

    p = write_catalog(cat(), tmp_path, provenance=PROV_SYN, formats=["fits"])["fits"]
    data = p.read_bytes()
    short = tmp_path / "short.fits"
    short.write_bytes(data[: max(2881, int(cut * len(data)))])
    with pytest.raises(InputError, match=r"short\.fits: unreadable or truncated fits file"):
        read_catalog(short)
    assert capfd.readouterr().err == ""  # no astropy warning on the way
    assert len(read_catalog(p)) == len(cat())  # a whole file reads
