"""Validation of the SED extrapolation: plumbing on constructed files, structure on real data."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from catalog import sed
from catalog.errors import InputError
from catalog.paths import shared_data_dir
from catalog.validate import run_validation
from planner.cli import main

HK = 6.62607015e-34 / 1.380649e-23
C = 299792458.0


def _two_comp(nu, nw, tw, nc, tc=20.9):
    g = lambda n, t: n * (nu / 1e12) ** 5 / np.expm1(HK * nu / t)  # noqa: E731
    return g(nw, tw) + g(nc, tc)


def _write_dustpedia(path, factor=2.0, n=12, seed=0):
    """A DustPedia-shaped CSV whose 'measured' Planck fluxes are the model times ``factor``."""
    rng = np.random.default_rng(seed)
    nw, tw, nc = 10 ** rng.uniform(-2, 0, n), rng.uniform(28, 70, n), 10 ** rng.uniform(0, 2, n)
    df = pd.DataFrame({"name": [f"G{i}" for i in range(n)]})
    for b in (25, 60, 100):
        v = _two_comp(C / (b * 1e-6), nw, tw, nc)
        df[f"IRAS_{b}"] = v
        df[f"IRAS_{b}_err"] = 0.05 * v
    for col, f in (("Planck_350", 857e9), ("Planck_550", 545e9), ("Planck_850", 353e9)):
        df[col] = factor * _two_comp(f, nw, tw, nc)
    # two unusable rows: no 100 um; 60 um below S/N 3
    df.loc[0, "IRAS_100"] = np.nan
    df.loc[1, "IRAS_60_err"] = df.loc[1, "IRAS_60"]
    # one row without a 353 GHz measurement
    df.loc[2, "Planck_850"] = np.nan
    df.to_csv(path, index=False)
    return df


def _write_hatlas(path, n=10, seed=1):
    """An H-ATLAS-shaped CSV (mJy) of redshifted galaxies with rest-frame T_c = 20.9 K."""
    rng = np.random.default_rng(seed)
    z = rng.uniform(0.03, 0.19, n)
    nw, tw, nc = 10 ** rng.uniform(-2, 0, n), rng.uniform(28, 70, n), 10 ** rng.uniform(0, 2, n)
    df = pd.DataFrame({"z": z})
    for b in (25, 60, 100):
        # observed at nu emitted at nu (1 + z), in mJy
        v = 1e3 * _two_comp(C / (b * 1e-6) * (1 + z), nw, tw, nc)
        df[f"IRAS_S{b}"] = v
        df[f"IRAS_E{b}"] = 0.05 * v
    df["HAT_S350"] = 1e3 * _two_comp(C / 350e-6 * (1 + z), nw, tw, nc)
    df.loc[0, "IRAS_S25"] = 0.0  # not detected at 25 um -> warm-only fallback
    df.to_csv(path, index=False)
    return df


def test_ratios_on_constructed_files_are_exact(tmp_path):
    dp, ha = tmp_path / "dp.csv", tmp_path / "ha.csv"
    _write_dustpedia(dp, factor=2.0)
    _write_hatlas(ha)
    band = shared_data_dir() is not None  # the bandpasses live in the shared data
    rep = run_validation(dp, ha, plot_dir=tmp_path / "plots", band=band)
    rows = {(r["set"], r["band"]): r for r in rep["sets"]}
    assert set(rows) == {("dustpedia", "857"), ("dustpedia", "545"), ("dustpedia", "353"),
                         ("hatlas", "857")}  # fmt: skip
    for freq in ("857", "545"):
        r = rows[("dustpedia", freq)]
        assert r["n"] == 10
        for k in ("median_ratio", "p16", "p84"):
            assert r[k] == pytest.approx(0.5, rel=1e-6)
        assert r["dropped"] == {"iras_60_or_100_below_snr_3": 1, "no_iras_60_100": 1}
    r353 = rows[("dustpedia", "353")]
    assert r353["n"] == 9 and r353["dropped"]["no_measurement"] == 1
    # H-ATLAS: all fitted in the observed frame with T_c / (1+z) -> exact except the
    # galaxy without 25 um, whose warm-only fallback under-predicts (no cold dust)
    h = rows[("hatlas", "857")]
    assert h["n"] == 10 and h["n_s25_upper_limit"] == 1
    assert h["median_ratio_s25_detected"] == pytest.approx(1.0, rel=1e-6)
    assert h["median_ratio_s25_upper_limit"] < 1.0
    # dust is steeper than nu^-1: band-integrated fluxes exceed monochromatic ones
    for r in rep["sets"]:
        assert (r["median_band_over_mono"] > 1.0) if band else ("median_ratio_band" not in r)
    assert len(rep["plots"]) == 2
    for p in rep["plots"]:
        with open(p, "rb") as fh:
            assert fh.read(8) == b"\x89PNG\r\n\x1a\n"


def test_missing_file_and_missing_columns(tmp_path):
    ha = tmp_path / "ha.csv"
    _write_hatlas(ha)
    with pytest.raises(InputError, match="nope.csv: not found"):
        run_validation(tmp_path / "nope.csv", ha, band=False)
    dp = tmp_path / "dp.csv"
    _write_dustpedia(dp).drop(columns=["IRAS_25_err", "Planck_550"]).to_csv(dp, index=False)
    with pytest.raises(InputError, match="missing column.*IRAS_25_err, Planck_550"):
        run_validation(dp, ha, band=False)
    dp2 = tmp_path / "dp2.csv"
    _write_dustpedia(dp2)
    pd.read_csv(ha).drop(columns=["HAT_S350"]).to_csv(ha, index=False)
    with pytest.raises(InputError, match="H-ATLAS.*HAT_S350"):
        run_validation(dp2, ha, band=False)


@pytest.fixture(scope="module")
def real_report(shared_data, tmp_path_factory):
    return run_validation(plot_dir=tmp_path_factory.mktemp("vplots"), band=True)


def _independent_counts(shared_data):
    """Usable galaxies per (set, band), counted from the raw files with direct sed calls."""
    out = {}
    dp = pd.read_csv(shared_data / "dustpedia_chrisfit" / "DustPedia_Combined_Photometry_2.2.csv")
    ha = pd.read_csv(shared_data / "mcirsed_iras_hatlas" / "iras_sample_data.csv")
    sets = [
        ("dustpedia", dp, lambda b: dp[f"IRAS_{b}"], lambda b: dp[f"IRAS_{b}_err"],
         np.full(len(dp), 20.9),
         {"857": dp["Planck_350"], "545": dp["Planck_550"], "353": dp["Planck_850"]}),
        ("hatlas", ha, lambda b: ha[f"IRAS_S{b}"], lambda b: ha[f"IRAS_E{b}"],
         20.9 / (1 + ha["z"].to_numpy()), {"857": ha["HAT_S350"]}),
    ]  # fmt: skip
    for name, _df, val, err, tc, meas in sets:
        v = {b: val(b).to_numpy(float) for b in (25, 60, 100)}
        e = {b: err(b).to_numpy(float) for b in (25, 60, 100)}
        det = {b: (v[b] > 0) & (v[b] >= 3 * e[b]) for b in (25, 60, 100)}
        full = sed.solve_two_component(v[25], v[60], v[100], t_cold_k=tc)
        warm = sed.warm_only_fallback(v[60], v[100], t_cold_k=tc)
        solved = np.where(det[25], full.ok, warm.ok)
        usable = det[60] & det[100] & solved
        for band, m in meas.items():
            m = m.to_numpy(float)
            out[(name, band)] = int(np.sum(usable & np.isfinite(m) & (m > 0)))
    return out


def test_real_data_structure_and_counts(real_report, shared_data):
    rows = real_report["sets"]
    assert [(r["set"], r["band"]) for r in rows] == [
        ("dustpedia", "857"), ("dustpedia", "545"), ("dustpedia", "353"), ("hatlas", "857"),
    ]  # fmt: skip
    counts = _independent_counts(shared_data)
    for r in rows:
        assert r["n"] == counts[(r["set"], r["band"])]
        assert r["n"] > 20
        assert r["n"] + sum(r["dropped"].values()) == r["n_input"]
        for k in ("median_ratio", "p16", "p84", "median_ratio_band", "p16_band", "p84_band",
                  "median_band_over_mono", "median_ratio_iras_cc", "p16_iras_cc",
                  "p84_iras_cc"):  # fmt: skip
            assert np.isfinite(r[k]) and r[k] > 0, k
        assert r["p16"] <= r["median_ratio"] <= r["p84"]
        assert r["p16_band"] <= r["median_ratio_band"] <= r["p84_band"]
        assert r["p16_iras_cc"] <= r["median_ratio_iras_cc"] <= r["p84_iras_cc"]
        assert r["n_s25_upper_limit"] <= r["n"]
    json.dumps(real_report)  # plain JSON types only


def test_real_planck_values_are_a_flux_limited_catalogue(real_report, shared_data):
    """DustPedia's Planck values: a completeness limit, and the galaxies kept are bright."""
    dp = pd.read_csv(shared_data / "dustpedia_chrisfit" / "DustPedia_Combined_Photometry_2.2.csv")
    rows = {r["band"]: r for r in real_report["sets"] if r["set"] == "dustpedia"}
    # the catalogue's limit is lower where galaxies are fainter and Planck's noise lower
    limits = [rows[b]["selection"]["threshold_jy"] for b in ("353", "545", "857")]
    assert limits == sorted(limits) and 0.05 < limits[0] < limits[2] < 2.0
    for band, col in (("857", "Planck_350"), ("545", "Planck_550"), ("353", "Planck_850")):
        r = rows[band]
        # entries with a value: the catalogue's own count, seen from the selection fit
        assert r["selection"]["n_entries"] == int(
            (np.isfinite(dp[col]) & np.isfinite(dp[r["spire_column"]])).sum()
        )
        for sub in ("s25_detected", "s25_upper_limit"):
            assert r[f"n_cens_{sub}"] == r[f"n_{sub}"] + r[f"n_missing_{sub}"]
            # SPIRE sees every galaxy: those with a Planck value are brighter than predicted
            assert (r[f"median_ratio_spire_with_value_{sub}"]
                    < r[f"median_ratio_spire_without_value_{sub}"])  # fmt: skip
    # at 353 GHz most 25 um-limit galaxies have no value
    assert rows["353"]["n_missing_s25_upper_limit"] > 5 * rows["353"]["n_s25_upper_limit"]


def test_cli_validate_json_and_table(shared_data, tmp_path, capsys):
    plots = tmp_path / "plots"
    rc = main(["catalog", "validate", "--json", "--plot-dir", str(plots)])
    out = capsys.readouterr().out
    assert rc == 0
    rep = json.loads(out)
    assert {r["set"] for r in rep["sets"]} == {"dustpedia", "hatlas"}
    assert sorted(p.name for p in plots.iterdir()) == [
        "validation_dustpedia.png",
        "validation_hatlas.png",
    ]
    rc = main(["catalog", "validate", "--no-band", "--plot-dir", str(plots)])
    out = capsys.readouterr().out
    assert rc == 0
    assert "dustpedia" in out and "hatlas" in out and "median" in out


def test_cli_no_band_json_has_no_band_keys(tmp_path, capsys):
    dp, ha = tmp_path / "dp.csv", tmp_path / "ha.csv"
    _write_dustpedia(dp)
    _write_hatlas(ha)
    rc = main(["catalog", "validate", "--json", "--no-band", "--dustpedia", str(dp),
               "--hatlas", str(ha), "--plot-dir", str(tmp_path / "p")])  # fmt: skip
    rep = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert all("median_ratio_band" not in r for r in rep["sets"])


def test_cli_missing_file_is_one_error_line(tmp_path, capsys):
    missing = tmp_path / "missing_dustpedia.csv"
    rc = main(["catalog", "validate", "--json", "--dustpedia", str(missing),
               "--plot-dir", str(tmp_path / "p")])  # fmt: skip
    cap = capsys.readouterr()
    assert rc != 0
    assert cap.out == ""
    assert "missing_dustpedia.csv" in cap.err and "not found" in cap.err
    assert "Traceback" not in cap.err
    assert not (tmp_path / "p").exists()  # nothing written on error


def test_progress_callback_sees_every_stage(tmp_path):
    dp, ha = tmp_path / "dp.csv", tmp_path / "ha.csv"
    _write_dustpedia(dp)
    _write_hatlas(ha)
    seen = []
    run_validation(dp, ha, band=False, progress=lambda s, i, n: seen.append((s, i, n)))
    assert [i for _, i, _ in seen] == [0, 1, 2, 3] and all(n == 3 for *_, n in seen)


# ------------------------------------------------------------------ files: cache, download
def _pin_to(monkeypatch, files: dict):
    """Pin the validation files to constructed ones and hide any local mirror."""
    import dataclasses
    import hashlib

    from catalog import validation_data

    pinned = dict(validation_data.FILES)
    for key, path in files.items():
        data = path.read_bytes()
        pinned[key] = dataclasses.replace(
            pinned[key], sha256=hashlib.sha256(data).hexdigest(), n_bytes=len(data)
        )
    monkeypatch.setattr(validation_data, "FILES", pinned)
    monkeypatch.setattr("catalog.paths.shared_data_dir", lambda: None)
    return pinned


class _Replay:
    """Stands in for the HTTP layer: answers GETs of the pinned URLs with given bytes."""

    def __init__(self, answers, status=200, fail=None):
        self.answers, self.status, self.fail, self.calls = answers, status, fail, []

    def __call__(self, session, method, url, **kw):
        import requests

        self.calls.append((method, url))
        if self.fail is not None:
            raise self.fail
        r = requests.Response()
        r.status_code = self.status
        r.url = url
        r._content = self.answers[url]
        return r


@pytest.fixture
def constructed(tmp_path):
    dp, ha = tmp_path / "src_dp.csv", tmp_path / "src_ha.csv"
    _write_dustpedia(dp, factor=2.0)
    _write_hatlas(ha)
    return dp, ha


def _replay(monkeypatch, pinned, constructed, **kw):
    import requests

    answers = {pinned["dustpedia"].url: constructed[0].read_bytes(),
               pinned["hatlas"].url: constructed[1].read_bytes()}  # fmt: skip
    fake = _Replay(answers, **kw)
    monkeypatch.setattr(requests.Session, "request", lambda s, m, u, **k: fake(s, m, u, **k))
    return fake


def test_download_then_cache_then_corrupt_cache(monkeypatch, constructed, tmp_path, capsys):
    from catalog import validation_data

    pinned = _pin_to(monkeypatch, {"dustpedia": constructed[0], "hatlas": constructed[1]})
    fake = _replay(monkeypatch, pinned, constructed)
    args = ["catalog", "validate", "--json", "--no-band", "--plot-dir", str(tmp_path / "p")]
    assert main(args) == 0
    rep = json.loads(capsys.readouterr().out)
    assert [u for _, u in fake.calls] == [pinned["dustpedia"].url, pinned["hatlas"].url]
    assert "downloaded from" in rep["file_sources"]["dustpedia"]
    for key, src in zip(("dustpedia", "hatlas"), constructed, strict=True):
        assert validation_data.cache_path(key).read_bytes() == src.read_bytes()
    rows = {(r["set"], r["band"]): r for r in rep["sets"]}
    assert rows[("dustpedia", "857")]["median_ratio"] == pytest.approx(0.5, rel=1e-6)
    # second run: from the cache, no network
    fake.calls.clear()
    fake.fail = AssertionError("the network must not be used")
    assert main(args) == 0
    rep = json.loads(capsys.readouterr().out)
    assert fake.calls == [] and "cached copy" in rep["file_sources"]["hatlas"]
    # a corrupt cache is discarded and downloaded again
    validation_data.cache_path("dustpedia").write_bytes(b"garbage")
    fake.fail = None
    assert main(args) == 0
    capsys.readouterr()
    assert [u for _, u in fake.calls] == [pinned["dustpedia"].url]
    assert validation_data.cache_path("dustpedia").read_bytes() == constructed[0].read_bytes()


def test_download_with_wrong_checksum_is_refused_and_not_cached(monkeypatch, constructed):
    from catalog import validation_data
    from catalog.errors import ServiceError

    pinned = _pin_to(monkeypatch, {"hatlas": constructed[1]})  # dustpedia keeps its real pin
    _replay(monkeypatch, pinned, constructed)
    with pytest.raises(ServiceError, match="sha256") as exc:
        validation_data.resolve("dustpedia")
    assert "\n" not in str(exc.value) and "--dustpedia PATH" in str(exc.value)
    assert not validation_data.cache_path("dustpedia").exists()


@pytest.mark.parametrize("status", [None, 404])
def test_no_file_no_cache_no_network_is_one_clear_line(monkeypatch, constructed, tmp_path,
                                                       capsys, status):  # fmt: skip
    import requests

    pinned = _pin_to(monkeypatch, {"dustpedia": constructed[0], "hatlas": constructed[1]})
    if status is None:
        _replay(monkeypatch, pinned, constructed,
                fail=requests.exceptions.ConnectionError("no route to host"))  # fmt: skip
    else:
        _replay(monkeypatch, pinned, constructed, status=status)
    rc = main(["catalog", "validate", "--json", "--plot-dir", str(tmp_path / "p")])
    cap = capsys.readouterr()
    assert rc != 0 and cap.out == ""
    lines = [ln for ln in cap.err.splitlines() if ln.strip() and "validation" not in ln]
    msg = lines[-1]
    assert "pass --dustpedia PATH" in msg and "DustPedia_Combined_Photometry_2.2.csv" in msg
    assert ("connection failed" if status is None else "HTTP 404") in msg
    assert "Traceback" not in cap.err and "shared" not in cap.err
    assert not (tmp_path / "p").exists()


def test_explicit_files_need_no_cache_or_network(monkeypatch, constructed, tmp_path, capsys):
    from catalog import validation_data

    pinned = _pin_to(monkeypatch, {})
    fake = _replay(monkeypatch, pinned, constructed, fail=AssertionError("no network"))
    rc = main(["catalog", "validate", "--no-band", "--dustpedia", str(constructed[0]),
               "--hatlas", str(constructed[1]), "--plot-dir", str(tmp_path / "p")])  # fmt: skip
    out = capsys.readouterr().out
    assert rc == 0 and fake.calls == []
    assert "dustpedia" in out and "S25 limit" in out
    assert not validation_data.cache_path("dustpedia").exists()


# ------------------------------------------------------------------ calibrated, side by side
def _write_calibrated_sets(tmp_path, n_dp=120, n_ha=40):
    """DustPedia- and H-ATLAS-shaped files of galaxies drawn from a known calibrated model."""
    from catalog import sed_calibrated as cal

    rng = np.random.default_rng(21)
    theta = cal.load_params().theta.copy()
    theta[7:9] = np.log(0.05)

    def draw(n, z):
        s100 = 10 ** rng.uniform(0, 1.5, n)
        s60 = s100 * 10 ** rng.uniform(-0.6, -0.1, n)
        lim = rng.random(n) < 0.4
        s25 = np.where(lim, 0.0, 0.1 * s60)
        return s25, s60, s100, lim

    s25, s60, s100, lim = draw(n_dp, 0.0)
    dist = rng.uniform(5.0, 40.0, n_dp)
    pred = cal.predict_jy(theta, [857e9, 545e9, 353e9], s60, s100, lim, 0.0,
                          cal.log_lum60(s60, dist))  # fmt: skip
    pred *= np.exp(0.05 * rng.standard_normal(pred.shape))
    dp = pd.DataFrame({"name": [f"D{i}" for i in range(n_dp)], "dist": dist})
    for b, v in ((25, s25), (60, s60), (100, s100)):
        dp[f"IRAS_{b}"], dp[f"IRAS_{b}_err"] = v, np.where(v > 0, 0.02 * v, 0.05)
    for j, col in enumerate(("Planck_350", "Planck_550", "Planck_850")):
        dp[col], dp[f"{col}_err"] = pred[j], 0.02 * pred[j]
    z = rng.uniform(0.03, 0.1, n_ha)
    s25h, s60h, s100h, limh = draw(n_ha, z)
    ell_h = cal.log_lum60(s60h, cal.luminosity_distance_mpc(z))
    ph = cal.predict_jy(theta, [C / 350e-6], s60h, s100h, limh, z, ell_h)[0]
    ha = pd.DataFrame({"z": z})
    for b, v in ((25, s25h), (60, s60h), (100, s100h)):
        ha[f"IRAS_S{b}"], ha[f"IRAS_E{b}"] = 1e3 * v, np.where(v > 0, 20 * v, 50.0)
    ha["HAT_S350"], ha["HAT_E350"] = 1e3 * ph, 20 * ph
    dpp, hap = tmp_path / "cal_dp.csv", tmp_path / "cal_ha.csv"
    dp.to_csv(dpp, index=False)
    ha.to_csv(hap, index=False)
    return dpp, hap, ha


def test_calibrated_rows_are_held_out_and_side_by_side(tmp_path, monkeypatch):
    from catalog import sed_calibrated as cal
    from catalog import validate

    dpp, hap, ha = _write_calibrated_sets(tmp_path)
    seen = []
    real_fit = cal.fit_params

    def spy(sample):
        seen.append(set(sample.ids.tolist()))
        return real_fit(sample)

    monkeypatch.setattr(cal, "fit_params", spy)
    # (one process: the spy sees every fit)
    rep = run_validation(dpp, hap, band=False, sed_model="calibrated", k_folds=3,
                         plot_dir=tmp_path / "plots", processes=1)  # fmt: skip
    assert len(seen) == 4  # 3 folds + the fit on all DustPedia galaxies used for H-ATLAS
    dp_ids = {f"D{i}" for i in range(120)}
    for s in seen:
        assert s <= dp_ids  # no H-ATLAS galaxy in any fit
    assert seen[3] == set().union(*seen[:3]) and all(len(s) == 80 for s in seen[:3])
    rows = {(r["set"], r["band"], r["model"]): r for r in rep["sets"]}
    assert set(rows) == {(s, b, m) for m in ("paper", "calibrated")
                         for s, b in (("dustpedia", "857"), ("dustpedia", "545"),
                                      ("dustpedia", "353"), ("hatlas", "857"))}  # fmt: skip
    for (s, _b, m), r in rows.items():
        if m != "calibrated":
            continue
        assert r["n"] == (120 if s == "dustpedia" else 40)
        # galaxies drawn from the model with 5 % scatter: held-out ratios near 1. H-ATLAS
        # is an extrapolation (z > 0, 350 um, 40 galaxies) of a fit whose cold share and
        # temperature are partly degenerate, hence the wider tolerance.
        tol = 0.05 if s == "dustpedia" else 0.15
        assert r["median_ratio"] == pytest.approx(1.0, abs=tol)
        assert r["p84"] / r["p16"] < 1.4
        for sub in ("s25_detected", "s25_upper_limit"):
            assert r[f"n_{sub}"] > 5 and abs(r[f"median_ratio_{sub}"] - 1) < 1.6 * tol
        assert "cross-validation" in r["evaluation"] if s == "dustpedia" else (
            "independent" in r["evaluation"])  # fmt: skip
    assert rep["decision"]["calibrated_wins"] is True
    assert rep["decision"]["meets_targets"] is True
    assert len(rep["decision"]["checks"]) == 8
    assert sorted(p.split("/")[-1] for p in rep["plots"]) == [
        "validation_dustpedia.png", "validation_dustpedia_calibrated.png",
        "validation_hatlas.png", "validation_hatlas_calibrated.png",
    ]  # fmt: skip
    assert validate.decide([r for r in rep["sets"] if r["model"] == "paper"])["checks"] == []


def test_cli_calibrated_table(tmp_path, capsys):
    dpp, hap, _ = _write_calibrated_sets(tmp_path, n_dp=60, n_ha=20)
    rc = main(["catalog", "validate", "--sed", "calibrated", "--folds", "3", "--no-band",
               "--dustpedia", str(dpp), "--hatlas", str(hap),
               "--plot-dir", str(tmp_path / "p")])  # fmt: skip
    out = capsys.readouterr().out
    assert rc == 0
    assert "calibrated" in out and "paper" in out and "held-out" in out
    assert "cross-validation" in out
    rc = main(["catalog", "validate", "--sed", "magic", "--dustpedia", str(dpp),
               "--hatlas", str(hap), "--plot-dir", str(tmp_path / "p")])  # fmt: skip
    assert rc == 2 and "--sed" in capsys.readouterr().err  # (was exit 4: a usage error)
    rc = main(["catalog", "validate", "--sed", "calibrated", "--folds", "1000", "--no-band",
               "--dustpedia", str(dpp), "--hatlas", str(hap),
               "--plot-dir", str(tmp_path / "p")])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and "--folds" in err and "expected 2 <= k <= 60" in err


@pytest.fixture(scope="module")
def real_calibrated(shared_data, tmp_path_factory):
    # (the fits side by side, one process per core)
    return run_validation(band=False, sed_model="calibrated", k_folds=3, processes=None,
                          plot_dir=tmp_path_factory.mktemp("cplots"))  # fmt: skip


def test_real_data_calibrated_held_out(real_calibrated):
    from catalog import sed_calibrated as cal

    rows = {(r["set"], r["band"], r["model"]): r for r in real_calibrated["sets"]}
    for band in ("857", "545", "353"):
        c, p = rows[("dustpedia", band, "calibrated")], rows[("dustpedia", band, "paper")]
        assert c["n"] >= p["n"] > 100
        # held-out DustPedia galaxies: unbiased, and tighter than the 2003 model
        assert 0.85 < c["median_ratio"] < 1.15
        assert c["p84"] / c["p16"] < p["p84"] / p["p16"]
    # the shipped parameters are the fit on all DustPedia galaxies the script makes
    shipped = cal.load_params().as_dict()
    for k, v in real_calibrated["calibrated"]["params_all_dustpedia"].items():
        assert v == pytest.approx(shipped[k], abs=0.05), k
    assert isinstance(real_calibrated["decision"]["calibrated_wins"], bool)
    # the independent test: 350 um of the H-ATLAS galaxies, which no fit saw
    h = rows[("hatlas", "857", "calibrated")]
    assert h["n"] > 300 and 0.8 < h["median_ratio"] < 1.25


def test_non_thermal_143_flags_flat_spectra_not_dust():
    from catalog import validate

    def grey(nu, t, beta):
        return (nu / 1e12) ** (3 + beta) / np.expm1(HK * nu / t)

    s353 = np.array([grey(353e9, 20.0, 1.5), grey(353e9, 12.0, 1.2), 1.0, 1.0])
    s143 = np.array([grey(143e9, 20.0, 1.5), grey(143e9, 12.0, 1.2), (143 / 353) ** -0.5,
                     0.5])  # fmt: skip
    e143 = np.array([0.01, 0.01, 0.01, 0.3]) * s143
    e143[3] = 0.3  # a flat spectrum measured too poorly to tell (< 2 sigma excess)
    got = validate.non_thermal_143(s143, e143, s353).tolist()
    assert got == [False, False, True, False]
    # the threshold is the flattest dust spectrum, cold beta = 1 dust: above any warmer one
    assert validate.R143_353_DUST_MAX > grey(143e9, 20.0, 1.0) / grey(353e9, 20.0, 1.0)


def test_shipped_checksums_match_the_local_copies(shared_data):
    import hashlib

    from catalog import validation_data

    for spec in validation_data.FILES.values():
        data = shared_data.joinpath(*spec.mirror).read_bytes()
        assert len(data) == spec.n_bytes
        assert hashlib.sha256(data).hexdigest() == spec.sha256


def _decision_row(model, set_name, band, det, lim):
    """A validation row: (median, p16, p84) for the detected and the upper-limit subsets."""
    row = {"set": set_name, "band": band, "model": model}
    for sub, (med, p16, p84) in (("s25_detected", det), ("s25_upper_limit", lim)):
        row.update({f"median_ratio_{sub}": med, f"p16_{sub}": p16, f"p84_{sub}": p84,
                    f"n_{sub}": 10})  # fmt: skip
    return row


def test_decide_beating_the_2003_model_is_not_meeting_the_targets():
    from catalog import validate

    paper = _decision_row("paper", "dustpedia", "353", (0.5, 0.25, 0.9), (0.11, 0.08, 0.22))
    # closer to 1 and narrower in both subsets, but 0.72 is outside 0.9-1.1
    cal = _decision_row("calibrated", "dustpedia", "353", (0.93, 0.6, 1.3), (0.72, 0.5, 1.3))
    d = validate.decide([paper, cal])
    assert d["calibrated_wins"] is True and d["meets_targets"] is False
    lim = next(c for c in d["checks"] if c["subset"] == "s25_upper_limit")
    assert lim["median_closer"] and lim["narrower"] and not lim["median_ok"]


@pytest.mark.parametrize(
    "cal_lim",
    [
        (2.5, 1.0, 2.0),  # |ln 2.5| > |ln 0.5|: further from 1 than the 2003 model
        (0.95, 0.2, 1.6),  # p84/p16 = 8 > 0.9/0.45 = 2: wider
    ],
)
def test_decide_a_single_lost_cell_keeps_the_2003_default(cal_lim):
    from catalog import validate

    paper = _decision_row("paper", "hatlas", "857", (2.1, 1.5, 2.8), (0.5, 0.45, 0.9))
    cal = _decision_row("calibrated", "hatlas", "857", (1.1, 0.9, 1.5), cal_lim)
    d = validate.decide([paper, cal])
    assert d["calibrated_wins"] is False and d["meets_targets"] is False


# ------------------------------------------------------------------ flux-limited Planck values
def test_flux_limited_planck_values_are_scored_censored_and_against_spire(tmp_path):
    """Planck values only above a catalogue limit: the plain median is biased, the others not.

    The 'measured' fluxes are the 2003 model (exact for these galaxies) times a log-normal
    scatter of 0.4 shared by every band of a galaxy; SPIRE measures every galaxy, the
    Planck catalogue only the brighter half (a sharp limit on the measured flux).
    """
    from catalog import validate

    path = tmp_path / "dp.csv"
    n = 400
    df = _write_dustpedia(path, factor=1.0, n=n, seed=3)
    g = np.random.default_rng(3)  # the galaxies _write_dustpedia drew (same seed, same order)
    nw, tw, nc = 10 ** g.uniform(-2, 0, n), g.uniform(28, 70, n), 10 ** g.uniform(0, 2, n)
    scatter = np.exp(0.4 * np.random.default_rng(7).standard_normal(n))
    for col in ("Planck_350", "Planck_550", "Planck_850"):
        v = df[col].to_numpy() / scatter
        df[col] = np.where(v > np.nanmedian(v), v, np.nan)  # the brighter half is catalogued
        df[f"{col}_err"] = 0.02 * v
    # SPIRE: the same galaxies with the same scatter, every one measured
    for name, um in (("SPIRE_350", 350e-6), ("SPIRE_500", 500e-6)):
        df[name] = _two_comp(C / um, nw, tw, nc) / scatter
        df[f"{name}_err"] = 0.02 * df[name]
    df.to_csv(path, index=False)
    rows, _, _ = validate.validate_dustpedia(path, band=False)
    for r in rows:
        assert r["n"] < r["n_cens"] == r["n_spire"]  # the catalogue misses some galaxies
        # the catalogue keeps the galaxies that scattered up: predicted / measured low
        assert r["median_ratio"] < 0.9
        assert r["median_ratio_cens"] == pytest.approx(1.0, abs=0.1)
        assert r["median_ratio_spire"] == pytest.approx(1.0, abs=0.1)
        assert r["median_ratio_spire_with_value"] < r["median_ratio_spire_without_value"]
        assert r["p84_cens"] / r["p16_cens"] == pytest.approx(np.exp(0.8), rel=0.2)
        assert r["selection"]["flux_from"].startswith("SPIRE_")
