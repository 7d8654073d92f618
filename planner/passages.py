"""Passages from the trajectory: the runs of rings that cross a source, found by root finding.

A ring ``k`` (spin axis ``z_k``) crosses a source ``p`` when ``f_k = p . z_k`` lies in the
band ``[c_lo, c_hi] = [cos(target + reach), cos(target - reach)]`` (the row centre's angle
from the spin axis, ``target``, plus or minus the reach).  A passage is a run of
consecutive crossing rings; its best ring is the one of smallest ``|arccos f_k - target|``
(earliest on ties).  Nothing here scans every ring: the work is proportional to the number
of sources times the number of coarse samples of the trajectory, plus a few evaluations per
passage, and the memory to the passages found.

Two ways to find the runs, one result:

- **Ecliptic spin axis** (longitude linear in time, latitude zero): ``f`` is
  ``cos(beta) cos(lambda_k - lambda_p)``, so the band is two arcs of longitude per
  revolution around the source's longitude, solved in closed form and mapped to ring
  indices; the first and last ring of every run are then checked with ``f`` itself, which
  settles the rounding of the closed form.
- **Any other trajectory** (user classes, or a forced coarse spacing; the built-in
  sinusoidal strategy steps along the trajectory instead, :mod:`planner.passages_sinusoidal`,
  with the same curvature bound): ``f`` is sampled every ``M`` rings
  (a coarse trajectory).  Between two samples ``a, b`` the ring-to-ring sequence deviates
  from the straight line through ``f_a, f_b`` by at most ``max|z_{i+1} - 2 z_i + z_{i-1}|
  (k - a)(b - k) / 2`` (the discrete second difference of ``f`` is ``p`` dotted into that of
  the trajectory, and ``|p| = 1``).  That bound brackets every crossing of a band edge: an
  interval whose envelope misses both edges is uniformly in or out of the band; otherwise
  the edge crossings are located by inverting the straight line, and only the few rings
  inside the uncertainty of that root are evaluated.  The bound holds for any sequence of
  unit vectors; a smooth trajectory only makes the brackets narrow (fast).

The best ring of a run comes from the same kind of bound: when the first step of ``f``
inside the run exceeds what the trajectory's curvature can change over the run, ``f`` is
monotone there, ``|D|`` is V-shaped, and its minimum sits at the root of ``f = cos(target)``,
bracketed from the run's end points; otherwise (grazing or very slow passages) every ring
of the run is evaluated.  For the ecliptic spin axis that root is known in closed form
(:func:`ecliptic_passages`): the two rings around it, when ``D`` changes sign between them,
are the best ring and the other ring of its pair, so most passages cost two ring
evaluations beyond their end rings.  The pair (:func:`pair_rings`) is settled on the way
wherever the monotone run makes the neighbours' signs certain.
"""

from __future__ import annotations

import numpy as np

#: Slack (in ``f``) added to every bound, far above float64 rounding of a dot product.
TOL = 1e-12
#: Ring-index slack of the closed form's edges; the end rings are checked with ``f``.
_EDGE_EPS_RAD = 1e-7


def band(target_rad: float, reach_rad: float) -> tuple[float, float]:
    """``(c_lo, c_hi)``: the cosine band of ``p . z`` for ``|omega - target| <= reach``."""
    c_hi = float(np.cos(max(target_rad - reach_rad, 0.0)))
    c_lo = float(np.cos(min(target_rad + reach_rad, np.pi)))
    return c_lo, c_hi


def _rowdot(P, src, Z, ring):
    # np.take gathers rows several times faster than fancy indexing
    return _dot_rows(np.take(P, src, axis=0), Z, ring)


def _dot_rows(A, Z, ring):
    """``A[i] . Z[ring[i]]`` for rows ``A`` already gathered."""
    return np.einsum("ij,ij->i", A, np.take(Z, ring, axis=0))


def _in_band(f, c_lo, c_hi):
    return (f >= c_lo) & (f <= c_hi)


_SD_CACHE: dict = {}


def _second_differences(Z):
    """Cached :func:`_second_differences_of` (the steps of one search share ``Z``)."""
    key = (id(Z), Z.shape, Z.ctypes.data)
    hit = _SD_CACHE.get(key)
    if hit is None or hit[0] is not Z:
        _SD_CACHE.clear()
        hit = (Z, _second_differences_of(Z))
        _SD_CACHE[key] = hit
    return hit[1]


def _second_differences_of(Z):
    """``|z_{k+1} - 2 z_k + z_{k-1}|`` per ring (0 at both ends), and the in-band bound.

    Writing the second difference as ``-kappa z_k + eps`` (``eps`` orthogonal to ``z_k``),
    ``|Delta^2 f| <= |kappa| |f| + |eps|``; inside the band ``|f| <= fmax``, which makes the
    bound used for the best ring much tighter than ``|Delta^2 z|`` for a great-circle-like
    trajectory.
    """
    K = len(Z)
    dd = np.zeros(K)
    kap = np.zeros(K)
    eps = np.zeros(K)
    if K >= 3:
        # column by column (three 1-D arrays, not (K, 3) reductions): a per-strategy cost
        ux, uy, uz = (Z[2:, i] - 2.0 * Z[1:-1, i] + Z[:-2, i] for i in range(3))
        zx, zy, zz = Z[1:-1, 0], Z[1:-1, 1], Z[1:-1, 2]
        np.sqrt(ux * ux + uy * uy + uz * uz, out=dd[1:-1])
        k = ux * zx + uy * zy + uz * zz
        np.abs(k, out=kap[1:-1])
        ux -= k * zx
        uy -= k * zy
        uz -= k * zz
        np.sqrt(ux * ux + uy * uy + uz * uz, out=eps[1:-1])
    return dd, kap, eps


def _merge_touching(src, start, end, f_start, f_end):
    """Merge runs of one source that overlap or touch (sorted by source, then start)."""
    if len(src) == 0:
        return src, start, end, f_start, f_end
    new = np.ones(len(src), dtype=bool)
    new[1:] = (src[1:] != src[:-1]) | (start[1:] > end[:-1] + 1)
    first = np.flatnonzero(new)
    if len(first) == len(src):
        return src, start, end, f_start, f_end
    # runs come in ring order and do not nest: a group ends with its last run
    last = np.append(first[1:], len(src)) - 1
    return src[first], start[first], end[last], f_start[first], f_end[last]


# --------------------------------------------------------------------------------------
# runs: ecliptic closed form
# --------------------------------------------------------------------------------------
def arc_rings(lam, a_in, a_out, K: int, lon0_rad: float, dlon_rad: float):
    """Ring intervals where a longitude drift ``lon0 + k dlon`` lies within
    ``[a_in, a_out]`` (rad) of each source's longitude ``lam``, on either side.

    Returns ``(row, side, centre, k0, k1)`` per arc holding at least one ring of
    ``[0, K - 1]``, in ring order per source (``row`` indexes ``lam``): ``k0, k1`` its first
    and last ring (a margin of the closed form's rounding wider), ``side`` 0 before the
    drift passes the longitude, 1 after, ``centre`` the fractional ring of that passage.
    """
    lam = np.asarray(lam, dtype=np.float64)
    # Ring-index coordinates: the spin axis passes the source's longitude at the rings
    # u + m R (any integer m, R rings per revolution), and the band is the two arcs
    # u + m R -/+ [a_in, a_out] / |dlon| around each (f depends on |dlam| alone, so the
    # direction of the drift does not matter).  Arc j = 2 m + side (side 0 before the
    # passage of the longitude, 1 after) is in ring order.
    step = abs(dlon_rad)
    inv = 1.0 / step
    R = 2.0 * np.pi * inv
    u = (lam - float(np.mod(lon0_rad, 2.0 * np.pi))) * (1.0 / dlon_rad)
    eps = _EDGE_EPS_RAD * inv
    ao, ai = a_out * inv, a_in * inv
    # per source the arcs that can hold a ring of [0, K - 1]: from the first whose end
    # reaches ring 0 to the last whose start is before ring K - 1 (a superset: an arc
    # without a ring is dropped below)
    m_lo = np.ceil((-ao - eps - u) * (1.0 / R) - 1e-9)
    j_lo = 2.0 * m_lo + (u + m_lo * R - ai + eps < -1e-6)
    m_hi = np.floor((K - 1.0 + ao + eps - u) * (1.0 / R) + 1e-9)
    j_hi = 2.0 * m_hi + (u + m_hi * R + ai - eps <= K - 1.0 + 1e-6)
    count = np.maximum(j_hi - j_lo, -1.0).astype(np.int64) + 1
    row = np.repeat(np.arange(len(lam)), count)
    start = np.cumsum(count) - count
    j = np.arange(len(row)) - np.repeat(start - j_lo.astype(np.int64), count)
    side = j & 1
    centre = np.take(u, row) + (j >> 1) * R
    q = 2 * row + side
    # arc edges (eps beyond the closed form's, whose rounding they cover), per source and side
    lo_off = np.empty((len(lam), 2))
    hi_off = np.empty((len(lam), 2))
    np.subtract(-ao, eps, out=lo_off[:, 0])
    np.subtract(ai, eps, out=lo_off[:, 1])
    np.add(-ai, eps, out=hi_off[:, 0])
    np.add(ao, eps, out=hi_off[:, 1])
    k0 = np.ceil(centre + np.take(lo_off.ravel(), q))
    np.maximum(k0, 0.0, out=k0)
    k1 = np.floor(centre + np.take(hi_off.ravel(), q))
    np.minimum(k1, K - 1.0, out=k1)
    ok = k0 <= k1
    if not ok.all():
        sel = np.flatnonzero(ok)
        row, side, centre, k0, k1 = (np.take(x, sel) for x in (row, side, centre, k0, k1))
    return row, side, centre, k0.astype(np.int64), k1.astype(np.int64)


def _ecliptic_candidates(P, Z, lon0_rad, dlon_rad, c_lo, c_hi, target_rad=None, lon_rad=None):
    """Runs of the closed form, end rings checked; with the root ring of each when asked.

    Returns ``(src, first, last, f_first, f_last, x_root, qx, qy)``, sorted by source then
    ring, not merged: ``qx, qy`` are the source's ``x, y`` per run.  ``x_root`` (fractional
    ring where ``f = cos(target)`` on the run's arc) is NaN where ``f`` is not monotone over
    the arc (the source's ``cos(beta)`` within the band, or the arc reaching the far side of
    the spin axis) or when not asked for.  ``lon_rad`` (the sources' longitudes, the angle
    of ``P``'s ``x, y`` to rounding) saves an ``arctan2``; it only places the arcs.
    """
    K = len(Z)
    px, py = P[:, 0], P[:, 1]
    cb = np.sqrt(px * px + py * py)  # (np.hypot is ~10x slower; no overflow to guard here)
    idx = np.flatnonzero(cb >= c_lo - 1e-9)
    if len(idx) < len(P):
        cb = np.take(cb, idx)
        px, py = np.take(px, idx), np.take(py, idx)
    else:
        px, py = px.copy(), py.copy()  # contiguous: gathered once per run below
    lam = None if lon_rad is None else np.take(np.asarray(lon_rad, dtype=np.float64), idx)
    if lam is None or not (np.abs(lam) <= 4.0 * np.pi).all():  # (far turns lose digits)
        lam = np.arctan2(py, px)
    with np.errstate(divide="ignore", invalid="ignore"):
        a_out = np.arccos(np.clip(c_lo / cb, -1.0, 1.0))  # f >= c_lo  <=>  |dlam| <= a_out
        a_in = np.arccos(np.clip(c_hi / cb, -1.0, 1.0))  # f <= c_hi  <=>  |dlam| >= a_in
    zero = cb <= 0
    if zero.any():
        a_out[zero], a_in[zero] = np.pi, 0.0
    row, side, centre, k0, k1 = arc_rings(lam, a_in, a_out, K, lon0_rad, dlon_rad)
    src = np.take(idx, row)
    inv = 1.0 / abs(dlon_rad)
    # The closed form is good to far better than a ring; the end rings decide.  The spin
    # axis has no z component, so p . z is a two-term sum (the same floats as einsum).
    zx, zy = Z[:, 0], Z[:, 1]
    qx, qy = np.take(px, row), np.take(py, row)
    f0 = qx * np.take(zx, k0) + qy * np.take(zy, k0)
    f1 = qx * np.take(zx, k1) + qy * np.take(zy, k1)
    out0 = (f0 < c_lo) | (f0 > c_hi)
    out1 = (f1 < c_lo) | (f1 > c_hi)
    k0 += out0
    k1 -= out1
    x_root = None
    if target_rad is not None:
        with np.errstate(invalid="ignore"):
            a_c = np.arccos(np.cos(target_rad) / cb) * inv
        # f is monotone along an arc unless the arc reaches offset 0 or pi
        mono = (a_in > 1e-6) & (a_out < np.pi - 1e-6)
        a_c[~mono] = np.nan
        x_root = centre + (2 * side - 1) * np.take(a_c, row)
    keep = k0 <= k1
    if not keep.all():
        src, k0, k1, f0, f1 = src[keep], k0[keep], k1[keep], f0[keep], f1[keep]
        out0, out1 = out0[keep], out1[keep]
        qx, qy = qx[keep], qy[keep]
        if x_root is not None:
            x_root = x_root[keep]
    if out0.any():
        f0[out0] = qx[out0] * np.take(zx, k0[out0]) + qy[out0] * np.take(zy, k0[out0])
    if out1.any():
        f1[out1] = qx[out1] * np.take(zx, k1[out1]) + qy[out1] * np.take(zy, k1[out1])
    return src, k0, k1, f0, f1, x_root, qx, qy


def ecliptic_runs(P, Z, lon0_rad: float, dlon_rad: float, c_lo: float, c_hi: float):
    """Runs ``(src, first, last, f_first, f_last)`` for longitude ``lon0 + k dlon``, latitude 0.

    ``Z`` must be that trajectory's ring axes (used to check the end rings of every run).
    Sorted by source, then ring; ``f`` is ``p . z`` at the run's first and last ring.
    """
    src, k0, k1, f0, f1, *_ = _ecliptic_candidates(P, Z, lon0_rad, dlon_rad, c_lo, c_hi)
    return _merge_touching(src, k0, k1, f0, f1)


def _pair_order_bounds(c_lo, c_hi):
    """``(rho, tau, gmin)``: when ``|f - cos(target)|`` alone orders ``|D|`` of two rings.

    Between ``f`` and ``c0 = cos(target)`` (both in the band) the mean-value theorem gives
    ``|D| = |f - c0| / sqrt(1 - xi^2)`` with ``xi`` in the band, so ``|D|`` lies within
    ``[|g| / s_max, |g| / s_min]`` (``g = f - c0``, ``s`` = ``sqrt(1 - xi^2)`` over the band).
    Two rings with ``|g_a| rho + tau < |g_b|`` (``rho = s_max / s_min``) then have
    ``|D_a| < |D_b|`` by more than the rounding of ``D`` (a few 1e-16 rad; ``tau``), and
    ``|g| > gmin`` fixes the sign of ``D``.
    """
    lo, hi = c_lo - 1e-9, c_hi + 1e-9
    big = max(lo * lo, hi * hi)
    small = 0.0 if lo <= 0.0 <= hi else min(lo * lo, hi * hi)
    s_min = np.sqrt(max(1.0 - big, 0.0))
    s_max = np.sqrt(max(1.0 - small, 0.0))
    rho = s_max / s_min * (1.0 + 1e-12) if s_min > 0 else np.inf
    return rho, 1e-14, 1e-14


def ecliptic_passages(P, Z, lon0_rad, dlon_rad, c_lo, c_hi, target_rad, lon_rad=None):
    """Passages of the ecliptic spin axis, with the pair of rings of each.

    Returns ``(src, first, last, best, d_best, ring2, bracketed)`` sorted by source then
    ring: the runs of :func:`ecliptic_runs`, the best ring of :func:`best_rings` and the
    pair of :func:`pair_rings`.  Along an arc where ``f`` is monotone, the closed-form root
    of ``f = cos(target)`` lies between two rings; when both are in the run and ``D``
    changes sign between them, one of them is the best ring (``|D|`` grows away from the
    root by far more than the rounding of ``D``) and the other completes the pair.  Which
    one, and the sign change, follow from ``f`` alone wherever the bounds of
    :func:`_pair_order_bounds` make them certain (all but a few passages in 1e4), so ``D``
    is evaluated once per passage, at its best ring.  Every other run (grazing, merged,
    clipped by the mission, ``D = 0`` exactly) goes the general way.  ``lon_rad``: see
    :func:`_ecliptic_candidates` (speed only).
    """
    src, k0, k1, f0, f1, x_root, qx, qy = _ecliptic_candidates(
        P, Z, lon0_rad, dlon_rad, c_lo, c_hi, target_rad, lon_rad
    )
    n = len(src)
    if n == 0:
        e = np.zeros(0, np.int64)
        return e, e, e, e, np.zeros(0), e, np.zeros(0, bool)
    with np.errstate(invalid="ignore"):
        w = np.floor(x_root)
        fast = (w >= k0) & (w < k1)  # False where x_root is NaN
        w = np.where(fast, w, k0).astype(np.int64)
    # runs of one source that touch (the two arcs of a grazing source) merge below
    if n > 1:
        t = (src[1:] == src[:-1]) & (k0[1:] <= k1[:-1] + 1)
        fast[1:] &= ~t
        fast[:-1] &= ~t
    zx, zy = Z[:, 0], Z[:, 1]
    w1 = w + 1  # inside the run where fast; clipped in the gathers elsewhere
    f_w = qx * np.take(zx, w) + qy * np.take(zy, w)
    f_w1 = qx * np.take(zx, w1, mode="clip") + qy * np.take(zy, w1, mode="clip")
    c0 = np.cos(target_rad)
    rho, tau, gmin = _pair_order_bounds(c_lo, c_hi)
    g0 = f_w - c0
    g1 = f_w1 - c0
    # a sign change of D is one of f - c0 where the order is certain (|g| > gmin)
    change = g0 * g1 < 0
    np.abs(g0, out=g0)
    np.abs(g1, out=g1)
    second = g1 < g0
    lo = np.minimum(g0, g1)
    unsure = (lo * rho + tau >= np.maximum(g0, g1)) | (lo <= gmin)
    fast &= change | unsure
    f_best = np.where(second, f_w1, f_w)
    with np.errstate(invalid="ignore"):  # (rows that are not fast are redone below)
        d_best = np.arccos(f_best) - target_rad
    u = np.flatnonzero(unsure & fast)
    if len(u):  # the order of |D| too close to call from f: D at both rings
        d0 = np.arccos(np.clip(f_w[u], -1.0, 1.0)) - target_rad
        d1 = np.arccos(np.clip(f_w1[u], -1.0, 1.0)) - target_rad
        fast[u] = d0 * d1 < 0
        second[u] = np.abs(d1) < np.abs(d0)
        d_best[u] = np.where(second[u], d1, d0)
    best = w + second
    ring2 = w + ~second
    if fast.all():
        return src, k0, k1, best, d_best, ring2, fast
    slow = np.flatnonzero(~fast)
    # the rest in the general way, merged first (runs of one source that touch); each
    # merged run takes the place of its first part, so the order stays (source, ring)
    s_s, a_s, b_s, fa_s, fb_s = (x[slow] for x in (src, k0, k1, f0, f1))
    new = np.ones(len(slow), dtype=bool)
    new[1:] = (s_s[1:] != s_s[:-1]) | (a_s[1:] > b_s[:-1] + 1)
    g = np.flatnonzero(new)
    last = np.append(g[1:], len(slow)) - 1
    s_s, a_s, b_s, fa_s, fb_s = s_s[g], a_s[g], b_s[last], fa_s[g], fb_s[last]
    bst, dbst = best_rings(P, Z, s_s, a_s, b_s, fa_s, fb_s, target_rad, c_lo, c_hi)
    r2, br = pair_rings(P, Z, s_s, bst, dbst, target_rad)
    at = slow[g]
    k1 = k1.copy()
    k1[at] = b_s
    best[at], d_best[at], ring2[at] = bst, dbst, r2
    bracketed = fast.copy()
    bracketed[at] = br
    fast[at] = True  # now the rows to keep
    return tuple(x[fast] for x in (src, k0, k1, best, d_best, ring2, bracketed))


def pair_rings(P, Z, src, ring, d, target_rad):
    """The pair of each passage: ``(ring2, bracketed)``.

    ``ring2`` is the neighbour of ``ring`` across which ``D`` changes sign (``bracketed``;
    when both do, the one of smaller ``|D|``, the earlier on ties) or, for a grazing
    passage, the neighbour of smaller ``|D|`` (the later one on ties; a neighbour outside
    the mission is never chosen).  Both neighbours change sign only where ``D`` turns
    within a ring of the row centre, or where the trajectory jumps: the pair across a jump
    of the spin axis (degrees between two rings) is not the pair closest to the source.
    """
    K = len(Z)
    Ps = np.take(P, src, axis=0)
    dn = []
    for k in (ring - 1, ring + 1):
        dk = np.arccos(np.clip(_dot_rows(Ps, Z, np.clip(k, 0, K - 1)), -1.0, 1.0)) - target_rad
        dk[(k < 0) | (k > K - 1)] = np.nan
        dn.append(dk)
    d_prev, d_next = dn
    br_prev = d_prev * d <= 0
    br_next = d_next * d <= 0
    bracketed = br_prev | br_next
    with np.errstate(invalid="ignore"):
        closer_next = ~(np.abs(d_next) >= np.abs(d_prev)) & ~np.isnan(d_next)
    with np.errstate(invalid="ignore"):
        both_closer_next = np.abs(d_next) < np.abs(d_prev)
    prefer_next = np.where(
        bracketed, np.where(br_prev & br_next, both_closer_next, ~br_prev), closer_next
    )
    return np.where(prefer_next, ring + 1, ring - 1), bracketed


# --------------------------------------------------------------------------------------
# runs: bracketed root find on a coarse trajectory
# --------------------------------------------------------------------------------------
def auto_coarse_rings(Z, c_lo: float, c_hi: float) -> int:
    """Coarse sampling (rings) whose curvature envelope is about half the band's half-width."""
    dd, _, _ = _second_differences(Z)
    a2 = float(dd.max()) if len(dd) else 0.0
    hw = 0.5 * (c_hi - c_lo)
    if a2 <= 0:
        m = 512
    else:
        m = int(np.sqrt(4.0 * hw / a2))
    return int(2 ** np.clip(np.floor(np.log2(max(m, 1))), 1, 9))


def bracketed_runs(
    P, Z, c_lo: float, c_hi: float, coarse_rings: int, progress=None, task=None, chunk=None
):
    """Runs ``(src, first, last, f_first, f_last)`` of any trajectory, by bracketing.

    Sorted by source, then ring; ``f`` is ``p . z`` at the run's first and last ring.
    ``coarse_rings`` only changes the speed.
    """
    K = len(Z)
    n = len(P)
    M = max(1, int(coarse_rings))
    r = np.arange(0, K, M)
    if r[-1] != K - 1:
        r = np.append(r, K - 1)
    J = len(r) - 1
    dd, _, _ = _second_differences(Z)
    nlen = np.diff(r).astype(np.float64)
    # the largest |Delta^2 z| inside each interval (its first ring included: conservative)
    E = np.maximum.reduceat(dd, r[:-1]) * nlen**2 / 8.0 + TOL
    # The coarse classification runs in float32 (half the memory traffic of float64); its
    # rounding (< 1e-6 in f) is added to the envelope, so it stays conservative, and only
    # exact float64 evaluations of rings decide which rings cross.
    slack = 2e-6
    Es = np.maximum(np.append(E, 0.0), np.append(0.0, E)) + slack  # per coarse sample
    # (an envelope wider than the band leaves no certain inside: the middle zone is empty)
    mid = 0.5 * (c_lo + c_hi)
    thr = np.stack(
        [c_lo - Es, np.minimum(c_lo + Es, mid), np.maximum(c_hi - Es, mid), c_hi + Es]
    ).astype(np.float32)
    Zc32 = Z[r].astype(np.float32)
    P32 = P.astype(np.float32)
    if chunk is None:
        chunk = max(256, min(8192, (1 << 20) // (J + 2)))
    F_buf = np.empty((chunk, J + 1), np.float32)
    amb_buf = np.zeros((chunk, J + 2), bool)
    out_s, out_a, out_b, out_fa, out_fb = [], [], [], [], []
    for s0 in range(0, n, chunk):
        Pc = P[s0 : s0 + chunk]
        m = len(Pc)
        F = F_buf[:m]
        # blocks of 256 rows: small products stay on one BLAS thread, which on a shared
        # machine is much faster than a multi-threaded product fighting for the cores
        for b0 in range(0, m, 256):
            np.matmul(P32[s0 + b0 : s0 + min(b0 + 256, m)], Zc32.T, out=F[b0 : b0 + 256])
        # zone of each sample: 0 below the lower edge's envelope, 1 within it, 2 inside,
        # 3 within the upper edge's envelope, 4 above; an interval between two samples of
        # the same even zone is uniformly out of (0, 4) or in (2) the band
        q = (F > thr[0]).view(np.int8)
        q = q + (F > thr[1]).view(np.int8)
        q += (F > thr[2]).view(np.int8)
        q += (F > thr[3]).view(np.int8)
        # columns: virtual start | the J intervals | virtual end (row-major = sorted)
        ext = amb_buf[:m]
        np.not_equal(q[:, :-1], q[:, 1:], out=ext[:, 1:-1])
        ext[:, 1:-1] |= (q[:, :-1] & 1).view(bool)
        ext[:, 0] = _in_band(Pc @ Z[0], c_lo, c_hi)
        ext[:, -1] = _in_band(Pc @ Z[K - 1], c_lo, c_hi)
        flat = np.flatnonzero(ext)
        i, col = np.divmod(flat, J + 2)
        j = np.clip(col - 1, 0, J - 1)
        a = r[j].astype(np.float64)
        b = r[j + 1].astype(np.float64)
        flat = i * (J + 1) + j
        va = np.take(F, flat).astype(np.float64)
        vb = np.take(F, flat + 1).astype(np.float64)
        e = E[j] + slack
        vmin, vmax = np.minimum(va, vb), np.maximum(va, vb)
        slope = (vb - va) / (b - a)
        # One window per band edge whose envelope the interval touches: the rings where
        # the straight line is within the envelope of the edge, plus one certain ring on
        # each side, inside the interval.  Between and around the windows the band test
        # is certain and constant, so every change of it lies inside a window.
        lims = []
        steep = np.abs(slope) > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            for c in (c_lo, c_hi):
                hit = (vmin - e <= c) & (vmax + e >= c)
                x1 = a + (c - e - va) / slope
                x2 = a + (c + e - va) / slope
                xl = np.where(steep, np.minimum(x1, x2), a)
                xh = np.where(steep, np.maximum(x1, x2), b)
                # the last certain ring before [xl, xh] and the first after it
                lo_c = np.clip(np.ceil(np.where(hit, xl, a)) - 1.0, a, b).astype(np.int64)
                hi_c = np.clip(np.floor(np.where(hit, xh, a)) + 1.0, a, b).astype(np.int64)
                lims.append((lo_c, np.where(hit, hi_c, lo_c - 1)))  # empty when not hit
        (a0, a1), (b0, b1) = lims
        swap = b0 < a0
        a0, b0 = np.where(swap, b0, a0), np.where(swap, a0, b0)
        a1, b1 = np.where(swap, b1, a1), np.where(swap, a1, b1)
        a_empty, b_empty = a1 < a0, b1 < b0
        a0, a1 = np.where(a_empty, b0, a0), np.where(a_empty, b1, a1)
        b1 = np.where(a_empty, b0 - 1, b1)
        overlap = ~b_empty & ~a_empty & (b0 <= a1 + 1)
        a1 = np.where(overlap, np.maximum(a1, b1), a1)
        b1 = np.where(overlap, b0 - 1, b1)
        virt0, virt1 = col == 0, col == J + 1
        a0 = np.where(virt0, -1, np.where(virt1, K - 1, a0))
        a1 = np.where(virt0, 0, np.where(virt1, K, a1))
        b1 = np.where(virt0 | virt1, b0 - 1, b1)
        w0 = np.stack([a0, b0], axis=1).ravel()
        w1 = np.stack([a1, b1], axis=1).ravel()
        length = np.maximum(w1 - w0 + 1, 0)
        rep = np.repeat(np.arange(len(w0)), length)
        ring = np.arange(len(rep)) - np.repeat(np.cumsum(length) - length - w0, length)
        srcw = i[rep // 2]
        f = _rowdot(Pc, srcw, Z, np.clip(ring, 0, K - 1))
        inside = _in_band(f, c_lo, c_hi) & (ring >= 0) & (ring < K)
        pos = np.flatnonzero((rep[1:] == rep[:-1]) & (inside[1:] != inside[:-1])) + 1
        up = inside[pos]
        starts, ends = pos[up], pos[~up] - 1
        out_s.append(srcw[starts] + s0)
        out_a.append(ring[starts])
        out_b.append(ring[ends])
        out_fa.append(f[starts])
        out_fb.append(f[ends])
        if progress is not None:
            progress.advance(task, len(Pc))
    if not out_s:
        e = np.zeros(0, np.int64)
        return e, e, e, np.zeros(0), np.zeros(0)
    # the runs are the exact change points of the band test: none touch, none to merge
    return tuple(np.concatenate(x) for x in (out_s, out_a, out_b, out_fa, out_fb))


# --------------------------------------------------------------------------------------
# best ring of each run
# --------------------------------------------------------------------------------------
def best_rings(P, Z, src, first, last, f_first, f_last, target_rad, c_lo, c_hi, pairs=False):
    """Ring of minimum ``|arccos(p . z_k) - target|`` in each run (earliest on ties), and D.

    ``f_first, f_last`` are ``p . z`` at the run's end rings (from the run search).  With
    ``pairs``, also ``(ring2, known)``: the pair of :func:`pair_rings` where the search
    settles it on the way (``f`` proven strictly monotone over the run and ``D`` changing
    sign between the best ring and a neighbour inside it), ``known`` False elsewhere.
    """
    nr = len(src)
    if nr == 0:
        e = np.zeros(0, np.int64)
        return (e, np.zeros(0), e, np.zeros(0, bool)) if pairs else (e, np.zeros(0))
    _, kap, eps = _second_differences(Z)
    fmax = max(abs(c_lo), abs(c_hi))
    a2 = float(np.max(kap * fmax + eps)) + TOL
    c0 = np.cos(target_rad)
    span = (last - first).astype(np.float64)
    f_a, f_b = f_first, f_last
    slope = (f_b - f_a) / np.maximum(span, 1.0)
    # every step of f lies within a2 (span - 1) of the mean step: same sign as the slope
    mono = (span >= 1) & (np.abs(slope) > a2 * np.maximum(span - 1.0, 0.0) + TOL)
    root = (f_a - c0) * (f_b - c0) <= 0
    d_a = np.arccos(np.clip(f_a, -1.0, 1.0)) - target_rad
    d_b = np.arccos(np.clip(f_b, -1.0, 1.0)) - target_rad
    # monotone without a root: |D| is monotone, the better end wins (the first on ties);
    # runs of one or two rings are settled by their ends too
    b_end = np.abs(d_b) < np.abs(d_a)
    best = np.where(b_end, last, first)
    d_best = np.where(b_end, d_b, d_a)
    todo = ~(mono & ~root) & (span >= 2)
    w0 = first.copy()
    w1 = last.copy()
    sel = todo & mono
    with np.errstate(divide="ignore", invalid="ignore"):
        # f is monotone: |D| is V-shaped around the root of f = cos(target), which lies
        # where the straight line through the ends says, give or take the curvature bound
        k_lin = first + (c0 - f_a) / slope
        half = (a2 * span**2 / 8.0 + TOL) / np.abs(slope)
        # the last ring of certain sign before the uncertain zone, the first after it
        lo_w = np.ceil(k_lin - half) - 1.0
        hi_w = np.floor(k_lin + half) + 1.0
    ok = sel & np.isfinite(lo_w) & np.isfinite(hi_w)
    w0[ok] = np.clip(lo_w[ok], first[ok], last[ok]).astype(np.int64)
    w1[ok] = np.clip(hi_w[ok], first[ok], last[ok]).astype(np.int64)
    # the common case: the root's bracketing pair alone (two rings)
    pair = np.flatnonzero(todo & (w1 == w0 + 1))
    if len(pair):
        Pp = np.take(P, np.take(src, pair), axis=0)
        k0 = np.take(w0, pair)
        d0 = np.arccos(np.clip(_dot_rows(Pp, Z, k0), -1.0, 1.0)) - target_rad
        d1 = np.arccos(np.clip(_dot_rows(Pp, Z, k0 + 1), -1.0, 1.0)) - target_rad
        second = np.abs(d1) < np.abs(d0)
        best[pair] = k0 + second
        d_best[pair] = np.where(second, d1, d0)
        todo[pair] = False
        if pairs:
            # f strictly monotone over the run: D keeps its sign away from the root, so a
            # sign change between k0 and k0 + 1 makes them the pair (for the best ring k0,
            # once its other neighbour is inside the run too)
            ok_pair = (d0 * d1 < 0) & (second | (k0 > np.take(first, pair)))
            ring2 = np.zeros(nr, np.int64)
            known = np.zeros(nr, bool)
            ring2[pair] = k0 + ~second
            known[pair] = ok_pair
    t = np.flatnonzero(todo)
    if len(t):
        length = w1[t] - w0[t] + 1
        starts = np.cumsum(length) - length
        rep = np.repeat(np.arange(len(t)), length)
        ring = np.arange(len(rep)) - np.repeat(starts - w0[t], length)
        d = np.arccos(np.clip(_rowdot(P, np.repeat(src[t], length), Z, ring), -1.0, 1.0))
        d -= target_rad
        ad = np.abs(d)
        amin = np.minimum.reduceat(ad, starts)
        hit = np.flatnonzero(ad == np.repeat(amin, length))
        keep = np.ones(len(hit), dtype=bool)
        keep[1:] = rep[hit[1:]] != rep[hit[:-1]]
        h = hit[keep]
        best[t] = ring[h]
        d_best[t] = d[h]
    if pairs:
        if not len(pair):
            ring2, known = np.zeros(nr, np.int64), np.zeros(nr, bool)
        return best, d_best, ring2, known
    return best, d_best


__all__ = [
    "auto_coarse_rings",
    "band",
    "best_rings",
    "bracketed_runs",
    "ecliptic_passages",
    "ecliptic_runs",
    "pair_rings",
]
