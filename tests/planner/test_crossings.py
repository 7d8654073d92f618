"""Crossings: exact passages vs an independent brute force; coverage; A = 0 equivalence."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from catalog.errors import InputError
from planner import crossings as cx
from planner.instrument import Instrument
from planner.scanning import Ecliptic, Sinusoidal
from tests.fakes import sky_columns

YEAR = 365.25
ARCMIN = np.pi / 180 / 60
REACH = 8.0  # arcmin, fixed so the reference below does not depend on the default


@pytest.fixture(scope="module")
def inst():
    return Instrument.load("planck-hfi-857")


def _catalog(n, seed=0, elat_max=90.0):
    rng = np.random.default_rng(seed)
    lon = rng.uniform(0, 360, n)
    s = np.sin(np.radians(elat_max))
    lat = np.degrees(np.arcsin(rng.uniform(-s, s, n)))
    return pd.DataFrame(
        {
            "name": [f"src{i:05d}" for i in range(n)],
            "class": np.where(rng.random(n) < 0.5, "galactic", "extragalactic"),
            # positions given in ecliptic coordinates, the others consistent with them
            # (compute_crossings refuses ecliptic columns that are not those of ra/dec)
            **sky_columns(lon, lat),
            "s857_jy": rng.uniform(1, 50, n),
        }
    )


def _row_centre(inst):
    y = inst.cross_scan_rad(0.0)
    return 0.5 * (y.max() + y.min())


def _brute_force(cat, lon_s, lat_s, target, reach):
    """Independent reference: spherical cos(omega) formula (SPEC 2.3) on every ring."""
    b = np.radians(cat["elat_deg"].to_numpy())[:, None]
    lam = np.radians(cat["elon_deg"].to_numpy())[:, None]
    cosw = np.cos(b) * np.cos(lat_s) * np.cos(lam - lon_s) + np.sin(b) * np.sin(lat_s)
    d = np.arccos(np.clip(cosw, -1, 1)) - target
    rows = []
    for i in range(len(cat)):
        inside = np.abs(d[i]) <= reach
        k = 0
        while k < len(inside):
            if inside[k]:
                k0 = k
                while k < len(inside) and inside[k]:
                    k += 1
                run = np.arange(k0, k)
                best = run[np.argmin(np.abs(d[i, run]))]
                rows.append((i, best, d[i, best], k - k0))
            else:
                k += 1
    return pd.DataFrame(rows, columns=["source_index", "ring", "d", "n_rings"]), d


def test_ecliptic_matches_brute_force(inst):
    cat = _catalog(120, seed=1)
    out = cx.compute_crossings(cat, Ecliptic(), inst, reach_arcmin=REACH)
    k = np.arange(8766)
    lon_s = 2 * np.pi * k / (24 * YEAR)
    target = np.radians(85.0) + _row_centre(inst)
    ref, d = _brute_force(cat, lon_s, np.zeros_like(lon_s), target, REACH * ARCMIN)
    assert len(ref) > 200
    assert list(zip(out.source_index, out.ring, strict=True)) == list(
        zip(ref.source_index, ref.ring, strict=True)
    )
    np.testing.assert_array_equal(out["passage_rings"], ref["n_rings"])
    np.testing.assert_allclose(
        out["cross_scan_arcmin"], (ref["d"] + _row_centre(inst)) / ARCMIN, atol=1e-6
    )
    # step: the hourly spin-axis step of the ecliptic trajectory
    np.testing.assert_allclose(out["step_arcmin"], 360 / YEAR / 24 * 60, rtol=1e-9)
    # phase from the ecliptic: sin(psi) = |sin(beta)| / sin(omega_1) on ring 1 of the pair
    ka = np.minimum(out["ring"], out["ring2"]).to_numpy()
    beta = np.radians(out["elat_deg"].to_numpy())
    w1 = d[out["source_index"].to_numpy(), ka] + target
    psi = np.degrees(np.arcsin(np.clip(np.abs(np.sin(beta)) / np.sin(w1), 0, 1)))
    np.testing.assert_allclose(out["phase_deg"], psi, atol=1e-6)
    # the pair brackets the row centre whenever D changes sign there
    i = out["source_index"].to_numpy()
    da, db = d[i, out["ring"]], d[i, out["ring2"]]
    assert np.all(np.abs(out["ring"] - out["ring2"]) == 1)
    assert np.array_equal(out["bracketed"].to_numpy(), da * db <= 0)
    assert out["bracketed"].mean() > 0.9
    np.testing.assert_allclose(out["time_days"], out["ring"] / 24.0)
    np.testing.assert_array_equal(out["week"], np.floor(out["ring"] / 24.0 / 7).astype(int))


def test_sinusoidal_matches_brute_force(inst):
    cat = _catalog(80, seed=2)
    a, n, phi = 10.0, 4.0, 30.0
    out = cx.compute_crossings(cat, Sinusoidal(a, n, phi), inst, reach_arcmin=REACH)
    k = np.arange(8766)
    lon_s = 2 * np.pi * k / (24 * YEAR)
    lat_s = np.radians(a) * np.sin(n * lon_s + np.radians(phi))
    target = np.radians(85.0) + _row_centre(inst)
    ref, _ = _brute_force(cat, lon_s, lat_s, target, REACH * ARCMIN)
    assert list(zip(out.source_index, out.ring, strict=True)) == list(
        zip(ref.source_index, ref.ring, strict=True)
    )
    # the step is the actual angle between the pair's spin axes (longer than 2.46')
    za = np.stack([np.cos(lat_s) * np.cos(lon_s), np.cos(lat_s) * np.sin(lon_s), np.sin(lat_s)], 1)
    step = np.degrees(np.arccos(np.clip(np.sum(za[out.ring] * za[out.ring2], 1), -1, 1))) * 60
    np.testing.assert_allclose(out["step_arcmin"], step, rtol=1e-6)
    assert out["step_arcmin"].max() > 1.1 * 360 / YEAR / 24 * 60
    # phase on ring 1's circle from the plane through the two axes:
    # p = cos(w1) z1 + sin(w1) (cos(psi) e1 + sin(psi) n)  =>  sin(psi) = |p . n| / sin(w1)
    ka = np.minimum(out.ring, out.ring2).to_numpy()
    kb = np.maximum(out.ring, out.ring2).to_numpy()
    nrm = np.cross(za[ka], za[kb])
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    lam, bet = np.radians(out["elon_deg"]), np.radians(out["elat_deg"])
    p = np.stack([np.cos(bet) * np.cos(lam), np.cos(bet) * np.sin(lam), np.sin(bet)], 1)
    w1 = np.arccos(np.sum(p * za[ka], 1))
    psi = np.degrees(np.arcsin(np.clip(np.abs(np.sum(p * nrm, 1)) / np.sin(w1), 0, 1)))
    np.testing.assert_allclose(out["phase_deg"], psi, atol=1e-5)
    assert ((out["phase_deg"] >= 0) & (out["phase_deg"] <= 90)).all()


def test_result_does_not_depend_on_coarse_sampling(inst):
    cat = _catalog(300, seed=3)
    ref = cx.compute_crossings(cat, Sinusoidal(6, 2, 10), inst, coarse_rings=1)
    for m in (2, 7, 48, 64, 400, 5000, None):
        out = cx.compute_crossings(cat, Sinusoidal(6, 2, 10), inst, coarse_rings=m)
        pd.testing.assert_frame_equal(out, ref)


def _epochs(times_days, gap_days=20.0):
    t = np.sort(np.asarray(times_days))
    if len(t) == 0:
        return 0
    gaps = np.diff(np.concatenate([t, [t[0] + YEAR]]))  # circular: the year wraps
    return max(1, int(np.sum(gaps > gap_days)))


def test_ecliptic_two_sky_coverages_a_year(inst):
    cat = _catalog(3000, seed=4)
    # plus 600 sources in the polar caps, 83 < |beta| < 86.5 deg
    rng = np.random.default_rng(40)
    cap = _catalog(600, seed=41)
    cap_lat = rng.choice([-1, 1], 600) * rng.uniform(83.0, 86.5, 600)
    cap = cap.assign(
        name=[f"cap{i:03d}" for i in range(600)], **sky_columns(cap["elon_deg"], cap_lat)
    )
    cat = pd.concat([cat, cap], ignore_index=True)
    out = cx.compute_crossings(cat, Ecliptic(), inst)
    by_src = out.groupby("source_index")["time_days"].apply(_epochs)
    epochs = np.zeros(len(cat), int)
    epochs[by_src.index.to_numpy()] = by_src.to_numpy()
    beta = np.abs(cat["elat_deg"].to_numpy())
    low = beta < 85.0
    assert low.sum() > 3000 and (low & (beta > 84)).sum() > 100
    assert np.all(epochs[low] == 2), np.unique(epochs[low], return_counts=True)
    # beyond alpha + row offset + reach (~85.7 deg) the scan never reaches the source
    assert (beta > 86.0).sum() > 50
    assert np.all(epochs[beta > 86.0] == 0)


def test_sinusoidal_zero_amplitude_reproduces_ecliptic_exactly(inst):
    cat = _catalog(2000, seed=5)
    e = cx.compute_crossings(cat, Ecliptic(start_lon_deg=17.0), inst)
    s = cx.compute_crossings(cat, Sinusoidal(0.0, 3, 77, start_lon_deg=17.0), inst)
    assert len(e) > 3000
    pd.testing.assert_frame_equal(e, s)


def test_snr_and_columns(inst):
    cat = _catalog(50, seed=6)
    out = cx.compute_crossings(cat, "ecliptic", inst)
    assert list(out.columns) == cx.OUTPUT_COLUMNS
    np.testing.assert_allclose(
        out["snr"], cat["s857_jy"].to_numpy()[out["source_index"]] / inst.noise_jy
    )
    assert (out["name"] == cat["name"].to_numpy()[out["source_index"]]).all()
    # default reach: row half extent (|rho| <= 3 deg) + 3 sigma, a few arcmin
    assert 4.0 < out.attrs["reach_arcmin"] < 15.0
    assert out.attrs["row_centre_arcmin"] == pytest.approx(_row_centre(inst) / ARCMIN)


def test_coordinates_from_radec_when_ecliptic_columns_absent(inst):
    # the north ecliptic pole (RA 18h, Dec 66.56 deg) and a point on the equator at the
    # vernal equinox (on the ecliptic, longitude 0)
    df = pd.DataFrame({"ra_deg": [270.0, 0.0], "dec_deg": [66.56071, 0.0]})
    c = cx.source_coordinates(df)
    assert c["elat_deg"].iloc[0] == pytest.approx(90.0, abs=0.01)
    assert c["elat_deg"].iloc[1] == pytest.approx(0.0, abs=0.01)
    assert min(c["elon_deg"].iloc[1], 360 - c["elon_deg"].iloc[1]) < 0.01


def test_missing_columns_named(inst):
    cat = _catalog(5).drop(columns=["s857_jy", "class"])
    cat.attrs["path"] = "cats/mine.parquet"
    with pytest.raises(InputError) as e:
        cx.compute_crossings(cat, "ecliptic", inst)
    msg = str(e.value)
    assert "cats/mine.parquet" in msg and "s857_jy" in msg and "class" in msg


def test_start_date_shifts_the_epochs(inst):
    cat = _catalog(200, seed=7, elat_max=60)
    a = cx.compute_crossings(cat, Ecliptic(start_lon_deg=0.0), inst)
    b = cx.compute_crossings(cat, Ecliptic(), inst, start="2009-03-20T12:00")  # anti-Sun ~180
    assert b.attrs["strategy"]["params"]["start_lon_deg"] == pytest.approx(180, abs=1)
    # starting half a year later: the same passages, ~182.6 days shifted (mod one year)
    ta = np.sort(a["time_days"].to_numpy() % YEAR)
    tb = np.sort(
        (b["time_days"].to_numpy() + b.attrs["strategy"]["params"]["start_lon_deg"] * YEAR / 360.0)
        % YEAR
    )
    assert abs(len(ta) - len(tb)) <= 4
    assert np.median(np.abs(ta[: min(len(ta), len(tb))] - tb[: min(len(ta), len(tb))])) < 1.0


def test_sources_without_flux_are_skipped(inst):
    cat = _catalog(300, seed=8, elat_max=60)
    ref = cx.compute_crossings(cat, "ecliptic", inst)
    bad = cat.copy()
    bad.loc[[3, 10, 11], "s857_jy"] = [np.nan, 0.0, -2.0]
    out = cx.compute_crossings(bad, "ecliptic", inst)
    assert not out["source_index"].isin([3, 10, 11]).any()
    keep = ~ref["source_index"].isin([3, 10, 11])
    pd.testing.assert_frame_equal(out, ref[keep].reset_index(drop=True))
    assert out.attrs["n_sources_skipped_no_flux"] == 3


def test_isotropic_sources_phase_distribution(inst):
    # Ecliptic strategy: a passage's phase psi (from the ecliptic) obeys
    # sin(beta) = sin(omega) sin(psi), omega = alpha + row offset. An isotropic sky has
    # sin(beta) uniform, so sin(psi) is uniform: the passages per 10-deg phase bin fall
    # as cos(psi) (the sky area swept per unit phase), not flat. Sources with |beta| < 80.
    cat = _catalog(4000, seed=6, elat_max=80.0)
    out = cx.compute_crossings(cat, Ecliptic(), inst)
    omega = np.radians(85.0) + _row_centre(inst)
    psi_max = np.arcsin(np.sin(np.radians(80.0)) / np.sin(omega))
    edges = np.radians(np.arange(0, 91, 10))
    cdf = np.sin(np.minimum(edges, psi_max)) / np.sin(psi_max)
    expected = np.diff(cdf) * len(out)
    counts, _ = np.histogram(out["phase_deg"], bins=np.arange(0, 91, 10))
    assert len(out) == pytest.approx(2 * len(cat), rel=0.01)  # two passages a year each
    ok = expected > 0
    z = (counts[ok] - expected[ok]) / np.sqrt(expected[ok])
    assert np.all(np.abs(z) < 5), (counts, np.round(expected))
    assert counts[0] > 3 * counts[7]  # strongly non-uniform: ~cos(psi)
    # psi > psi_max (~81 deg) would need |beta| > 80 (0.5 deg slack: the row's reach)
    assert out["phase_deg"].max() <= np.degrees(psi_max) + 0.5


def test_coordinates_added_once_give_the_same_crossings(inst):
    # a sweep adds the coordinates once; the crossings must not change
    cat = _catalog(300, seed=9, elat_max=70).drop(
        columns=["elon_deg", "elat_deg", "glon_deg", "glat_deg"]
    )
    full = cx.with_coordinates(cat)
    assert {"elon_deg", "elat_deg", "glon_deg", "glat_deg"} <= set(full.columns)
    assert cx.with_coordinates(full) is full
    pd.testing.assert_frame_equal(
        cx.compute_crossings(full, "ecliptic", inst), cx.compute_crossings(cat, "ecliptic", inst)
    )


@pytest.mark.parametrize(
    "z",
    [
        Sinusoidal(amplitude_deg=9.0, periods=3.0, phase_deg=40.0).ring_axes(20.0),
        # a stationary stretch: identical consecutive axes take the fallback plane
        np.repeat(Ecliptic().ring_axes(2.0), 2, axis=0),
    ],
)
def test_ring_pair_geometry_is_the_phase_frame_and_the_angle(z):
    from planner import geometry

    n, e1, step = cx._pair_geometry(z)
    n0, e10 = cx._phase_frame(z[:-1], z[1:])
    assert np.array_equal(n, n0) and np.array_equal(e1, e10)
    assert np.array_equal(step, geometry.angle_between_rad(z[:-1], z[1:]))
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0)
    np.testing.assert_allclose(np.sum(n * z[:-1], axis=1), 0.0, atol=1e-12)
