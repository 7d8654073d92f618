"""The synthetic sky against the published statistics it is calibrated to.

Reduced skies: a sky of ``n`` rows stands for ``n / 245,889`` of the PSC, so each
published target is scaled by that fraction. A reduced sky's statistics scatter by their
own Poisson noise, larger in proportion than the full sky's, so each check allows the
target's own tolerance (3 % totals, 5 % control grades, 15 % count cells) plus three
Poisson sigma of the scaled target: thresholds from the targets, never from the output.
Fluxes are predicted with the 2003 SED model, named explicitly (the published counts
were made with it).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from catalog.build import build_catalog
from catalog.published import load_published
from catalog.sky_calibration import (
    PSCZ_GALAXIES,
    SED_MODEL,
    calibration_summary,
    ks_statistic,
    position_tests,
    sky_statistics,
)

N_FULL = 245_889
N_REDUCED = 61_472  # a quarter of the PSC
PUB = load_published()


def _build(n_rows, seed=2003):
    return build_catalog(sky="synthetic", out_dir=None, n_mc=1, seed=seed, n_rows=n_rows)


@pytest.fixture(scope="module")
def reduced():
    res = _build(N_REDUCED)
    return res, sky_statistics(res.flagged, sed=SED_MODEL)


def _close(value, target_full, rel, n_rows=N_REDUCED):
    """|value - scaled target| within the target's tolerance + 3 Poisson sigma."""
    t = target_full * n_rows / N_FULL
    tol = rel * t + 3.0 * math.sqrt(max(t, 1.0))
    return abs(value - t) <= tol, (value, round(t, 1), round(tol, 1))


def test_selected_totals_and_pscz_size(reduced):
    _, st = reduced
    cat = PUB["catalogue"]
    for value, target in (
        (st["selected_total"], cat["selected_total"]),
        (st["selected_pscz"], cat["selected_pscz"]),
        (st["pscz_rows"], PSCZ_GALAXIES),
    ):
        ok, info = _close(value, target, 0.03)
        assert ok, info
    # the galactic share of the calibrators, too (7,874 - 5,588)
    ok, info = _close(
        st["selected_total"] - st["selected_pscz"],
        cat["selected_total"] - cat["selected_pscz"],
        0.03,
    )
    assert ok, info


def test_stellar_control_sample(reduced):
    _, st = reduced
    ctrl = PUB["catalogue"]["stellar_control"]
    c = st["control"]
    ok, info = _close(c["count"], ctrl["n_stars"], 0.05)
    assert ok, info
    for g, n in ctrl["grade100"].items():
        ok, info = _close(c["grade_100"][g], n, 0.05)
        assert ok, (g, info)
    # all 60 um grade A: at most a few Poisson fluctuations' worth of others
    not_a = c["count"] - c["grade_60"]["A"]
    assert not_a <= 3.0 * math.sqrt(0.01 * c["count"]) + 0.01 * c["count"]


@pytest.mark.parametrize("cls", ["galactic", "extragalactic"])
def test_counts_table(reduced, cls):
    _, st = reduced
    bad = []
    for ch, published in PUB["counts"][cls].items():
        for k, n in enumerate(published):
            rel = 0.15 if n >= 20 else 0.0
            ok, info = _close(st["counts"][cls][ch][k], n, rel)
            if not ok:
                bad.append((ch, PUB["meta"]["snr_levels"][k], info))
    assert not bad


def test_channel_ratios_of_galactic_counts(reduced):
    """857 : 545 : 353 at SNR 10 under the beta = 2.3 model, as published."""
    _, st = reduced
    pub = PUB["counts"]["galactic"]
    n857 = st["counts"]["galactic"]["857"][0]
    for ch in ("545", "353"):
        r_pub = pub[ch][0] / pub["857"][0]
        r = st["counts"]["galactic"][ch][0] / n857
        # binomial error of the ratio on the reduced sky, plus the 15 % cell tolerance
        sig = math.sqrt(r_pub * (1 - r_pub) / n857)
        assert abs(r - r_pub) <= 0.15 * r_pub + 3 * sig, (ch, r, r_pub)


def test_galaxy_submm_ratios_are_bounded_by_the_cold_component(reduced):
    """Under the 2003 model a galaxy is warm + 20.9 K (beta = 2) dust, so S353/S857 and
    S545/S857 can be no larger than the cold component's own ratios: the 353 GHz SNR-10
    cell (1.54 Jy) counts no more galaxies than 857 GHz does above 1.54 Jy / that ratio
    (~26.4 Jy, just below the SNR-100 threshold of 28.4 Jy). No galaxy colour can move
    the one cell without the other (docs/catalogue.md)."""
    from catalog.sky_calibration import predict_paper_fluxes

    res, _ = reduced
    f = res.flagged
    gal = f[f["selected"] & (f["class"] == "extragalactic")]
    pred = predict_paper_fluxes(gal)
    s = {ch: pred[f"s{ch}_jy"].to_numpy(float) for ch in ("353", "545", "857")}
    ok = np.isfinite(s["857"]) & (s["857"] > 0)
    assert ok.sum() > 1000

    def cold_ratio(nu_ghz):  # beta = 2 greybody at 20.9 K, relative to 857 GHz
        hk = 0.0479924  # h / k in K per GHz
        return (nu_ghz / 857) ** 5 * np.expm1(hk * 857 / 20.9) / np.expm1(hk * nu_ghz / 20.9)

    for ch in ("353", "545"):
        assert np.all(s[ch][ok] / s["857"][ok] <= cold_ratio(int(ch)) * (1 + 1e-6)), ch
        # ...and the bright galaxies sit at that bound (their cold dust dominates)
        bright = ok & (s["857"] > 10.0)
        assert np.median(s[ch][bright] / s["857"][bright]) > 0.97 * cold_ratio(int(ch)), ch
    thr = PUB["count_thresholds_jy"]
    n353 = np.sum(s["353"] >= thr["353"][0] - 1e-9)
    assert n353 <= np.sum(s["857"] >= thr["353"][0] / cold_ratio(353) - 1e-6)
    assert thr["353"][0] / cold_ratio(353) < thr["857"][2]


def test_galactic_positions_follow_the_tabulated_targets(reduced):
    res, _ = reduced
    tests = position_tests(res.flagged)
    assert {(t["population"], t["coord"]) for t in tests} == {
        ("compact_hii", "l"), ("compact_hii", "absb"), ("evolved", "l"), ("evolved", "absb"),
    }  # fmt: skip
    for t in tests:
        # ~1,500 compact HII and ~65 evolved-star calibrators on the full sky
        assert t["n"] >= (100 if t["population"] == "compact_hii" else 3)
        # KS at the 1 % level against the tabulated target
        assert t["ks_d"] <= 1.628 / math.sqrt(t["n"]), t


def test_ks_statistic_detects_a_wrong_distribution():
    """The KS helper: small for a sample of the CDF itself, large for a shifted one."""
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 1, 4000)
    assert ks_statistic(x, lambda v: np.clip(v, 0, 1)) < 1.628 / math.sqrt(4000)
    assert ks_statistic(x**2, lambda v: np.clip(v, 0, 1)) > 0.2


def test_seed_to_seed_spread_is_poisson():
    """Three seeds give the same statistics within their Poisson noise."""
    n = 40_000
    stats = [sky_statistics(_build(n, seed).flagged, sed=SED_MODEL) for seed in (11, 12, 13)]

    def values(st):
        return {
            "selected_total": st["selected_total"],
            "selected_pscz": st["selected_pscz"],
            "pscz_rows": st["pscz_rows"],
            "control": st["control"]["count"],
            "gal857_10": st["counts"]["galactic"]["857"][0],
            "gal857_100": st["counts"]["galactic"]["857"][2],
            "gal545_100": st["counts"]["galactic"]["545"][2],
            "gal353_50": st["counts"]["galactic"]["353"][1],
            "x857_10": st["counts"]["extragalactic"]["857"][0],
            "control_B": st["control"]["grade_100"]["B"],
        }

    rows = [values(s) for s in stats]
    differ = 0
    for key in rows[0]:
        v = np.array([r[key] for r in rows], dtype=float)
        mean = v.mean()
        assert mean > 0, key
        # each seed within 3.5 Poisson sigma of the mean of the three
        assert np.all(np.abs(v - mean) <= 3.5 * math.sqrt(mean)), (key, v)
        differ += len(set(v)) > 1
    # the seeds do differ (the variance reduction keeps counts near their expectation,
    # so a small cell may coincide; the large ones cannot all)
    assert differ >= 4
    # and the means agree with the scaled targets (the calibration is not one seed's)
    ok, info = _close(np.mean([r["selected_pscz"] for r in rows]), PUB["catalogue"]["selected_pscz"],
                      0.03, n)  # fmt: skip
    assert ok, info


def test_summary_rows_scale_with_the_sky(reduced):
    res, st = reduced
    rows = calibration_summary(res.flagged)
    by = {r["target"]: r for r in rows}
    f = N_REDUCED / N_FULL
    r = by["selected PSCz galaxies"]
    assert r["published"] == PUB["catalogue"]["selected_pscz"]
    assert r["expected"] == pytest.approx(PUB["catalogue"]["selected_pscz"] * f, abs=1e-3)
    assert r["value"] == st["selected_pscz"]
    assert r["difference"] == pytest.approx(r["value"] - r["expected"], abs=1e-3)
    assert by["PSC rows"]["value"] == N_REDUCED and by["PSC rows"]["ok"]
    n_cells = sum(len(v) for c in PUB["counts"].values() for v in c.values())
    assert sum(t.startswith("N ") for t in by) == n_cells
    assert sum("distribution" in t for t in by) == 4


def test_the_60um_grade_target_is_a_share_of_the_skys_own_control_stars(reduced):
    # the target "all A" was a count on the 100 um grades' base (447): a sky with 471
    # control stars, 470 of them grade A, failed it
    res, st = reduced
    by = {r["target"]: r for r in calibration_summary(res.flagged)}
    r = by["control 60 um grade A (share of the control stars)"]
    n = st["control"]["count"]
    assert r["published"] == PUB["catalogue"]["stellar_control"]["grade60_a_fraction"] == 1.0
    assert r["expected"] == pytest.approx(n) and r["value"] == st["control"]["grade_60"]["A"]


@pytest.mark.slow
def test_full_sky_default_seed():
    """The default seed at full size (a few-second build). The totals, the control sample
    (per grade) and every galactic count cell meet their own rule (3 %; 5 % per grade,
    2 Poisson sigma below 20; 15 % for N >= 20, 2 Poisson sigma below); so do the
    positions (KS at 1 %). A cell with N ~ 20-60 has a Poisson noise of 13-22 %: the
    generator's variance reduction (evenly spread quantiles) is what lets one seed meet
    the 15 % rule. The extragalactic cells meet their rule or, where the model's own
    expectation falls short of the published value (docs/catalogue.md), lie within 2
    Poisson sigma of it."""
    res = _build(None)
    rows = calibration_summary(res.flagged)
    for r in rows:
        if not r["target"].startswith("N extragalactic"):
            assert r["ok"], r
        else:
            poisson = 2.0 * math.sqrt(max(r["expected"], 1.0))
            assert r["ok"] or abs(r["difference"]) <= poisson, r
    prov = res.provenance["synthetic_calibration"]
    assert prov["n_targets"] == len(rows) and prov["sed_model"] == SED_MODEL
    assert prov["n_ok"] == sum(r["ok"] for r in rows)


def test_build_prints_and_records_the_calibration(tmp_path, monkeypatch, capsys):
    import functools

    import catalog.synthetic as synthetic
    from catalog.export import read_catalog
    from planner.cli import main

    monkeypatch.setattr(
        synthetic, "make_synthetic_sky", functools.partial(synthetic.make_synthetic_sky, 3000)
    )
    rc = main(["catalog", "build", "--sky", "synthetic", "--out", str(tmp_path), "--mc", "5"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert "synthetic sky vs published statistics" in out
    flat = " ".join(out.split())
    assert "targets within tolerance" in flat
    # the table wraps its cells on a narrow terminal: look for the words, not the line
    assert all(w in out for w in ("selected", "PSCz", "galaxies", "control", "grade"))
    prov = read_catalog(tmp_path / "calibrators.parquet").attrs["provenance"]
    cal = prov["synthetic_calibration"]
    targets = [r["target"] for r in cal["rows"]]
    assert "control 100 um grade B" in targets and "N galactic 353 GHz SNR 400" in targets
    row = cal["rows"][targets.index("selected total")]
    assert row["expected"] == pytest.approx(7874 * 3000 / N_FULL, abs=1e-3)


def test_real_sky_builds_carry_no_calibration(tmp_path):
    from catalog.synthetic import make_synthetic_sky

    psc, pscz = make_synthetic_sky(3000, seed=3)
    psc.attrs.clear()
    pscz.attrs.clear()
    psc.drop(columns=["synth_pop"]).to_csv(tmp_path / "psc.csv", index=False)
    pscz.to_csv(tmp_path / "pscz.csv", index=False)
    res = build_catalog(psc=tmp_path / "psc.csv", pscz=tmp_path / "pscz.csv", out_dir=None,
                        n_mc=1)  # fmt: skip
    assert "synthetic_calibration" not in res.provenance
    assert res.summary["synthetic_calibration"] is None


def test_counts_use_the_2003_sed_model_explicitly(monkeypatch):
    """Whatever the catalogue's default SED model, the calibration asks for the 2003 one."""
    import pandas as pd

    import catalog.flux as flux
    from catalog.sky_calibration import predict_paper_fluxes

    seen = {}

    def fake(df, *, n_mc=200, seed=0, band=False, iras_colour=False, sed_model="calibrated"):
        seen.update(n_mc=n_mc, sed_model=sed_model)
        return pd.DataFrame({"s857_jy": [1.0], "s545_jy": [1.0], "s353_jy": [1.0]})

    monkeypatch.setattr(flux, "predict_fluxes", fake)
    predict_paper_fluxes(pd.DataFrame({"x": [1]}))
    assert seen == {"n_mc": 0, "sed_model": SED_MODEL} and SED_MODEL == "paper"


def test_a_file_labelled_synthetic_gets_no_calibration(tmp_path):
    # a rebuild from a synthetic build's own selected calibrators: a selection, not a sky
    first = build_catalog(sky="synthetic", n_rows=3000, out_dir=tmp_path / "a", n_mc=1)
    assert first.provenance["synthetic_seed"] == 2003 and first.provenance["sky_generated"]
    again = build_catalog(
        psc=tmp_path / "a" / "calibrators.csv", pscz=tmp_path / "a" / "calibrators.csv",
        out_dir=None, n_mc=1,
    )  # fmt: skip
    assert again.provenance["sky"] == "synthetic"  # the label survives
    assert "synthetic_calibration" not in again.provenance
    assert again.provenance["synthetic_seed"] is None and not again.provenance["sky_generated"]
