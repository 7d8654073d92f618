"""The calibrated galaxy SED: exact 60/100 um, parameter recovery, honest cross-validation."""

from __future__ import annotations

import functools

import numpy as np
import pandas as pd
import pytest

from catalog import sed
from catalog import sed_calibrated as cal
from catalog.errors import InputError

NUS = np.array([857e9, 545e9, 353e9])
#: A model unlike the shipped one and unlike the fit's starting point.
TRUE = np.array([1.7, np.log(22.0), 0.8, -0.15, 0.5, 3.0, -1.0, np.log(0.08), np.log(0.10),
                 0.15, 1.0, 0.04])  # fmt: skip


def _galaxies(n, seed, theta=TRUE, e_iras=0.05, e_meas=0.05, bands_missing=0.2):
    """Galaxies drawn from the model ``theta`` itself, with every noise term of its likelihood."""
    rng = np.random.default_rng(seed)
    s100 = 10 ** rng.uniform(-0.5, 1.5, n)
    s60 = s100 * 10 ** rng.uniform(-0.6, -0.05, n)
    lim = rng.random(n) < 0.3
    ell = rng.uniform(-1.5, 1.0, n)
    # a third of the galaxies are extended (0.5-8 arcmin): their total flux is exp(kappa a)
    # times what the quoted IRAS fluxes imply
    size = np.where(rng.random(n) < 1 / 3, rng.uniform(0.5, 8.0, n), 0.0)
    true_pred = cal.predict_jy(theta, NUS, s60, s100, lim, 0.0, ell) * np.exp(theta[11] * size)
    assert np.isfinite(true_pred).all()
    sa, ss = np.exp(theta[7:9])
    meas = true_pred * np.exp(sa * rng.standard_normal(n) + ss * rng.standard_normal((3, n)))
    meas *= 1 + e_meas * rng.standard_normal((3, n))
    meas[rng.random((3, n)) < bands_missing] = np.nan
    obs60 = s60 * (1 + e_iras * rng.standard_normal(n))
    obs100 = s100 * (1 + e_iras * rng.standard_normal(n))
    return cal.FitSample(
        ids=np.array([f"g{i}" for i in range(n)]), nu_hz=NUS, s60=obs60, s100=obs100,
        e60=e_iras * s60, e100=e_iras * s100, s25_limit=lim, z=np.zeros(n), meas_jy=meas,
        err_jy=e_meas * np.abs(meas), log_lum=ell, size_arcmin=size,
    )  # fmt: skip


def test_components_reproduce_s60_s100_exactly_and_are_physical():
    rng = np.random.default_rng(4)
    n = 2000
    s100 = 10 ** rng.uniform(-1, 2, n)
    s60 = s100 * 10 ** rng.uniform(-0.9, 0.2, n)
    lim = rng.random(n) < 0.5
    z = rng.uniform(0, 0.2, n)
    fit = cal.components(cal.load_params(), s60, s100, lim, z)
    assert fit.ok.all()
    np.testing.assert_allclose(fit.predict_jy(sed.IRAS_NU_HZ[60]), s60, rtol=1e-9)
    np.testing.assert_allclose(fit.predict_jy(sed.IRAS_NU_HZ[100]), s100, rtol=1e-9)
    assert (fit.n_cold > 0).all() and (fit.n_warm >= 0).all()
    two = fit.n_warm > 0
    assert (fit.t_warm_k[two] > fit.t_cold_k[two]).all()


def test_galaxy_colder_than_its_cold_component_is_one_greybody():
    th = TRUE.copy()
    th[1], th[2] = np.log(40.0), 0.0  # a 40 K cold component, whatever the colour
    s100 = np.array([10.0, 10.0])
    s60 = s100 * np.array([0.15, 2.0])  # ~20 K (colder than 40 K) and ~90 K
    fit = cal.components(th, s60, s100, [False, False])
    t_own, _ = sed.temperature_from_ratio(s60 / s100, sed.IRAS_NU_HZ[60], sed.IRAS_NU_HZ[100],
                                          th[0])  # fmt: skip
    assert fit.n_warm[0] == 0 and fit.t_cold_k[0] == pytest.approx(t_own[0], rel=1e-9)
    assert fit.n_warm[1] > 0 and fit.t_cold_k[1] == pytest.approx(40.0, rel=1e-9)
    np.testing.assert_allclose(fit.predict_jy(sed.IRAS_NU_HZ[60]), s60, rtol=1e-9)


def test_non_positive_or_impossible_colours_have_no_prediction():
    fit = cal.components(TRUE, [1.0, -1.0, np.nan, 50.0], [2.0, 2.0, 2.0, 1.0], False)
    assert fit.ok.tolist() == [True, False, False, False]  # S60/S100 = 50: hotter than RJ
    assert np.isnan(fit.predict_jy(857e9)[1:]).all()


@pytest.mark.slow  # a 12-parameter fit of 800 galaxies: ~25 s CPU
def test_fit_recovers_known_parameters():
    sample = _galaxies(800, seed=1)
    got = cal.fit_params(sample, fixed=()).theta
    # tolerances: a few times the statistical error of 800 galaxies
    assert got[0] == pytest.approx(TRUE[0], abs=0.15)  # beta
    # T0 and the cold share trade off against each other (a warmer cold component with a
    # smaller share gives a similar submm SED), so T0 alone is known to ~10 % here
    assert np.exp(got[1]) == pytest.approx(22.0, rel=0.15)  # T0
    assert got[2] == pytest.approx(TRUE[2], abs=0.25)  # T_c slope with colour
    assert got[3] == pytest.approx(TRUE[3], abs=0.08)  # T_c offset of 25 um limits
    assert got[9] == pytest.approx(TRUE[9], abs=0.08)  # T_c slope with luminosity
    assert got[11] == pytest.approx(TRUE[11], abs=0.01)  # IRAS aperture term
    args = (NUS, sample.s60, sample.s100, sample.s25_limit, 0.0, sample.log_lum)
    pred_true, pred_got = cal.predict_jy(TRUE, *args), cal.predict_jy(got, *args)
    # the fitted SED agrees with the true one far better than the 10 % per-band scatter
    assert np.median(np.abs(np.log(pred_got / pred_true))) < 0.03
    assert np.exp(got[8]) == pytest.approx(0.10, abs=0.03)  # per-band intrinsic scatter
    # and the likelihood prefers the fit to the truth (it is a maximum)
    assert cal.neg_log_likelihood(got, sample) <= cal.neg_log_likelihood(TRUE, sample)


def test_prediction_uncertainty_matches_the_scatter_of_held_out_galaxies():
    train, test = _galaxies(500, seed=2), _galaxies(400, seed=3)
    p = cal.fit_params(train, fixed=())
    pred, sig = cal.predict_sigma_ln(p, NUS, test.s60, test.s100, test.e60, test.e100,
                                     test.s25_limit, 0.0, test.log_lum)  # fmt: skip
    pred = pred * np.exp(p.theta[11] * test.size_arcmin)
    good = np.isfinite(test.meas_jy) & (test.meas_jy > 0)
    pull = np.log(test.meas_jy / pred)[good] / np.sqrt(
        sig[good] ** 2 + (test.err_jy / test.meas_jy)[good] ** 2
    )
    assert np.std(pull) == pytest.approx(1.0, abs=0.15)
    assert abs(np.median(pull)) < 0.15


def test_colour_temperature_is_kept_by_content_and_read_only():
    nu60, nu100 = sed.IRAS_NU_HZ[60], sed.IRAS_NU_HZ[100]
    r = np.array([0.3, 0.5, 0.8, np.nan])
    ref, ok_ref = sed.temperature_from_ratio(r, nu60, nu100, 2.0)
    for x in (r, r[::-1].copy(), r.copy()):  # same shape, other values; then a copy
        t, ok = cal._colour_temperature(x)
        ref_x, _ = sed.temperature_from_ratio(x, nu60, nu100, 2.0)
        np.testing.assert_array_equal(t, ref_x)
    np.testing.assert_array_equal(ok, ok_ref)
    with pytest.raises(ValueError):
        t[0] = 1.0  # a caller cannot change what the next one gets


def test_cross_validation_in_a_pool_of_processes_is_the_same():
    sample = _galaxies(60, seed=5)
    # a real fit (two free parameters, to keep it short), picklable for the pool
    free = ("ln_t0_k", "share0")
    fit = functools.partial(cal.fit_params, fixed=[k for k in cal.PARAM_NAMES if k not in free])
    here = cal.cross_validate(sample, k=3, seed=11, fit=fit)
    pool = cal.fit_executor(3, processes=2)
    assert pool is not None
    with pool:
        there = cal.cross_validate(sample, k=3, seed=11, fit=fit, executor=pool)
    # each fit is deterministic: the same parameters and predictions, to the bit
    for a, b in zip(here.params, there.params, strict=True):
        np.testing.assert_array_equal(a.theta, b.theta)
    np.testing.assert_array_equal(here.pred_jy, there.pred_jy)
    np.testing.assert_array_equal(here.sigma_ln, there.sigma_ln)
    assert here.held_out_nll == there.held_out_nll
    # the fits differ from fold to fold (each saw other galaxies)
    assert len({tuple(p.theta) for p in here.params}) == 3
    assert cal.fit_executor(4, processes=1) is None  # one process: fitted in this one
    with pytest.raises(InputError, match="processes"):
        cal.fit_executor(4, processes=0)
    # in a multiprocessing pool's worker (daemonic: it may not start processes), the fits
    # run in that worker
    import multiprocessing

    with multiprocessing.get_context("spawn").Pool(1) as mp_pool:
        assert mp_pool.apply(cal.fit_executor, (4, 2)) is None


def test_cross_validation_never_scores_a_galaxy_with_a_model_that_saw_it():
    sample = _galaxies(60, seed=5)
    seen = []

    def spy_fit(train):
        seen.append(set(train.ids.tolist()))
        # a model that depends on who was in the training set (as a real fit does)
        th = TRUE.copy()
        th[1] += 0.01 * len(seen)
        return cal.CalibratedParams(th)

    cv = cal.cross_validate(sample, k=4, seed=11, fit=spy_fit)
    assert len(seen) == 4
    assert sorted(np.bincount(cv.fold).tolist()) == [15, 15, 15, 15]
    for j in range(4):
        held = set(sample.ids[cv.fold == j].tolist())
        assert held and not (held & seen[j])  # fold j's model never saw its galaxies
        assert seen[j] | held == set(sample.ids.tolist())
        # and the held-out galaxies were predicted by fold j's model, not another one
        idx = np.flatnonzero(cv.fold == j)
        ref = cal.predict_jy(cv.params[j], NUS, sample.s60[idx], sample.s100[idx],
                             sample.s25_limit[idx], 0.0, sample.log_lum[idx])  # fmt: skip
        ref = ref * np.exp(cv.params[j].theta[11] * sample.size_arcmin[idx])
        np.testing.assert_allclose(cv.pred_jy[:, idx], ref, rtol=1e-12)
    assert np.isfinite(cv.pred_jy).all()


def test_non_thermal_galaxies_are_never_fitted():
    sample = _galaxies(60, seed=7)
    flagged = np.zeros(len(sample), bool)
    flagged[::10] = True
    meas = sample.meas_jy.copy()
    meas[:, flagged] *= 30.0  # synchrotron-dominated: no dust model predicts these
    dirty = cal.FitSample(**{**sample.__dict__, "meas_jy": meas, "non_thermal": flagged})
    # a short run suffices: the same galaxies must give the same run, converged or not
    got = cal.fit_params(dirty, max_evals=300)
    clean = cal.fit_params(sample.subset(np.flatnonzero(~flagged)), max_evals=300)
    np.testing.assert_array_equal(got.theta, clean.theta)
    assert got.meta["n_excluded_non_thermal"] == 6 and got.meta["n_galaxies"] == 54
    with pytest.raises(InputError, match="fixed parameter"):
        cal.fit_params(sample, fixed=("no_such_parameter",))


def test_luminosity_descriptor_against_astropy():
    from astropy import constants as const
    from astropy import units as u
    from astropy.cosmology import FlatLambdaCDM

    z = np.array([0.0, 0.01, 0.05, 0.19])
    ref = FlatLambdaCDM(H0=70, Om0=0.3, Tcmb0=0).luminosity_distance(z).to_value(u.Mpc)
    np.testing.assert_allclose(cal.luminosity_distance_mpc(z), ref, rtol=1e-5, atol=1e-9)
    lum = (4 * np.pi * (100 * u.Mpc) ** 2 * (const.c / (60 * u.um)) * 2.5 * u.Jy).to(u.W)
    want = np.log10((lum / (1e10 * u.L_sun)).to_value(u.dimensionless_unscaled))
    assert cal.log_lum60(2.5, 100.0) == pytest.approx(want, abs=2e-3)  # L_sun conventions
    assert np.isnan(cal.log_lum60([2.5, -1.0], [np.nan, 100.0])).all()
    # an unknown luminosity is the reference one
    s60, s100 = np.array([3.0]), np.array([6.0])
    np.testing.assert_array_equal(
        cal.predict_jy(TRUE, NUS, s60, s100, False, 0.0, np.nan),
        cal.predict_jy(TRUE, NUS, s60, s100, False, 0.0, 0.0),
    )


def test_params_toml_round_trip_and_bad_files():
    p = cal.CalibratedParams(TRUE)
    text = cal.params_toml(p, {"sample": 'a "quoted" name', "n_galaxies": 3})
    back = cal.load_params(text)
    np.testing.assert_array_equal(back.theta, TRUE)
    assert back.meta["fit"]["sample"] == 'a "quoted" name'
    with pytest.raises(InputError, match="beta"):
        cal.load_params("[params]\nln_t0_k = 3.0\n")
    with pytest.raises(InputError, match="finite"):
        cal.CalibratedParams(np.full(12, np.nan))
    with pytest.raises(InputError, match="at least 12"):
        cal.fit_params(_galaxies(5, seed=0))
    with pytest.raises(InputError, match="folds"):
        cal.cross_validate(_galaxies(10, seed=0), k=1)


def test_shipped_parameters_say_how_they_were_fitted():
    p = cal.load_params()
    fit = p.meta["fit"]
    for key in ("sample", "source_url", "source_sha256", "method", "script", "n_galaxies"):
        assert key in fit
    assert fit["script"] == "scripts/fit_sed_calibrated.py"
    assert 1.0 < p.as_dict()["beta"] < 2.5 and 10.0 < np.exp(p.as_dict()["ln_t0_k"]) < 40.0


def test_predict_fluxes_calibrated_gives_central_values_and_errors_for_s25_limits():
    from catalog import flux

    rng = np.random.default_rng(9)
    n = 40
    s100 = 10 ** rng.uniform(0, 1.5, n)
    df = pd.DataFrame({
        "fnu_25": 0.1 * s100, "fnu_60": s100 * 10 ** rng.uniform(-0.6, -0.1, n),
        "fnu_100": s100, "q_25": np.where(np.arange(n) % 2 == 0, 1, 3), "q_60": 3, "q_100": 3,
        "class": ["extragalactic"] * (n - 4) + ["galactic"] * 4,
    })  # fmt: skip
    for b in (25, 60, 100):
        df[f"e_fnu_{b}"] = 0.1 * df[f"fnu_{b}"]
    out = flux.predict_fluxes(df, n_mc=20, sed_model="calibrated")
    gal = df["class"] == "extragalactic"
    assert (out["sed_model"][gal] == "calibrated").all()
    assert (out["sed_model"][~gal] == "greybody").all()
    lim = gal & (df["q_25"] == 1)
    assert (out["sed_flag"][lim] == "s25_upper_limit").all()
    params = cal.load_params()
    s25_lim = (df["q_25"] == 1).to_numpy()
    ref = cal.predict_jy(params, [353e9, 545e9, 857e9], df["fnu_60"], df["fnu_100"], s25_lim)
    for j, f in enumerate((353, 545, 857)):
        np.testing.assert_allclose(out[f"s{f}_jy"][gal], ref[j][gal], rtol=1e-12)
        e = out[f"s{f}_err_jy"][gal].to_numpy()
        # never below the fitted intrinsic scatter, whatever the IRAS errors
        floor = np.sinh(np.exp(params.theta[8])) * out[f"s{f}_jy"][gal].to_numpy()
        assert (e >= floor * (1 - 1e-9)).all() and np.isfinite(e).all()
        assert out[f"s{f}_max_jy"][gal].isna().all()  # no bound: a central value
    # the same galaxies under the 2003 model: limits are only lower bounds there
    paper = flux.predict_fluxes(df, n_mc=0)
    assert (paper["s857_jy"][lim] < out["s857_jy"][lim]).mean() > 0.9
    with pytest.raises(InputError, match="^sed_model: got .black_box."):
        flux.predict_fluxes(df, sed_model="black_box")


def test_predict_fluxes_calibrated_uses_the_pscz_velocity():
    from catalog import flux

    n = 6
    s100 = np.linspace(1.0, 6.0, n)
    df = pd.DataFrame({
        "fnu_25": 0.1 * s100, "fnu_60": 0.4 * s100, "fnu_100": s100, "q_25": 1, "q_60": 3,
        "q_100": 3, "class": "extragalactic",
        "cz": [3000.0, 9000.0, 20000.0, np.nan, -50.0, 45000.0],
    })  # fmt: skip
    for b in (25, 60, 100):
        df[f"e_fnu_{b}"] = 0.1 * df[f"fnu_{b}"]
    out = flux.predict_fluxes(df, n_mc=0, sed_model="calibrated")
    p = cal.load_params()
    z = df["cz"].to_numpy() / 299792.458
    known = np.isfinite(z) & (z > 0)
    z = np.where(known, z, 0.0)
    ell = np.where(known, cal.log_lum60(df["fnu_60"], cal.luminosity_distance_mpc(z)), np.nan)
    ref = cal.predict_jy(p, [857e9], df["fnu_60"], df["fnu_100"], True, z, ell)[0]
    np.testing.assert_allclose(out["s857_jy"], ref, rtol=1e-12)
    # without a velocity: z = 0 and the reference luminosity
    bare = flux.predict_fluxes(df.drop(columns="cz"), n_mc=0, sed_model="calibrated")
    assert out["s857_jy"][3] == bare["s857_jy"][3] and out["s857_jy"][4] == bare["s857_jy"][4]
    assert not np.allclose(out["s857_jy"][[0, 1, 2, 5]], bare["s857_jy"][[0, 1, 2, 5]])
