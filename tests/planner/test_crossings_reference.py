"""The root-finding crossing search against the ring-scanning reference (tests only).

Same passages (source, best ring, length), same pair of rings, same bracketing flag, and the
same phases, steps and offsets to float tolerance, on seeded random skies, every strategy
preset, sinusoidal and user trajectories (smooth and not), grazing sources and several
mission lengths.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner import crossings as cx
from planner import passages
from planner.instrument import Instrument
from planner.scanning import Ecliptic, PythonStrategy, Sinusoidal, list_strategies, load_strategy
from tests.fakes import sky_columns

from .reference_crossings import find_passages_by_ring_scan

EXACT = ["source_index", "name", "ring", "ring2", "week", "passage_rings", "bracketed"]


@pytest.fixture(scope="module")
def inst():
    return Instrument.load("planck-hfi-857")


def _sky(n, seed, lat_lo=-90.0, lat_hi=90.0):
    rng = np.random.default_rng(seed)
    lon = rng.uniform(0, 360, n)
    s0, s1 = np.sin(np.radians(lat_lo)), np.sin(np.radians(lat_hi))
    lat = np.degrees(np.arcsin(rng.uniform(s0, s1, n)))
    return pd.DataFrame(
        {
            "name": [f"r{i:05d}" for i in range(n)],
            "class": np.where(rng.random(n) < 0.5, "galactic", "extragalactic"),
            # ecliptic positions, the other coordinates consistent with them
            # (compute_crossings refuses columns that are not those of ra/dec)
            **sky_columns(lon, lat),
            "s857_jy": rng.uniform(1, 50, n),
        }
    )


def _ring_scan_with_pairs(P, Z, target_rad, reach_rad, **kw):
    # the pair straight from its definition, from the neighbours' D
    kw.pop("lon_rad", None)  # the closed form's hint (speed only): no use to a ring scan
    src, ring, d, n_rings = find_passages_by_ring_scan(P, Z, target_rad, reach_rad, **kw)
    K = len(Z)
    nb = []
    for k in (ring - 1, ring + 1):
        dk = np.full(len(src), np.nan)
        ok = (k >= 0) & (k < K)
        dk[ok] = np.arccos(np.clip(np.sum(P[src[ok]] * Z[k[ok]], axis=1), -1, 1)) - target_rad
        nb.append(dk)
    d_prev, d_next = nb
    ring2 = np.empty_like(ring)
    bracketed = np.zeros(len(src), bool)
    for i in range(len(src)):  # one passage at a time: the definition, not the vector code
        prev_br, next_br = d_prev[i] * d[i] <= 0, d_next[i] * d[i] <= 0
        if prev_br and next_br:  # D changes sign to both: the closer scan (earlier on ties)
            later = abs(d_next[i]) < abs(d_prev[i])
            ring2[i], bracketed[i] = ring[i] + (1 if later else -1), True
        elif prev_br:
            ring2[i], bracketed[i] = ring[i] - 1, True
        elif next_br:
            ring2[i], bracketed[i] = ring[i] + 1, True
        elif np.isnan(d_next[i]) or (not np.isnan(d_prev[i]) and abs(d_prev[i]) <= abs(d_next[i])):
            ring2[i] = ring[i] - 1
        else:
            ring2[i] = ring[i] + 1
    return src, ring, d, n_rings, ring2, bracketed


def _reference(monkeypatch, *args, **kw):
    with monkeypatch.context() as m:
        m.setattr(cx, "find_passages_and_pairs", _ring_scan_with_pairs)
        return cx.compute_crossings(*args, **kw)


def _assert_same(out, ref):
    assert len(out) == len(ref)
    for c in EXACT:
        np.testing.assert_array_equal(out[c].to_numpy(), ref[c].to_numpy(), err_msg=c)
    for c in ("phase_deg", "cross_scan_arcmin", "row_offset_arcmin", "step_arcmin", "time_days"):
        np.testing.assert_allclose(out[c], ref[c], rtol=0, atol=1e-8, err_msg=c)
    assert out.attrs == ref.attrs


class Wobble:
    """A smooth user trajectory: non-uniform longitude, two latitude harmonics."""

    def spin_axis(self, t):
        t = np.asarray(t, float)
        lon = np.radians(0.9856 * t + 8.0 * np.sin(2 * np.pi * t / 91.0))
        lat = np.radians(6.0 * np.sin(2 * np.pi * t / 30.0) + 2.0 * np.cos(2 * np.pi * t / 7.0))
        return np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], -1)


class Jumpy:
    """A non-smooth user trajectory: the axis jumps by up to a few degrees every ring."""

    def spin_axis(self, t):
        t = np.asarray(t, float)
        rng = np.random.default_rng(11)
        lon = np.radians(0.9856 * t) + rng.normal(0, 0.04, len(t))
        lat = rng.normal(0, 0.04, len(t))
        return np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], -1)


class Still:
    """A spin axis that stands still for two days in the middle of its drift."""

    def spin_axis(self, t):
        t = np.asarray(t, float)
        lon = np.radians(0.9856 * (np.minimum(t, 1.5) + np.maximum(t - 3.5, 0.0)))
        return np.stack([np.cos(lon), np.sin(lon), np.zeros_like(lon)], -1)


@pytest.mark.parametrize("name", [s["name"] for s in list_strategies()])
def test_every_preset_matches_the_ring_scan(inst, monkeypatch, name):
    cat = _sky(2500, seed=1)
    strat = load_strategy(name)
    out = cx.compute_crossings(cat, strat, inst)
    ref = _reference(monkeypatch, cat, strat, inst)
    assert len(ref) > 4000
    _assert_same(out, ref)


@pytest.mark.parametrize(
    "strat",
    [
        Sinusoidal(10.0, 4.0, 30.0),
        Sinusoidal(10.0, 1.0, 90.0),
        Sinusoidal(2.5, 2.0, 200.0, start_lon_deg=123.0),
        Sinusoidal(20.0, 3.0, 10.0, force=True),
        Sinusoidal(0.0, 3.0, 77.0, start_lon_deg=17.0),
        Ecliptic(start_lon_deg=250.0, rate_deg_per_day=-0.9856),
        Ecliptic(rate_deg_per_day=3.0, ring_hours=2.0),
        PythonStrategy(Wobble),
    ],
    ids=lambda s: s.label(),
)
def test_strategies_match_the_ring_scan(inst, monkeypatch, strat):
    cat = _sky(1500, seed=2)
    out = cx.compute_crossings(cat, strat, inst)
    ref = _reference(monkeypatch, cat, strat, inst)
    assert len(ref) > 2000
    _assert_same(out, ref)


def test_grazing_sources_near_the_scan_limit(inst, monkeypatch):
    # omega is smallest (|beta|) when the spin axis passes the source's longitude: sources
    # with |beta| within the reach of alpha + row offset see passages that touch the band
    # without crossing it, runs holding the extremum of omega, two passages that merge
    yc, reach = cx.row_geometry_rad(inst)
    edge = np.degrees(np.radians(inst.boresight_deg) + yc)
    r = np.degrees(reach)
    north = _sky(800, seed=3, lat_lo=edge - 1.5 * r, lat_hi=edge + 1.5 * r)
    south = _sky(800, seed=4, lat_lo=-edge - 1.5 * r, lat_hi=-edge + 1.5 * r)
    cat = pd.concat([north, south], ignore_index=True)
    cat["name"] = [f"g{i}" for i in range(len(cat))]
    for strat in (Ecliptic(), Sinusoidal(10.0, 2.0, 45.0), PythonStrategy(Wobble)):
        out = cx.compute_crossings(cat, strat, inst)
        ref = _reference(monkeypatch, cat, strat, inst)
        assert len(ref) > 300
        if not isinstance(strat, Sinusoidal):  # (its latitude excursion crosses these deeply)
            # grazing passages are in the sample: best ring far from the row centre
            assert (ref["row_offset_arcmin"].abs() > 0.5 * ref.attrs["reach_arcmin"]).sum() > 5
        _assert_same(out, ref)


@pytest.mark.parametrize("strat", [Ecliptic(), Sinusoidal(10.0, 2.0, 45.0)], ids=str)
def test_passages_cut_by_the_mission_edge_keep_only_those_with_their_pair(inst, strat):
    # near the ecliptic poles passages last days: a mission's first and last rings cut many.
    # A short mission's passages are the year's passages whose best ring it holds, and a
    # passage whose row-centre transit is outside it (best ring at its edge, no sign
    # change of D) is not one: the ring that brackets the source is not in the mission.
    yc, reach = cx.row_geometry_rad(inst)
    edge = np.degrees(np.radians(inst.boresight_deg) + yc)
    cat = pd.concat([_sky(1500, seed=8), _sky(800, seed=9, lat_lo=edge - 3.0, lat_hi=89.0)])
    cat["name"] = [f"c{i}" for i in range(len(cat))]
    year = cx.compute_crossings(cat, strat, inst, mission_days=365.25)
    for days in (7.0, 30.0):
        short = cx.compute_crossings(cat, strat, inst, mission_days=days)
        last = int(round(days * 24)) - 1
        assert not (short["ring"].isin([0, last]) & ~short["bracketed"]).any()
        key = ["source_index", "ring"]
        both = short[key + ["row_offset_arcmin", "bracketed"]].merge(
            year[key + ["row_offset_arcmin", "bracketed"]], on=key, how="left", indicator=True
        )
        same = (both["_merge"] == "both").to_numpy()
        if isinstance(strat, Sinusoidal):
            # a long passage may hold two minima of |D|: cut short, its best ring can be the
            # earlier one, a transit inside the mission (bracketed) all the same
            assert both.loc[~same, "bracketed_x"].all()
        else:
            assert same.all()  # no passage the year places elsewhere
        m = both[same]
        np.testing.assert_allclose(m["row_offset_arcmin_x"], m["row_offset_arcmin_y"])
        assert (m["bracketed_x"] == m["bracketed_y"]).all()


@pytest.mark.parametrize(
    "strat, n", [(PythonStrategy(Jumpy), 400), (PythonStrategy(Still), 5000)], ids=str
)
def test_rough_and_stationary_trajectories(inst, monkeypatch, strat, n):
    # the bounds hold for any sequence of unit vectors, only the speed depends on smoothness
    cat = _sky(n, seed=5)
    out = cx.compute_crossings(cat, strat, inst, mission_days=5.0)
    ref = _reference(monkeypatch, cat, strat, inst, mission_days=5.0)
    assert len(ref) > 5
    _assert_same(out, ref)


@pytest.mark.parametrize("days", [3.0, 100.0, 2 * 365.25, 4 * 365.25])
def test_mission_lengths(inst, monkeypatch, days):
    cat = _sky(600, seed=6)
    for strat in (Ecliptic(start_lon_deg=40.0), Sinusoidal(7.0, 2.0, 10.0)):
        out = cx.compute_crossings(cat, strat, inst, mission_days=days)
        ref = _reference(monkeypatch, cat, strat, inst, mission_days=days)
        assert len(ref) > 5
        _assert_same(out, ref)


@settings(
    max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    seed=st.integers(0, 2**31 - 1),
    amplitude=st.sampled_from([0.0, 0.5, 3.0, 10.0]),
    periods=st.sampled_from([1.0, 2.0, 4.0, 6.0]),
    phase=st.floats(0.0, 360.0),
    start=st.floats(0.0, 360.0),
    days=st.floats(5.0, 500.0),
    reach=st.floats(1.0, 40.0),
)
def test_random_skies_match_the_ring_scan(
    inst, monkeypatch, seed, amplitude, periods, phase, start, days, reach
):
    cat = _sky(300, seed=seed)
    strat = Sinusoidal(amplitude, periods, phase, start_lon_deg=start)
    kw = {"mission_days": days, "reach_arcmin": reach}
    out = cx.compute_crossings(cat, strat, inst, **kw)
    ref = _reference(monkeypatch, cat, strat, inst, **kw)
    _assert_same(out, ref)


def test_closed_form_and_root_find_agree_for_any_coarse_spacing(inst):
    cat = _sky(1500, seed=7)
    ref = cx.compute_crossings(cat, Ecliptic(start_lon_deg=5.0), inst)
    for m in (1, 3, 64, 1000, 9000):
        out = cx.compute_crossings(cat, Ecliptic(start_lon_deg=5.0), inst, coarse_rings=m)
        pd.testing.assert_frame_equal(out, ref)


def test_closed_form_runs_equal_ring_by_ring_runs():
    # the runs themselves (first, last ring) against a direct evaluation of every ring
    rng = np.random.default_rng(8)
    lon, lat = rng.uniform(0, 2 * np.pi, 400), np.arcsin(rng.uniform(-1, 1, 400))
    P = np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], 1)
    strat = Ecliptic(start_lon_deg=33.0)
    Z = strat.ring_axes(200.0)
    c_lo, c_hi = passages.band(np.radians(85.5), np.radians(0.15))
    f = P @ Z.T
    inside = (f >= c_lo) & (f <= c_hi)
    edges = np.diff(np.pad(inside.astype(np.int8), ((0, 0), (1, 1))), axis=1)
    s_ref, a_ref = np.nonzero(edges == 1)
    _, b_ref = np.nonzero(edges == -1)
    dlon = np.radians(strat.params["rate_deg_per_day"] / 24.0)
    s, a, b, *_ = passages.ecliptic_runs(P, Z, np.radians(33.0), dlon, c_lo, c_hi)
    np.testing.assert_array_equal(s, s_ref)
    np.testing.assert_array_equal(a, a_ref)
    np.testing.assert_array_equal(b, b_ref - 1)
    s2, a2, b2, *_ = passages.bracketed_runs(P, Z, c_lo, c_hi, 128)
    np.testing.assert_array_equal(np.stack([s2, a2, b2]), np.stack([s, a, b]))


def test_no_usable_source_gives_an_empty_table(inst):
    cat = _sky(20, seed=9)
    cat["s857_jy"] = np.nan
    for strat in (Ecliptic(), Sinusoidal(5.0, 2.0, 0.0)):
        out = cx.compute_crossings(cat, strat, inst)
        assert len(out) == 0 and list(out.columns) == cx.OUTPUT_COLUMNS


def _ecliptic_against_general_steps(P, Z, lon0, dlon, c_lo, c_hi, target):
    """The closed form's passages, checked against the general run, best-ring and pair steps."""
    out = passages.ecliptic_passages(P, Z, lon0, dlon, c_lo, c_hi, target)
    src, first, last, best, d, ring2, bracketed = out
    runs = passages.ecliptic_runs(P, Z, lon0, dlon, c_lo, c_hi)
    np.testing.assert_array_equal(np.stack([src, first, last]), np.stack(runs[:3]))
    best_ref, d_ref = passages.best_rings(P, Z, *runs, target, c_lo, c_hi)
    np.testing.assert_array_equal(best, best_ref)
    np.testing.assert_array_equal(d, d_ref)
    ring2_ref, br_ref = passages.pair_rings(P, Z, src, best_ref, d_ref, target)
    np.testing.assert_array_equal(ring2, ring2_ref)
    np.testing.assert_array_equal(bracketed, br_ref)
    return out


@pytest.mark.parametrize(
    "strat", [Ecliptic(start_lon_deg=33.0), Ecliptic(start_lon_deg=200.0, rate_deg_per_day=-0.9856)]
)
def test_ecliptic_shortcut_equals_the_general_runs_best_rings_and_pairs(strat):
    # the closed-form root's two rings against the general best-ring and pair steps, on a
    # sky with grazing sources (|beta| near the scan limit) and a mission cut mid-passage
    rng = np.random.default_rng(12)
    target, reach = np.radians(85.5), np.radians(0.15)
    lat = np.concatenate(
        [
            np.arcsin(rng.uniform(-1, 1, 3000)),
            rng.uniform(-1, 1, 600) * 2 * reach + np.pi / 2 - target,
        ]
    )
    lon = rng.uniform(0, 2 * np.pi, len(lat))
    P = np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], 1)
    Z = strat.ring_axes(123.4)
    c_lo, c_hi = passages.band(target, reach)
    lon0 = np.radians(strat.params["start_lon_deg"])
    dlon = np.radians(strat.params["rate_deg_per_day"] / 24.0)
    src, first, last, best, d, ring2, bracketed = _ecliptic_against_general_steps(
        P, Z, lon0, dlon, c_lo, c_hi, target
    )
    # both kinds of passage are in the sample: merged grazing runs and cut ones
    assert (last - first + 1 > 60).sum() > 5 and (~bracketed).sum() > 5
    assert first.min() == 0 and last.max() == len(Z) - 1


@pytest.mark.parametrize("frac", [0.5, 1e-13, 1.0 - 1e-13, 0.25])
def test_ecliptic_pair_order_too_close_to_call_from_f(frac):
    # roots of p . z = cos(target) placed at a fraction of a ring: half way (|D| of the two
    # rings equal to first order, so f alone cannot order them), a hair after a ring (D
    # there ~1e-16: its sign is not known from f) and a quarter (ordered from f)
    strat = Ecliptic(start_lon_deg=33.0)
    Z = strat.ring_axes(60.0)
    target, reach = np.radians(85.5), np.radians(0.15)
    c_lo, c_hi = passages.band(target, reach)
    lon0 = np.radians(33.0)
    dlon = np.radians(strat.params["rate_deg_per_day"] / 24.0)
    rng = np.random.default_rng(21)
    n = 400
    lat = np.arcsin(rng.uniform(-0.95, 0.95, n))
    a_c = np.arccos(np.cos(target) / np.cos(lat))
    k = rng.integers(100, len(Z) - 100, n)
    side = np.where(rng.random(n) < 0.5, 1.0, -1.0)  # root after / before the longitude
    lon = lon0 + (k + frac) * dlon - side * a_c
    P = np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], 1)
    f = np.einsum("ij,ij->i", P, Z[k]), np.einsum("ij,ij->i", P, Z[k + 1])
    g0, g1 = np.abs(f[0] - np.cos(target)), np.abs(f[1] - np.cos(target))
    rho, tau, gmin = passages._pair_order_bounds(c_lo, c_hi)
    unsure = (np.minimum(g0, g1) * rho + tau >= np.maximum(g0, g1)) | (np.minimum(g0, g1) <= gmin)
    assert unsure.mean() > 0.9 if frac != 0.25 else not unsure.any()
    src, first, last, best, d, ring2, bracketed = _ecliptic_against_general_steps(
        P, Z, lon0, dlon, c_lo, c_hi, target
    )
    # every constructed root is in a passage, at ring k or k + 1
    at = np.isin(best, np.concatenate([k, k + 1]))
    assert at.sum() >= n


def _equator(lon_rad):
    lon = np.asarray(lon_rad, float)
    return np.stack([np.cos(lon), np.sin(lon), np.zeros_like(lon)], -1)


def test_the_pair_is_the_closer_neighbour_when_both_change_sign():
    # spin axes 2.5' apart on the equator, a source on it: D_k = (4.4 - k) x step near the
    # crossing, so D changes sign between rings 4 and 5.  Ring 3 jumps 7 deg ahead (a
    # precession with a jump): D changes sign towards it too, and the pair across the jump
    # (7 deg of spin-axis motion) is not the pair of scans closest to the source.
    step = np.radians(2.5 / 60)
    target = np.radians(85.0)
    lon = np.arange(10) * step
    lon_p = target + 4.4 * step
    lon[3] = lon_p - target + np.radians(7.0)  # omega_3 = target - 7 deg: D_3 < 0
    Z, P = _equator(lon), _equator([lon_p])
    d = np.arccos(np.clip(Z @ P[0], -1, 1)) - target
    assert d[4] > 0 > d[5] and d[3] < 0 and abs(d[5]) < abs(d[3])
    ring2, bracketed = passages.pair_rings(P, Z, np.array([0]), np.array([4]), d[[4]], target)
    assert ring2[0] == 5 and bracketed[0]
    # without the jump the one sign change decides, as before
    Z[3] = _equator([3 * step])[0]
    d = np.arccos(np.clip(Z @ P[0], -1, 1)) - target
    ring2, bracketed = passages.pair_rings(P, Z, np.array([0]), np.array([4]), d[[4]], target)
    assert ring2[0] == 5 and bracketed[0]
