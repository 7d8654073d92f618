"""Quantities at the public edge of instrument, geometry, scanning, two_ring, sed, bandpass.

Each public function whose parameter carries a unit in its name (or docstring) must read an
astropy Quantity of a compatible unit in that unit (60 arcmin is 1 deg, not 60 deg), and
refuse a Quantity of an incompatible unit with an InputError naming the parameter. The
reference of every "same result" check is the plain number in the named unit, converted by
hand here (not by the code under test); where the old bug would give a different answer,
that is checked too, so the test fails on the unfixed code.
"""

from __future__ import annotations

import math

import astropy.units as u
import numpy as np
import pytest
from scipy import constants

from catalog import bandpass, sed
from catalog.errors import InputError
from planner import geometry as geo
from planner import scanning
from planner import two_ring as tr
from planner.instrument import Instrument

DEG = math.pi / 180.0
ARCMIN = DEG / 60.0


@pytest.fixture(scope="module")
def inst():
    return Instrument.load("planck-hfi-857")


def _close(a, b):
    np.testing.assert_allclose(np.asarray(a, float), np.asarray(b, float), rtol=1e-12, atol=1e-15)


# ---------------------------------------------------------------------- instrument
def test_row_extent_reads_arcmin_as_arcmin(inst):
    q = inst.row_extent_arcmin(60 * u.arcmin)
    _close(q, inst.row_extent_arcmin(1.0))
    assert float(q) != pytest.approx(float(inst.row_extent_arcmin(60.0)))  # the old reading
    _close(inst.row_extent_arcmin([-1.0, 2.0] * u.deg), inst.row_extent_arcmin([-1.0, 2.0]))
    with pytest.raises(InputError, match="rho_deg"):
        inst.row_extent_arcmin(1 * u.s)


def test_cross_and_in_scan_read_degrees_as_degrees(inst):
    _close(inst.cross_scan_rad(1 * u.deg), inst.cross_scan_rad(DEG))
    _close(inst.in_scan_rad(90 * u.arcmin), inst.in_scan_rad(1.5 * DEG))
    # the instrument's own convention, by hand: Y = u cos(rho) - v sin(rho)
    rho = 2.0 * DEG
    _close(inst.cross_scan_rad(2 * u.deg), inst.u_rad * math.cos(rho) - inst.v_rad * math.sin(rho))
    for f in (inst.cross_scan_rad, inst.in_scan_rad):
        with pytest.raises(InputError, match="rho_rad"):
            f(1 * u.m)


# ---------------------------------------------------------------------- geometry
def test_radec_to_vec_reads_radians_as_radians():
    _close(geo.radec_to_vec((np.pi / 2) * u.rad, 0 * u.rad), [0.0, 1.0, 0.0])
    _close(geo.radec_to_vec(5400 * u.arcmin, [0.0, 30.0] * u.deg), geo.radec_to_vec(90.0, [0, 30]))
    with pytest.raises(InputError, match="ra_deg"):
        geo.radec_to_vec(1 * u.s, 0.0)
    with pytest.raises(InputError, match="dec_deg"):
        geo.radec_to_vec(0.0, 1 * u.kg)


GEOMETRY_CASES = [
    # (function, args as Quantities, the same args as plain numbers in the named units)
    (
        lambda a: geo.cross_scan_rad(geo.radec_to_vec(0.0, 5.0), [0, 0, 1], a),
        80 * u.deg,
        80 * DEG,
    ),
    (geo.fold_phase_rad, [-30.0, 120.0] * u.deg, np.array([-30.0, 120.0]) * DEG),
    (geo.fold_phase_deg, (np.pi / 6) * u.rad, 30.0),
    (
        lambda o, p: geo.point_on_ring(*geo.spin_axes_pair(1e-3), o, p),
        (85 * u.deg, 1800 * u.arcmin),
        (85 * DEG, 30 * DEG),
    ),
    (geo.spin_axes_pair, 2.5 * u.arcmin, 2.5 * ARCMIN),
    (
        geo.s12_at_phase_rad,
        (2.5 * u.arcmin, 85 * u.deg, 30 * u.deg, 3 * u.arcmin),
        (2.5 * ARCMIN, 85 * DEG, 30 * DEG, 3 * ARCMIN),
    ),
    (geo.s12_paper_rad, (1 * u.deg, 85 * u.deg, 60 * u.deg), (DEG, 85 * DEG, 60 * DEG)),
    (geo.s12_first_order_rad, (1 * u.deg, 60 * u.deg), (DEG, 60 * DEG)),
    (geo.beta_delta_rad, (1 * u.deg, 85 * u.deg, 60 * u.deg), (DEG, 85 * DEG, 60 * DEG)),
    (geo.beta_correction_rad, (1 * u.deg, 85 * u.deg, 60 * u.deg), (DEG, 85 * DEG, 60 * DEG)),
]


@pytest.mark.parametrize("f, q, plain", GEOMETRY_CASES)
def test_geometry_angles_take_quantities(f, q, plain):
    q = q if isinstance(q, tuple) else (q,)
    plain = plain if isinstance(plain, tuple) else (plain,)
    got, want = f(*q), f(*plain)
    for a, b in zip(np.atleast_1d(got), np.atleast_1d(want), strict=True):
        _close(a, b)
    # an incompatible unit in the first angle is refused, naming it
    with pytest.raises(InputError, match=r"_(rad|deg)\w*: got"):
        f(*((1 * u.s,) + q[1:]))


def test_fold_phase_deg_by_hand():
    _close(geo.fold_phase_deg([200.0, 300.0] * u.deg), [20.0, 60.0])  # module doctest's values
    with pytest.raises(InputError, match="psi_deg"):
        geo.fold_phase_deg(3 * u.m)


# ---------------------------------------------------------------------- scanning
def test_spin_axis_reads_years_as_years():
    e = scanning.Ecliptic()
    # a quarter of a Julian year at the anti-Sun rate (360 deg / 365.25 d) is 90 deg
    _close(e.spin_axis(0.25 * u.yr), [[0.0, 1.0, 0.0]])
    _close(e.spin_axis([0, 36, 48] * u.hour), e.spin_axis([0.0, 1.5, 2.0]))
    s = scanning.Sinusoidal(amplitude_deg=5, periods=2)
    _close(s.spin_axis(2 * u.week), s.spin_axis(14.0))
    with pytest.raises(InputError, match="t_days"):
        e.spin_axis(1 * u.deg)


def test_python_strategy_gets_days():
    seen = []

    class Probe:
        def spin_axis(self, t):
            seen.append(np.array(t))
            return np.tile([0.0, 0.0, 1.0], (len(t), 1))

    scanning.PythonStrategy(Probe).spin_axis(36 * u.hour)
    _close(seen[-1], [1.5])
    with pytest.raises(InputError, match="t_days"):
        scanning.PythonStrategy(Probe).spin_axis(1 * u.m)


def test_ring_times_ring_axes_and_widest_step_take_quantities():
    _close(scanning.ring_times_days(2 * u.day, 30 * u.min), scanning.ring_times_days(2.0, 0.5))
    assert len(scanning.ring_times_days(1 * u.week)) == 7 * 24  # hourly rings
    e = scanning.Ecliptic()
    _close(e.ring_times_days(48 * u.hour), e.ring_times_days(2.0))
    _close(e.ring_axes(1 * u.week), e.ring_axes(7.0))
    s = scanning.Sinusoidal(amplitude_deg=5)  # a subclass path of ring_axes as well
    _close(s.ring_axes(3 * u.day), s.ring_axes(3.0))
    assert e.widest_step_arcmin(720 * u.hour) == pytest.approx(e.widest_step_arcmin(30.0))
    with pytest.raises(InputError, match="mission_days"):
        scanning.ring_times_days(1 * u.deg)
    with pytest.raises(InputError, match="ring_hours"):
        scanning.ring_times_days(1.0, 1 * u.m)
    with pytest.raises(InputError, match="mission_days"):
        e.ring_axes(1 * u.kg)


def test_lonlat_to_vec_takes_quantities():
    _close(scanning.lonlat_to_vec(90 * u.deg, 0 * u.deg), [0.0, 1.0, 0.0])
    with pytest.raises(InputError, match="lat_rad"):
        scanning.lonlat_to_vec(0.0, 1 * u.s)


def test_strategy_parameters_take_quantities():
    e = scanning.Ecliptic(
        start_lon_deg=(np.pi / 2) * u.rad,
        rate_deg_per_day=360 * u.deg / u.yr,
        ring_hours=120 * u.min,
    )
    assert e.params["start_lon_deg"] == pytest.approx(90.0)
    assert e.params["rate_deg_per_day"] == pytest.approx(360.0 / 365.25)
    assert e.ring_hours == pytest.approx(2.0)
    s = scanning.Sinusoidal(amplitude_deg=600 * u.arcmin, phase_deg=(np.pi / 4) * u.rad)
    assert s.params["amplitude_deg"] == pytest.approx(10.0)  # within the 10 deg limit
    assert s.params["phase_deg"] == pytest.approx(45.0)
    with pytest.raises(InputError, match="10 deg"):
        scanning.Sinusoidal(amplitude_deg=0.2 * u.rad)  # 11.5 deg: over the limit
    with pytest.raises(InputError, match="start_lon_deg"):
        scanning.Ecliptic(start_lon_deg=1 * u.s)
    with pytest.raises(InputError, match="rate_deg_per_day"):
        scanning.Ecliptic(rate_deg_per_day=1 * u.deg)


# ---------------------------------------------------------------------- two_ring
def test_check_rho_deg_reads_arcmin_as_arcmin():
    _close(tr.check_rho_deg([30] * u.arcmin), [0.5])
    _close(tr.check_rho_deg(-(np.pi / 36) * u.rad), [-5.0])
    with pytest.raises(InputError, match="roll angle"):
        tr.check_rho_deg(5700 * u.arcmin)  # 95 deg
    with pytest.raises(InputError, match="my_roll"):
        tr.check_rho_deg(1 * u.s, name="my_roll")


def test_two_ring_estimators_take_arcmin(inst):
    sig = inst.sigma_rad
    y = inst.cross_scan_rad(1.5 * DEG)
    a1, a2 = tr.model_amplitudes(-4e-4, 7e-4, y, sig)
    q1, q2 = tr.model_amplitudes(
        (-4e-4 / ARCMIN) * u.arcmin, (7e-4 / DEG) * u.deg, y * u.rad, (sig / ARCMIN) * u.arcmin
    )
    _close(q1, a1)
    _close(q2, a2)
    du, dv = inst.pair_offsets_rad()
    s12_q = (7e-4 / ARCMIN) * u.arcmin
    du_q, dv_q = (du / ARCMIN) * u.arcmin, (dv / ARCMIN) * u.arcmin
    rho = tr.estimate_roll(a1, a2, sig / ARCMIN * u.arcmin, s12_q, du_q, dv_q, inst.pairs)
    assert float(rho) == pytest.approx(1.5 * DEG, abs=1e-12)  # the roll we built it with
    _close(
        tr.offset_difference_rad(a1, a2, sig * u.rad, s12_q),
        tr.offset_difference_rad(a1, a2, sig, 7e-4),
    )
    d = tr.offset_difference_rad(a1, a2, sig, 7e-4)
    _close(
        tr.pair_separation_rad(d / ARCMIN * u.arcmin, inst.pairs),
        tr.pair_separation_rad(d, inst.pairs),
    )
    c = tr.pair_separation_rad(d, inst.pairs)
    for method in tr.ROLL_METHODS:
        _close(
            tr.roll_from_separation_rad(c / ARCMIN * u.arcmin, du_q, dv_q, method=method),
            tr.roll_from_separation_rad(c, du, dv, method=method),
        )
    _close(
        tr.roll_variance_rad2(a1, a2, 0.01, 0.01, sig * u.rad, s12_q, du_q, dv_q, inst.pairs),
        tr.roll_variance_rad2(a1, a2, 0.01, 0.01, sig, 7e-4, du, dv, inst.pairs),
    )
    for got, want in zip(
        tr.cross_scan_position(a1, a2, sig * u.rad, s12_q, y / DEG * u.deg),
        tr.cross_scan_position(a1, a2, sig, 7e-4, y),
        strict=True,
    ):
        _close(got, want)
    _close(tr.effective_boresight(85 * u.deg, 3 * u.arcmin), 85 * DEG - 3 * ARCMIN)


def test_single_ring_fits_take_quantities(inst):
    y, sig = np.array([1e-3, 2e-3, 1e-3, 2e-3]), np.full(4, 8e-4)
    a, _ = tr.model_amplitudes(1.3e-3, 0.0, y, sig, amplitude=2.0)
    f = tr.single_ring_fit(a, sig / ARCMIN * u.arcmin, y / DEG * u.deg)
    assert float(f.c_rad) == pytest.approx(1.3e-3, abs=1e-12)
    grid = np.array([-1.0, 0.0, 1.0])
    p_q = tr.single_ring_chi2_profile(a, inst.sigma_rad, inst, grid * u.deg)
    p = tr.single_ring_chi2_profile(a, inst.sigma_rad, inst, grid * DEG)
    _close(p_q.chi2, p.chi2)


TWO_RING_REFUSALS = [
    ("c1_rad", lambda b: tr.model_amplitudes(b, 0.0, np.zeros(4), np.ones(4))),
    ("s12_rad", lambda b: tr.offset_difference_rad(np.ones(4), np.ones(4), np.ones(4), b)),
    ("du_rad", lambda b: tr.roll_from_separation_rad(0.0, b, 1.0)),
    ("sigma_rad", lambda b: tr.cross_scan_position(np.ones(4), np.ones(4), b, 1.0, 0.0)),
    ("omega_rad", lambda b: tr.effective_boresight(b, 0.0)),
    ("y_rad", lambda b: tr.single_ring_fit(np.ones(4), np.ones(4), b)),
]


@pytest.mark.parametrize("name, call", TWO_RING_REFUSALS, ids=[c[0] for c in TWO_RING_REFUSALS])
def test_two_ring_refuses_non_angles(name, call):
    with pytest.raises(InputError, match=f"{name}: got"):
        call(1 * u.Jy)


# ---------------------------------------------------------------------- sed
def _greybody_by_hand(nu_hz, n, t_k, beta):
    x = nu_hz / 1e12
    return n * x ** (beta + 3.0) / math.expm1(constants.h * nu_hz / (constants.k * t_k))


def test_greybody_reads_ghz_as_ghz():
    want = _greybody_by_hand(857e9, 1.0, 20.0, 2.0)
    assert want == pytest.approx(0.068, abs=5e-4)  # the reviewer's number
    assert float(sed.greybody_jy(857 * u.GHz, 1.0, 20.0, 2.0)) == pytest.approx(want, rel=1e-12)
    got = sed.greybody_jy(8.57e8 * u.kHz, 1000 * u.mJy, 20 * u.K, 2.0)
    assert float(got) == pytest.approx(want, rel=1e-12)
    with pytest.raises(InputError, match="nu_hz"):
        sed.greybody_jy(350 * u.um, 1.0, 20.0, 2.0)  # a wavelength: refused, not guessed
    with pytest.raises(InputError, match="t_k"):
        sed.greybody_jy(857e9, 1.0, 20 * u.m, 2.0)
    with pytest.raises(InputError, match="n: got"):
        sed.greybody_jy(857e9, 1 * u.K, 20.0, 2.0)


def test_sed_solvers_take_quantities():
    nu60, nu100 = sed.IRAS_NU_HZ[60], sed.IRAS_NU_HZ[100]
    t, ok = sed.temperature_from_ratio(0.5, nu60, nu100, 2.0)
    tq, okq = sed.temperature_from_ratio(
        10 * u.Jy / (20_000 * u.mJy), nu60 / 1e9 * u.GHz, nu100 / 1e12 * u.THz, 2.0
    )
    _close(tq, t)
    assert bool(ok) and bool(okq)
    g = sed.solve_greybody([10.0], [20.0])
    gq = sed.solve_greybody([10_000] * u.mJy, [20.0] * u.Jy)
    _close(gq.t_k, g.t_k)
    _close(gq.n, g.n)
    _close(gq.predict_jy(857 * u.GHz), g.predict_jy(857e9))
    nus = [sed.IRAS_NU_HZ[k] for k in (25, 60, 100)]
    f = sed.fit_greybody([[1.0], [10.0], [20.0]], [[0.1], [1.0], [2.0]], nus)
    fq = sed.fit_greybody(
        [[1.0], [10.0], [20.0]] * u.Jy,
        [[100.0], [1000.0], [2000.0]] * u.mJy,
        [v / 1e9 * u.GHz for v in nus],
    )
    _close(fq.t_k, f.t_k)
    two = sed.solve_two_component([1.0], [10.0], [20.0], t_cold_k=20.9)
    twoq = sed.solve_two_component(
        [1000.0] * u.mJy,
        [10.0] * u.Jy,
        [20.0] * u.Jy,
        t_cold_k=20.9 * u.K,
        x0_inv_t=[1 / 40.0] / u.K,
    )
    _close(twoq.t_warm_k, two.t_warm_k)
    _close(twoq.predict_jy(857 * u.GHz), two.predict_jy(857e9))
    w = sed.warm_only_fallback([10.0], [20.0], t_cold_k=20.9)
    wq = sed.warm_only_fallback([10.0] * u.Jy, [2e4] * u.mJy, t_cold_k=20.9 * u.K)
    _close(wq.t_warm_k, w.t_warm_k)


SED_REFUSALS = [
    ("nu_a_hz", lambda b: sed.temperature_from_ratio(0.5, b, 3e12, 2.0)),
    ("ratio", lambda b: sed.temperature_from_ratio(b, 5e12, 3e12, 2.0)),
    ("s60", lambda b: sed.solve_greybody(b, [20.0])),
    ("s_jy", lambda b: sed.fit_greybody(b, [[1.0], [1.0]], [5e12, 3e12])),
    ("nu_hz", lambda b: sed.fit_greybody([[1.0], [1.0]], [[1.0], [1.0]], [b, 3e12])),
    ("s100", lambda b: sed.solve_two_component([1.0], [10.0], b)),
    ("t_cold_k", lambda b: sed.solve_two_component([1.0], [10.0], [20.0], t_cold_k=b)),
    ("t_cold_k", lambda b: sed.warm_only_fallback([10.0], [20.0], t_cold_k=b)),
]


@pytest.mark.parametrize("name, call", SED_REFUSALS, ids=[c[0] for c in SED_REFUSALS])
def test_sed_refuses_incompatible_units(name, call):
    with pytest.raises(InputError, match=f"{name}: got"):
        call([[1.0]] * u.s)


# ---------------------------------------------------------------------- bandpass
def test_planck_bandpass_takes_a_frequency_quantity():
    bp = bandpass.load_planck_bandpass(857)
    assert bandpass.load_planck_bandpass(857 * u.GHz) is bp
    assert bandpass.load_planck_bandpass(0.857 * u.THz) is bp
    assert bandpass.load_planck_bandpass(np.float64(545.0)).name == "planck_545"
    assert bp.nu_c_hz == 857e9


@pytest.mark.parametrize("bad", [857.9, 856, 100 * u.GHz, 857.5 * u.GHz, "857", True])
def test_planck_bandpass_refuses_frequencies_that_are_not_channels(bad):
    with pytest.raises(InputError, match="freq_ghz: got .*353, 545, 857 GHz"):
        bandpass.load_planck_bandpass(bad)


def test_planck_bandpass_refuses_a_non_frequency():
    with pytest.raises(InputError, match="freq_ghz: got .*convertible to GHz"):
        bandpass.load_planck_bandpass(350 * u.um)


def test_bandpass_methods_take_quantities():
    bp = bandpass.load_planck_bandpass(353)
    spec = bp.nu_c_hz / bp.nu_hz  # a nu^-1 spectrum of 1 Jy at nu_c: band flux 1 Jy
    assert float(bp.band_flux_jy(spec * 1000 * u.mJy)) == pytest.approx(1.0, rel=1e-12)
    _close(bp.greybody_factor([20.0, 40.0] * u.K, 2.0), bp.greybody_factor([20.0, 40.0], 2.0))
    _close(bp.greybody_band_jy(1000 * u.mJy, 20 * u.K, 2.0), bp.greybody_band_jy(1.0, 20.0, 2.0))
    with pytest.raises(InputError, match="s_nu_jy"):
        bp.band_flux_jy(spec * u.K)
    with pytest.raises(InputError, match="t_k"):
        bp.greybody_factor(20 * u.Jy, 2.0)


def test_a_table_column_with_a_unit_is_converted_like_a_quantity():
    # Tables are taken across the API: t["fnu_60"] or t["ra"] keeps its unit
    from astropy.table import Column

    from catalog.quantities import value_in
    from planner import geometry

    np.testing.assert_allclose(value_in(Column([60.0], unit="arcmin"), "deg", "x"), [1.0])
    np.testing.assert_allclose(
        geometry.radec_to_vec(Column([np.pi / 2], unit="rad"), 0.0), [[0.0, 1.0, 0.0]], atol=1e-12
    )
    assert value_in(Column([60.0]), "deg", "x")[0] == 60.0  # (no unit: taken as it is)


def test_the_bandpass_takes_round_off_and_numpy_scalars_not_neighbours():
    from catalog.bandpass import load_planck_bandpass

    ref = load_planck_bandpass(857).nu_c_hz
    f32 = u.Quantity(857, u.GHz, dtype=np.float32).to(u.THz)  # 0.85700005 THz
    assert load_planck_bandpass(f32).nu_c_hz == ref
    assert load_planck_bandpass(np.array(857)).nu_c_hz == ref
    with pytest.raises(InputError, match="not an available channel"):
        load_planck_bandpass(857.5)
