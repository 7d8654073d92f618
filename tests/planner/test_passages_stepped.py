"""The stepped search of the sinusoidal strategy against ring-by-ring definitions.

Runs against every ring evaluated directly, best rings and pairs against the general
search (:func:`planner.passages.best_rings`, :func:`planner.passages.pair_rings`), and the
whole crossing table against the ring-scanning reference, for large amplitudes (with
force), several periods and phases, a retrograde drift, sources near the poles, near the
scan limit and grazing the band.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from planner import crossings as cx
from planner import passages
from planner import passages_sinusoidal as ps
from planner.instrument import Instrument
from planner.scanning import PythonStrategy, Sinusoidal
from tests.fakes import count_calls, sky_columns

from .test_crossings_reference import Wobble, _assert_same, _reference, _sky

TARGET, REACH = np.radians(85.5), np.radians(0.15)

STRATEGIES = [
    Sinusoidal(10.0, 4.0, 0.0),
    Sinusoidal(10.0, 1.0, 90.0, start_lon_deg=300.0),
    Sinusoidal(3.0, 2.5, 200.0),
    Sinusoidal(45.0, 3.0, 77.0, force=True, rate_deg_per_day=-0.9856),
    Sinusoidal(90.0, 6.0, 10.0, force=True),
]


def _vectors(lat_deg, seed):
    rng = np.random.default_rng(seed)
    lat = np.radians(lat_deg)
    lon = rng.uniform(0, 2 * np.pi, len(lat))
    return np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], 1)


def _hard_sky(amplitude_deg, seed=0):
    # the whole sky, the poles, and the latitudes where the band's edge is reached: the
    # scan limit 90 - target, moved by up to the amplitude of the axis' latitude
    rng = np.random.default_rng(seed)
    edge = 90.0 - np.degrees(TARGET)
    r = np.degrees(REACH)
    a = amplitude_deg
    lat = np.concatenate(
        [
            np.degrees(np.arcsin(rng.uniform(-1, 1, 300))),
            rng.uniform(80.0, 90.0, 60) * rng.choice([-1, 1], 60),
            rng.uniform(edge - 2 * r, edge + 2 * r, 80) * rng.choice([-1, 1], 80),
            rng.uniform(edge - a - 2 * r, edge + a + 2 * r, 80) * rng.choice([-1, 1], 80),
        ]
    )
    return _vectors(np.clip(lat, -90.0, 90.0), seed + 1)


def _placed(Z, n, seed):
    """Sources the trajectory grazes, and sources in the band at the mission's ends.

    A source at angle ``theta`` from ``z_k``, off the direction of motion, sees the angle
    reach its extremum ``theta`` at ring ``k``: with ``theta`` near ``target +- reach`` the
    passage grazes the band's edge (long runs, ``D`` of one sign); at ``theta = target`` from
    the first or last axis the mission starts or ends inside a passage.
    """
    rng = np.random.default_rng(seed)
    K = len(Z)
    k = np.concatenate([rng.integers(1, K - 1, n), np.zeros(4, int), np.full(4, K - 2)])
    z = Z[k]
    v = Z[k + 1] - Z[k - 1] if K > 2 else Z[k]
    side = np.cross(z, v)
    side /= np.linalg.norm(side, axis=1, keepdims=True)
    side *= rng.choice([-1.0, 1.0], len(k))[:, None]
    theta = TARGET + REACH * rng.choice([-1.0, 1.0], len(k)) * rng.uniform(0.3, 1.05, len(k))
    theta[n:] = TARGET
    k_end = np.concatenate([np.zeros(4, int), np.full(4, K - 1)])
    z[n:] = Z[k_end]
    return np.cos(theta)[:, None] * z + np.sin(theta)[:, None] * side


def _runs_by_every_ring(P, Z, c_lo, c_hi):
    f = P @ Z.T
    inside = (f >= c_lo) & (f <= c_hi)
    edges = np.diff(np.pad(inside.astype(np.int8), ((0, 0), (1, 1))), axis=1)
    s, a = np.nonzero(edges == 1)
    _, b = np.nonzero(edges == -1)
    return s, a, b - 1, f[s, a], f[s, b - 1]


@pytest.mark.parametrize("strat", STRATEGIES, ids=lambda s: s.label())
@pytest.mark.parametrize("days", [40.0, 500.0])
def test_stepped_runs_equal_ring_by_ring_runs(strat, days):
    Z = strat.ring_axes(days)
    P = np.concatenate(
        [_hard_sky(strat.params["amplitude_deg"], seed=int(days)), _placed(Z, 60, 1)]
    )
    c_lo, c_hi = passages.band(TARGET, REACH)
    ref = _runs_by_every_ring(P, Z, c_lo, c_hi)
    windows = ps.latitude_windows(P, len(Z), *cx._sinusoidal_motion(strat), c_lo, c_hi)
    # stepped over the whole mission, and confined to the latitude windows: the same runs
    for got in (ps.stepped_runs(P, Z, c_lo, c_hi), ps.stepped_runs(P, Z, c_lo, c_hi, windows)):
        for g, r in zip(got[:3], ref[:3], strict=True):
            np.testing.assert_array_equal(g, r)
        for g, r in zip(got[3:], ref[3:], strict=True):
            np.testing.assert_allclose(g, r, rtol=0, atol=1e-15)
    assert len(ref[0]) > 100
    # long runs (grazing, polar) and runs cut by the mission's ends are in the sample
    assert (ref[2] - ref[1] > 3 * np.median(ref[2] - ref[1])).sum() > 3
    assert ref[1].min() == 0 and ref[2].max() == len(Z) - 1


@pytest.mark.parametrize("strat", STRATEGIES, ids=lambda s: s.label())
def test_stepped_passages_equal_the_general_best_rings_and_pairs(strat):
    Z = strat.ring_axes(200.0)
    P = np.concatenate([_hard_sky(strat.params["amplitude_deg"], seed=3), _placed(Z, 60, 2)])
    c_lo, c_hi = passages.band(TARGET, REACH)
    motion = cx._sinusoidal_motion(strat)
    got = ps.stepped_passages(P, Z, c_lo, c_hi, TARGET, motion)
    for a, b in zip(got, ps.stepped_passages(P, Z, c_lo, c_hi, TARGET), strict=True):
        np.testing.assert_array_equal(a, b)  # with and without the latitude windows
    src, first, last, best, d, ring2, bracketed = got
    runs = passages.bracketed_runs(P, Z, c_lo, c_hi, 32)
    np.testing.assert_array_equal(np.stack([src, first, last]), np.stack(runs[:3]))
    best_ref, d_ref = passages.best_rings(P, Z, *runs, TARGET, c_lo, c_hi)
    np.testing.assert_array_equal(best, best_ref)
    np.testing.assert_allclose(d, d_ref, rtol=0, atol=1e-15)
    ring2_ref, br_ref = passages.pair_rings(P, Z, src, best_ref, d_ref, TARGET)
    np.testing.assert_array_equal(ring2, ring2_ref)
    np.testing.assert_array_equal(bracketed, br_ref)
    # both kinds of passage are in the sample: pairs settled on the way and grazing ones
    assert bracketed.sum() > 100 and (~bracketed).sum() > 3


@pytest.mark.parametrize(
    "strat,days",
    [(s, 500.0) for s in STRATEGIES]
    # two-hour rings over three years (several revolutions), started elsewhere
    + [(Sinusoidal(8.0, 2.0, 30.0, start_lon_deg=250.0, ring_hours=2.0), 3 * 365.25)],
    ids=lambda x: x.label() if hasattr(x, "label") else str(x),
)
def test_latitude_windows_hold_every_crossing_ring(strat, days):
    # every ring that crosses a source (p . z in the band, ring by ring) lies in one of its
    # windows; the windows are ordered by source then ring, apart, and inside the mission
    Z = strat.ring_axes(days)
    K = len(Z)
    P = np.concatenate([_hard_sky(strat.params["amplitude_deg"], seed=5), _placed(Z, 60, 4)])
    c_lo, c_hi = passages.band(TARGET, REACH)
    src, k0, k1 = ps.latitude_windows(P, K, *cx._sinusoidal_motion(strat), c_lo, c_hi)
    assert (k0 <= k1).all() and k0.min() >= 0 and k1.max() <= K - 1
    key = src * K + k0
    assert (np.diff(key) > 0).all()
    same = src[1:] == src[:-1]
    assert (k0[1:][same] > k1[:-1][same] + 1).all()
    f = P @ Z.T
    inside = (f >= c_lo) & (f <= c_hi)
    covered = np.zeros_like(inside)
    for s_, a, b in zip(src, k0, k1, strict=True):
        covered[s_, a : b + 1] = True
    assert inside.sum() > 1000
    assert not (inside & ~covered).any()
    # and they are a small part of the mission for small amplitudes
    if strat.params["amplitude_deg"] <= 10:
        assert covered.mean() < 0.25


def test_a_window_that_would_start_inside_the_band_falls_back_to_the_whole_mission():
    # the check before the stepping: a window whose previous ring is in the band (which the
    # bound rules out; constructed here) is replaced by one window over the whole mission
    strat = Sinusoidal(10.0, 4.0, 0.0)
    Z = strat.ring_axes(100.0)
    c_lo, c_hi = passages.band(TARGET, REACH)
    P = _hard_sky(10.0, seed=9)
    src, k0, k1 = ps.latitude_windows(P, len(Z), *cx._sinusoidal_motion(strat), c_lo, c_hi)
    ref = _runs_by_every_ring(P, Z, c_lo, c_hi)
    # move the start of the windows of a source with a run past that run's first ring
    s0 = int(ref[0][np.flatnonzero(ref[1] > 5)[0]])
    a0 = int(ref[1][np.flatnonzero((ref[0] == s0) & (ref[1] > 5))[0]])
    k0 = k0.copy()
    k0[src == s0] = np.maximum(k0[src == s0], a0 + 2)
    checked = ps._checked(P, Z, (src, k0, k1), c_lo, c_hi)
    mine = checked[0] == s0
    assert mine.sum() == 1 and checked[1][mine][0] == 0 and checked[2][mine][0] == len(Z) - 1
    got = ps.stepped_runs(P, Z, c_lo, c_hi, checked)
    for g, r in zip(got[:3], ref[:3], strict=True):
        np.testing.assert_array_equal(g, r)


def test_stepped_search_of_nothing():
    Z = Sinusoidal(2.0, 4.0, 0.0).ring_axes(100.0)
    c_lo, c_hi = passages.band(TARGET, REACH)
    out = ps.stepped_passages(np.zeros((0, 3)), Z, c_lo, c_hi, TARGET)
    assert all(len(x) == 0 for x in out)
    # the ecliptic pole stays 88-92 deg from this axis: out of the band at every ring
    runs = ps.stepped_runs(np.array([[0.0, 0.0, 1.0]]), Z, c_lo, c_hi)
    assert all(len(x) == 0 for x in runs)


@pytest.fixture(scope="module")
def inst():
    return Instrument.load("planck-hfi-857")


@pytest.mark.parametrize(
    "strat",
    [
        Sinusoidal(10.0, 6.0, 300.0, start_lon_deg=45.0),
        Sinusoidal(60.0, 2.0, 120.0, force=True),
        Sinusoidal(90.0, 1.0, 0.0, force=True, rate_deg_per_day=-0.9856),
    ],
    ids=lambda s: s.label(),
)
def test_sinusoidal_tables_match_the_ring_scan(inst, monkeypatch, strat):
    cat = _sky(800, seed=21)
    yc, reach = cx.row_geometry_rad(inst)
    edge = 90.0 - np.degrees(np.radians(inst.boresight_deg) + yc)
    lat = np.clip(edge + np.random.default_rng(22).uniform(-3, 3, 400) * np.degrees(reach), -90, 90)
    near = _sky(400, seed=23)
    near = near.assign(**sky_columns(near["elon_deg"], lat * np.where(np.arange(400) % 2, 1, -1)))
    cat = pd.concat([cat, near], ignore_index=True)
    cat["name"] = [f"s{i}" for i in range(len(cat))]
    out = cx.compute_crossings(cat, strat, inst, mission_days=150.0)
    ref = _reference(monkeypatch, cat, strat, inst, mission_days=150.0)
    assert len(ref) > 1000
    _assert_same(out, ref)


def test_only_the_sinusoidal_strategy_takes_the_stepped_search(inst, monkeypatch):
    cat = _sky(200, seed=24)
    calls = count_calls(monkeypatch, ps, "stepped_passages")
    cx.compute_crossings(cat, Sinusoidal(5.0, 2.0, 0.0), inst, mission_days=30.0)
    assert calls
    calls.clear()
    # user trajectories and a forced coarse spacing keep the coarse-sample search
    cx.compute_crossings(cat, PythonStrategy(Wobble), inst, mission_days=30.0)
    cx.compute_crossings(cat, Sinusoidal(5.0, 2.0, 0.0), inst, mission_days=30.0, coarse_rings=16)
    assert not calls
