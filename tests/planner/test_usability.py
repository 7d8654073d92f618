"""Tests of the usability model P_use(SNR, psi, rho) (planner.usability)."""

from __future__ import annotations

import numpy as np
import pytest

from catalog.errors import InputError
from planner import usability
from planner.instrument import Instrument
from planner.simulation import SimulationSettings, run_simulation
from planner.usability import UsabilityModel, check_compatible, get_or_build, quick_settings
from tests.fakes import count_calls


@pytest.fixture(scope="module")
def inst():
    return Instrument.load("planck-hfi-857")


@pytest.fixture(scope="module")
def model(inst, tmp_path_factory):
    return get_or_build(inst, quick_settings(), cache_dir=tmp_path_factory.mktemp("u"))


def test_exact_at_grid_nodes(model):
    g = model.grid
    rng = np.random.default_rng(1)
    idx = [rng.integers(0, n, 40) for n in g.shape]
    got = model(
        model.snr[idx[0]],
        model.psi_deg[idx[1]],
        model.rho_deg[idx[2]],
        requirement_arcmin=model.requirement_axis_arcmin[idx[3]],
    )
    np.testing.assert_allclose(got, g[tuple(idx)], atol=1e-12)


def test_default_requirement_is_a_node(model):
    q = int(np.argmin(np.abs(model.requirement_axis_arcmin - 4.4)))
    assert model.requirement_axis_arcmin[q] == pytest.approx(4.4)
    got = model(model.snr[2], model.psi_deg[3], model.rho_deg[1])
    assert got == pytest.approx(model.grid[2, 3, 1, q])


def test_linear_between_nodes(model):
    # midway in log(snr) and in psi: the mean of the four corner values
    s0, s1 = model.snr[1], model.snr[2]
    p0, p1 = model.psi_deg[2], model.psi_deg[3]
    q = int(np.argmin(np.abs(model.requirement_axis_arcmin - 4.4)))
    corners = model.grid[1:3, 2:4, 2, q]
    got = model(np.sqrt(s0 * s1), 0.5 * (p0 + p1), model.rho_deg[2])
    assert got == pytest.approx(corners.mean(), abs=1e-12)


def test_snr_outside_grid(model):
    psi, rho = 40.0, 0.0
    top = model(model.snr[-1], psi, rho)
    assert model(1e5, psi, rho) == pytest.approx(top)
    assert model(model.detect_sigma, psi, rho) == 0.0
    assert model(1.0, psi, rho) == 0.0
    # the grid starts at the detection limit: every SNR above it is simulated or between
    # simulated nodes
    assert model.snr[0] == model.detect_sigma


def _model(snr, rho, req, seed=5):
    rng = np.random.default_rng(seed)
    return UsabilityModel(
        snr,
        np.arange(1.0, 90.0, 2.0),
        rho,
        req,
        rng.uniform(0, 1, (len(snr), 45, len(rho), len(req))),
        settings={},
        settings_hash="x",
        instrument_name="test",
        instrument_hash="y",
        requirement_arcmin=4.4,
        step_arcmin=2.5,
    )


def test_outside_the_grid_is_refused_not_clipped(model):
    # the roll grid ends at 3 deg: 4, 7 and 20 deg used to give the value at 3 deg
    top = float(model.rho_deg[-1])
    assert model(100.0, 30.0, top) >= 0.0
    for rho in (top + 1.0, 7.0, 20.0, float(model.rho_deg[0]) - 0.5):
        with pytest.raises(usability.OutsideGridError, match=r"rho_deg = .*-3 to 3 deg.*--rho"):
            model(100.0, 30.0, rho)
        with pytest.raises(usability.OutsideGridError, match="rho_deg"):
            model.evaluate_many([100.0, 50.0], [30.0, 10.0], [0.0, rho], [4.4])
    q_hi = float(model.requirement_axis_arcmin[-1])
    for q in (q_hi + 1.0, 0.05):
        with pytest.raises(usability.OutsideGridError, match="requirement_axis_arcmin"):
            model(100.0, 30.0, 0.0, requirement_arcmin=q)
        with pytest.raises(usability.OutsideGridError, match="requirement_arcmin"):
            model.evaluate_many([100.0], [30.0], [0.0], [4.4, q])
    # an OutsideGridError is an InputError (one-line CLI error)
    assert issubclass(usability.OutsideGridError, InputError)


def test_snr_between_detection_limit_and_lowest_node_is_refused():
    m = _model([50.0, 100.0, 200.0, 400.0], [-1.0, 0.0, 1.0], [3.0, 4.4])
    with pytest.raises(usability.OutsideGridError, match=r"SNR 20 .*\(5\).*\(50\)"):
        m(20.0, 30.0, 0.0)
    with pytest.raises(usability.OutsideGridError, match="lowest simulated"):
        m.evaluate_many([20.0, 100.0], [30.0, 30.0], [0.0], [4.4])
    # at/below the detection limit: 0; above the top node: the top node's value
    assert m(5.0, 30.0, 0.0) == 0.0 and m(2.0, 30.0, 0.0) == 0.0
    assert m(1e4, 30.0, 0.0) == pytest.approx(m(400.0, 30.0, 0.0), abs=1e-12)


def test_a_node_below_the_detection_limit_does_not_fill_the_range_above_it():
    # nodes at SNR 4 (never detected: P_use 0) and 50: the SNRs in (5, 50) were not simulated
    m = _model([4.0, 50.0, 100.0], [-1.0, 0.0, 1.0], [3.0, 4.4])
    with pytest.raises(usability.OutsideGridError, match=r"SNR 10 .*\(5\).*\(50\)"):
        m(10.0, 30.0, 0.0)
    assert m(4.5, 30.0, 0.0) == 0.0 and m(60.0, 30.0, 0.0) > 0.0
    # a node at the limit itself is simulated: the range above it is interpolated
    m5 = _model([5.0, 50.0, 100.0], [-1.0, 0.0, 1.0], [3.0, 4.4])
    assert 0.0 <= m5(10.0, 30.0, 0.0) <= 1.0


def test_values_in_unit_interval_and_broadcast(model):
    snr = np.geomspace(1, 1e4, 30)[:, None, None]
    psi = np.linspace(-200, 400, 25)[None, :, None]
    rho = np.linspace(-3, 3, 7)[None, None, :]
    p = model(snr, psi, rho)
    assert p.shape == (30, 25, 7)
    assert np.all((p >= 0) & (p <= 1))


def test_phase_folding_symmetry(model):
    psi = np.array([3.0, 17.0, 44.0, 71.0, 88.0])
    ref = model(120.0, psi, 0.5)
    for other in (-psi, 180.0 - psi, 180.0 + psi, psi + 360.0):
        np.testing.assert_allclose(model(120.0, other, 0.5), ref, atol=1e-12)


def test_requirement_monotone(model):
    rng = np.random.default_rng(3)
    snr = np.exp(rng.uniform(np.log(20), np.log(500), 200))
    psi = rng.uniform(0, 90, 200)
    rho = rng.uniform(-2, 2, 200)
    prev = np.zeros(200)
    for q in (3.0, 3.4, 3.7, 4.0, 4.4, 6.0):
        cur = model(snr, psi, rho, requirement_arcmin=q)
        assert np.all(cur >= prev - 1e-12)
        prev = cur


def test_step_mapping(model):
    s0 = model.step_arcmin
    # twice the nominal step at 60 deg: the same gap as the nominal step at 0 deg
    assert model.equivalent_phase_deg(60.0, 2 * s0) == pytest.approx(0.0, abs=1e-6)
    psi = np.array([45.0, 60.0, 80.0])  # 1.3 cos(psi) < 1: inside the nominal table
    eq = np.degrees(np.arccos(1.3 * np.cos(np.radians(psi))))
    np.testing.assert_allclose(
        model(150.0, psi, 0.0, step_arcmin=1.3 * s0), model(150.0, eq, 0.0), atol=1e-12
    )
    # the nominal step changes nothing
    np.testing.assert_allclose(model(150.0, psi, 0.0, step_arcmin=s0), model(150.0, psi, 0.0))
    # wider-than-nominal gaps use the wide-gap table: at its nodes, exactly its values
    g = model.gap_ext_ratio
    assert g.size >= 2 and model.grid_ext.shape[1] == g.size
    q = int(np.argmin(np.abs(model.requirement_axis_arcmin - 4.4)))
    for k in range(g.size):
        got = model(model.snr, 0.0, model.rho_deg[:, None], step_arcmin=g[k] * s0)
        np.testing.assert_allclose(got, model.grid_ext[:, k, :, q].T, atol=1e-12)
    # beyond the widest simulated gap: never above the widest node's value
    snr, rho = model.snr[:, None], model.rho_deg[None, :]
    widest = model(snr, 0.0, rho, step_arcmin=g[-1] * s0)
    beyond = model(snr, 0.0, rho, step_arcmin=1.5 * g[-1] * s0)
    assert np.all(beyond <= widest + 1e-12) and np.all(beyond >= 0)


def test_a_pair_that_did_not_move_has_no_gap_at_any_phase(model):
    # step 0 (a trajectory that stood still between the two rings): the gap s |cos psi| is
    # 0 at every phase, as for the nominal step where two scans cross (psi = 90 deg)
    psi = np.array([0.0, 30.0, 60.0, 89.0])
    for snr in (20.0, 150.0):
        np.testing.assert_allclose(
            model(snr, psi, 0.0, step_arcmin=0.0), np.full(4, model(snr, 90.0, 0.0)), atol=1e-12
        )
        many = model.evaluate_many([snr] * 4, psi, [0.0], [4.4], step_arcmin=np.zeros(4))
        np.testing.assert_allclose(many[0, 0], model(snr, 90.0, 0.0), atol=1e-12)
    for bad in (-1.0, np.nan, np.inf):
        with pytest.raises(InputError, match="step_arcmin must be a finite number >= 0"):
            model(100.0, 30.0, 0.0, step_arcmin=bad)


def test_wide_gaps_match_direct_simulation(inst):
    # P_use of a crossing whose step is 3.0' or 3.5' (sinusoidal strategies), read from the
    # nominal 2.5' model, against a model simulated directly with that step.  The old
    # clipping to phase 0 was optimistic by up to ~0.3 here; the wide-gap table agrees to
    # the Monte Carlo noise.
    base = SimulationSettings(
        snr=(50.0, 100.0, 200.0),
        rho_deg=(-3.0, -1.0, 0.0, 2.0, 3.0),
        phase_bin_deg=5.0,
        n_positions=8,
        realisations=40,
    )
    nominal = UsabilityModel.from_result(run_simulation(inst, base))
    no_ext = UsabilityModel.from_result(run_simulation(inst, base.replace(gap_ext_ratios=())))
    snr, rho = np.array(base.snr)[:, None], np.array(base.rho_deg)[None, :]
    worst_old = 0.0
    for step in (3.0, 3.5):
        direct = UsabilityModel.from_result(
            run_simulation(inst, base.replace(step_arcmin=step, gap_ext_ratios=()))
        )
        for psi in (2.5, 22.5):  # gap ratios 1.2-1.4, all beyond the nominal table
            truth = direct(snr, psi, rho)
            got = nominal(snr, psi, rho, step_arcmin=step)
            assert np.abs(got - truth).max() < 0.08
            old = nominal(snr, nominal.equivalent_phase_deg(psi, step), rho)
            worst_old = max(worst_old, float((old - truth).max()))
            # the fallback without a wide-gap table is capped by the widest nominal gap
            assert np.all(no_ext(snr, psi, rho, step_arcmin=step) <= no_ext(snr, 2.5, rho) + 1e-12)
    assert worst_old > 0.15


def test_save_load_round_trip(model, tmp_path):
    p = model.save(tmp_path / "u.npz")
    m2 = UsabilityModel.load(p)
    for attr in ("snr", "psi_deg", "rho_deg", "requirement_axis_arcmin", "grid"):
        np.testing.assert_array_equal(getattr(m2, attr), getattr(model, attr))
    for attr in ("settings_hash", "instrument_name", "instrument_hash", "requirement_arcmin",
                 "step_arcmin", "settings", "code_version"):  # fmt: skip
        assert getattr(m2, attr) == getattr(model, attr)
    pts = (np.array([30.0, 300.0]), np.array([10.0, 80.0]), np.array([-1.5, 0.7]))
    np.testing.assert_array_equal(m2(*pts), model(*pts))


def test_load_errors_name_the_file(tmp_path):
    with pytest.raises(InputError, match="not found"):
        UsabilityModel.load(tmp_path / "missing.npz")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip file")
    with pytest.raises(InputError, match="bad.npz"):
        UsabilityModel.load(bad)
    other = tmp_path / "other.npz"
    np.savez(other, x=np.zeros(3))
    with pytest.raises(InputError, match="missing"):
        UsabilityModel.load(other)


def test_check_compatible(model, inst):
    check_compatible(model, inst)  # same instrument: no error
    other = Instrument.load("planck-hfi-2003-nominal")
    with pytest.raises(InputError) as e:
        check_compatible(model, other)
    assert "planck-hfi-857" in str(e.value) and "planck-hfi-2003-nominal" in str(e.value)


def test_cache_is_reused_and_keyed_by_hash(inst, tmp_path, monkeypatch):
    st = quick_settings()
    m1 = get_or_build(inst, st, cache_dir=tmp_path)
    path = tmp_path / f"{st.hash(inst)}.npz"
    assert path.is_file() and m1.settings_hash == st.hash(inst)

    def boom(*a, **k):
        raise AssertionError("should have come from the cache")

    monkeypatch.setattr("planner.simulation.run_simulation", boom)
    m2 = get_or_build(inst, st, cache_dir=tmp_path)
    np.testing.assert_array_equal(m1.grid, m2.grid)
    # other settings -> another file (and a simulation)
    with pytest.raises(AssertionError, match="cache"):
        get_or_build(inst, st.replace(seed=st.seed + 1), cache_dir=tmp_path)


def test_cached_model_of_other_code_is_rebuilt(inst, tmp_path, monkeypatch):
    import planner.simulation as sim

    st = quick_settings()
    m1 = get_or_build(inst, st, cache_dir=tmp_path)
    assert m1.code_version == sim.code_version() != ""
    assert usability.cached_model(inst, st, tmp_path) is not None
    assert usability.has_current_model(inst, st, tmp_path)
    # the same settings, simulated by another version of the simulation: stale
    monkeypatch.setattr(sim, "SIMULATION_VERSION", sim.SIMULATION_VERSION + 1)
    assert usability.cached_model(inst, st, tmp_path) is None
    assert not usability.has_current_model(inst, st, tmp_path)
    calls = count_calls(monkeypatch, sim, "run_simulation")
    m2 = get_or_build(inst, st, cache_dir=tmp_path)
    assert calls == [1] and m2.code_version.endswith(f"simulation {sim.SIMULATION_VERSION}")
    # the rebuilt model replaced the stale file: the next call reads it
    assert usability.cached_model(inst, st, tmp_path).code_version == m2.code_version
    get_or_build(inst, st, cache_dir=tmp_path)
    assert calls == [1]


def test_model_file_without_a_code_version_is_stale(model, inst, tmp_path):
    # a file written before the code version was recorded loads (as not known) but is
    # never taken as current by the cache
    path = usability.model_path(inst, quick_settings(), tmp_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    model.save(path)
    with np.load(path) as z:
        d = {k: z[k] for k in z.files if k != "code_version"}
    np.savez_compressed(path, **d)
    assert UsabilityModel.load(path).code_version == ""
    assert usability.cached_model(inst, quick_settings(), tmp_path) is None
    assert UsabilityModel.read_stamp(path)["code_version"] == ""
    assert not usability.has_current_model(inst, quick_settings(), tmp_path)


def test_the_stamp_is_read_without_the_tables(model, inst, tmp_path, monkeypatch):
    # what the cache checks (hashes and code version), without inflating the tables:
    # the same answer as cached_model for a current, a missing, an empty, a foreign file
    st = quick_settings()
    path = usability.model_path(inst, st, tmp_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    assert not usability.has_current_model(inst, st, tmp_path)  # no file
    path.write_bytes(b"")
    assert not usability.has_current_model(inst, st, tmp_path)
    model.save(path)
    read = []
    real = np.lib.npyio.NpzFile.__getitem__

    def getitem(self, key):
        read.append(key)
        return real(self, key)

    monkeypatch.setattr(np.lib.npyio.NpzFile, "__getitem__", getitem)
    stamp = UsabilityModel.read_stamp(path)
    assert sorted(read) == ["code_version", "instrument_hash", "settings_hash"]
    assert stamp == {k: getattr(model, k) for k in stamp}
    assert usability.has_current_model(inst, st, tmp_path)
    assert usability.has_current_model(inst, st, tmp_path) == (
        usability.cached_model(inst, st, tmp_path) is not None
    )
    # another instrument's key: not current
    other = Instrument.load("planck-hfi-2003-nominal")
    model.save(usability.model_path(other, st, tmp_path))
    assert not usability.has_current_model(other, st, tmp_path)
    with pytest.raises(InputError, match="missing"):
        np.savez(tmp_path / "x.npz", snr=np.ones(2))
        UsabilityModel.read_stamp(tmp_path / "x.npz")


def test_default_cache_dir_honours_env(inst, tmp_path, monkeypatch):
    monkeypatch.setenv("POINTCAL_CACHE_DIR", str(tmp_path))
    p = usability.model_path(inst, quick_settings())
    assert p.parent == tmp_path / "usability"


def test_quick_settings_is_small():
    st = quick_settings()
    assert isinstance(st, SimulationSettings)

    def size(s):
        return len(s.snr) * len(s.rho_deg) * len(s.phase_deg) * s.n_positions * s.realisations

    assert size(st) < size(SimulationSettings()) / 20
    assert st.snr[0] == st.detect_sigma  # it too starts at the detection limit


def test_bad_query_values(model):
    with pytest.raises(InputError, match="requirement_arcmin"):
        model(100.0, 10.0, 0.0, requirement_arcmin=0.0)
    with pytest.raises(InputError, match="finite"):
        model(np.nan, 10.0, 0.0)


def _per_call(m, snr, psi, rhos, reqs, step):
    # the reference: one ordinary model(...) call per pair
    return np.array(
        [
            [
                m(snr, psi, np.full(snr.shape, r), requirement_arcmin=q, step_arcmin=step)
                for q in reqs
            ]
            for r in rhos
        ]
    )


def _random_passages(m, n, seed):
    rng = np.random.default_rng(seed)
    snr = np.exp(rng.uniform(np.log(1.0), np.log(5000.0), n))
    snr[:40] = m.snr[rng.integers(0, m.snr.size, 40)]  # exactly on nodes
    snr[40:50] = m.detect_sigma  # at the threshold: 0
    psi = rng.uniform(-200.0, 400.0, n)
    psi[50:80] = m.psi_deg[rng.integers(0, m.psi_deg.size, 30)]
    step = rng.uniform(0.8, 7.0, n)  # narrower, wider and far beyond the wide-gap table
    step[::3] = m.step_arcmin
    return snr, psi, step


def _grid_points(axes, rng, n):
    """Query points on a table's axes: random, on every node, midway between nodes, at
    both ends (each axis drawn independently, so all the mixes occur)."""
    cols = []
    for a in axes:
        pool = np.concatenate([a, 0.5 * (a[1:] + a[:-1]), [a[0], a[-1]] * 5])
        col = rng.choice(pool, n)
        col[: n // 3] = rng.uniform(a[0], a[-1], n // 3)
        cols.append(col)
    return np.stack(cols, axis=-1)


def _scipy_call(m, snr, psi, rho, req, step):
    """``m(...)`` as it was computed with scipy's RegularGridInterpolator (the reference
    for the numpy interpolation that replaced it; 1-D inputs of one length)."""
    from scipy.interpolate import RegularGridInterpolator

    logs, psi_eq, gap, wide = m._passage_terms(snr, psi, step)

    def ev(axes, table, second):
        rgi = RegularGridInterpolator(axes, table, method="linear")
        cols = [logs, second, rho, req]
        pts = [np.clip(c, a[0], a[-1]) for c, a in zip(cols, axes, strict=True)]
        return rgi(np.stack(pts, axis=-1))

    out = ev(m._axes, m._table, psi_eq)
    g = m._gap_axis
    p_w = ev(m._gap_axes, m._gap_table, gap)
    if g.size >= 2:
        p_last = ev(m._gap_axes, m._gap_table, np.full_like(gap, g[-1]))
        p_prev = ev(m._gap_axes, m._gap_table, np.full_like(gap, g[-2]))
        slope = (p_last - p_prev) / (g[-1] - g[-2])
        extra = np.clip(p_last + slope * (gap - g[-1]), 0.0, p_last)
        p_w = np.where(gap > g[-1], extra, p_w)
    out = np.where(wide, p_w, out)
    return np.clip(np.where(snr <= m.detect_sigma, 0.0, out), 0.0, 1.0)


def _single_node_model():
    # no wide-gap table (the fallback gap axis), one roll and one requirement node (the
    # duplicated-axis path)
    return _model([5.0, 20.0, 60.0, 150.0, 700.0], [0.0], [4.4])


@pytest.mark.parametrize("which", ["quick", "single-node"])
def test_interpolation_is_scipys_bit_for_bit(model, which):
    # __call__ interpolates in numpy since scipy.interpolate cost plan weekly ~0.4 s to
    # import: the plans must not change by one bit, so both tables, at random points,
    # nodes, midpoints and edges, and whole calls, are compared with scipy's floats
    from scipy.interpolate import RegularGridInterpolator

    m = model if which == "quick" else _single_node_model()
    rng = np.random.default_rng(21)
    for axes, table in [(m._axes, m._table), (m._gap_axes, m._gap_table)]:
        pts = _grid_points(axes, rng, 60_000)
        want = RegularGridInterpolator(axes, table, method="linear")(pts)
        got = m._multilinear(axes, table, list(pts.T))
        assert got.tobytes() == want.tobytes()
        assert np.ptp(want) > 0.5  # a non-trivial comparison
    snr, psi, step = _random_passages(m, 30_000, 22)
    # rolls and requirements on their nodes and between them
    r_ax, q_ax = m.rho_deg, m.requirement_axis_arcmin
    rho = rng.choice(np.concatenate([r_ax, rng.uniform(r_ax[0], r_ax[-1], 9)]), snr.size)
    req = rng.choice(np.concatenate([q_ax, rng.uniform(q_ax[0], q_ax[-1], 9)]), snr.size)
    got = m(snr, psi, rho, requirement_arcmin=req, step_arcmin=step)
    assert got.tobytes() == _scipy_call(m, snr, psi, rho, req, step).tobytes()


def test_evaluate_many_equals_per_call(model):
    snr, psi, step = _random_passages(model, 3000, 11)
    rhos = [model.rho_deg[0], -1.0, 0.0, 0.37, 2.0, model.rho_deg[-1]]  # incl. the edges
    reqs = [4.4, 4.0, 3.7, 3.4, 3.0, 3.05, None, 0.5, model.requirement_axis_arcmin[-1]]
    assert model.grid_ext is not None  # the wide-gap branch is exercised
    got = model.evaluate_many(snr, psi, rhos, reqs, step_arcmin=step)
    assert got.shape == (len(rhos), len(reqs), snr.size)
    ref = _per_call(model, snr, psi, rhos, reqs, step)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)
    assert np.ptp(ref) > 0.5  # a non-trivial comparison
    # default step, and broadcasting of a scalar step
    np.testing.assert_allclose(
        model.evaluate_many(snr, psi, [0.5], [4.4])[0, 0], model(snr, psi, 0.5), atol=1e-12
    )
    np.testing.assert_allclose(
        model.evaluate_many(snr, psi, [0.5], [4.4], step_arcmin=3.1)[0, 0],
        model(snr, psi, 0.5, step_arcmin=3.1),
        atol=1e-12,
    )


def test_evaluate_many_fallback_and_single_node_axes():
    # a random table without a wide-gap grid, one roll node and one requirement node (the
    # interpolator's duplicated-axis path), SNR grid from the detection limit
    m = _single_node_model()
    assert m.grid_ext is None
    snr, psi, step = _random_passages(m, 2000, 12)
    rhos, reqs = [0.0], [4.4]
    got = m.evaluate_many(snr, psi, rhos, reqs, step_arcmin=step)
    np.testing.assert_allclose(got, _per_call(m, snr, psi, rhos, reqs, step), atol=1e-12)


def test_evaluate_many_edge_cases(model):
    assert model.evaluate_many([], [], [0.0, 1.0], [4.4]).shape == (2, 1, 0)
    with pytest.raises(InputError, match="requirement_arcmin"):
        model.evaluate_many([100.0], [10.0], [0.0], [4.4, 0.0])
    with pytest.raises(InputError, match="step_arcmin"):
        model.evaluate_many([100.0], [10.0], [0.0], [4.4], step_arcmin=[-1.0])
    with pytest.raises(InputError, match="finite"):
        model.evaluate_many([100.0], [np.nan], [0.0], [4.4])


def test_load_model_builds_with_any_progress_form(tmp_path):
    # `plan weekly`, `plan sweep` and `run` hand a rich Progress to the loader when the
    # model must be simulated; the simulation itself reports progress(done, total).
    from rich.console import Console
    from rich.progress import Progress

    from planner.instrument import Instrument
    from planner.usability import load_model, quick_settings

    inst = Instrument.load("planck-hfi-857")
    calls = []
    m1 = load_model(
        inst,
        settings=quick_settings(),
        cache_dir=tmp_path / "a",
        progress=lambda done, total: calls.append((done, total)),
    )
    assert calls and calls[-1][0] == calls[-1][1] > 0
    with Progress(console=Console(file=open(tmp_path / "bar.txt", "w"))) as bar:
        m2 = load_model(inst, settings=quick_settings(), cache_dir=tmp_path / "b", progress=bar)
        assert bar.tasks == []  # the model's task is removed once it is built
    np.testing.assert_array_equal(m1.grid, m2.grid)
    # and from the saved file, checked against the instrument
    m1.save(tmp_path / "m.npz")
    m3 = load_model(inst, tmp_path / "m.npz")
    np.testing.assert_array_equal(m3.grid, m1.grid)


def test_load_model_extends_the_cached_model_on_demand(tmp_path, monkeypatch):
    inst = Instrument.load("planck-hfi-857")
    base = SimulationSettings(
        snr=(5.0, 50.0, 400.0),
        rho_deg=(-1.0, 0.0, 1.0),
        phase_bin_deg=15.0,
        n_positions=4,
        realisations=4,
        gap_ext_ratios=(),
    )
    m = usability.load_model(inst, settings=base, cache_dir=tmp_path, rho_deg=[2.2, 0.0])
    np.testing.assert_allclose(m.rho_deg, [-1.0, 0.0, 1.0, 2.0, 3.0])  # in its own step
    assert 0.0 <= m(100.0, 30.0, 2.2) <= 1.0
    assert m.settings_hash == usability.covering_settings(base, rho_deg=[2.2]).hash(inst)
    # cached under the widened settings: a second call does not simulate again
    monkeypatch.setattr("planner.simulation.run_simulation", lambda *a, **k: pytest.fail("rebuilt"))
    m2 = usability.load_model(inst, settings=base, cache_dir=tmp_path, rho_deg=[2.2])
    assert m2.settings_hash == m.settings_hash
    # a model file that does not cover the request is refused, with the range
    p = m.save(tmp_path / "m.npz")
    with pytest.raises(usability.OutsideGridError, match=r"-1 to 3 deg"):
        usability.load_model(inst, p, rho_deg=[4.0])
    with pytest.raises(InputError, match="rho_deg"):
        usability.covering_settings(base, rho_deg=[95.0])


def test_load_model_refuses_another_instrument(tmp_path):
    from planner.instrument import Instrument
    from planner.usability import load_model, quick_settings

    inst = Instrument.load("planck-hfi-857")
    m = load_model(inst, settings=quick_settings(), cache_dir=tmp_path)
    m.save(tmp_path / "m.npz")
    other = Instrument.load("planck-hfi-2003-nominal")
    with pytest.raises(InputError, match="planck-hfi-2003-nominal"):
        load_model(other, tmp_path / "m.npz")
    with pytest.raises(InputError, match="not found"):
        load_model(inst, tmp_path / "nope.npz")


@pytest.mark.parametrize(
    ("kw", "needle"),
    [
        ({"rho_deg": [1e300]}, "cannot be simulated"),
        ({"rho_deg": [-1e300]}, "cannot be simulated"),
        ({"requirement_arcmin": [1e300]}, "grid steps"),
    ],
)
def test_covering_settings_refuses_absurd_values_at_once(kw, needle):
    # an absurd value must be refused before any node list is built (no overflow, no hang)
    with pytest.raises(InputError, match=needle):
        usability.covering_settings(None, **kw)


def test_load_model_takes_an_instrument_name(model, inst, tmp_path):
    f = tmp_path / "m.npz"
    model.save(f)  # (built for planck-hfi-857)
    by_name = usability.load_model("planck-hfi-857", f)
    assert by_name.instrument_hash == inst.hash()
    with pytest.raises(InputError, match="planck-hfi-999"):
        usability.load_model("planck-hfi-999", f)
    # another instrument: the error names the file given
    with pytest.raises(InputError, match=rf"^{f}: usability model was built for instrument"):
        usability.load_model("planck-hfi-545", f)
    with pytest.raises(InputError, match="is a folder; expected a usability model file"):
        usability.load_model("planck-hfi-857", tmp_path)


def test_a_roll_whose_grid_node_would_reach_90_deg_is_refused_plainly():
    from planner.simulation import SimulationSettings
    from planner.usability import covering_settings

    with pytest.raises(InputError, match=r"rho_deg: 89.9 needs a grid node at 90, which cannot"):
        covering_settings(SimulationSettings(), rho_deg=[89.9])
    assert covering_settings(SimulationSettings(), rho_deg=[89.5]).rho_deg[-1] == 89.5


def test_a_cache_that_cannot_be_written_costs_a_note_not_the_plan(tmp_path, monkeypatch):
    # the model was simulated, then the run failed on the cache write (exit 4)
    from planner import usability

    inst = Instrument.load("planck-hfi-857")

    def refuse(*a, **k):
        raise PermissionError(1, "Operation not permitted", str(tmp_path / "usability"))

    monkeypatch.setattr(usability, "store_model", refuse)
    with pytest.warns(usability.CacheNotWritten, match="not cached .*Operation not permitted"):
        m = usability.get_or_build(inst, usability.quick_settings(), cache_dir=tmp_path / "c")
    assert 0.0 <= float(m(100.0, 30.0, 0.0)) <= 1.0


def test_a_cache_folder_that_is_not_writable_costs_a_note_too(tmp_path, monkeypatch):
    # a read-only cache raised OutputError (not an OSError): exit 5 after the simulation
    from catalog.errors import OutputError
    from planner import usability

    def refuse(*a, **k):
        raise OutputError(f"output folder {tmp_path}/usability: not writable")

    monkeypatch.setattr(usability, "store_model", refuse)
    with pytest.warns(usability.CacheNotWritten, match="not writable"):
        usability.get_or_build(
            Instrument.load("planck-hfi-857"), usability.quick_settings(), cache_dir=tmp_path
        )
