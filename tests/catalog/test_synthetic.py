"""The synthetic sky: deterministic, PSC-format, with its populations and masks.

Its calibration to the published statistics is tested in test_sky_calibration.py."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from catalog.errors import InputError
from catalog.selection import stellar_mask
from catalog.synthetic import DETECTION_LIMIT_JY, make_synthetic_sky


@pytest.fixture(scope="module")
def sky():
    return make_synthetic_sky()


def test_full_size_and_attrs(sky):
    psc, pscz = sky
    assert len(psc) == 245_889
    for df in (psc, pscz):
        assert df.attrs["sky"] == "synthetic"
        assert df.attrs["synthetic"] is True
        assert df.attrs["source"] == "synthetic seed=2003"


def test_deterministic_and_seed_dependent():
    a = make_synthetic_sky(5000, seed=7)
    b = make_synthetic_sky(5000, seed=7)
    pd.testing.assert_frame_equal(a[0], b[0])
    pd.testing.assert_frame_equal(a[1], b[1])
    c = make_synthetic_sky(5000, seed=8)
    assert not np.array_equal(a[0]["fnu_60"].to_numpy(), c[0]["fnu_60"].to_numpy())


def test_schema(sky):
    psc, pscz = sky
    bands = (12, 25, 60, 100)
    expected = ["name", "ra_deg", "dec_deg"]
    for pre in ("fnu_", "e_fnu_", "q_", "cc_"):
        expected += [f"{pre}{b}" for b in bands]
    assert list(psc.columns[: len(expected)]) == expected
    for b in bands:
        assert psc[f"fnu_{b}"].dtype == np.float64
        assert psc[f"q_{b}"].dtype == np.int8
        assert set(np.unique(psc[f"q_{b}"])) <= {1, 2, 3}
        assert set(psc[f"cc_{b}"].unique()) <= set("ABCDE")
        assert (psc[f"fnu_{b}"] > 0).all() and (psc[f"e_fnu_{b}"] > 0).all()
    assert psc["ra_deg"].between(0, 360).all() and psc["dec_deg"].between(-90, 90).all()
    assert list(pscz.columns) == ["pscz_id", "iras_name", "ra_deg", "dec_deg"]
    # every source is detected in at least one band (as in the real PSC)
    q = psc[[f"q_{b}" for b in bands]].to_numpy()
    assert (q > 1).any(axis=1).all()


def test_names_unique_and_from_b1950(sky):
    """Names are HHMMm+DDMM of the B1950 position, recomputed here independently."""
    import astropy.units as u
    from astropy.coordinates import FK4, FK5, SkyCoord

    psc, _ = sky
    assert psc["name"].is_unique
    assert psc["name"].str.fullmatch(r"\d{5}[+-]\d{4}").all()
    sub = psc.sample(300, random_state=1)
    c = SkyCoord(sub["ra_deg"].to_numpy() * u.deg, sub["dec_deg"].to_numpy() * u.deg,
                 frame=FK5(equinox="J2000"))  # fmt: skip
    b = c.transform_to(FK4(equinox="B1950", obstime="B1950"))
    for name, ra, dec in zip(sub["name"], b.ra.deg, b.dec.deg, strict=True):
        minutes = ra / 15.0 * 60.0
        hh, mm = int(minutes // 60), minutes % 60
        sign = "-" if dec < 0 else "+"
        dd, dm = int(abs(dec)), int((abs(dec) * 60) % 60)
        ref = f"{hh:02d}{int(mm):02d}{int((mm * 10) % 10)}{sign}{dd:02d}{dm:02d}"
        assert name == ref


def _gal(psc):
    import astropy.units as u
    from astropy.coordinates import FK5, SkyCoord

    c = SkyCoord(psc["ra_deg"].to_numpy() * u.deg, psc["dec_deg"].to_numpy() * u.deg,
                 frame=FK5(equinox="J2000"))  # fmt: skip
    return c.galactic.l.deg, c.galactic.b.deg


def test_galactic_population_in_plane_and_inner_galaxy(sky):
    psc, _ = sky
    g = psc[psc["synth_pop"] == "compact_hii"]
    lon, lat = _gal(g)
    assert np.mean(np.abs(lat) < 5) > 0.8
    inner = np.sum((lon < 60) | (lon > 300))
    outer = np.sum((lon > 120) & (lon < 240))
    assert inner > 3 * outer


def test_no_source_in_the_coverage_gaps_and_pscz_mask_area(sky):
    """No PSC source in the IRAS coverage gaps; the PSCz mask covers ~16 % of the sky
    (the PSCz's published coverage is 84 %), checked on uniform points on the sphere."""
    from catalog.synthetic import in_coverage_gap, in_pscz_mask

    psc, pscz = sky
    lon, lat = _gal(psc)
    assert not in_coverage_gap(lon, lat).any()
    rng = np.random.default_rng(0)
    u_l = rng.uniform(0, 360, 400_000)
    u_b = np.degrees(np.arcsin(rng.uniform(-1, 1, 400_000)))
    assert np.mean(in_pscz_mask(u_l, u_b)) == pytest.approx(0.16, abs=0.015)
    assert np.mean(in_coverage_gap(u_l, u_b)) == pytest.approx(0.03, abs=0.01)
    import astropy.units as u
    from astropy.coordinates import FK5, SkyCoord

    c = SkyCoord(pscz["ra_deg"].to_numpy() * u.deg, pscz["dec_deg"].to_numpy() * u.deg,
                 frame=FK5(equinox="J2000")).galactic  # fmt: skip
    # PSCz positions are ~10 arcsec from the PSC ones: a 0.05 deg margin at the edges
    inside = in_pscz_mask(c.l.deg, c.b.deg)
    edge = in_pscz_mask(c.l.deg, c.b.deg + 0.05) != in_pscz_mask(c.l.deg, c.b.deg - 0.05)
    assert not (inside & ~edge).any()


def test_ecliptic_rotation_matches_astropy():
    import astropy.units as u
    from astropy.coordinates import BarycentricTrueEcliptic, SkyCoord

    from catalog.synthetic import ecliptic_from_galactic

    rng = np.random.default_rng(1)
    lon, lat = rng.uniform(0, 360, 200), rng.uniform(-89, 89, 200)
    e = SkyCoord(l=lon * u.deg, b=lat * u.deg, frame="galactic").transform_to(
        BarycentricTrueEcliptic(equinox="J2000")
    )
    el, eb = ecliptic_from_galactic(lon, lat)
    assert np.allclose(eb, e.lat.deg, atol=1e-6)
    assert np.allclose(np.mod(el - e.lon.deg + 180, 360) - 180, 0, atol=1e-6)


def test_galaxies_isotropic_with_euclidean_counts(sky):
    psc, _ = sky
    g = psc[psc["synth_pop"] == "galaxy"]
    _, lat = _gal(g)
    # isotropic (outside the coverage gaps): P(|b| < 30 deg) = sin(30 deg) = 0.5
    assert abs(np.mean(np.abs(lat) < 30) - 0.5) < 0.02
    s = g.loc[g["q_60"] == 3, "fnu_60"].to_numpy()
    s1, s2 = 3.0, 30.0  # well above the detection limit
    slope = np.log(np.sum(s >= s2) / np.sum(s >= s1)) / np.log(s2 / s1)
    assert slope == pytest.approx(-1.5, abs=0.15)


def test_upper_limits(sky):
    psc, _ = sky
    faint = psc[(psc["synth_pop"] == "galaxy") & (psc["fnu_60"] < 1.0)]
    assert np.mean(faint["q_25"] == 1) > 0.8 and np.mean(faint["q_12"] == 1) > 0.8
    for b in (12, 25, 60, 100):
        lim = psc.loc[psc[f"q_{b}"] == 1, f"fnu_{b}"]
        assert (lim >= DETECTION_LIMIT_JY[b]).all()  # a limit is never below the nominal one


def test_errors_are_integer_percents_in_jy(sky):
    psc, _ = sky
    for b in (12, 25, 60, 100):
        pct = 100 * psc[f"e_fnu_{b}"] / psc[f"fnu_{b}"]
        assert np.allclose(pct, np.rint(pct), atol=1e-6)
        assert pct.between(3, 40).all()


def test_grades_follow_point_likeness(sky):
    psc, _ = sky
    det = psc[psc["q_100"] == 3]
    frac_a = det.groupby("synth_pop")["cc_100"].apply(lambda s: np.mean(s.isin(["A", "B"])))
    assert frac_a["galaxy"] > 0.5
    assert frac_a["cirrus"] < 0.05
    assert frac_a["galaxy"] > frac_a["compact_hii"] > frac_a["cirrus"]


def test_stellar_control_sample_non_empty_and_stellar(sky):
    psc, _ = sky
    m = stellar_mask(psc)
    assert m.sum() >= 20
    assert np.mean(psc.loc[m, "synth_pop"].isin(["star", "evolved"])) > 0.9


def test_pscz_lists_bright_galaxies(sky):
    psc, pscz = sky
    assert pscz["pscz_id"].is_unique
    named = pscz.loc[pscz["iras_name"] != "", "iras_name"]
    assert len(named) > 0.9 * len(pscz)
    pop = psc.set_index("name")["synth_pop"]
    assert (pop.loc[named.to_numpy()] == "galaxy").all()
    assert (pscz["iras_name"] == "").sum() > 0  # some need the positional fallback
    from catalog.synthetic import in_pscz_mask

    lon, lat = _gal(psc)
    bright = (psc["synth_pop"] == "galaxy") & (psc["fnu_60"] >= 0.6) & (psc["q_60"] >= 2)
    # off the mask (0.1 deg margin for rounding)
    bright &= ~in_pscz_mask(lon, lat + 0.1) & ~in_pscz_mask(lon, lat - 0.1)
    listed = psc["name"].isin(set(named))
    assert listed[bright].mean() > 0.85


def test_n_galaxies_and_bad_sizes():
    psc, _ = make_synthetic_sky(2000, seed=3, n_galaxies=500)
    assert (psc["synth_pop"] == "galaxy").sum() == 500
    assert len(psc) == 2000
    with pytest.raises(InputError, match="n_galaxies"):
        make_synthetic_sky(100, n_galaxies=200)
    with pytest.raises(InputError, match="n_rows"):
        make_synthetic_sky(3)


def test_upper_limits_bound_the_true_flux():
    """A quoted upper limit bounds the true flux, also for sources just below threshold."""
    from catalog.synthetic import BANDS_UM, _measure

    rng = np.random.default_rng(11)
    n = 40_000
    nominal = np.array([DETECTION_LIMIT_JY[b] for b in BANDS_UM])[:, None]
    # high latitude (no confusion), point-like; true fluxes straddle the threshold
    s_true = nominal * rng.uniform(0.3, 1.5, (4, n))
    quoted, _, q, _ = _measure(rng, s_true, np.full(n, 90.0), np.zeros(n))
    lim = q == 1
    assert lim.sum() > 0.2 * lim.size  # plenty of limits, including true > threshold
    assert (s_true[lim] > nominal.repeat(n, axis=1)[lim]).sum() > 1000
    # a 3-sigma bound: violated only by rare noise excursions
    assert np.mean(s_true[lim] > quoted[lim]) < 0.005
    assert (quoted[lim] >= nominal.repeat(n, axis=1)[lim]).all()


def test_galaxy_colours_admit_the_two_component_model(sky):
    """Galaxies follow warm + cold (~20.9 K) dust: S60/S100 is warmer than the cold
    component alone for nearly all of them, so the SPEC 1.4 solve has a solution."""
    from catalog.flux import FLAG_NO_SOLUTION, predict_fluxes

    psc, _ = sky
    g = psc[(psc["synth_pop"] == "galaxy") & (psc["q_60"] == 3) & (psc["q_100"] == 3)]
    assert len(g) > 1000
    # colour of a beta = 2 greybody at 20.9 K, written out independently of catalog.sed
    x60, x100 = 14387.77 / (60 * 20.9), 14387.77 / (100 * 20.9)
    cold_ratio = (100 / 60) ** 5 * np.expm1(x100) / np.expm1(x60)
    ratio = g["fnu_60"] / g["fnu_100"]
    assert np.mean(ratio <= cold_ratio) < 0.05
    # IRAS galaxies are warm at 60/100 um: median S60/S100 between 0.25 and 0.8
    assert 0.25 < np.median(ratio) < 0.8
    pred = predict_fluxes(g.assign(**{"class": "extragalactic"}), n_mc=0)
    assert np.mean(pred["sed_flag"] == FLAG_NO_SOLUTION) < 0.05
    # ...but the scatter of T_c around 20.9 K leaves a few without one (exercises the flag)
    assert (pred["sed_flag"] == FLAG_NO_SOLUTION).sum() > 0


def test_halton_quantiles_are_uniform_and_evenly_spread():
    """The variance-reduced quantiles: each coordinate uniform on [0, 1), spread far more
    evenly than independent draws (KS D well below the iid 1 % critical value, a
    low-discrepancy set's D ~ log(n)/n), also in pairs of coordinates, and seeded."""
    from catalog.synthetic import _halton

    n = 20_000
    u = _halton(np.random.default_rng(5), n, 4)
    assert u.shape == (4, n) and (u > 0).all() and (u < 1).all()
    iid_crit = 1.628 / np.sqrt(n)
    grid = np.linspace(0, 1, 201)
    for x in u:
        ecdf = np.searchsorted(np.sort(x), grid) / n
        assert np.max(np.abs(ecdf - grid)) < 0.1 * iid_crit
    # any box [0, a) x [0, b) holds n a b points to within a few per mille of n
    for i, j in ((0, 1), (1, 2), (0, 3), (2, 3)):
        for a in (0.1, 0.37, 0.5, 0.9):
            for b in (0.05, 0.33, 0.71):
                frac = np.mean((u[i] < a) & (u[j] < b))
                assert abs(frac - a * b) < 0.003, (i, j, a, b, frac)
    # seeded: same seed same set, another seed another set
    assert np.array_equal(u, _halton(np.random.default_rng(5), n, 4))
    assert not np.allclose(u, _halton(np.random.default_rng(6), n, 4))


def test_broken_power_law_quantiles():
    """N(>S) ~ S^-a1 from s_min, S^-a2 above the break, continuous: the fraction of
    quantiles above S equals the analytic survival function."""
    from catalog.synthetic import _broken_power_law

    u = (np.arange(200_000) + 0.5) / 200_000
    s = _broken_power_law(u, 2.0, 0.7, 50.0, 1.4)
    assert s.min() >= 2.0 and np.all(np.diff(s) > 0)

    def survival(x):
        y_b = (50.0 / 2.0) ** -0.7
        return np.where(x < 50.0, (x / 2.0) ** -0.7, y_b * (x / 50.0) ** -1.4)

    for x in (3.0, 10.0, 49.0, 51.0, 200.0, 2000.0):
        assert np.mean(s >= x) == pytest.approx(float(survival(x)), abs=2e-5)
    # without a break: a single power law
    s1 = _broken_power_law(u, 2.0, 1.5)
    assert np.mean(s1 >= 20.0) == pytest.approx(10**-1.5, abs=2e-5)
