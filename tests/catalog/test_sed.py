"""SED models: analytic form, exact round trips, and the no-solution cases (SPEC 1.4)."""

from __future__ import annotations

import numpy as np
import pytest
from astropy import units as u
from astropy.modeling.physical_models import BlackBody
from hypothesis import given, settings
from hypothesis import strategies as st

from catalog import sed

NU = sed.IRAS_NU_HZ


def _astropy_greybody(nu_hz, n, t_k, beta):
    """N x^beta B_nu(T) / (2 h nu_ref^3 / c^2), from astropy's Planck function (Jy)."""
    bb = BlackBody(temperature=t_k * u.K, scale=1.0 * u.Jy / u.sr)
    b_nu = bb(nu_hz * u.Hz).to_value(u.Jy / u.sr)
    const = (2 * 6.62607015e-34 * sed.NU_REF_HZ**3 / 299792458.0**2) * 1e26  # Jy/sr
    return n * (nu_hz / sed.NU_REF_HZ) ** beta * b_nu / const


@pytest.mark.parametrize("t_k,beta", [(20.9, 2.0), (45.0, 2.0), (15.0, 2.3), (300.0, 1.5)])
def test_greybody_matches_astropy_planck_function(t_k, beta):
    nu = np.geomspace(1e11, 3e13, 50)
    got = sed.greybody_jy(nu, 2.5, t_k, beta)
    ref = np.array([_astropy_greybody(v, 2.5, t_k, beta) for v in nu])
    np.testing.assert_allclose(got, ref, rtol=1e-9)


def _two_comp_fluxes(nw, tw, nc, tc=sed.T_COLD_K):
    return [
        _astropy_greybody(NU[b], nw, tw, 2.0) + _astropy_greybody(NU[b], nc, tc, 2.0)
        for b in (25, 60, 100)
    ]


def test_two_component_round_trip_seeded_grid():
    rng = np.random.default_rng(12345)
    n = 3000
    nw = 10 ** rng.uniform(-4, 1, n)
    tw = np.exp(rng.uniform(np.log(22.0), np.log(1000.0), n))
    nc = 10 ** rng.uniform(-2, 3, n)
    s25, s60, s100 = _two_comp_fluxes(nw, tw, nc)
    fit = sed.solve_two_component(s25, s60, s100)
    assert fit.ok.all()
    np.testing.assert_allclose(fit.t_warm_k, tw, rtol=1e-6)
    np.testing.assert_allclose(fit.n_warm, nw, rtol=1e-6)
    np.testing.assert_allclose(fit.n_cold, nc, rtol=1e-6)
    # and the fit reproduces the three input fluxes
    for b, s in zip((25, 60, 100), (s25, s60, s100), strict=True):
        np.testing.assert_allclose(fit.predict_jy(NU[b]), s, rtol=1e-9)


def test_two_component_round_trip_per_source_cold_temperature():
    rng = np.random.default_rng(7)
    n = 500
    tc = sed.T_COLD_K / (1 + rng.uniform(0.0, 0.2, n))  # observed-frame T_c of z <= 0.2
    nw = 10 ** rng.uniform(-3, 0, n)
    tw = rng.uniform(25.0, 90.0, n)
    nc = 10 ** rng.uniform(-1, 2, n)
    s25, s60, s100 = _two_comp_fluxes(nw, tw, nc, tc)
    fit = sed.solve_two_component(s25, s60, s100, t_cold_k=tc)
    assert fit.ok.all()
    np.testing.assert_allclose(fit.t_warm_k, tw, rtol=1e-6)
    np.testing.assert_allclose(fit.n_cold, nc, rtol=1e-6)


def test_two_component_starting_guess_does_not_change_the_root():
    rng = np.random.default_rng(3)
    nw, tw, nc = 10 ** rng.uniform(-3, 0, 200), rng.uniform(25, 80, 200), rng.uniform(1, 50, 200)
    s = _two_comp_fluxes(nw, tw, nc)
    fit = sed.solve_two_component(*s, x0_inv_t=1.0 / (tw * rng.uniform(0.5, 2.0, 200)))
    np.testing.assert_allclose(fit.t_warm_k, tw, rtol=1e-6)


def test_two_component_warm_only_boundary_and_below():
    # A single beta=2 greybody (N_c = 0) is the edge of the family: S25 exactly on it
    # solves with N_c ~ 0; any less S25 has no physical solution (would need N_c < 0).
    t = np.array([30.0, 45.0, 70.0])
    s25, s60, s100 = (_astropy_greybody(NU[b], 1.0, t, 2.0) for b in (25, 60, 100))
    edge = sed.solve_two_component(s25 * (1 + 1e-7), s60, s100)
    assert edge.ok.all()
    np.testing.assert_allclose(edge.t_warm_k, t, rtol=1e-5)
    assert np.all(edge.n_cold < 1e-4 * edge.n_warm)
    low = sed.solve_two_component(0.5 * s25, s60, s100)
    assert not low.ok.any()
    assert np.all(low.reason == sed.REASON_S25_LOW)
    assert np.isnan(low.t_warm_k).all() and np.isnan(low.n_cold).all()


def test_two_component_no_solution_cases():
    # colder than the fixed cold component: S60/S100 of a 15 K beta=2 greybody
    c25, c60, c100 = (_astropy_greybody(NU[b], 1.0, 15.0, 2.0) for b in (25, 60, 100))
    # S25 far above anything dust at <= 5000 K can give with these S60, S100
    h25, h60, h100 = _two_comp_fluxes(0.01, 40.0, 5.0)
    fit = sed.solve_two_component(
        [c25, h25 * 1e4, 1.0, np.nan], [c60, h60, -1.0, 1.0], [c100, h100, 2.0, 2.0]
    )
    assert not fit.ok.any()
    assert list(fit.reason) == [
        sed.REASON_COLD_COLOUR,
        sed.REASON_S25_HIGH,
        sed.REASON_BAD_FLUX,
        sed.REASON_BAD_FLUX,
    ]


def test_greybody_round_trip_and_range():
    rng = np.random.default_rng(99)
    n = 5000
    t = np.exp(rng.uniform(np.log(5.0), np.log(2000.0), n))
    nn = 10 ** rng.uniform(-3, 4, n)
    s60 = _astropy_greybody(NU[60], nn, t, 2.3)
    s100 = _astropy_greybody(NU[100], nn, t, 2.3)
    fit = sed.solve_greybody(s60, s100, beta=2.3)
    assert fit.ok.all()
    np.testing.assert_allclose(fit.t_k, t, rtol=1e-6)
    np.testing.assert_allclose(fit.n, nn, rtol=1e-6)
    # Rayleigh-Jeans limit: S60/S100 < (5/3)^(beta+2) for any finite T
    bad = sed.solve_greybody([(5 / 3) ** 4.3 * 1.01, 1.0, 0.0], [1.0, np.nan, 1.0], beta=2.3)
    assert not bad.ok.any()
    assert list(bad.reason) == [sed.REASON_RATIO_RANGE, sed.REASON_BAD_FLUX, sed.REASON_BAD_FLUX]


def test_weighted_greybody_fit_recovers_noise_free_parameters():
    rng = np.random.default_rng(5)
    n = 300
    t = rng.uniform(15.0, 120.0, n)
    nn = 10 ** rng.uniform(-1, 2, n)
    nus = [NU[25], NU[60], NU[100]]
    s = np.array([_astropy_greybody(v, nn, t, 2.3) for v in nus])
    e = 0.1 * s
    fit = sed.fit_greybody(s, e, nus, beta=2.3)
    assert fit.ok.all()
    np.testing.assert_allclose(fit.t_k, t, rtol=1e-6)
    np.testing.assert_allclose(fit.n, nn, rtol=1e-6)
    assert np.all(fit.chi2 < 1e-10)


def test_weighted_fit_lowers_chi2_below_the_exact_60_100_solution():
    # With an inconsistent S25 the weighted fit must do at least as well (chi2) as the
    # exact two-band solution, which fits 60/100 perfectly but misses 25 um.
    nus = [NU[25], NU[60], NU[100]]
    s = np.array([[2.0], [10.0], [20.0]])
    e = np.array([[0.2], [1.0], [2.0]])
    fit = sed.fit_greybody(s, e, nus, beta=2.3)
    exact = sed.solve_greybody(s[1], s[2], beta=2.3)
    chi2_exact = (((exact.predict_jy(np.array(nus)[:, None]) - s) / e) ** 2).sum()
    assert fit.ok.all()
    assert fit.chi2[0] <= chi2_exact + 1e-12
    assert fit.chi2[0] > 0


def test_temperature_from_ratio_is_monotonic():
    r = np.geomspace(1e-3, 8.9, 400)
    t, ok = sed.temperature_from_ratio(r, NU[60], NU[100], 2.3)
    assert ok.all()
    assert np.all(np.diff(t) > 0)


@settings(max_examples=80, deadline=None)
@given(
    log_nw=st.floats(-4.0, 1.0),
    tw=st.floats(21.5, 1500.0),
    log_nc=st.floats(-2.0, 3.0),
    t_grey=st.floats(5.0, 1500.0),
)
def test_round_trips_property(log_nw, tw, log_nc, t_grey):
    nw, nc = 10.0**log_nw, 10.0**log_nc
    fit = sed.solve_two_component(*_two_comp_fluxes(np.array([nw]), np.array([tw]), np.array([nc])))
    assert fit.ok[0]
    assert fit.t_warm_k[0] == pytest.approx(tw, rel=1e-6)
    assert fit.n_warm[0] == pytest.approx(nw, rel=1e-6)
    assert fit.n_cold[0] == pytest.approx(nc, rel=1e-6)
    g = sed.solve_greybody(
        [_astropy_greybody(NU[60], 3.0, t_grey, 2.3)],
        [_astropy_greybody(NU[100], 3.0, t_grey, 2.3)],
    )
    assert g.ok[0] and g.t_k[0] == pytest.approx(t_grey, rel=1e-6)
    assert g.n[0] == pytest.approx(3.0, rel=1e-6)


def test_log_expm1_same_on_every_path():
    small = np.array([1e-8, 0.5, 3.0, 29.9])
    # the small values alone, then beside values the large-x form takes (and a NaN)
    mixed = np.concatenate([small, [30.5, 200.0, np.nan]])
    np.testing.assert_array_equal(sed._log_expm1(small), sed._log_expm1(mixed)[:4])
    np.testing.assert_allclose(sed._log_expm1(small), np.log(np.expm1(small)), rtol=1e-15)
    # large x: log(e^x - 1) = x + log(1 - e^-x)
    np.testing.assert_allclose(sed._log_expm1(mixed)[4:6], [30.5 - np.exp(-30.5), 200.0],
                               rtol=1e-15)  # fmt: skip
    assert np.isnan(sed._log_expm1(mixed)[6])
