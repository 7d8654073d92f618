"""Weekly availability: sums per passage, weeks, summary shape, modes, errors, outputs."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from catalog.errors import InputError
from planner import availability as av
from planner.instrument import Instrument
from planner.scanning import Ecliptic, Sinusoidal
from planner.simulation import code_version as sim_code_version
from tests.fakes import sky_columns

YEAR = 365.25


class FakeModel:
    """A usability model with a known closed form; records its calls."""

    requirement_arcmin = 4.4
    settings_hash = "fakesettings0001"
    instrument_name = "planck-hfi-857"

    def __init__(self, instrument_hash):
        self.instrument_hash = instrument_hash
        self.calls = []

    def __call__(self, snr, psi_deg, rho_deg, *, requirement_arcmin=None, step_arcmin=None):
        self.calls.append({"req": requirement_arcmin, "step": np.asarray(step_arcmin)})
        snr, psi, rho = np.broadcast_arrays(snr, psi_deg, rho_deg)
        req = self.requirement_arcmin if requirement_arcmin is None else requirement_arcmin
        return (
            np.clip(snr / 100.0, 0, 1)
            * np.cos(np.radians(psi)) ** 2
            * (req / 4.4)
            / (1 + np.abs(rho))
        )


class OneModel(FakeModel):
    def __call__(self, snr, psi_deg, rho_deg, **kw):
        return np.ones(np.shape(snr))


@pytest.fixture(scope="module")
def inst():
    return Instrument.load("planck-hfi-857")


def _catalog(n, seed=0, elat_max=90.0):
    rng = np.random.default_rng(seed)
    lon = rng.uniform(0, 360, n)
    s = np.sin(np.radians(elat_max))
    lat = np.degrees(np.arcsin(rng.uniform(-s, s, n)))
    df = pd.DataFrame(
        {
            "name": [f"src{i:05d}" for i in range(n)],
            "class": np.where(rng.random(n) < 0.4, "galactic", "extragalactic"),
            **sky_columns(lon, lat),
            "s857_jy": rng.uniform(1, 60, n),
        }
    )
    df.attrs["sky"] = "synthetic"
    return df


def _model_p(x, rho, req=4.4):
    return (
        np.clip(x["snr"] / 100, 0, 1)
        * np.cos(np.radians(x["phase_deg"])) ** 2
        * (req / 4.4)
        / (1 + abs(rho))
    )


def test_weekly_sums_match_independent_groupby(inst):
    cat = _catalog(1500, seed=1)
    model = FakeModel(inst.hash())
    res = av.plan_weekly(cat, Ecliptic(), inst, model, rho_deg=1.0)
    x = res.crossings
    p = _model_p(x, 1.0)
    np.testing.assert_allclose(x["p_use"], p, rtol=1e-12)
    w = res.weekly
    assert list(w["week"]) == list(range(53))
    ref_total = p.groupby(x["week"]).sum().reindex(range(53), fill_value=0.0)
    np.testing.assert_allclose(w["total"], ref_total, rtol=1e-10, atol=1e-12)
    for cls in ("galactic", "extragalactic"):
        m = x["class"] == cls
        ref = p[m].groupby(x["week"][m]).sum().reindex(range(53), fill_value=0.0)
        np.testing.assert_allclose(w[cls], ref, rtol=1e-10, atol=1e-12)
    # phase bins partition each week
    np.testing.assert_allclose(w[av.PHASE_COLUMNS].sum(axis=1), w["total"], rtol=1e-10)
    b = (x["phase_deg"] >= 20) & (x["phase_deg"] < 30)
    ref_b = p[b].groupby(x["week"][b]).sum().reindex(range(53), fill_value=0.0)
    np.testing.assert_allclose(w["phase_20_30"], ref_b, rtol=1e-10, atol=1e-12)
    # the model received the actual step of every passage and the model's default requirement
    assert model.calls[-1]["req"] is None
    np.testing.assert_allclose(model.calls[-1]["step"], x["step_arcmin"])


def test_one_contribution_per_passage_two_per_year(inst):
    # With P_use = 1, each source contributes exactly one per sky coverage: 2 a year.
    cat = _catalog(800, seed=2, elat_max=70)
    # keep sources whose two crossing longitudes (lambda_s = lambda_p +- arccos(cos w0 /
    # cos beta)) are away from the year boundary, where one passage is split in two
    w0 = np.radians(85.0) + np.radians(32.05 / 60)
    beta = np.radians(cat["elat_deg"])
    dl = np.degrees(np.arccos(np.cos(w0) / np.cos(beta)))
    cross = np.stack([(cat["elon_deg"] + dl) % 360, (cat["elon_deg"] - dl) % 360], 1)
    safe = np.all((cross > 3) & (cross < 357), axis=1)
    cat = cat[safe].reset_index(drop=True)
    res = av.plan_weekly(cat, Ecliptic(), inst, OneModel(inst.hash()))
    assert res.summary["total"] == pytest.approx(2 * len(cat))
    assert len(res.crossings) == 2 * len(cat)
    n_gal = int((cat["class"] == "galactic").sum())
    assert res.summary["galactic"]["total"] == pytest.approx(2 * n_gal)
    assert res.summary["extragalactic"]["total"] == pytest.approx(2 * (len(cat) - n_gal))


def test_summary_shape_and_week_statistics(inst):
    cat = _catalog(600, seed=3)
    res = av.plan_weekly(cat, Sinusoidal(5, 2, 30), inst, FakeModel(inst.hash()))
    s = res.summary
    required = {
        "strategy",
        "instrument",
        "channel",
        "rho_deg",
        "requirement_arcmin",
        "total",
        "weekly_min",
        "weekly_max",
        "weekly_mean",
        "galactic",
        "extragalactic",
        "weeks_below_one",
        "sky",
    }
    assert set(s) == required  # provenance is separate
    assert s["instrument"] == "planck-hfi-857" and s["channel"] == "857 GHz"
    assert s["strategy"] == {"name": "sinusoidal", "params": Sinusoidal(5, 2, 30).params}
    assert s["requirement_arcmin"] == 4.4 and s["rho_deg"] == 0.0 and s["sky"] == "synthetic"
    w = res.weekly
    # 365.25 days: 52 complete weeks and a 1.25-day partial one
    assert w["complete"].sum() == 52 and w["days"].iloc[-1] == pytest.approx(1.25)
    full = w[w["complete"]]
    assert s["weekly_min"] == pytest.approx(full["total"].min())
    assert s["weekly_max"] == pytest.approx(full["total"].max())
    assert s["weekly_mean"] == pytest.approx(full["total"].mean())
    assert s["total"] == pytest.approx(w["total"].sum())
    assert s["weeks_below_one"] == int((full["total"] < 1).sum())
    assert s["galactic"]["total"] + s["extragalactic"]["total"] == pytest.approx(s["total"])
    prov = res.provenance
    assert prov["instrument"] == {"name": inst.name, "hash": inst.hash()}
    assert prov["usability_settings_hash"] == "fakesettings0001"
    assert prov["sky"] == "synthetic"
    json.dumps(s)  # JSON-serialisable


def test_requirement_and_rho_reach_the_model(inst):
    cat = _catalog(300, seed=4)
    model = FakeModel(inst.hash())
    a = av.plan_weekly(cat, Ecliptic(), inst, model, rho_deg=0.0)
    b = av.plan_weekly(cat, Ecliptic(), inst, model, rho_deg=-1.0, requirement_arcmin=3.3)
    assert model.calls[-1]["req"] == 3.3
    assert b.summary["requirement_arcmin"] == 3.3
    assert b.summary["total"] == pytest.approx(a.summary["total"] * 0.75 / 2)


def test_snr_min_drops_faint_sources(inst):
    cat = _catalog(500, seed=5)
    res = av.plan_weekly(cat, Ecliptic(), inst, FakeModel(inst.hash()), snr_min=100.0)
    assert (res.crossings["snr"] >= 100.0).all()
    n_bright = int((cat["s857_jy"] / inst.noise_jy >= 100).sum())
    assert res.provenance["settings"]["n_sources_used"] == n_bright < len(cat)


def test_galactic_spread_paper(inst):
    cat = _catalog(2000, seed=6)
    out = av.spread_galactic_paper(cat, seed=11)
    gal = (cat["class"] == "galactic").to_numpy()
    assert (np.abs(out.loc[gal, "glat_deg"]) <= 5.0).all()
    np.testing.assert_array_equal(
        np.floor(out.loc[gal, "glon_deg"] / 10), np.floor(cat.loc[gal, "glon_deg"] / 10)
    )
    # extragalactic rows untouched
    pd.testing.assert_frame_equal(out.loc[~gal, cat.columns], cat.loc[~gal])
    # uniform in sin(b): about half the sources within |b| < 2.5 deg
    frac = np.mean(np.abs(out.loc[gal, "glat_deg"]) < 2.5)
    assert 0.44 < frac < 0.56
    # new ecliptic coordinates consistent with the new galactic ones (|b| <= 5: not at the poles)
    assert (np.abs(out.loc[gal, "elat_deg"]) < 70).all()
    again = av.spread_galactic_paper(cat, seed=11)
    pd.testing.assert_frame_equal(out, again)
    other = av.spread_galactic_paper(cat, seed=12)
    assert not np.allclose(other.loc[gal, "glat_deg"], out.loc[gal, "glat_deg"])
    res = av.plan_weekly(cat, Ecliptic(), inst, FakeModel(inst.hash()), galactic_spread="paper")
    g = res.crossings[res.crossings["class"] == "galactic"]
    assert (np.abs(g["glat_deg"]) <= 5).all()
    with pytest.raises(InputError, match="galactic_spread"):
        av.plan_weekly(cat, Ecliptic(), inst, FakeModel(inst.hash()), galactic_spread="smear")


def test_model_for_another_instrument_refused(inst):
    with pytest.raises(InputError, match="instrument"):
        av.plan_weekly(_catalog(10), Ecliptic(), inst, FakeModel("0123456789abcdef"))


def test_catalogue_file_missing_columns(tmp_path, inst):
    f = tmp_path / "cat.parquet"
    _catalog(10).drop(columns=["s857_jy", "dec_deg"]).to_parquet(f)
    with pytest.raises(InputError) as e:
        av.plan_weekly(f, Ecliptic(), inst, FakeModel(inst.hash()))
    assert str(f) in str(e.value) and "s857_jy" in str(e.value) and "dec_deg" in str(e.value)
    with pytest.raises(InputError, match="not found"):
        av.plan_weekly(tmp_path / "none.parquet", Ecliptic(), inst, FakeModel(inst.hash()))


def test_write_outputs(tmp_path, inst):
    cat = _catalog(400, seed=7)
    res = av.plan_weekly(cat, Ecliptic(), inst, FakeModel(inst.hash()))
    paths = av.write_weekly_outputs(res, tmp_path / "out", report=False)
    w = pd.read_csv(paths["weekly"])
    np.testing.assert_allclose(w["total"], res.weekly["total"])
    assert {"week", "start_day", "galactic", "extragalactic", "total", "phase_80_90"} <= set(w)
    x = pd.read_parquet(paths["crossings"])
    for col in (
        "name",
        "class",
        "ring",
        "time_days",
        "week",
        "phase_deg",
        "cross_scan_arcmin",
        "step_arcmin",
        "snr",
        "p_use",
    ):
        assert col in x.columns
    assert len(x) == len(res.crossings)
    s = json.loads(paths["summary"].read_text())
    assert s["total"] == pytest.approx(res.summary["total"])
    assert list(s) == list(av.SUMMARY_KEYS)
    prov = json.loads(paths["provenance"].read_text())
    assert prov["instrument"]["hash"] == inst.hash() and prov["sky"] == "synthetic"
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "crossings.parquet",
        "provenance.json",
        "summary.json",
        "weekly.csv",
    ]


def test_write_outputs_with_report(tmp_path, inst):
    res = av.plan_weekly(_catalog(300, seed=8), Ecliptic(), inst, FakeModel(inst.hash()))
    paths = av.write_weekly_outputs(res, tmp_path)
    html = paths["report"].read_text()
    assert html.lower().startswith("<!doctype html") and "data:image/png;base64" in html


def test_failing_report_leaves_no_partial_output(tmp_path, inst, monkeypatch):
    from planner import report

    res = av.plan_weekly(_catalog(200, seed=9), Ecliptic(), inst, FakeModel(inst.hash()))

    def broken(result):
        raise RuntimeError("figure failed")

    monkeypatch.setattr(report, "render_weekly_report", broken)
    with pytest.raises(RuntimeError, match="figure failed"):
        av.write_weekly_outputs(res, tmp_path / "out")
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


@pytest.fixture(scope="module")
def quick_model(inst, tmp_path_factory):
    from planner import usability

    return usability.get_or_build(
        inst, usability.quick_settings(), cache_dir=tmp_path_factory.mktemp("usab")
    )


def test_passages_wider_than_the_model_simulated_are_counted_and_warned(inst, quick_model):
    # a 6-hour ring (or a drift rate given in the wrong unit) makes 15' steps: the model's
    # P_use there is extrapolated, which the plan said nowhere
    from planner.scanning import Ecliptic

    cat = _catalog(400, seed=9)
    nominal = av.plan_weekly(cat, Ecliptic(), inst, quick_model, rho_deg=0.0)
    st = nominal.provenance["settings"]
    assert st["n_passages_beyond_simulated_gap"] == 0 and av.beyond_gap_warning(nominal) is None
    widest = st["widest_simulated_gap_arcmin"]
    assert widest == pytest.approx(quick_model.widest_gap_ratio * quick_model.step_arcmin)
    with pytest.warns(av.ModelRangeWarning, match="scan gap wider"):  # (Python too)
        long = av.plan_weekly(cat, Ecliptic(ring_hours=6.0), inst, quick_model, rho_deg=0.0)
    x = long.crossings
    gap = x["step_arcmin"].to_numpy() * np.abs(np.cos(np.radians(x["phase_deg"].to_numpy())))
    n = int(np.count_nonzero(gap > widest * (1 + 1e-9)))
    assert n > 0.5 * len(x)  # most of them: the step is 6 x 2.46'
    assert long.provenance["settings"]["n_passages_beyond_simulated_gap"] == n
    assert f"{n:,} of {len(x):,} passages" in av.beyond_gap_warning(long)


def test_passages_brighter_than_the_top_snr_are_counted_and_warned(inst, quick_model):
    # above the model's top SNR node P_use is held at its value there (a lower bound):
    # the plan counts those passages and says so, in Python as on the command line
    import warnings

    cat = _catalog(400, seed=9)
    plain = av.plan_weekly(cat, "ecliptic", inst, quick_model, rho_deg=0.0)
    x = plain.crossings
    st = plain.provenance["settings"]
    top = float(quick_model.snr[-1])
    assert st["top_simulated_snr"] == top
    assert st["n_passages_above_top_snr"] == int((x["snr"] > top).sum())
    # a model whose top node is lower: the passages above it are counted
    snr = x["snr"].to_numpy()
    assert (snr > 160.0).sum() > 0
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        res = av.plan_weekly(cat, "ecliptic", inst, _CutTop(quick_model, 160.0), rho_deg=0.0)
    n = int((snr > 160.0).sum())
    assert res.provenance["settings"]["n_passages_above_top_snr"] == n
    text = av.above_top_snr_warning(res)
    assert f"{n:,} of {len(x):,} passages are brighter" in text and "(160)" in text
    assert [str(w.message) for w in seen if w.category is av.ModelRangeWarning] == [text]
    n_plain = int((x["snr"] > top).sum())
    assert (av.above_top_snr_warning(plain) is None) == (n_plain == 0)


class _CutTop:
    """A usability model that reports a lower top SNR node (the P_use it gives is the
    wrapped model's: only the range check is under test)."""

    def __init__(self, model, top):
        self._m, self.snr = model, np.asarray(model.snr)[np.asarray(model.snr) <= top]

    def __getattr__(self, name):
        return getattr(self._m, name)

    def __call__(self, *a, **k):
        return self._m(*a, **k)


def test_real_usability_model_end_to_end(inst, quick_model):
    cat = _catalog(2000, seed=9)
    res = av.plan_weekly(cat, Sinusoidal(10, 4, 0), inst, quick_model, rho_deg=1.0)
    x = res.crossings
    # the weekly sum is the model evaluated once per passage, with its actual step
    p = quick_model(
        x["snr"].to_numpy(),
        x["phase_deg"].to_numpy(),
        1.0,
        step_arcmin=x["step_arcmin"].to_numpy(),
    )
    np.testing.assert_allclose(x["p_use"], p)
    assert res.summary["total"] == pytest.approx(p.sum())
    assert 0 < res.summary["total"] < len(x)
    assert res.summary["requirement_arcmin"] == quick_model.requirement_arcmin
    assert res.provenance["usability_settings_hash"] == quick_model.settings_hash
    assert res.provenance["usability_code_version"] == sim_code_version()
    # a tighter requirement cannot give more usable calibrators
    tight = av.plan_weekly(
        cat, Sinusoidal(10, 4, 0), inst, quick_model, rho_deg=1.0, requirement_arcmin=3.0
    )
    assert tight.summary["total"] <= res.summary["total"] + 1e-9


def test_real_model_for_another_instrument_refused(quick_model):
    other = Instrument.load("planck-hfi-2003-nominal")
    with pytest.raises(InputError, match="instrument"):
        av.plan_weekly(_catalog(10), Ecliptic(), other, quick_model)


def test_sinusoidal_zero_amplitude_plan_equals_ecliptic_plan(inst):
    cat = _catalog(1500, seed=10)
    model = FakeModel(inst.hash())
    e = av.plan_weekly(cat, Ecliptic(), inst, model, rho_deg=0.5)
    s = av.plan_weekly(cat, Sinusoidal(0.0, 2, 45), inst, model, rho_deg=0.5)
    pd.testing.assert_frame_equal(e.weekly, s.weekly)
    pd.testing.assert_frame_equal(e.crossings, s.crossings)
    for key in ("total", "weekly_min", "weekly_max", "weekly_mean", "galactic", "extragalactic"):
        assert e.summary[key] == s.summary[key]


class TwoHour:
    """Repoints every two hours with hourly rings: pairs of rings with the same spin axis."""

    def spin_axis(self, t):
        t = np.floor(np.asarray(t, float) * 12.0) / 12.0
        lon = np.radians(0.9856 * t)
        return np.stack([np.cos(lon), np.sin(lon), np.zeros_like(lon)], -1)


def test_pairs_whose_spin_axes_coincide_are_planned_as_gapless(tmp_path):
    from planner.scanning import PythonStrategy
    from tests.fakes import random_calibrators
    from tests.planner.test_usability import _model

    inst = Instrument.load("planck-hfi-857")
    model = _model([5.0, 50.0, 100.0, 200.0, 400.0], [-1.0, 0.0, 1.0], [3.0, 4.4, 6.0])
    model.instrument_hash = inst.hash()
    cat = random_calibrators(3000, seed=11)
    res = av.plan_weekly(cat, PythonStrategy(TwoHour), inst, model, mission_days=20.0)
    x = res.crossings
    still = x["step_arcmin"].to_numpy() == 0.0
    assert still.any() and (~still).any()
    # each such passage gets the model's value for no gap: the value where two scans cross
    snr = x["snr"].to_numpy()[still]
    np.testing.assert_allclose(x["p_use"].to_numpy()[still], model(snr, 90.0, 0.0), atol=1e-12)


def test_a_roll_of_minus_zero_is_zero_and_days_are_rounded():
    import math

    from tests.fakes import random_calibrators
    from tests.planner.test_usability import _model

    inst = Instrument.load("planck-hfi-857")
    model = _model([5.0, 50.0, 100.0, 200.0, 400.0], [-1.0, 0.0, 1.0], [3.0, 4.4, 6.0])
    model.instrument_hash = inst.hash()
    res = av.plan_weekly(random_calibrators(200, seed=2), Ecliptic(), inst, model,
                         rho_deg=-0.0, mission_days=7.1)  # fmt: skip
    assert math.copysign(1.0, res.summary["rho_deg"]) == 1.0  # "rho = 0", never "-0"
    assert res.weekly["days"].tolist() == [7.0, 0.1]


def test_a_frame_is_read_as_a_file_is_and_left_unchanged(inst):
    # a notebook's frame: capitalised classes, a few rows without flux, an astropy Table
    from astropy.table import Table

    cat = _catalog(600, seed=8)
    cat.loc[[3, 10, 11], "s857_jy"] = np.nan  # no flux: skipped
    edited = cat.copy()
    edited["class"] = edited["class"].str.capitalize()
    before = edited.copy()
    model = FakeModel(inst.hash())
    ref = av.plan_weekly(cat, Ecliptic(), inst, model, mission_days=60.0)
    got = av.plan_weekly(edited, Ecliptic(), inst, model, mission_days=60.0)
    pd.testing.assert_frame_equal(edited, before)  # the caller's frame is not changed
    assert got.summary["galactic"] == ref.summary["galactic"]
    assert got.summary["galactic"]["total"] > 0
    # source_index points at the rows of the catalogue given (flux-less rows included)
    x = got.crossings
    assert (cat["name"].to_numpy()[x["source_index"].to_numpy()] == x["name"].to_numpy()).all()
    tab = av.plan_weekly(Table.from_pandas(cat), Ecliptic(), inst, model, mission_days=60.0)
    assert tab.summary["total"] == ref.summary["total"]
    bad = cat.copy()
    bad.loc[4, "class"] = "star"
    with pytest.raises(InputError, match="catalogue DataFrame: row 5, column class: 'star'"):
        av.plan_weekly(bad, Ecliptic(), inst, model, mission_days=60.0)


def test_crossings_and_sweeps_take_names(inst, tmp_path):
    from planner import crossings as cx
    from planner import sweep

    cat = _catalog(300, seed=9)
    by_name = cx.compute_crossings(cat, "ecliptic", "planck-hfi-857", mission_days=30.0)
    by_obj = cx.compute_crossings(cat, Ecliptic(), inst, mission_days=30.0)
    pd.testing.assert_frame_equal(by_name, by_obj)
    res = sweep.run_sweep(cat, ["ecliptic"], inst, FakeModel(inst.hash()), rho_deg_list=[0.0],
                          requirement_list=[4.4], out_dir=tmp_path / "s",
                          scheduler="synchronous", mission_days=30.0)  # fmt: skip
    assert len(res.table) == 1 and res.table["strategy"].iloc[0] == "ecliptic"


@pytest.mark.parametrize("fmt", ["fits", "vot", "csv"])
def test_a_synthetic_catalogue_read_with_table_read_stays_synthetic(
    inst, quick_model, tmp_path, fmt
):
    # the label rides in the file's own marks (FITS keywords, the VOTable description):
    # an astropy Table read from the file, passed to plan_weekly, keeps it
    import warnings

    from astropy.table import Table

    from catalog.export import write_catalog

    paths = write_catalog(
        _catalog(200, seed=4), tmp_path / "cat", provenance={"sky": "synthetic"}, formats=(fmt,)
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # (astropy's unit notes on reading)
        kw = {"format": "ascii.csv", "comment": "#"} if fmt == "csv" else {}
        table = Table.read(paths[fmt], **kw)
    res = av.plan_weekly(table, "ecliptic", inst, quick_model, mission_days=14.0)
    assert res.summary["sky"] == "synthetic" and "SYNTHETIC SKY" in res.provenance["label"]
    out = av.write_weekly_outputs(res, tmp_path / "plan")
    assert "SYNTHETIC SKY" in out["report"].read_text()
