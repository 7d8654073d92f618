"""Flux prediction: models per class, upper-limit treatment, Monte Carlo errors, bandpasses."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from catalog import bandpass, flux, sed
from catalog.errors import InputError

NU = sed.IRAS_NU_HZ
HK = 6.62607015e-34 / 1.380649e-23


def _grey(nu, n, t, beta):
    # Independent of catalog.sed: N (nu/1THz)^(beta+3) / (exp(h nu / k T) - 1)
    return n * (nu / 1e12) ** (beta + 3) / np.expm1(HK * nu / t)


def _frame(rows):
    return pd.DataFrame(rows)


def _galaxy_row(nw, tw, nc, err_frac=0.0, q25=3):
    s = {b: _grey(NU[b], nw, tw, 2.0) + _grey(NU[b], nc, 20.9, 2.0) for b in (25, 60, 100)}
    return {
        "class": "extragalactic",
        **{f"fnu_{b}": s[b] for b in s},
        **{f"e_fnu_{b}": err_frac * s[b] for b in s},
        "q_25": q25,
        "q_60": 3,
        "q_100": 3,
    }


def _galactic_row(n, t, err_frac=0.0, q60=3, q100=3):
    s = {b: _grey(NU[b], n, t, 2.3) for b in (25, 60, 100)}
    return {
        "class": "galactic",
        **{f"fnu_{b}": s[b] for b in s},
        **{f"e_fnu_{b}": err_frac * s[b] for b in s},
        "q_25": 3,
        "q_60": q60,
        "q_100": q100,
    }


def test_predictions_match_the_generating_models():
    rng = np.random.default_rng(11)
    rows, truth = [], []
    for _ in range(40):
        nw, tw, nc = 10 ** rng.uniform(-3, 0), rng.uniform(25, 90), 10 ** rng.uniform(-1, 2)
        rows.append(_galaxy_row(nw, tw, nc))
        truth.append(
            {f: _grey(f * 1e9, nw, tw, 2) + _grey(f * 1e9, nc, 20.9, 2) for f in (353, 545, 857)}
        )
    for _ in range(40):
        n, t = 10 ** rng.uniform(-1, 3), rng.uniform(12, 150)
        rows.append(_galactic_row(n, t))
        truth.append({f: _grey(f * 1e9, n, t, 2.3) for f in (353, 545, 857)})
    df = _frame(rows)
    df.index = pd.RangeIndex(100, 180)  # the output keeps the input index
    pred = flux.predict_fluxes(df, n_mc=0)
    assert list(pred.index) == list(df.index)
    assert (pred["sed_model"].iloc[:40] == "two_component").all()
    assert (pred["sed_model"].iloc[40:] == "greybody").all()
    assert (pred["sed_flag"] == "ok").all()
    for f in (353, 545, 857):
        np.testing.assert_allclose(pred[f"s{f}_jy"], [t[f] for t in truth], rtol=1e-6)
    # the galactic rows carry greybody parameters only, galaxies two-component ones only
    assert pred["t_k"].iloc[:40].isna().all() and pred["t_warm_k"].iloc[40:].isna().all()


def test_s25_upper_limit_fallback_bounds_and_flags():
    rows = [_galaxy_row(0.05, 40.0, 10.0, q25=1) for _ in range(3)]
    # make the quoted 25 um "limit" generous: 3x the true flux
    for r in rows:
        r["fnu_25"] *= 3.0
    rows.append(_galaxy_row(0.05, 40.0, 10.0))  # detected: normal solve
    # limit below even the warm-only prediction -> no two-component model fits the limit
    tight = _galaxy_row(0.05, 40.0, 10.0, q25=1)
    tight["fnu_25"] = 1e-6  # the warm-only (T ~ 24 K) model gives ~6e-5 Jy here
    rows.append(tight)
    pred = flux.predict_fluxes(_frame(rows), n_mc=0)
    assert list(pred["sed_flag"]) == ["s25_upper_limit"] * 3 + ["ok", "no_physical_solution"]
    assert list(pred["sed_model"]) == ["two_component"] * 4 + ["none"]
    lim = pred.iloc[:3]
    # warm-only member: no cold dust, and T_w = the beta=2 colour temperature of S60/S100
    assert (lim["n_cold"] == 0).all()
    r = rows[0]
    g = sed.solve_greybody([r["fnu_60"]], [r["fnu_100"]], beta=2.0)
    np.testing.assert_allclose(lim["t_warm_k"], g.t_k[0], rtol=1e-9)
    # the detected twin lies inside [warm-only lower bound, limit upper bound]
    for f in (353, 545, 857):
        assert (lim[f"s{f}_jy"] < pred[f"s{f}_jy"].iloc[3]).all()
        assert (lim[f"s{f}_max_jy"] > pred[f"s{f}_jy"].iloc[3]).all()
    assert pred.iloc[4][["s353_jy", "s857_jy"]].isna().all()
    summ = flux.summarise_flags(pred)
    assert summ["s25_upper_limit"] == 3
    assert summ["no_physical_solution"] == 1
    assert summ["flags"] == {"no_physical_solution": 1, "ok": 1, "s25_upper_limit": 3}
    assert summ["models"] == {"none": 1, "two_component": 4}


def test_input_upper_limits_and_bad_fluxes_get_no_model():
    rows = [
        _galactic_row(10.0, 30.0, q60=1),
        _galactic_row(10.0, 30.0, q100=1),
        {**_galactic_row(10.0, 30.0), "fnu_60": -1.0},
        {**_galactic_row(10.0, 30.0), "fnu_100": np.nan},
    ]
    pred = flux.predict_fluxes(_frame(rows), n_mc=20)
    assert list(pred["sed_flag"]) == ["input_upper_limit"] * 2 + ["bad_input_flux"] * 2
    assert (pred["sed_model"] == "none").all()
    assert pred[["s353_jy", "s857_jy", "s857_err_jy"]].isna().all().all()


def test_monte_carlo_zero_errors_and_reproducibility():
    rows = [_galaxy_row(0.05, 40.0, 10.0), _galactic_row(10.0, 30.0)]
    pred0 = flux.predict_fluxes(_frame(rows), n_mc=50, seed=1)
    np.testing.assert_array_equal(pred0[["s353_err_jy", "s857_err_jy"]].to_numpy(), 0.0)
    rows = [_galaxy_row(0.05, 40.0, 10.0, err_frac=0.1), _galactic_row(10.0, 30.0, err_frac=0.1)]
    a = flux.predict_fluxes(_frame(rows), n_mc=100, seed=3)
    b = flux.predict_fluxes(_frame(rows), n_mc=100, seed=3)
    c = flux.predict_fluxes(_frame(rows), n_mc=100, seed=4)
    pd.testing.assert_frame_equal(a, b)
    assert not np.allclose(a["s857_err_jy"], c["s857_err_jy"])
    assert (a["s857_err_jy"] > 0).all()
    # the central values do not depend on the Monte Carlo
    np.testing.assert_array_equal(a["s857_jy"], c["s857_jy"])


def _linear_sigma(fn, s, e, h=1e-6):
    """Linear error propagation by central differences (independent of the MC)."""
    var = 0.0
    for i in range(len(s)):
        up, dn = list(s), list(s)
        up[i] = s[i] * (1 + h)
        dn[i] = s[i] * (1 - h)
        d = (fn(*up) - fn(*dn)) / (2 * h * s[i])
        var = var + (d * e[i]) ** 2
    return np.sqrt(var)


@pytest.mark.parametrize("kind", ["greybody", "two_component"])
def test_monte_carlo_error_matches_linear_propagation_for_small_errors(kind):
    # 1 % errors: the predictions are near-linear, so the MC sigma (half the 16-84 range)
    # must agree with first-order propagation; 4000 draws give ~3 % sampling scatter.
    if kind == "greybody":
        row = _galactic_row(10.0, 30.0, err_frac=0.01)

        def fn(s25, s60, s100):
            return sed.solve_greybody([s60], [s100], beta=2.3).predict_jy(857e9)[0]
    else:
        row = _galaxy_row(0.05, 40.0, 10.0, err_frac=0.01)

        def fn(s25, s60, s100):
            return sed.solve_two_component([s25], [s60], [s100]).predict_jy(857e9)[0]

    s = [row[f"fnu_{b}"] for b in (25, 60, 100)]
    e = [row[f"e_fnu_{b}"] for b in (25, 60, 100)]
    ref = _linear_sigma(fn, s, e)
    pred = flux.predict_fluxes(_frame([row] * 5), n_mc=4000, seed=0)
    np.testing.assert_allclose(pred["s857_err_jy"], ref, rtol=0.08)
    assert (pred["mc_ok_frac"] == 1.0).all()


def test_missing_columns_and_bad_class_raise_input_error():
    df = _frame([_galactic_row(10.0, 30.0)])
    with pytest.raises(InputError, match="e_fnu_60"):
        flux.predict_fluxes(df.drop(columns=["e_fnu_60"]))
    bad = df.assign(**{"class": "star"})
    with pytest.raises(InputError, match="row 1, column class: 'star'"):
        flux.predict_fluxes(bad)
    with pytest.raises(InputError, match="n_mc"):
        flux.predict_fluxes(df, n_mc=-1)


# ------------------------------------------------------------------ bandpasses
def _read_bandpass_csv(root, f):
    raw = pd.read_csv(root / "planck_rimo_insdb" / "bandpasses" / f"bandpass{f}__planck2018.csv")
    nu = raw["wavenumber_invcm"].to_numpy() * 299792458.0 * 100
    tr = raw["transmission"].to_numpy()
    keep = nu > 0
    return nu[keep], tr[keep]


@pytest.mark.parametrize("f", [353, 545, 857])
def test_band_flux_of_nu_minus_one_spectrum_is_its_monochromatic_flux(f):
    bp = bandpass.load_planck_bandpass(f)  # the package copy: no validation data needed
    assert bp.nu_c_hz == f * 1e9
    assert Path(bp.source).parent == bandpass.package_bandpass_dir()
    np.testing.assert_allclose(bp.band_flux_jy(3.0 * bp.nu_c_hz / bp.nu_hz), 3.0, rtol=1e-12)


@pytest.mark.parametrize("f", [353, 545, 857])
def test_band_predictions_match_direct_integration(shared_data, f):
    rows = [_galaxy_row(0.05, 40.0, 10.0), _galactic_row(10.0, 17.0)]
    pred = flux.predict_fluxes(_frame(rows), n_mc=0, band=True)
    nu, tr = _read_bandpass_csv(shared_data, f)
    norm = np.trapezoid(f * 1e9 / nu * tr, nu)
    gal = _grey(nu, 0.05, 40.0, 2) + _grey(nu, 10.0, 20.9, 2)
    grey = _grey(nu, 10.0, 17.0, 2.3)
    ref = [np.trapezoid(gal * tr, nu) / norm, np.trapezoid(grey * tr, nu) / norm]
    np.testing.assert_allclose(pred[f"s{f}_band_jy"], ref, rtol=1e-4)
    # dust spectra rise faster than nu^-1, so the band flux exceeds the monochromatic one
    assert (pred[f"s{f}_band_jy"] > pred[f"s{f}_jy"]).all()


def test_fits_and_csv_bandpasses_agree(shared_data):
    fits_path = shared_data / "planck_hfi_rimo_r300_subset" / "HFI_RIMO_R3.00.fits"
    if not fits_path.exists():
        pytest.skip(f"{fits_path} absent")
    a = bandpass.load_planck_bandpass(857)
    b = bandpass.load_planck_bandpass(857, str(fits_path))
    np.testing.assert_allclose(a.greybody_factor([15.0, 30.0, 60.0], 2.0),
                               b.greybody_factor([15.0, 30.0, 60.0], 2.0), rtol=1e-6)  # fmt: skip


@pytest.mark.parametrize("f", [353, 545, 857])
def test_package_bandpasses_are_the_rimo_curves(shared_data, f):
    # The shipped copy holds every row of the RIMO R3.00 channel bandpass, unchanged.
    nu, tr = _read_bandpass_csv(shared_data, f)
    bp = bandpass.load_planck_bandpass(f)
    np.testing.assert_array_equal(bp.nu_hz, nu)
    np.testing.assert_array_equal(bp.transmission, tr)
    # and the explicit-file path reads the original to the same colour factors
    orig = shared_data / "planck_rimo_insdb" / "bandpasses" / f"bandpass{f}__planck2018.csv"
    b = bandpass.load_planck_bandpass(f, str(orig))
    t = [12.0, 20.9, 35.0, 80.0]
    np.testing.assert_array_equal(bp.greybody_factor(t, 2.0), b.greybody_factor(t, 2.0))


@pytest.mark.parametrize("band", ["IRAS_12", "IRAS_25", "IRAS_60", "IRAS_100", "SPIRE_350"])
def test_package_transmissions_are_the_chrisfit_curves(shared_data, band):
    nu, tr = _read_transmission(shared_data, band)
    bp = bandpass.load_transmission_dat(band)
    assert Path(bp.source).parent == bandpass.package_bandpass_dir()
    keep = np.isfinite(nu) & np.isfinite(tr) & (nu > 0)
    np.testing.assert_array_equal(bp.nu_hz, nu[keep])
    np.testing.assert_array_equal(bp.transmission, tr[keep])


def test_band_prediction_needs_no_validation_data(tmp_path, monkeypatch):
    # A downloader's view: no validation folder anywhere. A greybody's band flux exceeds
    # its monochromatic value (dust spectra rise faster than the nu^-1 reference).
    import catalog.paths

    monkeypatch.delenv("POINTCAL_SHARED_DATA", raising=False)
    monkeypatch.setattr(catalog.paths, "shared_data_dir", lambda: None)
    pred = flux.predict_fluxes(_frame([_galactic_row(10.0, 30.0)]), n_mc=0, band=True)
    for f in (353, 545, 857):
        assert pred[f"s{f}_band_jy"].iloc[0] > pred[f"s{f}_jy"].iloc[0] > 0


def test_missing_bandpass_data_raises_input_error(tmp_path, monkeypatch):
    monkeypatch.setattr(bandpass, "package_bandpass_dir", lambda: tmp_path)
    bandpass.load_planck_bandpass.cache_clear()
    bandpass.load_transmission_dat.cache_clear()
    try:
        with pytest.raises(InputError, match=r"planck_hfi_353.csv.*pass a bandpass file"):
            flux.predict_fluxes(_frame([_galactic_row(10.0, 30.0)]), n_mc=0, band=True)
        with pytest.raises(InputError, match=r"transmissions.dat.*Transmissions.dat"):
            bandpass.load_transmission_dat("IRAS_60")
        with pytest.raises(InputError, match="not found"):
            bandpass.load_planck_bandpass(353, str(tmp_path / "nope.csv"))
        (tmp_path / "bad.csv").write_text("a,b\n1,2\n")
        with pytest.raises(InputError, match="wavenumber_invcm"):
            bandpass.load_planck_bandpass(353, str(tmp_path / "bad.csv"))
    finally:
        bandpass.load_planck_bandpass.cache_clear()
        bandpass.load_transmission_dat.cache_clear()


def test_full_scale_prediction_runs():
    # 245,889 synthetic rows: every path at scale (timing is in benchmarks/bench_sed.py)
    from catalog.synthetic import make_synthetic_sky

    psc, pscz = make_synthetic_sky(seed=5)
    psc["class"] = np.where(psc["name"].isin(pscz["iras_name"]), "extragalactic", "galactic")
    pred = flux.predict_fluxes(psc, n_mc=20, seed=0)
    assert len(pred) == len(psc)
    has = pred["sed_model"] != "none"
    assert has.sum() > 1000
    assert np.isfinite(pred.loc[has, "s857_jy"]).all() and (pred.loc[has, "s857_jy"] > 0).all()
    summ = flux.summarise_flags(pred)
    assert sum(summ["flags"].values()) == len(psc)
    assert summ["s25_upper_limit"] == int((pred["sed_flag"] == "s25_upper_limit").sum())


# ------------------------------------------------------------------ IRAS colour correction
def _read_transmission(root, band):
    """Parse a band block of Transmissions.dat (independently of catalog.bandpass)."""
    lam, tr, inside = [], [], False
    for line in (root / "dustpedia_chrisfit" / "Transmissions.dat").read_text().splitlines():
        if line.startswith("band,"):
            if inside:
                break
            inside = line.split(",", 1)[1].strip() == band
            continue
        if inside:
            try:
                a, b = (float(x) for x in line.split(",")[:2])
            except ValueError:
                continue
            lam.append(a)
            tr.append(b)
    nu = 299792458.0 / (np.array(lam) * 1e-6)
    order = np.argsort(nu)
    return nu[order], np.array(tr)[order]


@pytest.mark.parametrize("b", [25, 60, 100])
def test_iras_curves_reproduce_the_published_power_law_colour_corrections(shared_data, b):
    # Colour_Corrections_IRAS.csv: K for S ~ nu^alpha, quoted to 2 decimals (the 12 um
    # curve, unused here, agrees to 2.5 % only).
    table = pd.read_csv(shared_data / "dustpedia_chrisfit" / "Colour_Corrections_IRAS.csv")
    bp = bandpass.load_transmission_dat(f"IRAS_{b}")
    k = [bp.band_flux_jy((bp.nu_hz / bp.nu_c_hz) ** a) for a in table["alpha"]]
    np.testing.assert_allclose(k, table[f"K{b}"], atol=0.0151)


def test_iras_colour_correction_recovers_models_from_band_quoted_fluxes(shared_data):
    # Quote fluxes the IRAS way (band-integrated, nu^-1 convention) for known models; with
    # iras_colour=True the fit must recover the generating parameters.
    curves = {b: _read_transmission(shared_data, f"IRAS_{b}") for b in (25, 60, 100)}

    def quoted(spec_fn, b):
        nu, tr = curves[b]
        nu0 = NU[b]
        return np.trapezoid(spec_fn(nu) * tr, nu) / np.trapezoid(nu0 / nu * tr, nu)

    rows, truth = [], []
    for t in (18.0, 30.0, 60.0):
        fn = lambda nu, t=t: _grey(nu, 10.0, t, 2.3)  # noqa: E731
        r = _galactic_row(10.0, t, err_frac=0.05)
        for b in (25, 60, 100):
            r[f"fnu_{b}"] = quoted(fn, b)
        rows.append(r)
        truth.append(("t_k", t, _grey(857e9, 10.0, t, 2.3)))
    for tw in (35.0, 60.0):
        fn = lambda nu, tw=tw: _grey(nu, 0.05, tw, 2) + _grey(nu, 10.0, 20.9, 2)  # noqa: E731
        r = _galaxy_row(0.05, tw, 10.0, err_frac=0.05)
        for b in (25, 60, 100):
            r[f"fnu_{b}"] = quoted(fn, b)
        rows.append(r)
        truth.append(("t_warm_k", tw, fn(857e9)))
    df = _frame(rows)
    plain = flux.predict_fluxes(df, n_mc=0)
    cc = flux.predict_fluxes(df, n_mc=50, iras_colour=True)
    for i, (col, t, s857) in enumerate(truth):
        assert cc[col].iloc[i] == pytest.approx(t, rel=1e-5)
        assert cc["s857_jy"].iloc[i] == pytest.approx(s857, rel=1e-5)
        assert plain[col].iloc[i] != pytest.approx(t, rel=1e-3)  # uncorrected inputs are off
    assert np.isfinite(cc[["iras_k25", "iras_k60", "iras_k100", "s857_err_jy"]]).all().all()


def test_monte_carlo_with_large_errors_reports_failed_realisations():
    # 50 % errors: some draws are non-positive or have no physical solution; they are
    # dropped (mc_ok_frac < 1) and the error stays finite and positive.
    rows = [_galaxy_row(0.05, 40.0, 10.0, err_frac=0.5) for _ in range(4)]
    pred = flux.predict_fluxes(_frame(rows), n_mc=400, seed=2)
    assert (pred["mc_ok_frac"] < 1).all() and (pred["mc_ok_frac"] > 0.3).all()
    assert np.isfinite(pred["s857_err_jy"]).all() and (pred["s857_err_jy"] > 0).all()


def test_empty_input_gives_empty_frame():
    df = _frame([_galactic_row(10.0, 30.0)]).iloc[:0]
    pred = flux.predict_fluxes(df, n_mc=10)
    assert len(pred) == 0 and "s857_err_jy" in pred.columns
    assert flux.summarise_flags(pred) == {
        "n": 0, "models": {}, "flags": {}, "s25_upper_limit": 0, "no_physical_solution": 0,
    }  # fmt: skip


def test_monte_carlo_memory_estimate_bounds_and_follows_the_allocation():
    # it counted every source's draws at once: 12.7 GB for a run that peaked at 1.2 GB
    import tracemalloc

    from catalog.resources import flux_mc_bytes

    rows = [_galactic_row(1e-8 * (1 + i % 7), 25.0 + i % 11, err_frac=0.1) for i in range(6000)]
    df = _frame(rows)
    n_mc = 200
    tracemalloc.start()
    flux.predict_fluxes(df, n_mc=n_mc, seed=1)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    est = flux_mc_bytes(len(df), n_mc)
    # a bound, and beyond its fixed 50 MB allowance not several times the work arrays
    assert peak < est and est - 50e6 < 3 * peak
