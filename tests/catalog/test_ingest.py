"""catalog.ingest: VizieR download (replayed), cache, local formats, bad input, inputs choice.

No network: the HTTP layer (``requests.Session.request``, which astroquery's BaseQuery
uses) is patched to replay the constructed VOTables in tests/data/vizier/ (see
make_fixtures.py there), or to raise like an unreachable service would.
"""

from __future__ import annotations

import gzip
import hashlib
import io
import socket
import sys
import time
import types
from pathlib import Path

import astropy.units as u
import numpy as np
import pandas as pd
import pytest
import requests
from astropy.io import fits, votable
from astropy.table import Table

from catalog import ingest
from catalog.conf import conf, vizier_cache_dir
from catalog.errors import InputError, ServiceError
from catalog.ingest import (
    download_psc,
    download_pscz,
    has_cached,
    load_psc,
    load_pscz,
    resolve_inputs,
)
from catalog.readers import _from_astropy

FIX = Path(__file__).resolve().parents[1] / "data" / "vizier"
PSC_VOT = FIX / "ii_125_main.vot"
PSCZ_VOT = FIX / "vii_221_pscz.vot"
CDS_README = FIX / "psc_cds" / "ReadMe"
CDS_DAT = FIX / "psc_cds" / "main.dat"
BANDS = ("12", "25", "60", "100")


# ------------------------------------------------------------------------- HTTP replay


class FakeVizieR:
    """Stands in for the network at ``requests.Session.request``."""

    def __init__(self, tables=None, fail=None, status=200):
        self.tables = tables or {}
        self.fail = fail  # exception instance raised on every request
        self.status = status
        self.calls = []

    def __call__(self, session, method, url, **kw):
        self.calls.append((method, url, kw))
        if self.fail is not None:
            raise self.fail
        r = requests.Response()
        r.status_code = self.status
        r.url = url
        if method == "POST" and "/viz-bin/votable" in url:
            body = kw.get("data") or ""
            source = next(
                (
                    line.split("=", 1)[1]
                    for line in body.splitlines()
                    if line.startswith("-source=")
                ),
                None,
            )
            r._content = Path(self.tables[source]).read_bytes()
        else:
            r._content = b"<html>VizieR</html>"
        r.raw = io.BytesIO(r._content)
        return r

    def posts(self):
        return [c for c in self.calls if c[0] == "POST"]


@pytest.fixture
def vizier(monkeypatch):
    """Patch the HTTP layer with a replaying fake; tests adjust its attributes."""
    fake = FakeVizieR({"II/125/main": PSC_VOT, "VII/221/pscz": PSCZ_VOT})

    def request(session, method, url, **kw):  # a plain function so it binds as a method
        return fake(session, method, url, **kw)

    monkeypatch.setattr(requests.Session, "request", request)
    return fake


@pytest.fixture
def small_counts():
    """The fixtures hold 5 PSC and 3 PSCz rows: expect exactly those counts."""
    with conf.set_temp("psc_expected_rows", 5), conf.set_temp("pscz_expected_rows", 3):
        yield


def _vot_table(path=PSC_VOT):
    return votable.parse_single_table(str(path)).to_table(use_names_over_ids=True)


def _one_line(exc_info) -> str:
    msg = str(exc_info.value)
    assert "\n" not in msg and msg.strip() == msg and msg
    return msg


# ------------------------------------------------------------------------- download


def test_download_psc_normalises_the_vizier_answer(vizier, small_counts):
    df = download_psc()
    ref = _vot_table()
    assert len(df) == len(ref) == 5
    # J2000 straight from VizieR's computed columns
    np.testing.assert_allclose(df["ra_deg"], np.asarray(ref["_RAJ2000"], float), atol=0)
    np.testing.assert_allclose(df["dec_deg"], np.asarray(ref["_DEJ2000"], float), atol=0)
    for b in BANDS:
        fnu = np.asarray(ref[f"Fnu_{b}"], float)
        pct = np.asarray(ref[f"e_Fnu_{b}"], float)
        np.testing.assert_allclose(df[f"fnu_{b}"], fnu)
        np.testing.assert_allclose(df[f"e_fnu_{b}"], pct / 100.0 * fnu, rtol=1e-12)
        assert df[f"q_{b}"].dtype == np.int8
        assert df[f"q_{b}"].tolist() == [int(v) for v in ref[f"q_Fnu_{b}"]]
        assert df[f"cc_{b}"].tolist() == [str(v) for v in ref[f"CC_{b}"]]
    assert df["name"].tolist()[0] == "05327+3404"
    assert df.attrs["sky"] == "iras" and "II/125/main" in df.attrs["source"]
    # Row 0 by hand: 5 % of 1.23 Jy.
    assert df["e_fnu_12"].iloc[0] == pytest.approx(0.0615)


def test_download_asks_for_all_rows_and_j2000(vizier, small_counts):
    download_psc()
    ((method, url, kw),) = vizier.posts()
    assert url == "https://vizier.cds.unistra.fr/viz-bin/votable"
    body = kw["data"]
    assert "-source=II/125/main" in body
    assert "-out.max=unlimited" in body  # row_limit=-1, not astroquery's silent 50
    out = next(line for line in body.splitlines() if line.startswith("-out="))
    for col in ("IRAS", "Fnu_60", "q_Fnu_100", "e_Fnu_25", "CC_60", "Cirr3"):
        assert col in out.split("=", 1)[1].split(",")
    assert "-out.add=_RAJ2000,_DEJ2000" in body
    # a short connect timeout, a longer read timeout
    assert kw["timeout"][0] == pytest.approx(10.0)


def test_short_answer_is_a_service_error_and_not_cached(vizier):
    with conf.set_temp("psc_expected_rows", 6), pytest.raises(ServiceError) as e:
        download_psc()
    msg = _one_line(e)
    assert "returned 5 rows" in msg and "expected 6" in msg and "--psc FILE" in msg
    assert not has_cached("psc")
    assert not any(vizier_cache_dir().iterdir())


def test_cache_round_trip_needs_no_network(vizier, small_counts):
    first = download_psc()
    data = vizier_cache_dir() / "II_125_main.parquet"
    sums = data.with_name(data.name + ".sha256")
    assert data.exists() and sums.exists()
    assert sums.read_text().split()[0] == hashlib.sha256(data.read_bytes()).hexdigest()
    vizier.fail = requests.exceptions.ConnectionError("network is down")
    second = download_psc()
    pd.testing.assert_frame_equal(first, second)
    assert "cached" in second.attrs["source"] and second.attrs["sky"] == "iras"
    assert len(vizier.posts()) == 1  # only the first call went out


def test_corrupt_cache_is_downloaded_again(vizier, small_counts):
    download_psc()
    data = vizier_cache_dir() / "II_125_main.parquet"
    blob = bytearray(data.read_bytes())
    blob[len(blob) // 2] ^= 0xFF
    data.write_bytes(bytes(blob))
    df = download_psc()
    assert len(df) == 5 and len(vizier.posts()) == 2
    # corrupt again, and now the network is down too: a clear error naming the cache
    data.write_bytes(b"garbage")
    vizier.fail = requests.exceptions.ConnectionError("down")
    with pytest.raises(ServiceError) as e:
        download_psc()
    msg = _one_line(e)
    assert "corrupt" in msg and "unreachable" in msg


@pytest.mark.parametrize(
    "exc",
    [
        requests.exceptions.ConnectTimeout("HTTPSConnectionPool(host='x', port=443): timed out"),
        requests.exceptions.ConnectionError("Max retries exceeded\nwith url: /"),
    ],
)
def test_unreachable_service_is_one_clear_line(vizier, exc):
    vizier.fail = exc
    t0 = time.perf_counter()
    with pytest.raises(ServiceError) as e:
        download_psc()
    assert time.perf_counter() - t0 < 5
    msg = _one_line(e)
    assert msg.startswith("VizieR (vizier.cds.unistra.fr) unreachable (timeout 10 s): ")
    assert msg.endswith("use --psc FILE for a local copy or --sky synthetic")
    # the cheap probe went first, with the short timeout
    method, url, kw = vizier.calls[0]
    assert method == "GET" and max(kw["timeout"]) <= 10
    with pytest.raises(ServiceError) as e:
        download_pscz()
    assert "--pscz FILE" in _one_line(e)


def test_silent_server_times_out_quickly():
    """A real socket that accepts connections and never answers: no hang."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    port = srv.getsockname()[1]
    try:
        t0 = time.perf_counter()
        with pytest.raises(ServiceError) as e:
            download_psc(timeout_s=0.5, server=f"127.0.0.1:{port}")
        elapsed = time.perf_counter() - t0
    finally:
        srv.close()
    assert elapsed < 5
    assert "unreachable (timeout 0.5 s)" in _one_line(e)


def test_server_error_status(vizier):
    vizier.status = 503
    with pytest.raises(ServiceError) as e:
        download_psc()
    assert "HTTP 503" in _one_line(e)


def test_download_pscz(vizier, small_counts):
    z = download_pscz()
    assert z["pscz_id"].tolist() == ["A/111/011", "C/302/020", "H/021/104"]
    # 'F' prefix of an FSC-style name stripped; an empty name stays empty
    assert z["iras_name"].tolist() == ["05327+3404", "12265+0219", ""]
    ref = _vot_table(PSCZ_VOT)
    np.testing.assert_allclose(z["ra_deg"], np.asarray(ref["_RAJ2000"], float))
    assert z.attrs["sky"] == "iras"
    assert has_cached("pscz")


# ------------------------------------------------------------------------- CDS fixture


def test_cds_readme_and_dat_read_the_ii125_layout():
    a = load_psc(CDS_README)
    b = load_psc(CDS_DAT)
    pd.testing.assert_frame_equal(a, b)
    assert a["name"].tolist() == [
        "05327+3404",
        "12265+0219",
        "23599+7345",
        "16293-2422",
        "02590-0028",
    ]
    # values typed by hand into main.dat (make_fixtures.py ROWS)
    assert a["fnu_60"].tolist() == [20.1, 0.502, 0.400, 498.0, 1.05]
    assert a["q_100"].tolist() == [3, 1, 1, 3, 3]
    assert "".join(a["cc_100"]) == "BCEAA"
    # e_Fnu_60 of row 4 is 12 % of 498 Jy
    assert a["e_fnu_60"].iloc[3] == pytest.approx(0.12 * 498.0)
    assert a.attrs["sky"] == "local" and "main.dat" in a.attrs["source"]


def test_fast_cds_reader_agrees_with_astropy_ascii_cds():
    # pointcal slices the bytes itself (vectorised); astropy's reader is the reference
    fast = load_psc(CDS_README)
    t = Table.read(CDS_DAT, format="ascii.cds", readme=str(CDS_README))
    slow = ingest.normalise_psc(_from_astropy(t, fast.attrs["source"]))
    pd.testing.assert_frame_equal(fast, slow, check_dtype=False)


def test_cds_gzip_and_folder_forms(tmp_path):
    import gzip

    ref = load_psc(CDS_README)
    (tmp_path / "ReadMe").write_text(CDS_README.read_text())
    (tmp_path / "main.dat.gz").write_bytes(gzip.compress(CDS_DAT.read_bytes()))
    for p in (tmp_path / "ReadMe", tmp_path / "main.dat.gz", tmp_path):
        got = load_psc(p)
        pd.testing.assert_frame_equal(got, ref)


def test_b1950_to_j2000_matches_published_3c273():
    # Row 2 sits at the B1950 position of 3C 273 (12 26 33.2 +02 19 43, rounded as in
    # the PSC); its published J2000 position is 12 29 06.70 +02 03 08.6.
    df = load_psc(CDS_README)
    ra = 15 * (12 + 29 / 60 + 6.70 / 3600)
    dec = 2 + 3 / 60 + 8.6 / 3600
    d_ra = (df["ra_deg"].iloc[1] - ra) * np.cos(np.radians(dec)) * 3600
    d_dec = (df["dec_deg"].iloc[1] - dec) * 3600
    assert abs(d_ra) < 2.0 and abs(d_dec) < 2.0


def test_b1950_sign_and_precession_sanity():
    df = load_psc(CDS_README)
    # "-00 28 30" must stay south of the equator (sign carried by the DE- column)
    assert df["dec_deg"].iloc[4] < 0
    # 1950 -> 2000 precession near the equator: RA grows by ~50 yr x 3.07 s/yr
    b_ra = 15 * (2 + 59 / 60 + 1.5 / 3600)
    growth_s = (df["ra_deg"].iloc[4] - b_ra) * 3600 / 15
    assert 140 < growth_s < 170
    # agrees with VizieR-style J2000 columns of the VOTable fixture (4 decimals)
    v = load_psc(PSC_VOT)
    assert np.max(np.abs(v["dec_deg"] - df["dec_deg"])) * 3600 < 0.5


# ------------------------------------------------------------------------- local formats


def _vizier_table() -> Table:
    t = Table.read(PSC_VOT, format="votable")
    for c in t.colnames:
        if t[c].dtype.kind == "O":
            t[c] = t[c].astype(str)
    return t


@pytest.mark.parametrize("suffix", [".fits", ".vot", ".csv", ".parquet", ".tbl", ".ecsv"])
def test_every_local_format_round_trips(tmp_path, suffix):
    ref = load_psc(PSC_VOT)
    t = _vizier_table()
    p = tmp_path / f"psc{suffix}"
    if suffix == ".parquet":
        t.to_pandas().to_parquet(p)
    elif suffix == ".vot":
        t.write(p, format="votable")
    elif suffix == ".tbl":
        t.write(p, format="ascii.ipac")
    else:
        t.write(p)
    got = load_psc(p)
    assert got.attrs["sky"] == "local" and str(p) in got.attrs["source"]
    pd.testing.assert_frame_equal(got, ref, check_dtype=False, check_exact=False, rtol=1e-12)
    for b in BANDS:
        assert got[f"q_{b}"].dtype == np.int8


def test_percent_errors_written_to_fits_by_astropy(tmp_path):
    # astropy stores u.percent in FITS as TUNIT = '10**-2' (read back as 0.01)
    ref = load_psc(PSC_VOT)
    t = _vizier_table()
    for b in BANDS:
        t[f"e_Fnu_{b}"].unit = u.percent
    p = tmp_path / "psc.fits"
    t.write(p)
    h = fits.getheader(p, 1)
    col = next(i for i in range(1, h["TFIELDS"] + 1) if h[f"TTYPE{i}"] == "e_Fnu_12")
    assert h[f"TUNIT{col}"] == "10**-2"
    got = load_psc(p)
    pd.testing.assert_frame_equal(got, ref, check_dtype=False, check_exact=False, rtol=1e-12)


def test_gzipped_csv_reads_like_the_plain_one(tmp_path):
    ref = load_psc(PSC_VOT)
    p = tmp_path / "psc.csv"
    _vizier_table().write(p)
    gz = tmp_path / "psc.csv.gz"
    gz.write_bytes(gzip.compress(p.read_bytes()))
    pd.testing.assert_frame_equal(load_psc(gz), ref, check_dtype=False, check_exact=False)
    fake = tmp_path / "plain.csv.gz"
    fake.write_bytes(p.read_bytes())
    with pytest.raises(InputError, match=r"plain\.csv\.gz: named \.gz but not gzip-compressed"):
        load_psc(fake)
    cut = tmp_path / "cut.csv.gz"
    cut.write_bytes(gz.read_bytes()[:-100])
    with pytest.raises(InputError, match=r"cut\.csv\.gz: truncated or corrupt gzip"):
        load_psc(cut)


def test_irsa_column_names_and_case(tmp_path):
    ref = load_psc(PSC_VOT)
    t = _vizier_table().to_pandas()
    ren = {"IRAS": "PSCNAME", "_RAJ2000": "ra", "_DEJ2000": "dec"}
    for b in BANDS:
        ren |= {
            f"Fnu_{b}": f"fnu_{b}",
            f"q_Fnu_{b}": f"FQUAL_{b}",
            f"e_Fnu_{b}": f"relunc_{b}",
            f"CC_{b}": f"cc_{b}",
        }
    t = t.rename(columns=ren)
    t["cc_60"] = t["cc_60"].str.lower()
    p = tmp_path / "iraspsc.csv"
    t.to_csv(p, index=False)
    got = load_psc(p)
    pd.testing.assert_frame_equal(got, ref, check_dtype=False, check_exact=False, rtol=1e-12)


def test_b1950_only_file_converted(tmp_path):
    cds = load_psc(CDS_README)
    raw = Table.read(CDS_DAT, format="ascii.cds", readme=str(CDS_README)).to_pandas()
    sign = np.where(raw["DE-"] == "-", -1.0, 1.0)
    raw["RA1950"] = 15 * (raw["RAh"] + raw["RAm"] / 60 + raw["RAds"] / 36000)
    raw["DE1950"] = sign * (raw["DEd"] + raw["DEm"] / 60 + raw["DEs"] / 3600)
    raw = raw.drop(columns=["RAh", "RAm", "RAds", "DE-", "DEd", "DEm", "DEs"])
    p = tmp_path / "b1950.csv"
    raw.to_csv(p, index=False)
    got = load_psc(p)
    np.testing.assert_allclose(got["ra_deg"], cds["ra_deg"], atol=1e-9)
    np.testing.assert_allclose(got["dec_deg"], cds["dec_deg"], atol=1e-9)


def test_b1950_out_of_range_names_row_and_column(tmp_path):
    raw = Table.read(CDS_DAT, format="ascii.cds", readme=str(CDS_README)).to_pandas()
    # sexagesimal: 24h 30m is past 360 deg
    sexa = raw.copy()
    sexa.loc[2, "RAh"] = 24
    p = tmp_path / "sexa.csv"
    sexa.to_csv(p, index=False)
    with pytest.raises(InputError) as e:
        load_psc(p)
    assert "row 3, column RAh: " in _one_line(e) and "(expected 0..360)" in _one_line(e)
    # decimal B1950 columns
    dec = raw.drop(columns=["RAh", "RAm", "RAds", "DE-", "DEd", "DEm", "DEs"])
    dec["RA1950"], dec["DE1950"] = 10.0, 0.0
    dec.loc[1, "DE1950"] = -91.0
    p = tmp_path / "dec.csv"
    dec.to_csv(p, index=False)
    with pytest.raises(InputError) as e:
        load_psc(p)
    assert "row 2, column DE1950: -91 out of range (expected -90..90)" in _one_line(e)


def test_normalised_table_reads_back_unchanged(tmp_path):
    ref = load_psc(CDS_README)
    for suffix in (".parquet", ".csv", ".fits"):
        p = tmp_path / f"norm{suffix}"
        if suffix == ".parquet":
            ref.to_parquet(p)
        elif suffix == ".csv":
            ref.to_csv(p, index=False)
        else:
            t = Table.from_pandas(ref)
            for b in BANDS:  # astropy would store int8 as FITS logical
                t[f"q_{b}"] = t[f"q_{b}"].astype(np.int16)
            t.write(p)
        got = load_psc(p)  # e_fnu_* in Jy (pointcal schema), not percent
        pd.testing.assert_frame_equal(got, ref, check_dtype=False, check_exact=False)
    # the same names in capitals are the same schema (names match case-insensitively)
    p = tmp_path / "upper.csv"
    ref.rename(columns=str.upper).to_csv(p, index=False)
    pd.testing.assert_frame_equal(load_psc(p), ref, check_dtype=False, check_exact=False)


def test_fits_int8_quality_written_as_logical_is_reported(tmp_path):
    ref = load_psc(CDS_README)
    p = tmp_path / "int8.fits"
    Table.from_pandas(ref).write(p)
    with pytest.raises(InputError) as e:
        load_psc(p)
    assert "column q_12 is boolean" in _one_line(e)


def test_synthetic_label_survives_a_file(tmp_path):
    df = load_psc(CDS_README)
    df.attrs = {"sky": "synthetic", "synthetic": True}
    p = tmp_path / "syn.parquet"
    df.to_parquet(p)
    got = load_psc(p)
    assert got.attrs["sky"] == "synthetic" and got.attrs["synthetic"] is True
    # a CSV headed by pointcal's label line, and a FITS header keyword
    c = tmp_path / "syn.csv"
    c.write_text("# pointcal calibrator catalogue; SYNTHETIC SKY (seed=1)\n")
    with open(c, "a") as f:
        df.to_csv(f, index=False)
    assert load_psc(c).attrs["sky"] == "synthetic"
    t = Table.from_pandas(df)
    for b in BANDS:
        t[f"q_{b}"] = t[f"q_{b}"].astype(np.int16)
    t.meta["SKY"] = "SYNTHETIC"
    t.write(tmp_path / "syn.fits")
    assert load_psc(tmp_path / "syn.fits").attrs["sky"] == "synthetic"
    # and an ordinary file is not
    df.attrs = {}
    df.to_csv(tmp_path / "plain.csv", index=False)
    assert load_psc(tmp_path / "plain.csv").attrs["sky"] == "local"


def test_load_pscz_local(tmp_path):
    z = pd.DataFrame(
        {
            "PSCz": ["Q1", "Q2"],
            "IRAS": ["IRAS 05327+3404", "not a name"],
            "RAJ2000": [84.0, 10.0],
            "DEJ2000": [34.1, -5.0],
        }
    )
    p = tmp_path / "pscz.csv"
    z.to_csv(p, index=False)
    got = load_pscz(p)
    assert got["pscz_id"].tolist() == ["Q1", "Q2"]
    assert got["iras_name"].tolist() == ["05327+3404", ""]
    assert got["dec_deg"].tolist() == [34.1, -5.0]


def test_pscz_velocity_empty_is_unknown_text_is_an_error(tmp_path):
    z = pd.DataFrame(
        {"PSCz": ["Q1", "Q2", "Q3"], "IRAS": ["05327+3404", "", ""], "RAJ2000": [84.0, 10.0, 20.0],
         "DEJ2000": [34.1, -5.0, 3.0], "cz": ["1200", "", "3400.5"]}
    )  # fmt: skip
    p = tmp_path / "pscz.csv"
    z.to_csv(p, index=False)
    got = load_pscz(p)["cz"].to_numpy()
    assert got[0] == 1200.0 and np.isnan(got[1]) and got[2] == 3400.5
    z.loc[2, "cz"] = "abc"
    z.to_csv(p, index=False)
    with pytest.raises(InputError) as e:
        load_pscz(p)
    assert "pscz.csv: row 3, column cz: 'abc' is not a number" in _one_line(e)


# ------------------------------------------------------------------------- bad input


def _csv(tmp_path, mutate, name="bad.csv"):
    t = _vizier_table().to_pandas()
    t = mutate(t) if mutate else t
    p = tmp_path / name
    t.to_csv(p, index=False)
    return p


def test_missing_file_and_unknown_type(tmp_path):
    with pytest.raises(InputError) as e:
        load_psc(tmp_path / "nope.fits")
    assert "nope.fits: no such file" in _one_line(e)
    p = tmp_path / "psc.xlsx"
    p.write_text("x")
    with pytest.raises(InputError) as e:
        load_psc(p)
    assert "unknown file type '.xlsx'" in _one_line(e)


def test_truncated_cds_file(tmp_path):
    d = tmp_path / "cds"
    d.mkdir()
    (d / "ReadMe").write_text(CDS_README.read_text())
    lines = CDS_DAT.read_text().splitlines()
    (d / "main.dat").write_text("\n".join(lines[:4]) + "\n")
    with pytest.raises(InputError) as e:
        load_psc(d / "ReadMe")
    msg = _one_line(e)
    assert "main.dat" in msg and "4 records read but the ReadMe lists 5" in msg
    # cut in the middle of the last record
    (d / "main.dat").write_text("\n".join(lines[:4] + [lines[4][:60]]) + "\n")
    with pytest.raises(InputError) as e:
        load_psc(d / "main.dat")
    msg = _one_line(e)
    assert "row 5, column Fnu_60" in msg


def test_malformed_cds_flux(tmp_path):
    d = tmp_path / "cds"
    d.mkdir()
    (d / "ReadMe").write_text(CDS_README.read_text())
    lines = CDS_DAT.read_text().splitlines()
    lines[1] = lines[1][:45] + "four.five" + lines[1][54:]  # bytes 46-54: Fnu_25
    (d / "main.dat").write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError) as e:
        load_psc(d / "ReadMe")
    msg = _one_line(e)
    assert "main.dat" in msg and "row 2" in msg and "Fnu_25" in msg and "four.five" in msg


def test_dat_without_readme(tmp_path):
    p = tmp_path / "main.dat"
    p.write_text(CDS_DAT.read_text())
    with pytest.raises(InputError) as e:
        load_psc(p)
    assert "needs its ReadMe beside it" in _one_line(e)


@pytest.mark.parametrize("suffix", [".parquet", ".fits", ".vot"])
def test_truncated_binary_files(tmp_path, suffix):
    t = _vizier_table()
    p = tmp_path / f"psc{suffix}"
    if suffix == ".parquet":
        t.to_pandas().to_parquet(p)
    else:
        t.write(p, format="votable" if suffix == ".vot" else "fits")
    blob = p.read_bytes()
    p.write_bytes(blob[: len(blob) // 3])
    with pytest.raises(InputError) as e:
        load_psc(p)
    msg = _one_line(e)
    assert str(p) in msg


def test_missing_columns_are_listed(tmp_path):
    p = _csv(tmp_path, lambda t: t.drop(columns=["CC_60", "q_Fnu_100", "_DEJ2000"]))
    with pytest.raises(InputError) as e:
        load_psc(p)
    msg = _one_line(e)
    assert str(p) in msg and "missing required column(s)" in msg
    assert "q_100" in msg and "cc_60" in msg and "position" in msg
    assert "fnu_12" not in msg.split("missing required column(s)")[1].split("(expected")[0]


@pytest.mark.parametrize(
    "column, row, value, needle",
    [
        ("Fnu_60", 2, "abc", "bad.csv: row 3, column Fnu_60: 'abc' is not a number"),
        ("Fnu_100", 2, -1.0,
         "bad.csv: row 3, column Fnu_100: -1; expected a flux density in [0, 1e+07] Jy"),
        ("NHCON", 4, "two", "bad.csv: row 5, column NHCON: 'two' is not a number"),
    ],
)  # fmt: skip
def test_a_bad_cell_is_named_by_row_and_column(tmp_path, column, row, value, needle):
    def mutate(t):
        if column not in t:
            t[column] = np.arange(len(t))
        t[column] = t[column].astype(object)
        t.loc[row, column] = value
        return t

    with pytest.raises(InputError) as e:
        load_psc(_csv(tmp_path, mutate))
    assert needle in _one_line(e)


def test_empty_flux_cell(tmp_path):
    def mutate(t):
        t.loc[1, "Fnu_100"] = np.nan
        return t

    with pytest.raises(InputError) as e:
        load_psc(_csv(tmp_path, mutate))
    assert "row 2, column Fnu_100: empty" in _one_line(e)


def test_unknown_correlation_grade(tmp_path):
    def mutate(t):
        t.loc[1, "CC_100"] = "F"
        return t

    with pytest.raises(InputError) as e:
        load_psc(_csv(tmp_path, mutate))
    msg = _one_line(e)
    assert "row 2, column CC_100: unknown correlation grade 'F'" in msg
    assert "A, B, C, D, E" in msg


def test_blank_grade_only_allowed_for_upper_limits(tmp_path):
    def blank_limit(t):  # row 3 has q_Fnu_100 = 1 (upper limit)
        t.loc[2, "CC_100"] = ""
        return t

    got = load_psc(_csv(tmp_path, blank_limit, "ok.csv"))
    assert got["cc_100"].iloc[2] == ""

    def blank_detection(t):  # row 1 has q_Fnu_100 = 3
        t.loc[0, "CC_100"] = ""
        return t

    with pytest.raises(InputError) as e:
        load_psc(_csv(tmp_path, blank_detection))
    assert "row 1, column CC_100: unknown correlation grade '(empty)'" in _one_line(e)


def test_unknown_quality_code(tmp_path):
    def mutate(t):
        t.loc[3, "q_Fnu_25"] = 4
        return t

    with pytest.raises(InputError) as e:
        load_psc(_csv(tmp_path, mutate))
    msg = _one_line(e)
    assert "row 4, column q_Fnu_25: unknown flux quality code '4'" in msg


def test_missing_quality_code_in_nullable_column(tmp_path):
    t = _vizier_table().to_pandas()
    t["q_Fnu_12"] = t["q_Fnu_12"].astype("Int64")
    t.loc[1, "q_Fnu_12"] = pd.NA
    p = tmp_path / "nullable.parquet"
    t.to_parquet(p)
    with pytest.raises(InputError) as e:
        load_psc(p)
    assert "row 2, column q_Fnu_12: unknown flux quality code '(empty)'" in _one_line(e)


def test_header_only_file(tmp_path):
    p = _csv(tmp_path, lambda t: t.iloc[:0])
    with pytest.raises(InputError) as e:
        load_psc(p)
    assert "no rows" in _one_line(e)


def test_out_of_range_position(tmp_path):
    def mutate(t):
        t.loc[0, "_DEJ2000"] = 95.0
        return t

    with pytest.raises(InputError) as e:
        load_psc(_csv(tmp_path, mutate))
    assert "row 1, column _DEJ2000: 95 out of range" in _one_line(e)


def test_pscz_without_position(tmp_path):
    p = tmp_path / "pscz.csv"
    pd.DataFrame({"PSCz": ["Q1"], "IRAS": ["05327+3404"]}).to_csv(p, index=False)
    with pytest.raises(InputError) as e:
        load_pscz(p)
    msg = _one_line(e)
    assert "pscz.csv" in msg and "position" in msg


# ------------------------------------------------------------------------- resolve_inputs


@pytest.fixture
def fake_synthetic(monkeypatch):
    """A tiny stand-in for catalog.synthetic (another helper's module)."""
    seen = {}

    def make_synthetic_sky(n_rows=245_889, seed=2003, n_galaxies=None):
        seen["seed"] = seed
        psc = load_psc(CDS_README)
        pscz = load_pscz(PSCZ_VOT)
        for df in (psc, pscz):
            df.attrs = {"sky": "synthetic", "source": f"synthetic seed={seed}", "synthetic": True}
        return psc, pscz

    mod = types.ModuleType("catalog.synthetic")
    mod.make_synthetic_sky = make_synthetic_sky
    monkeypatch.setitem(sys.modules, "catalog.synthetic", mod)
    return seen


def test_files_win_and_no_network_is_touched(vizier, tmp_path):
    vizier.fail = AssertionError("no request expected")
    psc, pscz, prov = resolve_inputs("iras", psc=CDS_README, pscz=PSCZ_VOT)
    assert prov["sky"] == "local" and prov["warning"] is None
    assert "main.dat" in prov["psc_source"] and "vii_221_pscz.vot" in prov["pscz_source"]
    assert len(psc) == 5 and len(pscz) == 3 and vizier.calls == []


def test_synthetic_sky_uses_the_seed(fake_synthetic, vizier):
    vizier.fail = AssertionError("no request expected")
    psc, pscz, prov = resolve_inputs("synthetic", seed=7)
    assert fake_synthetic["seed"] == 7
    assert prov["sky"] == "synthetic" and prov["seed"] == 7 and prov["warning"] is None
    assert psc.attrs["synthetic"] is True and "synthetic" in prov["psc_source"]


def test_auto_prefers_the_cache(vizier, small_counts, fake_synthetic):
    download_psc()
    download_pscz()
    vizier.fail = requests.exceptions.ConnectionError("down")
    psc, pscz, prov = resolve_inputs("auto")
    assert prov["sky"] == "iras" and prov["warning"] is None
    assert "cached" in prov["psc_source"] and "cached" in prov["pscz_source"]
    assert "seed" not in fake_synthetic


def test_auto_downloads_when_reachable(vizier, small_counts, fake_synthetic):
    psc, pscz, prov = resolve_inputs("auto")
    assert prov["sky"] == "iras" and len(vizier.posts()) == 2
    assert "downloaded" in prov["psc_source"]


def test_auto_falls_back_to_synthetic_loudly(vizier, fake_synthetic):
    vizier.fail = requests.exceptions.ConnectTimeout("timed out")
    psc, pscz, prov = resolve_inputs("auto", seed=11)
    assert prov["sky"] == "synthetic" and fake_synthetic["seed"] == 11
    w = prov["warning"]
    assert "SYNTHETIC" in w and "NOT real IRAS" in w and "unreachable" in w and "\n" not in w


def test_auto_connects_with_the_short_timeout(vizier, fake_synthetic):
    # offline, auto gives up after conf.auto_timeout_s (not the 10 s of --sky iras)
    vizier.fail = requests.exceptions.ConnectTimeout("timed out")
    with conf.set_temp("auto_timeout_s", 1.5):
        _, _, prov = resolve_inputs("auto", seed=3)
    assert prov["sky"] == "synthetic" and "unreachable (timeout 1.5 s)" in prov["warning"]
    assert vizier.calls and all(max(kw["timeout"]) <= 1.5 for _, _, kw in vizier.calls)
    # an explicit shorter timeout still wins
    vizier.calls.clear()
    _, _, prov = resolve_inputs("auto", seed=3, timeout_s=0.5)
    assert "unreachable (timeout 0.5 s)" in prov["warning"]


def test_auto_download_keeps_the_long_read_timeout(vizier, small_counts, fake_synthetic):
    _, _, prov = resolve_inputs("auto")
    assert prov["sky"] == "iras"
    post = vizier.posts()[0][2]["timeout"]
    assert post[0] == pytest.approx(conf.auto_timeout_s) and post[1] == pytest.approx(
        conf.download_read_timeout_s
    )


def test_iras_errors_propagate(vizier):
    vizier.fail = requests.exceptions.ConnectionError("down")
    with pytest.raises(ServiceError):
        resolve_inputs("iras")


def test_bad_sky_and_mixed_synthetic():
    with pytest.raises(InputError) as e:
        resolve_inputs("planck")
    # a Python call: the parameters are named, not the CLI's flags
    assert _one_line(e).startswith("sky: got 'planck'")
    with pytest.raises(InputError) as e:
        resolve_inputs("synthetic", psc=CDS_README)
    assert "with sky='synthetic': also give pscz=FILE" in _one_line(e)
    assert "--" not in _one_line(e)


def test_psc_file_with_pscz_from_cache(vizier, small_counts):
    download_pscz()
    vizier.fail = requests.exceptions.ConnectionError("down")
    psc, pscz, prov = resolve_inputs("auto", psc=CDS_README)
    assert prov["sky"] == "local" and "cached" in prov["pscz_source"]


def test_module_exports():
    for name in ingest.__all__:
        assert hasattr(ingest, name)


# ------------------------------------------------------------------------- through the CLI


def _cli(args, capsys):
    from planner.cli import main

    rc = main(args)
    err = capsys.readouterr().err
    return rc, " ".join(err.split())  # rich may wrap long lines on a narrow terminal


def test_cli_bad_psc_file_one_error_no_output(tmp_path, capsys):
    d = tmp_path / "cds"
    d.mkdir()
    (d / "ReadMe").write_text(CDS_README.read_text())
    (d / "main.dat").write_text("\n".join(CDS_DAT.read_text().splitlines()[:3]) + "\n")
    out = tmp_path / "out"
    rc, err = _cli(
        [
            "catalog",
            "build",
            "--psc",
            str(d / "ReadMe"),
            "--pscz",
            str(PSCZ_VOT),
            "--out",
            str(out),
        ],
        capsys,
    )
    assert rc != 0
    assert "error:" in err and "3 records read but the ReadMe lists 5" in err
    assert "Traceback" not in err
    assert not out.exists() or not any(out.iterdir())


def test_cli_unreachable_vizier(vizier, tmp_path, capsys):
    vizier.fail = requests.exceptions.ConnectTimeout("timed out")
    out = tmp_path / "out"
    rc, err = _cli(["catalog", "build", "--sky", "iras", "--out", str(out)], capsys)
    assert rc == ServiceError.exit_code
    assert "VizieR (vizier.cds.unistra.fr) unreachable (timeout 10 s)" in err
    assert "Traceback" not in err
    assert not out.exists() or not any(out.iterdir())


def test_cli_pscz_that_matches_nothing(tmp_path, capsys):
    z = tmp_path / "other_pscz.csv"
    pd.DataFrame(
        {"PSCz": ["Q1"], "IRAS": ["11111+1111"], "RAJ2000": [170.0], "DEJ2000": [-60.0]}
    ).to_csv(z, index=False)
    out = tmp_path / "out"
    rc, err = _cli(
        ["catalog", "build", "--psc", str(CDS_README), "--pscz", str(z), "--out", str(out)],
        capsys,
    )
    assert rc != 0
    assert f"PSCz file {z}: none of its 1 rows matches" in err
    assert not out.exists() or not any(out.iterdir())


# ------------------------------------------------------------- position units and forms
@pytest.mark.parametrize(
    ("unit", "scale", "suffix"),
    [("rad", np.pi / 180.0, ".fits"), ("arcmin", 60.0, ".vot"), ("15deg", 1 / 15.0, ".vot")],
)
def test_positions_in_another_angle_unit_are_converted(tmp_path, unit, scale, suffix):
    # a position column in radians (or hours, 15 deg) was read as degrees, without a word
    ref = load_psc(PSC_VOT)
    t = _vizier_table()
    for c in ("_RAJ2000", "_DEJ2000"):
        t[c] = np.asarray(t[c], float) * scale
        t[c].unit = unit
    p = tmp_path / f"psc{suffix}"
    t.write(p, format="votable" if suffix == ".vot" else None)
    got = load_psc(p)
    np.testing.assert_allclose(got["ra_deg"], ref["ra_deg"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(got["dec_deg"], ref["dec_deg"], rtol=0, atol=1e-9)
    t["_RAJ2000"].unit = "mag"
    t.write(p, format="votable" if suffix == ".vot" else None, overwrite=True)
    with pytest.raises(InputError, match=r"column _RAJ2000 has unit 'mag' \(expected an angle"):
        load_psc(p)


def _sexagesimal(deg: np.ndarray, hours: bool) -> list[str]:
    # written here from the definition (not with the reader's parser)
    out = []
    for v in np.asarray(deg, float) / (15.0 if hours else 1.0):
        sign = "-" if v < 0 else ("" if hours else "+")
        a = abs(v)
        d = int(a)
        m = int((a - d) * 60)
        s = (a - d - m / 60) * 3600
        out.append(f"{sign}{d:02d} {m:02d} {s:07.4f}")
    return out


def test_a_vizier_tsv_download_with_units_and_sexagesimal_positions(tmp_path):
    # VizieR's tab-separated download: '#' lines, the names, a units line, a dashes line;
    # its web output gives J2000 positions in sexagesimal (RA in hours)
    ref = load_psc(PSC_VOT)
    df = _vizier_table().to_pandas()
    df["_RAJ2000"] = _sexagesimal(df["_RAJ2000"], hours=True)
    df["_DEJ2000"] = _sexagesimal(df["_DEJ2000"], hours=False)
    units = {"_RAJ2000": "h:m:s", "_DEJ2000": "d:m:s"}
    units |= {c: "Jy" for c in df.columns if c.startswith("Fnu_")}
    lines = ["#RESOURCE=yCat_2125", "#Table II_125_main:", "\t".join(df.columns)]
    lines.append("\t".join(units.get(c, "") for c in df.columns))
    lines.append("\t".join("-" * max(len(c), 3) for c in df.columns))
    lines += ["\t".join("" if pd.isna(v) else str(v) for v in row) for row in df.itertuples(False)]
    p = tmp_path / "psc.tsv"
    p.write_text("\n".join(lines) + "\n")
    got = load_psc(p)
    assert len(got) == len(ref)
    # the text's 4 decimals of a second of time are 1.5e-3 arcsec
    np.testing.assert_allclose(got["ra_deg"], ref["ra_deg"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(got["dec_deg"], ref["dec_deg"], rtol=0, atol=1e-6)
    for b in BANDS:
        np.testing.assert_allclose(got[f"fnu_{b}"], ref[f"fnu_{b}"], rtol=1e-12)
    bad = p.read_text().replace(df["_DEJ2000"].iloc[1], "+18 xx 24", 1)
    p.write_text(bad)
    with pytest.raises(InputError, match=r"row 2, column _DEJ2000: '\+18 xx 24' is not a position"):
        load_psc(p)


def test_a_pscz_id_twice_and_a_column_name_twice_in_other_case_are_refused(tmp_path):
    # a PSCz galaxy on two rows tagged two PSC sources with one id; Fnu_60 and fnu_60 were
    # silently "first match wins"
    from catalog.ingest import load_pscz

    t = Table.read(FIX / "vii_221_pscz.vot", format="votable")
    id_col = next(c for c in t.colnames if c.lower() in ("pscz", "pscz_id", "ident", "id"))
    t[id_col] = t[id_col].astype(str)
    t[id_col][2] = t[id_col][0]
    p = tmp_path / "pscz.vot"
    t.write(p, format="votable")
    with pytest.raises(InputError, match=rf"column {id_col}: .* appears in rows 1, 3; expected"):
        load_pscz(p)
    df = _vizier_table().to_pandas()
    df["fnu_60"] = df["Fnu_60"] * 2
    q = tmp_path / "psc.csv"
    df.to_csv(q, index=False)
    with pytest.raises(InputError, match="columns 'Fnu_60' and 'fnu_60' differ only in letter"):
        load_psc(q)


def test_a_row_of_empty_cells_is_data_not_a_vizier_dashes_line(tmp_path):
    # ",,," passed as the dashes line and the galaxy above it became a "units line"
    from catalog.ingest import load_pscz

    p = tmp_path / "pscz.csv"
    p.write_text("pscz_id,ra,dec,cz\nG1,10.5,20.25,1500\n,,,\nG2,11,21,1600\n")
    with pytest.raises(InputError, match=r"row 2, column ra: empty or not finite"):
        load_pscz(p)


@pytest.mark.parametrize(
    ("ra", "dec", "ra_deg", "dec_deg"),
    [
        ("12h34m56s", "+18d59m24s", 15 * (12 + 34 / 60 + 56 / 3600), 18 + 59 / 60 + 24 / 3600),
        ("12h 34m 56.7s", "-18°59'24.4\"", 15 * (12 + 34 / 60 + 56.7 / 3600),
         -(18 + 59 / 60 + 24.4 / 3600)),
        ("00:02:43.56", "-00:30:00", 15 * (2 / 60 + 43.56 / 3600), -0.5),
    ],
)  # fmt: skip
def test_sexagesimal_positions_with_marks(tmp_path, ra, dec, ra_deg, dec_deg):
    from catalog.ingest import load_pscz

    p = tmp_path / "pscz.csv"
    p.write_text(f'pscz_id,ra,dec\nG1,"{ra}","{dec.replace(chr(34), chr(34) * 2)}"\n')
    got = load_pscz(p)
    assert got["ra_deg"].iloc[0] == pytest.approx(ra_deg, abs=1e-9)
    assert got["dec_deg"].iloc[0] == pytest.approx(dec_deg, abs=1e-9)
    for bad_ra, bad_dec in (("12 75 00", "+10 00 00"), ("12 -30 00", "+10 00 00"),
                            ("12 30 00", "+-10 30 00")):  # fmt: skip
        p.write_text(f'pscz_id,ra,dec\nG0,"01 00 00","+01 00 00"\nG1,"{bad_ra}","{bad_dec}"\n')
        with pytest.raises(InputError, match=r"row 2, column (ra|dec): .* is not a position"):
            load_pscz(p)


def test_case_twins_are_refused_only_where_a_column_is_looked_up(tmp_path):
    # an unused pair (a VizieR download of every column) does not block the build
    ref = load_psc(PSC_VOT)
    df = _vizier_table().to_pandas()
    df["Note"], df["note"] = "a", "b"
    p = tmp_path / "psc.csv"
    df.to_csv(p, index=False)
    assert len(load_psc(p)) == len(ref)
