"""Tests of the two-ring Monte Carlo (planner.simulation) and ``pointcal simulate``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from catalog.errors import InputError
from planner.instrument import Instrument
from planner.simulation import SimulationSettings, run_simulation
from planner.usability import UsabilityModel

ARCMIN = np.pi / (180 * 60)


@pytest.fixture(scope="module")
def inst():
    return Instrument.load("planck-hfi-857")


def small(**kw):
    base = dict(
        snr=(50.0, 400.0),
        rho_deg=(-1.0, 0.0, 1.0),
        phase_bin_deg=10.0,
        n_positions=6,
        max_repointings=12,
        realisations=20,
        seed=7,
    )
    base.update(kw)
    return SimulationSettings(**base)


def exact(**kw):
    """Noise-free, error-free settings (only the geometry and the estimator remain)."""
    return small(noise_free=True, spin_axis_err_arcsec=0.0, phase_err_arcmin=0.0, **kw)


# -- validation ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kw, name",
    [
        ({"snr": (50.0, 0.0)}, "snr"),
        ({"snr": (-3.0,)}, "snr"),
        ({"rho_deg": (90.0,)}, "rho_deg"),
        ({"rho_deg": (-95.0,)}, "rho_deg"),
        ({"realisations": 0}, "realisations"),
        ({"criterion": "both"}, "criterion"),
        ({"search": "widest"}, "search"),
        ({"decision": "oracle"}, "decision"),
        ({"s12": "approx"}, "s12"),
        ({"phase_bin_deg": 7.0}, "phase_bin_deg"),
        ({"n_positions": 0}, "n_positions"),
        ({"gap_ext_ratios": (0.9, 1.2)}, "gap_ext_ratios"),
        ({"gap_ext_ratios": (1.3, 1.2)}, "gap_ext_ratios"),
    ],
)
def test_bad_settings_name_the_parameter(kw, name):
    with pytest.raises(InputError, match=name):
        SimulationSettings(**kw)


def test_defaults_follow_issue_3():
    s = SimulationSettings()
    # the SNR axis runs from the detection limit, geometric, through the reported values:
    # ten nodes per octave to 400, then three to 25,600 (the bright end)
    snr = np.asarray(s.snr)
    assert snr[0] == s.detect_sigma == 5.0 and snr[-1] == 25600.0
    dense = snr[1 : int(np.flatnonzero(snr == 400.0)[0]) + 1]
    np.testing.assert_allclose(np.diff(np.log2(dense)), 0.1, atol=1e-3)
    np.testing.assert_allclose(np.diff(np.log2(snr[snr >= 400.0])), 1 / 3, atol=1e-3)
    assert set(s.report_snr) <= set(s.snr) and s.report_snr == (50.0, 100.0, 200.0, 400.0)
    assert s.rho_deg[0] == -4.0 and s.rho_deg[-1] == 4.0 and len(s.rho_deg) == 17
    assert s.phase_deg[0] == 1.0 and s.phase_deg[-1] == 89.0 and len(s.phase_deg) == 45
    assert (s.max_repointings, s.realisations) == (24, 32)
    assert (s.spin_axis_err_arcsec, s.phase_err_arcmin, s.requirement_arcmin) == (1.0, 20.0, 4.4)
    assert 10 <= s.n_positions <= 20


def test_hash_depends_on_settings_and_instrument(inst):
    s = small()
    other = Instrument.load("planck-hfi-2003-nominal")
    assert len(s.hash(inst)) == 16
    assert s.hash(inst) == small().hash(inst)
    assert s.hash(inst) != small(seed=8).hash(inst)
    assert s.hash(inst) != s.hash(other)
    assert SimulationSettings.from_dict(s.to_dict()) == s
    assert s.hash(inst) != small(gap_ext_ratios=()).hash(inst)
    assert SimulationSettings.from_dict(small(gap_ext_ratios=()).to_dict()).gap_ext_ratios == ()


# -- noise-free limit ----------------------------------------------------------------------
@pytest.mark.parametrize("criterion", ["paper", "signed"])
@pytest.mark.parametrize("decision", ["truth", "amplitudes"])
def test_noise_free_estimates_are_exact(inst, criterion, decision):
    res = run_simulation(
        inst, exact(criterion=criterion, decision=decision, snr=(400.0,), rho_deg=(-0.5, 0.5, 1.5))
    )
    assert res.n_usable.sum() > 0
    used = res.n_usable > 0
    # amplitudes are stored as float32 (rel. 6e-8): the residual is ~1e-6 arcmin, not 0
    assert np.nanmax(np.abs(res.roll_rms_arcmin[used])) < 1e-4  # arcmin
    assert np.nanmax(np.abs(res.cross_rms_arcsec[used])) < 1e-2  # arcsec
    # with no error every usable sample is within any requirement
    np.testing.assert_allclose(res.p_use[..., 0].transpose(0, 2, 1), res.area_frac, atol=1e-12)


def test_noise_free_paper_area_matches_geometry(inst):
    """Independent first-order geometry: a usable pair exists iff the scans can clear the
    row on both sides within max_repointings (all detections pass at this SNR)."""
    st = exact(
        criterion="paper",
        search="any",
        gap_origin="row",
        decision="truth",
        snr=(1e6,),
        rho_deg=(-1.0, 0.0, 2.0),
    )
    res = run_simulation(inst, st)
    P, M = st.n_positions, st.max_repointings
    t = (np.arange(P) + 0.5) / P
    for j, rho in enumerate(st.rho_deg):
        y = inst.cross_scan_rad(np.radians(rho))
        lo, hi = y.mean() - y.min(), y.max() - y.mean()
        g = st.resolved_step_arcmin(inst) * ARCMIN * np.cos(np.radians(st.phase_deg))
        # scan 1+m is (1 - t + m) g below the row centre; scan -n is (t + n) g above
        m_min = np.maximum(0, np.floor(lo / g[None, :] - (1 - t[:, None])) + 1)
        n_min = np.maximum(0, np.floor(hi / g[None, :] - t[:, None]) + 1)
        expect = ((m_min + n_min + 1) <= M).mean(axis=0)
        np.testing.assert_allclose(res.area_frac[0, j], expect, atol=1.0 / P + 1e-9)
        assert np.abs(res.area_frac[0, j] - expect).mean() < 0.02


def test_amplitude_decision_equals_truth_without_noise(inst):
    """Criterion (ii) judged from amplitude ratios (no knowledge of rho) is exact when the
    amplitudes and S12 are."""
    kw = dict(criterion="paper", snr=(1e6,), rho_deg=(-1.5, 0.0, 2.5))
    t = run_simulation(inst, exact(decision="truth", **kw))
    a = run_simulation(inst, exact(decision="amplitudes", **kw))
    np.testing.assert_array_equal(a.area_frac, t.area_frac)
    np.testing.assert_array_equal(a.repointings_mean, t.repointings_mean)


def test_paper_s12_formula_fails_at_high_phase_only(inst):
    st = exact(criterion="paper", search="any", gap_origin="row", decision="truth", s12="paper")
    res = run_simulation(inst, st)
    mae = res.roll_mae_arcmin[1, 1]  # SNR 400, rho 0, per phase
    assert mae[0] < 0.05 * mae[-1]  # phase 5 deg: close to exact; 85 deg: in-scan part
    assert mae[-1] > 1.0


def test_phase_error_grows_with_phase(inst):
    st = small(noise_free=True, spin_axis_err_arcsec=0.0, phase_err_arcmin=20.0, rho_deg=(2.0,))
    res = run_simulation(inst, st)
    mae = res.roll_mae_arcmin[1, 0]
    assert np.nanmean(mae[-3:]) > 3 * np.nanmean(mae[:3])


# -- invariants ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def paper_any(inst):
    return run_simulation(inst, small(criterion="paper", search="any", decision="truth"))


def test_area_in_range_and_monotone_in_snr(paper_any):
    a = paper_any.area_percent()
    assert np.all((a >= 0) & (a <= 100))
    assert np.all((paper_any.area_frac >= 0) & (paper_any.area_frac <= 1))
    assert np.all(np.diff(paper_any.area_frac, axis=0) >= 0)  # common random numbers


def test_p_use_bounded_by_area_and_monotone_in_requirement(paper_any):
    p = paper_any.p_use  # (snr, phase, rho, q)
    assert np.all(np.diff(p, axis=-1) >= -1e-12)
    assert np.all(p <= paper_any.area_frac.transpose(0, 2, 1)[..., None] + 1e-12)


def test_phase_weights_are_the_gap_width(paper_any):
    w = np.cos(np.radians(paper_any.phase_deg))
    # exact gap = first order + O(step^2 cot(omega)): 3e-4 relative at 85 deg phase
    np.testing.assert_allclose(paper_any.phase_weight, w / w.sum(), rtol=1e-3)


def test_symmetric_search_never_beats_any_without_noise(inst):
    a = run_simulation(inst, exact(criterion="paper", decision="truth", search="any"))
    s = run_simulation(inst, exact(criterion="paper", decision="truth", search="symmetric"))
    assert np.all(s.area_frac <= a.area_frac + 1e-12)
    assert s.area_frac.sum() < a.area_frac.sum()


def test_signed_area_at_least_paper(inst):
    p = run_simulation(inst, small(criterion="paper", decision="truth"))
    s = run_simulation(inst, small(criterion="signed", decision="truth"))
    assert np.all(s.area_frac >= p.area_frac - 1e-12)


def test_fixed_search_uses_one_separation_per_phase(inst):
    res = run_simulation(inst, small(criterion="paper", decision="truth", search="fixed"))
    best = res.separation_area_frac.max(axis=-1)
    np.testing.assert_allclose(res.area_frac, best, atol=1e-12)


def test_deterministic_with_seed(inst):
    a = run_simulation(inst, small(realisations=8))
    b = run_simulation(inst, small(realisations=8))
    c = run_simulation(inst, small(realisations=8, seed=99))
    np.testing.assert_array_equal(a.p_use, b.p_use)
    np.testing.assert_array_equal(a.roll_rms_arcmin, b.roll_rms_arcmin)
    assert not np.array_equal(a.sums["roll_sq"], c.sums["roll_sq"])


def test_headline_shape_and_edge_bias(paper_any):
    h = paper_any.headline()
    assert len(h["area_percent"]) == 2 * 3
    row = h["area_percent"][0]
    assert set(row) >= {"snr", "rho_deg", "percent", "criterion", "decision"}
    assert set(h["roll_error_arcmin"][0]) >= {"snr", "rho_deg", "mean"}
    assert {"edge_cells_bias_arcmin", "core_cells_bias_arcmin"} <= set(h["edge_bias"])
    json.dumps(h)


# -- CLI -----------------------------------------------------------------------------------
def _run(argv, capsys):
    from planner.cli import main

    rc = main(argv)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def test_cli_writes_outputs_and_json(tmp_path, capsys):
    out = tmp_path / "sim"
    argv = ["simulate", "--instrument", "planck-hfi-857", "--out", str(out), "--snr", "100",
            "--rho", "-1,0,2", "--realisations", "5", "--positions", "4",
            "--max-repointings", "10", "--criterion", "paper", "--json"]  # fmt: skip
    rc, stdout, _ = _run(argv, capsys)
    assert rc == 0
    head = json.loads(stdout)
    assert [r["rho_deg"] for r in head["area_percent"]] == [-1.0, 0.0, 2.0]
    assert all(r["criterion"] == "paper" for r in head["area_percent"])
    for name in ("usability.npz", "area.csv", "errors.csv", "settings.json",
                 "sim_area_vs_rho.png", "sim_contour.png", "sim_roll_error.png",
                 "sim_cross_scan_error.png"):  # fmt: skip
        assert (out / name).is_file(), name
    area = pd.read_csv(out / "area.csv")
    assert len(area) == 3 and area["area_percent"].between(0, 100).all()
    settings = json.loads((out / "settings.json").read_text())
    assert settings["realisations"] == 5 and settings["criterion"] == "paper"


def test_cli_simulate_caches_the_model_for_the_planner(tmp_path, capsys, monkeypatch):
    from planner import usability

    monkeypatch.setenv("POINTCAL_CACHE_DIR", str(tmp_path / "cache"))
    out = tmp_path / "sim"
    argv = ["simulate", "--out", str(out), "--snr", "100", "--rho", "0,1",
            "--realisations", "3", "--positions", "4", "--max-repointings", "6"]  # fmt: skip
    rc, _, err = _run(argv, capsys)
    assert rc == 0
    st = SimulationSettings(
        snr=(100.0,), rho_deg=(0.0, 1.0), realisations=3, n_positions=4, max_repointings=6
    )
    inst = Instrument.load("planck-hfi-857")
    cached = usability.cached_model(inst, st)
    assert cached is not None and "cached for the planner in" in err
    written = UsabilityModel.load(out / "usability.npz")
    np.testing.assert_array_equal(cached.grid, written.grid)
    assert cached.settings_hash == written.settings_hash == st.hash(inst)

    # the planner finds it: no second simulation
    def boom(*a, **k):
        raise AssertionError("simulated again")

    monkeypatch.setattr("planner.simulation.run_simulation", boom)
    assert usability.get_or_build(inst, st).settings_hash == st.hash(inst)


def test_store_model_refuses_a_model_of_other_settings(tmp_path):
    from planner import usability

    inst = Instrument.load("planck-hfi-857")
    st = SimulationSettings(snr=(100.0,), rho_deg=(0.0,), realisations=2, n_positions=2)
    model = UsabilityModel.from_result(run_simulation(inst, st.replace(max_repointings=4)))
    with pytest.raises(InputError, match="not simulated with these settings"):
        usability.store_model(model, inst, st, tmp_path)
    assert not list(tmp_path.iterdir())
    path = usability.store_model(model, inst, st.replace(max_repointings=4), tmp_path)
    assert usability.cached_model(inst, st.replace(max_repointings=4), tmp_path) is not None
    assert path.parent == tmp_path


@pytest.mark.parametrize(
    "extra, word",
    [
        (["--snr", "0"], "snr"),
        (["--snr", "abc"], "--snr"),
        (["--rho", "90"], "rho"),
        (["--realisations", "0"], "realisations"),
        (["--criterion", "both"], "criterion"),
        (["--instrument", "no-such-instrument"], "no-such-instrument"),
    ],
)
def test_cli_bad_input(tmp_path, capsys, extra, word):
    out = tmp_path / "sim"
    rc, stdout, err = _run(["simulate", "--out", str(out), "--realisations", "2"] + extra, capsys)
    assert rc != 0
    assert word in err
    assert "Traceback" not in err and stdout == ""
    assert not (out / "usability.npz").exists()


def test_wide_gap_extension(inst):
    # The wide-gap table (one extra run at the step max(ratio) x s0, at the phases where the
    # gap is each ratio x s0) has one column per ratio; P_use falls as the gap widens (the
    # bracketing scans are farther from the source), and the nominal table is unchanged.
    st = small(phase_bin_deg=90.0, gap_ext_ratios=(1.2, 1.6))
    res = run_simulation(inst, st)
    assert res.gap_ext_ratio.tolist() == [1.2, 1.6]
    assert res.p_use_ext.shape == (2, 2, 3, len(st.requirement_axis_arcmin))
    q = int(np.argmin(np.abs(res.requirement_axis_arcmin - 4.4)))
    p12, p16 = res.p_use_ext[..., 0, :, q], res.p_use_ext[..., 1, :, q]
    assert np.all(p16 <= p12 + 0.05) and p16.sum() < p12.sum() - 0.5
    no_ext = run_simulation(inst, st.replace(gap_ext_ratios=()))
    assert no_ext.p_use_ext is None and no_ext.gap_ext_ratio.size == 0
    np.testing.assert_array_equal(no_ext.p_use, res.p_use)


def test_progress_counts_every_cell_once(inst):
    calls = []
    st = small(snr=(100.0,), rho_deg=(0.0, 1.0), realisations=4)
    run_simulation(inst, st, progress=lambda done, total: calls.append((done, total)))
    # nominal grid + wide-gap extension: 2 x (1 SNR x 2 rolls) cells, one call each
    assert calls == [(1, 4), (2, 4), (3, 4), (4, 4)]
    calls.clear()
    run_simulation(inst, st.replace(gap_ext_ratios=()), progress=lambda d, t: calls.append((d, t)))
    assert calls == [(1, 2), (2, 2)]


# -- the 2003 area readings, the faint end, the headline table --------------------------
def test_paper_reading_reproduces_the_2003_area_table():
    """The published area at rho = 0 (a fact of the study, not our output) is met within
    3 points by the paper criterion's reading on the study's focal plane."""
    from catalog.published import load_published

    pub = load_published()["area"]
    st = SimulationSettings(
        snr=tuple(pub["snr"]), rho_deg=(0.0,), criterion="paper", realisations=100
    )
    assert (st.search, st.gap_origin, st.area_weighting) == ("symmetric", "pair", "strip")
    res = run_simulation(Instrument.load("planck-hfi-2003-nominal"), st)
    got = res.area_percent()[:, 0]
    assert np.all(np.abs(got - np.asarray(pub["percent"])) < 3.0), got
    # the same runs normalised by the real area between the scans are far above it
    assert np.all(res.area_percent("gap")[:, 0] > np.asarray(pub["percent"]) + 15)


def test_area_weightings_are_the_gap_geometry(inst):
    res = run_simulation(inst, small(criterion="paper", search="any", gap_origin="row"))
    cos = np.cos(np.radians(res.phase_deg))
    # gap: real area between the scans (first order: step cos psi), normalised
    np.testing.assert_allclose(res.area_weights("gap"), cos / cos.sum(), rtol=1e-3)
    np.testing.assert_allclose(res.area_weights("bins"), 1.0 / cos.size)
    # strip: the same areas over a band one step wide: sum = mean(cos psi)
    np.testing.assert_allclose(res.area_weights("strip"), cos / cos.size, rtol=1e-3)
    a_gap, a_strip = res.area_percent("gap"), res.area_percent("strip")
    assert np.all(a_strip <= a_gap + 1e-9)
    with pytest.raises(InputError, match="area_weighting"):
        res.area_percent("sky")


def test_criterion_implies_its_reading_unless_given():
    p = SimulationSettings(criterion="paper")
    assert (p.search, p.gap_origin, p.area_weighting) == ("symmetric", "pair", "strip")
    s = p.replace(criterion="signed")
    assert (s.search, s.gap_origin, s.area_weighting) == ("any", "row", "gap")
    q = SimulationSettings(criterion="paper", search="any", area_weighting="gap")
    assert (q.search, q.gap_origin, q.area_weighting) == ("any", "pair", "gap")
    with pytest.raises(InputError, match="gap_origin"):
        SimulationSettings(gap_origin="frp")


def test_default_snr_grid_resolves_the_faint_end(inst):
    """A reduced run of the default SNR axis (fewer rolls, phases, positions and
    realisations): the phase-averaged P_use changes by less than 0.05 between adjacent
    nodes, and the nodes below SNR 50 are simulated (some of them usable)."""
    st = SimulationSettings(
        rho_deg=(-2.0, 0.0, 2.0),
        phase_bin_deg=6.0,
        n_positions=8,
        realisations=24,
        gap_ext_ratios=(),
    )
    assert st.snr == SimulationSettings().snr
    res = run_simulation(inst, st)
    q = int(np.argmin(np.abs(res.requirement_axis_arcmin - 4.4)))
    avg = np.einsum("sfr,f->sr", res.p_use[..., q], res.phase_weight)  # (snr, rho)
    assert np.abs(np.diff(avg, axis=0)).max() < 0.05
    faint = res.snr < 50
    assert faint.sum() >= 20 and avg[faint, 1].max() > 0.5  # rho 0: usable below SNR 50
    assert avg[0].max() == 0.0  # at the detection limit nothing passes


def test_default_snr_grid_resolves_the_bright_end(inst):
    """Above SNR 400 the default grid has three nodes per octave up to 25,600: P_use still
    rises there at large roll (|rho| >= 3 deg), and interpolating it linearly in log SNR
    between the nodes is within 0.015 of a simulation at the midpoints (reduced run).
    One node per octave would not be (0.026 on the same run)."""
    from planner.simulation import SNR_DENSE_TOP, SNR_TOP

    g = np.asarray(SimulationSettings().snr)
    nodes = g[g >= SNR_DENSE_TOP]
    assert nodes[0] == SNR_DENSE_TOP == 400.0 and nodes[-1] == SNR_TOP == 25600.0
    assert np.allclose(np.diff(np.log2(nodes)), 1.0 / 3.0)
    mids = np.sqrt(nodes[1:] * nodes[:-1])
    st = SimulationSettings(
        snr=tuple(np.sort(np.concatenate([nodes, mids]))),
        rho_deg=(-4.0, -3.0, 3.0, 4.0),
        phase_bin_deg=6.0,
        n_positions=8,
        realisations=16,
        gap_ext_ratios=(),
    )
    res = run_simulation(inst, st)
    q = int(np.argmin(np.abs(res.requirement_axis_arcmin - 4.4)))
    avg = np.einsum("sfr,f->sr", res.p_use[..., q], res.phase_weight)
    at_nodes, at_mids = avg[0::2], avg[1::2]
    assert np.abs(0.5 * (at_nodes[1:] + at_nodes[:-1]) - at_mids).max() < 0.015
    # the reason for the nodes: at rho = -4 deg P_use is far from its SNR-400 value
    assert at_nodes[-1, 0] - at_nodes[0, 0] > 0.5


def test_headline_reports_the_report_snrs_only(inst):
    res = run_simulation(inst, small(snr=(40.0, 50.0, 60.0)))
    h = res.headline()
    assert {r["snr"] for r in h["area_percent"]} == {50.0}
    assert {r["snr"] for r in h["roll_error_arcmin"]} == {50.0}
    assert np.isnan(res.separation_area_frac[0]).all()  # contour only where reported
    assert np.isfinite(res.separation_area_frac[1]).all()


def test_cli_prints_the_headline_table(tmp_path, capsys):
    out = tmp_path / "sim"
    argv = ["simulate", "--out", str(out), "--snr", "50,100", "--rho", "-1,0",
            "--realisations", "4", "--positions", "4", "--max-repointings", "8"]  # fmt: skip
    rc, stdout, err = _run(argv, capsys)
    assert rc == 0
    area = pd.read_csv(out / "area.csv")
    assert "SNR 50" in stdout and "SNR 100" in stdout and "rho (deg)" in stdout
    for r in area.itertuples():
        assert f"{r.area_percent:.1f} /" in stdout
    assert "simulating" in err and "wrote" in err


def test_threads_over_rolls_give_the_same_result(inst):
    st = small(rho_deg=(-1.0, 0.0, 1.0, 2.0))
    one = run_simulation(inst, st, workers=1)
    two = run_simulation(inst, st, workers=2)
    for name in ("area_frac", "p_use", "n_usable", "separation_area_frac"):
        np.testing.assert_array_equal(getattr(one, name), getattr(two, name))
    for k in one.sums:
        np.testing.assert_array_equal(one.sums[k], two.sums[k])
    with pytest.raises(InputError, match="workers"):
        run_simulation(inst, st, workers=0)


def test_contour_map_labels_its_separation_axis(inst, tmp_path, monkeypatch):
    # the label went on the panel of SNR node 0, which the default grid does not report
    import matplotlib.pyplot as plt

    from planner.simulation_outputs import write_plots

    res = run_simulation(inst, small(snr=(5.0, 50.0, 400.0), realisations=4, n_positions=3))
    assert 0 not in res.report_index()
    figs, close = [], plt.close

    def keep(fig=None):
        figs.append(fig)
        return close(fig)

    monkeypatch.setattr(plt, "close", keep)
    paths = write_plots(res, tmp_path)
    contour = figs[list(paths).index("contour")]
    assert contour.axes[0].get_ylabel() == "spin-axis separation (arcmin)"


def test_a_default_requirement_off_the_requirement_axis_is_refused():
    # the model would tabulate P_use on 0.1-15' and refuse its own default when planning
    for q in (0.01, 20.0):
        with pytest.raises(InputError, match=r"requirement_arcmin: .* outside the requirement"):
            small(requirement_arcmin=q)


def test_p_use_percent_interpolates_and_never_exceeds_the_area(inst):
    res = run_simulation(inst, small(criterion="paper", gap_ext_ratios=()))
    # "usable AND within the requirement" is a part of "usable", weighted alike
    assert np.all(res.p_use_percent() <= res.area_percent() + 1e-9)
    ax = res.requirement_axis_arcmin
    lo, hi = res.p_use_percent(float(ax[30])), res.p_use_percent(float(ax[31]))
    mid = res.p_use_percent(0.5 * (float(ax[30]) + float(ax[31])))
    np.testing.assert_allclose(mid, 0.5 * (lo + hi), rtol=1e-12, atol=1e-12)
    with pytest.raises(InputError, match="outside the simulated requirement axis"):
        res.p_use_percent(100.0)


def test_one_repointing_simulates_and_writes_its_outputs(inst, tmp_path):
    # (the contour map needs two separations: it is left out, its data is in the CSV)
    res = run_simulation(inst, small(max_repointings=1, snr=(400.0,), rho_deg=(0.0,)))
    from planner.simulation import write_outputs
    from planner.usability import UsabilityModel

    paths = write_outputs(res, UsabilityModel.from_result(res), tmp_path / "sim")
    names = {Path(p).name for p in paths.values()}
    assert "usability.npz" in names and "separation.csv" in names
    assert "sim_contour.png" not in names and "sim_area_vs_rho.png" in names


def test_settings_convert_error_quantities_and_refuse_bad_numbers(inst):
    import astropy.units as u

    # the knowledge errors in another unit of angle: the same settings (same hash) as the
    # plain numbers in the units their names carry
    q = small(phase_err_arcmin=(1 / 3) * u.deg, spin_axis_err_arcsec=(1 / 60) * u.arcmin)
    plain = small(phase_err_arcmin=20.0, spin_axis_err_arcsec=1.0)
    assert q.phase_err_arcmin == pytest.approx(20.0) and q.spin_axis_err_arcsec == pytest.approx(
        1.0
    )
    assert small(phase_err_arcmin=20 * u.arcmin).hash(inst) == plain.hash(inst)
    for kw, name in ((dict(seed="x"), "seed"), (dict(seed=-1), "seed"),
                     (dict(detect_sigma="5"), "detect_sigma"),
                     (dict(realisations="10"), "realisations"),
                     (dict(phase_err_arcmin=1 * u.s), "phase_err_arcmin")):  # fmt: skip
        with pytest.raises(InputError, match=name):
            small(**kw)


def test_cli_requirement_off_the_axis_names_the_flag(tmp_path, capsys):
    # the model tabulates 0.1-15': the CLI says so in its own terms, before simulating
    argv = ["simulate", "--out", str(tmp_path / "s"), "--requirement-arcmin", "20"]
    rc, _, err = _run(argv, capsys)
    assert rc != 0 and "--requirement-arcmin: got 20.0; expected a number in [0.1, 15]" in err
    assert not (tmp_path / "s").exists()


def test_the_roll_threads_leave_ctrl_c_to_the_main_thread(inst, monkeypatch):
    # A Ctrl-C the kernel handed to a roll thread was noted but never raised: the main
    # thread slept on the rolls' lock until the whole run ended (seen as a hang in CI,
    # the child's stacks showing the main thread in Future.result). The roll threads
    # block SIGINT and SIGTERM, so the kernel hands them to the main thread.
    import signal
    import threading

    from planner import simulation

    seen = {}
    real = simulation.select_pairs

    def recording(ctx):
        seen[threading.get_ident()] = signal.pthread_sigmask(signal.SIG_BLOCK, [])
        return real(ctx)

    monkeypatch.setattr(simulation, "select_pairs", recording)
    run_simulation(inst, small(rho_deg=(-1.0, 0.0, 1.0)), workers=2)
    workers = {t: m for t, m in seen.items() if t != threading.main_thread().ident}
    assert workers and all({signal.SIGINT, signal.SIGTERM} <= m for m in workers.values())
    # and the main thread's own mask is untouched
    assert signal.SIGINT not in signal.pthread_sigmask(signal.SIG_BLOCK, [])
