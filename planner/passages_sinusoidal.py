"""Passages of the sinusoidal spin axis: a stepped search along the trajectory.

Ring ``k`` crosses a source when ``f_k = p . z_k`` lies in the band ``[c_lo, c_hi]``
(:mod:`planner.passages`).  The discrete second difference of ``f`` is ``p`` dotted into
that of the trajectory, so ``|f_{k+1} - 2 f_k + f_{k-1}| <= B = max|z_{k+1} - 2 z_k + z_{k-1}|``
(``|p| = 1``).  From two consecutive evaluated rings ``k, k + 1`` the rings ahead are then
bounded by the extrapolated line and the curvature::

    |f_{k+1+j} - f_{k+1} - j (f_{k+1} - f_k)| <= B j (j + 1) / 2

which tells how many rings ahead are certainly on the same side of both band edges as
ring ``k + 1`` (the root of a quadratic); the search evaluates the next pair of rings after
them.  Every ring is thus either evaluated or certainly of the status of the last evaluated
ring before it, and a change of the band test is only ever seen between two evaluated
rings: the runs are exactly those of the ring-by-ring definition.  Far from the band the
steps are long (hundreds of rings), near it they shrink to the crossing like a Newton step
(the slope is the local one), inside the band they jump to the other edge.  About 18
steps (two ring evaluations each) per source and year for the sinusoidal benchmark
strategy (A = 10 deg, n = 4), against ~137 coarse samples of
:func:`planner.passages.bracketed_runs`; and the search needs no envelope of a whole
coarse interval, so no ring near a crossing is evaluated only to be certain.

For the built-in strategy the stepping is also confined to each source's latitude windows
(:func:`latitude_windows`): the spin axis' longitude is the ecliptic drift and its latitude
at most the amplitude ``A``, so ``p . z`` differs from the ecliptic strategy's by at most
``cos(b) (1 - cos A) + |sin b| sin A`` and the rings that can cross a source lie in the
closed-form arcs of the ecliptic drift for a band widened by that much.  The stepping
starts at each window as if after an out ring (checked) and leaves it once past its end
and out of the band: about half the steps of stepping the whole mission (the far-from-band
ones), the same runs.

The sources are stepped together (vectorised, the finished ones dropped); the few slow
ones left at the end (long grazing or polar passages, where every step would cost the
overhead of a dozen array operations) go to :func:`planner.passages.bracketed_runs`.  The
bound holds for any sequence of unit vectors; the trajectory's smoothness only sets the
step lengths.  Tried and dropped: a float32 coarse pass to jump over the intervals far
from the band (it cost as much as the steps it saved, and more for large amplitudes).
It is used for the built-in sinusoidal strategy (:func:`planner.crossings.find_passages`);
user trajectories keep :func:`planner.passages.bracketed_runs`.  (Tried and dropped with the
windows: stepping the last few hundred slow sources on instead of the coarse-sample search,
which cost more.)

The best ring and the pair of each passage (:func:`stepped_passages`) follow
:func:`planner.passages.best_rings`: where ``f`` is proven monotone over the run and the
root of ``f = cos(target)`` is bracketed to two rings, those two rings give the best ring
and, most often, the pair; every other passage goes through
:func:`planner.passages.best_rings` and :func:`planner.passages.pair_rings`.
"""

from __future__ import annotations

import numpy as np

from planner import passages as _p

#: Sources per call of the crossing search for this strategy (its arrays do not grow
#: with the mission, and a step costs less per source on more sources).
SOURCES_PER_CHUNK = 1 << 16
#: The stepping stops when fewer sources than this (or a sixteenth of them) are left; the
#: coarse-sample search finds their runs.
TAIL_SOURCES = 512


def _dot_at(zx, zy, zz, k, px, py, pz):
    """``p . z_k`` per source from the rings' coordinate columns (in place: few temporaries)."""
    f = np.take(zx, k) * px
    t = np.take(zy, k)
    t *= py
    f += t
    t = np.take(zz, k)
    t *= pz
    f += t
    return f


def stepped_runs(P, Z, c_lo: float, c_hi: float, windows=None):
    """Runs ``(src, first, last, f_first, f_last)`` of any trajectory, by stepping.

    Sorted by source, then ring; ``f`` is ``p . z`` at the run's first and last ring (the
    same runs as :func:`planner.passages.bracketed_runs`).  ``windows`` (optional,
    :func:`latitude_windows`): ``(src, k0, k1)``, ring intervals of each source outside
    which no ring crosses it; the stepping then starts at each window and leaves it as
    soon as it is past its end and out of the band.  Without them, every source is
    stepped over the whole mission.
    """
    K = len(Z)
    n = len(P)
    e = np.zeros(0, np.int64)
    if n == 0:
        return e, e, e, np.zeros(0), np.zeros(0)
    if windows is None:
        w_src, w_k0, w_k1 = np.arange(n), np.zeros(n, np.int64), np.full(n, K - 1, np.int64)
    else:
        w_src, w_k0, w_k1 = (np.asarray(x, dtype=np.int64) for x in windows)
    dd, _, _ = _p._second_differences(Z)
    # bound on |Delta^2 f| of the computed f: the trajectory's, plus float64 rounding of
    # the dot products (a few 1e-16 per ring, the 1e-14 covers it many times)
    B = float(dd.max()) * (1.0 + 1e-9) + 1e-14
    hB = 0.5 * B
    tol = _p.TOL
    zx, zy, zz = (np.ascontiguousarray(Z[:, i]) for i in range(3))
    zx1, zy1, zz1 = zx[1:], zy[1:], zz[1:]  # ring k + 1 at index k
    # per zone of f_{k+1} (0 below the band, 1 inside, 2 above): the limit the rings ahead
    # must stay short of, and the sign that turns "stay short of" into "stay below"
    LIM = np.array([c_lo - tol, c_hi - tol, c_hi + tol])
    SG = np.array([1.0, 1.0, -1.0])
    lo_in = c_lo + tol
    # the walkers are the windows (ordered by source, then ring): events carry the window
    idx = np.arange(len(w_src))
    px, py, pz = (np.take(P[:, i], w_src) for i in range(3))
    k = np.minimum(w_k0, K - 2)  # (both rings k, k + 1 are evaluated)
    end = w_k1.copy()
    # the band test of the last ring before k: none, or outside the window (out)
    prev = np.zeros(len(idx), bool)
    ss, sr, sf, es, er = [], [], [], [], []
    tail = max(32, min(TAIL_SOURCES, len(idx) // 16))
    while len(idx):
        if len(idx) < tail:
            # the few slow sources left (long grazing or polar passages) would make each
            # step cost the overhead of the array operations: the coarse-sample search
            # takes them, whole
            break
        # k <= K - 2: both rings exist
        f0 = _dot_at(zx, zy, zz, k, px, py, pz)
        f1 = _dot_at(zx1, zy1, zz1, k, px, py, pz)
        t = np.empty_like(f1)  # work buffer of the step bound below
        in0 = (f0 >= c_lo) & (f0 <= c_hi)
        # zone of ring k + 1: 0 below the band, 1 inside, 2 above
        z1 = (f1 >= c_lo).view(np.int8) + (f1 > c_hi).view(np.int8)
        in1 = z1 == 1
        # changes of the band test: before k -> k, and k -> k + 1
        ch = np.flatnonzero(in0 ^ prev)
        if len(ch):
            up = in0[ch]
            c = ch[up]
            ss.append(idx[c])
            sr.append(k[c])
            sf.append(f0[c])
            c = ch[~up]
            es.append(idx[c])
            er.append(k[c] - 1)
        ch = np.flatnonzero(in1 ^ in0)
        if len(ch):
            up = in1[ch]
            c = ch[up]
            ss.append(idx[c])
            sr.append(k[c] + 1)
            sf.append(f1[c])
            c = ch[~up]
            es.append(idx[c])
            er.append(k[c])
        # rings k + 1 + j (j >= 1) certainly keep the status of k + 1 while the envelope
        # f1 + j s +- hB j (j + 1) stays short of the limit: j < the root of
        # hB j^2 + b j - d = 0, b = sg s + hB, d = sg (lim - f1)
        sg = np.take(SG, z1)
        d = np.take(LIM, z1)
        d -= f1
        d *= sg
        s = f1 - f0
        b = s * sg
        b += hB
        np.maximum(d, 0.0, out=t)
        t *= 4.0 * hB
        t += b * b
        np.sqrt(t, out=t)
        t -= b
        # (the factor also makes room for the rounding of the root, below)
        t *= (1.0 - 1e-9) / (2.0 * hB)
        t[d <= 0] = 0.0
        ii = np.flatnonzero(in1)
        if len(ii):
            # inside the band the lower edge bounds the steps too
            d2 = np.take(f1, ii) - lo_in
            b2 = hB - np.take(s, ii)
            j2 = np.sqrt(b2 * b2 + 4.0 * hB * np.maximum(d2, 0.0)) - b2
            j2 *= (1.0 - 1e-9) / (2.0 * hB)
            j2[d2 <= 0] = 0.0
            t[ii] = np.minimum(np.take(t, ii), j2)
        # the largest whole j strictly below the root, with room for its rounding
        t -= 1e-9
        np.maximum(t, 0.0, out=t)
        k += 2
        k += t.astype(np.int64)  # (truncation: floor, t >= 0)
        prev = in1
        past = k > end
        if not past.any() and k.max() < K - 1:
            continue
        # done: past the mission's last ring, or past the window's end and out of the band
        # (every ring after the window is out until the source's next window)
        done = past & (~in1 | (k >= K))
        if done.any():
            # every ring to the end keeps the status of k + 1: close the open runs
            c = np.flatnonzero(done & in1)
            if len(c):
                es.append(idx[c])
                er.append(np.full(len(c), K - 1, np.int64))
            keep = np.flatnonzero(~done)
            idx, px, py, pz, k, prev, end = (
                np.take(x, keep) for x in (idx, px, py, pz, k, prev, end)
            )
        # the last ring alone: step back one ring (ring K - 2 is certain, no change seen)
        k[k == K - 1] = K - 2
    if ss:
        ss, sr, sf = (np.concatenate(x) for x in (ss, sr, sf))
        es, er = np.concatenate(es), np.concatenate(er)
    else:
        ss, sr, es, er, sf = e, e, e, e, np.zeros(0)
    rest = np.unique(np.take(w_src, idx))
    if len(ss):
        # the events of one window come in ring order, and the windows are in (source,
        # ring) order: a stable sort by window orders them all
        o = np.argsort(ss, kind="stable")
        o_end = np.argsort(es, kind="stable")
        ss, sr, sf = (np.take(x, o) for x in (ss, sr, sf))
        ss = np.take(w_src, ss)
        es, er = np.take(w_src, np.take(es, o_end)), np.take(er, o_end)
    if len(rest):
        # a source left for the coarse-sample search goes there whole (all its windows)
        redo = np.zeros(n, bool)
        redo[rest] = True
        keep = np.flatnonzero(~np.take(redo, ss))
        ss, sr, sf = np.take(ss, keep), np.take(sr, keep), np.take(sf, keep)
        keep = np.flatnonzero(~np.take(redo, es))
        es, er = np.take(es, keep), np.take(er, keep)
    src, first, f_first, last = ss, sr, sf, er
    f_last = _p._dot_rows(np.take(P, src, axis=0), Z, last)
    if len(rest):
        b = _p.bracketed_runs(P[rest], Z, c_lo, c_hi, _p.auto_coarse_rings(Z, c_lo, c_hi))
        parts = [(src, first, last, f_first, f_last), (np.take(rest, b[0]), *b[1:])]
        src, first, last, f_first, f_last = (np.concatenate(x) for x in zip(*parts, strict=True))
        o = np.argsort(src, kind="stable")
        src, first, last, f_first, f_last = (
            np.take(x, o) for x in (src, first, last, f_first, f_last)
        )
    return src, first, last, f_first, f_last


def latitude_windows(P, K: int, lon0_rad, dlon_rad, amplitude_rad, c_lo, c_hi):
    """Ring intervals ``(src, k0, k1)`` outside which no ring can cross each source.

    For a spin axis of longitude ``lambda_k = lon0 + k dlon`` and latitude ``|beta| <= A``,
    ``f = p . z = cos(beta) g + p_z sin(beta)`` with ``g = cos(b) cos(lambda - l)`` (the
    source at longitude ``l``, latitude ``b``), so ``|f - g| <= delta = cos(b) (1 - cos A)
    + |p_z| sin A``: a crossing needs ``g`` within ``[c_lo - delta, c_hi + delta]``, which
    is two arcs of longitude per revolution around the source's (closed form,
    :func:`planner.passages.arc_rings`).  Arcs of a source closer than a few rings are
    merged.  Sorted by source, then ring.
    """
    px, py, pz = P[:, 0], P[:, 1], P[:, 2]
    cb = np.sqrt(px * px + py * py)
    a = float(amplitude_rad)
    delta = cb * (1.0 - np.cos(a)) + np.abs(pz) * np.sin(a) + 1e-9
    lo, hi = c_lo - delta, c_hi + delta
    idx = np.flatnonzero(cb >= lo)  # below: g never reaches the band
    cb, lo, hi = np.take(cb, idx), np.take(lo, idx), np.take(hi, idx)
    lam = np.arctan2(np.take(py, idx), np.take(px, idx))
    with np.errstate(divide="ignore", invalid="ignore"):
        a_out = np.arccos(np.clip(lo / cb, -1.0, 1.0))
        a_in = np.arccos(np.clip(hi / cb, -1.0, 1.0))
    zero = cb <= 0
    if zero.any():
        a_out[zero], a_in[zero] = np.pi, 0.0
    row, _, _, k0, k1 = _p.arc_rings(lam, a_in, a_out, K, lon0_rad, dlon_rad)
    src = np.take(idx, row)
    if len(src) > 1:
        # merge the arcs of a source that overlap or nearly touch
        new = np.ones(len(src), dtype=bool)
        new[1:] = (src[1:] != src[:-1]) | (k0[1:] > k1[:-1] + 3)
        first = np.flatnonzero(new)
        src, k0, k1 = src[first], k0[first], np.maximum.reduceat(k1, first)
    return src, k0, k1


def _checked(P, Z, windows, c_lo, c_hi):
    """``windows`` with the ring before each one checked to be out of the band (the
    stepping starts there as if after an out ring); a source failing it (never seen: the
    bound has a wide margin) gets one window over the whole mission instead."""
    src, k0, k1 = windows
    K = len(Z)
    # the stepping evaluates rings k and k + 1: a window may not start at the last ring
    k0 = np.minimum(k0, K - 2)
    before = np.flatnonzero(k0 > 0)
    f = _p._dot_rows(np.take(P, np.take(src, before), axis=0), Z, np.take(k0, before) - 1)
    bad = before[(f >= c_lo) & (f <= c_hi)]
    if len(bad):
        redo = np.zeros(len(P), bool)
        redo[np.take(src, bad)] = True
        keep = ~np.take(redo, src)
        whole = np.flatnonzero(redo)
        src = np.concatenate([src[keep], whole])
        k0 = np.concatenate([k0[keep], np.zeros(len(whole), np.int64)])
        k1 = np.concatenate([k1[keep], np.full(len(whole), K - 1, np.int64)])
        o = np.lexsort((k0, src))  # back to (source, ring) order
        src, k0, k1 = src[o], k0[o], k1[o]
    return src, k0, k1


def stepped_passages(P, Z, c_lo: float, c_hi: float, target_rad: float, motion=None):
    """Passages found by :func:`stepped_runs`, with the best ring and pair of each.

    Returns ``(src, first, last, best, d_best, ring2, bracketed)`` sorted by source then
    ring, as :func:`planner.passages.ecliptic_passages`.  ``motion`` (optional): ``(lon0_rad,
    dlon_rad, amplitude_rad)`` of a spin axis of longitude ``lon0 + k dlon`` and latitude at
    most ``amplitude`` (the sinusoidal strategy); the stepping is then confined to the
    windows of :func:`latitude_windows`.
    """
    windows = None
    if motion is not None and len(Z) >= 2:
        windows = _checked(P, Z, latitude_windows(P, len(Z), *motion, c_lo, c_hi), c_lo, c_hi)
    runs = stepped_runs(P, Z, c_lo, c_hi, windows)
    return _best_and_pairs(P, Z, *runs, target_rad, c_lo, c_hi)


def _best_and_pairs(P, Z, src, first, last, f_a, f_b, target_rad, c_lo, c_hi):
    """Best ring and pair of each run: two ring evaluations where the root is bracketed.

    The fast case is the one of :func:`planner.passages.best_rings`: ``f`` strictly monotone
    over the run (its mean step exceeds what the curvature can change over the run), the root
    of ``f = cos(target)`` inside it and bracketed to two rings ``w, w + 1``; then ``|D|`` is
    V-shaped and one of them is the best ring.  The pair is the other one when ``D`` changes
    sign between them and the best ring's other neighbour is in the run (``D`` keeps its sign
    there).  Every other run goes the general way.
    """
    nr = len(src)
    if nr == 0:
        e = np.zeros(0, np.int64)
        return e, e, e, e, np.zeros(0), e, np.zeros(0, bool)
    _, kap, eps = _p._second_differences(Z)
    fmax = max(abs(c_lo), abs(c_hi))
    a2 = float(np.max(kap * fmax + eps)) + _p.TOL
    c0 = np.cos(target_rad)
    span = (last - first).astype(np.float64)
    slope = (f_b - f_a) / np.maximum(span, 1.0)
    mono = (span >= 2) & (np.abs(slope) > a2 * (span - 1.0) + _p.TOL)
    mono &= (f_a - c0) * (f_b - c0) <= 0
    with np.errstate(divide="ignore", invalid="ignore"):
        k_lin = first + (c0 - f_a) / slope
        half = (a2 * span**2 / 8.0 + _p.TOL) / np.abs(slope)
        lo_w = np.ceil(k_lin - half) - 1.0
        hi_w = np.floor(k_lin + half) + 1.0
    mono &= np.isfinite(lo_w) & np.isfinite(hi_w)
    w0 = np.clip(np.where(mono, lo_w, first), first, last).astype(np.int64)
    w1 = np.clip(np.where(mono, hi_w, last), first, last).astype(np.int64)
    fast = mono & (w1 == w0 + 1)
    Ps = np.take(P, src, axis=0)
    d0 = np.arccos(np.clip(_p._dot_rows(Ps, Z, w0), -1.0, 1.0)) - target_rad
    d1 = np.arccos(np.clip(_p._dot_rows(Ps, Z, np.minimum(w0 + 1, len(Z) - 1)), -1.0, 1.0))
    d1 -= target_rad
    second = np.abs(d1) < np.abs(d0)
    best = w0 + second
    d_best = np.where(second, d1, d0)
    ring2 = w0 + ~second
    # the pair is settled where D changes sign and the best ring's other neighbour is in
    # the run (f strictly monotone: no second sign change there)
    bracketed = (d0 * d1 < 0) & (second | (w0 > first))
    known = fast & bracketed
    slow = np.flatnonzero(~fast)
    if len(slow):
        bst, dbst = _p.best_rings(
            P, Z, src[slow], first[slow], last[slow], f_a[slow], f_b[slow], target_rad, c_lo, c_hi
        )
        best[slow], d_best[slow] = bst, dbst
    rest = np.flatnonzero(~known)
    if len(rest):
        ring2[rest], bracketed[rest] = _p.pair_rings(
            P, Z, src[rest], best[rest], d_best[rest], target_rad
        )
    bracketed[known] = True
    return src, first, last, best, d_best, ring2, bracketed


__all__ = ["stepped_passages", "stepped_runs"]
