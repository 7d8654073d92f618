"""``pointcal catalog build|controls|counts`` through the CLI, full scale and error cases."""

from __future__ import annotations

import functools
import json

import numpy as np
import pandas as pd
import pytest

import catalog.synthetic as synthetic
from catalog.errors import ServiceError
from catalog.export import read_catalog
from planner.cli import main

_MAKE_SKY = synthetic.make_synthetic_sky


def run(capsys, *args):
    rc = main(["catalog", *map(str, args)])
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture(scope="module")
def full_build(tmp_path_factory):
    """The full-scale synthetic build (245,889 rows) through the CLI, once per module."""
    out_dir = tmp_path_factory.mktemp("full")
    import contextlib
    import io

    so, se = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(so), contextlib.redirect_stderr(se):
        rc = main(["catalog", "build", "--sky", "synthetic", "--out", str(out_dir),
                   "--mc", "30", "--json"])  # fmt: skip
    return rc, so.getvalue(), se.getvalue(), out_dir


@pytest.mark.slow
def test_full_scale_synthetic_build(full_build):
    rc, out, err, out_dir = full_build
    assert rc == 0, err
    s = json.loads(out)  # --json: stdout is only JSON
    assert s["rows_read"] == 245_889
    assert s["sky"] == "synthetic" and s["synthetic"] is True
    assert "SYNTHETIC SKY" in err
    assert 0 < s["selected"] < s["rows_read"]
    assert s["galactic"] + s["extragalactic"] == s["selected"]
    assert s["galactic"] > 0 and s["extragalactic"] > 0
    kept = [c["kept_cumulative"] for c in s["cuts"]]
    assert kept == sorted(kept, reverse=True) and kept[-1] == s["selected"]
    names = sorted(p.name for p in out_dir.iterdir())
    assert names == ["calibrators.csv", "calibrators.fits", "calibrators.parquet",
                     "calibrators.vot", "psc_flagged.parquet"]  # fmt: skip
    flagged = pd.read_parquet(out_dir / "psc_flagged.parquet")
    assert len(flagged) == 245_889 and int(flagged["selected"].sum()) == s["selected"]
    assert s["stellar_controls"]["count"] > 0
    assert sum(s["sed"]["models"].values()) == s["selected"]


@pytest.mark.slow
def test_counts_and_controls_on_the_build(full_build, capsys):
    _, out, _, out_dir = full_build
    s = json.loads(out)
    rc, out, err = run(capsys, "counts", out_dir / "calibrators.parquet", "--json")
    assert rc == 0, err
    c = json.loads(out)
    assert c["sky"] == "synthetic" and "SYNTHETIC SKY" in err
    assert c["noise_jy"] == {"353": 0.154, "545": 0.251, "857": 0.284}
    assert len(c["rows"]) == 15
    # brute force from the catalogue file itself
    cat = pd.read_parquet(out_dir / "calibrators.parquet")
    for r in c["rows"]:
        s_f = cat[f"s{r['freq_ghz']}_jy"]
        assert r["n_galactic"] == int(((cat["class"] == "galactic") & (s_f >= r["flux_jy"])).sum())
        assert r["n_extragalactic"] == int(
            ((cat["class"] == "extragalactic") & (s_f >= r["flux_jy"])).sum()
        )
    # every format gives the same counts
    for suffix in ("fits", "csv", "vot"):
        rc, out2, _ = run(capsys, "counts", out_dir / f"calibrators.{suffix}", "--json")
        assert rc == 0 and json.loads(out2)["rows"] == c["rows"], suffix
    rc, out, err = run(capsys, "controls", out_dir / "psc_flagged.parquet", "--json")
    assert rc == 0, err
    ctl = json.loads(out)
    assert ctl["count"] == s["stellar_controls"]["count"] > 0
    assert sum(ctl["grade_60"].values()) == ctl["count"]
    assert sum(ctl["grade_100"].values()) == ctl["count"]
    # on the selected-only file the colour cut has removed the stars: warned
    rc, out, err = run(capsys, "controls", out_dir / "calibrators.fits", "--json")
    assert rc == 0 and "only selected" in err
    assert json.loads(out)["count"] == 0


def test_controls_on_a_plain_psc_file(capsys, tmp_path):
    psc, _ = synthetic.make_synthetic_sky(3000, seed=2)
    p = tmp_path / "psc.csv"
    psc.drop(columns=["synth_pop"]).to_csv(p, index=False)
    rc, out, err = run(capsys, "controls", p, "--json")
    assert rc == 0, err
    from catalog.selection import stellar_mask

    assert json.loads(out)["count"] == int(stellar_mask(psc).sum())
    rc, out, err = run(capsys, "controls", p)  # the table form
    assert rc == 0 and "stellar control sample" in out


@pytest.fixture
def small_synthetic(monkeypatch):
    """Make --sky synthetic/auto use a 3000-row sky so the error tests stay quick."""
    monkeypatch.setattr(synthetic, "make_synthetic_sky", functools.partial(_MAKE_SKY, 3000))


def test_auto_without_network_warns_loudly(capsys, tmp_path, small_synthetic, monkeypatch):
    import catalog.ingest as ingest

    def offline(*a, **k):
        raise ServiceError("VizieR unreachable (test)")

    monkeypatch.setattr(ingest, "download_psc", offline)
    monkeypatch.setattr(ingest, "download_pscz", offline)
    rc, out, err = run(capsys, "build", "--out", tmp_path, "--mc", "10")
    assert rc == 0, err
    assert "WARNING" in err and "SYNTHETIC SKY" in err
    flat = " ".join(err.split())  # rich wraps the warning on a narrow terminal
    assert flat.count("WARNING") == 1  # said once, with the reason and what to do
    assert "VizieR unreachable (test)" in flat and "--sky iras" in flat
    assert "SYNTHETIC SKY" in out  # the printed summary table is labelled too
    assert "rows read" in out and "3,000" in out
    assert read_catalog(tmp_path / "calibrators.csv").attrs["sky"] == "synthetic"
    first = (tmp_path / "calibrators.csv").read_text().splitlines()[0]
    assert "SYNTHETIC SKY" in first


def _assert_one_line_error(rc, out, err, *needles):
    assert rc != 0
    assert out == ""
    lines = [x for x in err.strip().splitlines() if x.strip()]
    errors = [x for x in lines if x.startswith("error:")]
    assert len(errors) == 1 and lines[-1] == errors[0], err  # ONE error line, last
    assert "Traceback" not in err
    for n in needles:
        assert n in errors[0], (n, err)


def test_unwritable_out(capsys, tmp_path, small_synthetic):
    blocker = tmp_path / "blocker"
    blocker.write_text("x")
    rc, out, err = run(capsys, "build", "--sky", "synthetic", "--out", blocker / "cat")
    _assert_one_line_error(rc, out, err, "blocker")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["blocker"]


def test_malformed_psc_file(capsys, tmp_path):
    psc, pscz = synthetic.make_synthetic_sky(200, seed=4)
    text = psc.drop(columns=["synth_pop"]).astype({"fnu_60": object})
    text.loc[7, "fnu_60"] = "abc"  # a non-numeric flux in one row
    bad = tmp_path / "psc.csv"
    text.to_csv(bad, index=False)
    pscz_path = tmp_path / "pscz.csv"
    pscz.to_csv(pscz_path, index=False)
    out_dir = tmp_path / "out"
    rc, out, err = run(capsys, "build", "--psc", bad, "--pscz", pscz_path, "--out", out_dir)
    _assert_one_line_error(rc, out, err, "psc.csv", "abc")
    assert not out_dir.exists()  # not even an empty folder
    # a file missing the flux columns altogether
    bad.write_text("name,ra_deg,dec_deg\n00000+0000,1.0,2.0\n")
    rc, out, err = run(capsys, "build", "--psc", bad, "--pscz", pscz_path, "--out", out_dir)
    _assert_one_line_error(rc, out, err, "psc.csv", "fnu_60")
    assert not out_dir.exists()  # not even an empty folder


def test_pscz_that_matches_nothing(capsys, tmp_path):
    psc, _ = synthetic.make_synthetic_sky(2000, seed=5)
    psc.attrs = {}
    psc_path = tmp_path / "psc.parquet"
    psc.drop(columns=["synth_pop"]).to_parquet(psc_path)
    pscz = pd.DataFrame({"pscz_id": ["Z1", "Z2"], "iras_name": ["99999+9999", "99998-9999"],
                         "ra_deg": [10.0, 20.0], "dec_deg": [89.99, -89.99]})  # fmt: skip
    # keep the fake PSCz away from every PSC position
    assert np.min(np.abs(psc["dec_deg"].abs() - 89.99)) > 0.05
    pscz_path = tmp_path / "pscz.csv"
    pscz.to_csv(pscz_path, index=False)
    out_dir = tmp_path / "out"
    rc, out, err = run(capsys, "build", "--psc", psc_path, "--pscz", pscz_path, "--out", out_dir)
    _assert_one_line_error(rc, out, err, "pscz.csv")
    assert not out_dir.exists()  # not even an empty folder


def test_bad_sky_and_bad_files_for_counts(capsys, tmp_path):
    rc, out, err = run(capsys, "build", "--sky", "planck", "--out", tmp_path / "o")
    _assert_one_line_error(rc, out, err, "--sky")
    plain = tmp_path / "plain.parquet"
    pd.DataFrame({"a": [1.0]}).to_parquet(plain)
    rc, out, err = run(capsys, "counts", plain, "--json")
    _assert_one_line_error(rc, out, err, "plain.parquet", "not a pointcal catalogue")
    rc, out, err = run(capsys, "controls", tmp_path / "missing.fits")
    _assert_one_line_error(rc, out, err, "missing.fits")


def test_iras_unreachable_is_one_line_error(capsys, tmp_path, monkeypatch):
    import catalog.ingest as ingest

    def offline(*a, **k):
        raise ServiceError("VizieR II/125/main: unreachable within 10 s (test)")

    monkeypatch.setattr(ingest, "download_psc", offline)
    monkeypatch.setattr(ingest, "download_pscz", offline)
    out_dir = tmp_path / "out"
    rc, out, err = run(capsys, "build", "--sky", "iras", "--out", out_dir)
    _assert_one_line_error(rc, out, err, "VizieR", "unreachable")
    assert rc == ServiceError.exit_code
    assert not out_dir.exists()


@pytest.mark.parametrize("case", ["grade", "quality", "truncated_csv", "truncated_parquet"])
def test_bad_psc_rows_and_truncated_files_through_the_cli(capsys, tmp_path, case):
    """Unknown grade / quality code, truncated files: one error line, exit != 0, no output."""
    psc, pscz = synthetic.make_synthetic_sky(500, seed=6)
    psc = psc.drop(columns=["synth_pop"])
    psc.attrs = {}
    pscz_path = tmp_path / "pscz.csv"
    pscz.to_csv(pscz_path, index=False)
    if case == "grade":
        psc.loc[4, "cc_60"] = "Z"
        path, needles = tmp_path / "psc.csv", ["psc.csv", "row 5", "cc_60", "'Z'"]
        psc.to_csv(path, index=False)
    elif case == "quality":
        psc["q_100"] = psc["q_100"].astype(int)
        psc.loc[8, "q_100"] = 7
        path, needles = tmp_path / "psc.csv", ["psc.csv", "row 9", "q_100", "7"]
        psc.to_csv(path, index=False)
    elif case == "truncated_csv":
        full = tmp_path / "full.csv"
        psc.to_csv(full, index=False)
        data = full.read_bytes()
        path = tmp_path / "psc.csv"
        path.write_bytes(data[: len(data) // 2])  # cut in the middle of a row
        needles = ["psc.csv", "row"]
    else:
        full = tmp_path / "full.parquet"
        psc.to_parquet(full)
        data = full.read_bytes()
        path = tmp_path / "psc.parquet"
        path.write_bytes(data[: len(data) // 2])
        needles = ["psc.parquet", "truncated"]
    out_dir = tmp_path / "out"
    rc, out, err = run(capsys, "build", "--psc", path, "--pscz", pscz_path, "--out", out_dir)
    _assert_one_line_error(rc, out, err, *needles)
    assert not out_dir.exists()


def test_cli_sed_default_is_the_library_default():
    import inspect

    from catalog.build import DEFAULT_SED, build_catalog
    from planner.cli.catalog_cmd import build_cmd

    cli_default = inspect.signature(build_cmd).parameters["sed"].default.default
    assert cli_default == DEFAULT_SED == inspect.signature(build_catalog).parameters["sed"].default
