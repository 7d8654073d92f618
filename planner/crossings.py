"""Which rings of a scanning strategy cross which sources, when and at what phase (docs/science.md §2.3, 6).

Definitions (see ``docs/planning.md``):

- Ring ``k`` has spin axis ``z_k``; a source at ``p`` has ``cos omega_k = p . z_k`` and
  cross-scan position ``C_k = omega_k - alpha`` (``alpha`` = boresight angle of the FRP;
  positive = away from the spin axis), exact on the sphere.
- The channel's detector row sits at cross-scan positions ``Y_j`` from the FRP scan
  (``instrument.cross_scan_rad(rho)``), centred on ``Yc = (max Y + min Y) / 2`` (~32' for
  the 857 GHz row).  Detector ``j`` passes over the source when ``C = Y_j``, so the row
  centre passes over it when ``D_k = C_k - Yc = 0``.
- Ring ``k`` **crosses** a source when ``|D_k| <= reach``; the default reach is the row's
  half cross-scan extent (largest over roll angles ``|rho| <= 3 deg``) plus 3 beam sigma:
  beyond it no detector of the row sees the source above ~1 % of its peak.
- A **passage** is a run of consecutive crossing rings of one source.  One row per passage,
  at the ring ``k*`` of minimum ``|D|``.  The **pair** of rings used is the bracketing pair
  around ``k*`` (``D`` changes sign between them; ``bracketed = True``) or, for a grazing
  passage that never changes sign, ``k*`` and its neighbour of smaller ``|D|``.
- **Phase** ``psi``: the source's position angle along the scan circle, measured from the
  plane through the pair's two spin axes (for the ecliptic strategy, the ecliptic), folded
  to 0-90 deg: ``psi = atan2(|p . n|, |p . t|)`` with ``n`` the unit normal of that plane and
  ``t = n x z_mid``.  Scan circles of the pair cross near ``psi = 90 deg``.
- **Step**: the angle between the pair's two spin axes (from the actual trajectory).

Speed: the passages are found from the trajectory, not by scanning every ring
(:mod:`planner.passages`): in closed form for the ecliptic spin axis, by a bracketed root
find on a coarse trajectory for any other (the curvature of the trajectory bounds how far
the ring-to-ring ``p . z_k`` can stray from a straight line between two coarse samples);
the sinusoidal strategy steps along the trajectory with the same bound, from one pair of
rings to the next ring whose status is not certain (:mod:`planner.passages_sinusoidal`).
The cost is linear in sources and in mission length, the memory proportional to the
passages found, and the passages are exactly the runs of crossing rings defined above.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from catalog.errors import InputError
from planner import geometry, passages, passages_sinusoidal, scanning

if TYPE_CHECKING:
    import pandas as pd

# pandas (and planner.channels, which needs it) are imported by the functions that make
# or read tables: a sweep's workers run the table-free kernels here only, and importing
# pandas and pyarrow cost each worker ~0.9 s of CPU per sweep.

ARCMIN = np.pi / (180.0 * 60.0)
#: Beam sigmas added to the row's half extent for the default reach.
REACH_SIGMAS = 3.0
#: Roll angles (deg) over which the row extent is maximised for the default reach.
REACH_RHO_DEG = np.linspace(-3.0, 3.0, 13)
#: Sources per chunk of the whole search for a one-year mission (fewer for longer ones).
SOURCES_PER_CHUNK_YEAR = 1 << 15
#: Sources per chunk of the ecliptic closed form.
ECLIPTIC_CHUNK = 1 << 16
#: Raised with any change to which passages are found or how they are described (2: the
#: passages cut by the mission's edge without their pair are left out; 3: where ``D``
#: changes sign towards both neighbours, the pair is the closer one); a sweep's part
#: files made by other crossing code are then not reused by ``--resume``.
CROSSINGS_VERSION = 3
#: Catalogue columns the planner needs besides the planned channel's flux
#: (:func:`planner.channels.flux_columns`: ``s857_jy`` for 857 GHz, ``s545_jy`` for 545).
REQUIRED_COLUMNS = ("name", "class", "ra_deg", "dec_deg")

OUTPUT_COLUMNS = [
    "source_index",
    "name",
    "class",
    "ring",
    "ring2",
    "time_days",
    "week",
    "phase_deg",
    "cross_scan_arcmin",
    "row_offset_arcmin",
    "step_arcmin",
    "passage_rings",
    "bracketed",
    "snr",
    "ra_deg",
    "dec_deg",
    "glon_deg",
    "glat_deg",
    "elon_deg",
    "elat_deg",
]


def _angle(a, b):
    return geometry.angle_between_rad(a, b)


def phase_folded_rad(p, z1, z2):
    """Folded phase (0..pi/2) of ``p`` on the scan circle, from the plane through z1, z2.

    :func:`planner.geometry.phase_rad` folded with :func:`planner.geometry.fold_phase_rad`;
    a pair of identical axes defines no plane, so there the plane through the axis and the
    ecliptic pole is used instead (keeps the phase defined for a stationary spin axis).

    Parameters
    ----------
    p, z1, z2 : array_like (..., 3)
        Source direction and the two spin axes (unit vectors).

    Examples
    --------
    >>> z1, z2 = np.array([1.0, 0, 0]), np.array([np.cos(1e-3), np.sin(1e-3), 0])
    >>> round(float(np.degrees(phase_folded_rad(np.array([0, 0, 1.0]), z1, z2))), 6)
    90.0
    """
    p, z1, z2 = np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in (p, z1, z2)))
    n, e1 = _phase_frame(z1, z2)
    return geometry.fold_phase_rad(np.arctan2(np.sum(p * n, axis=-1), np.sum(p * e1, axis=-1)))


def _phase_frame(z1, z2):
    """``(n, e1)`` of :func:`planner.geometry.ring_frame`, defined for identical axes too."""
    degenerate = np.linalg.norm(np.cross(z1, z2), axis=-1) < 1e-15
    if np.any(degenerate):
        pole = np.array([0.0, 0.0, 1.0])
        ref = np.cross(z1, pole)
        ref = np.where(np.linalg.norm(ref, axis=-1, keepdims=True) < 1e-12, [0.0, 1.0, 0.0], ref)
        # a fake second axis a tiny step away, in the plane through z1 and the pole
        z2 = np.where(degenerate[..., None], z1 + 1e-6 * np.cross(ref, z1), z2)
    return geometry.ring_frame(z1, z2)


def _pair_geometry(Z):
    """Phase frame ``(n, e1)`` and angle (rad) of every pair of consecutive rings.

    The floats of :func:`_phase_frame` and :func:`planner.geometry.angle_between_rad` on
    ``(Z[:-1], Z[1:])`` (the same operations in the same order), with the cross product
    ``z1 x z2`` formed once, column by column: the sweep pays this once per strategy.
    """
    z1, z2 = Z[:-1], Z[1:]
    ax, ay, az = z1[:, 0], z1[:, 1], z1[:, 2]
    bx, by, bz = z2[:, 0], z2[:, 1], z2[:, 2]
    cx = ay * bz - az * by
    cy = az * bx - ax * bz
    cz = ax * by - ay * bx
    cn = np.sqrt(cx * cx + cy * cy + cz * cz)
    step = np.arctan2(cn, ax * bx + ay * by + az * bz)
    if np.any(cn < 1e-15):  # identical axes: the fallback plane of _phase_frame
        n, e1 = _phase_frame(z1, z2)
        return n, e1, step
    n = np.empty_like(z1)
    np.divide(cx, cn, out=n[:, 0])
    np.divide(cy, cn, out=n[:, 1])
    np.divide(cz, cn, out=n[:, 2])
    nx, ny, nz = n[:, 0], n[:, 1], n[:, 2]
    e1 = np.empty_like(z1)
    e1[:, 0] = ay * nz - az * ny
    e1[:, 1] = az * nx - ax * nz
    e1[:, 2] = ax * ny - ay * nx
    return n, e1, step


def _take_column(series: pd.Series, idx):
    """Rows ``idx`` of a column, kept in its own array type (Arrow strings stay Arrow)."""
    if isinstance(series.dtype, np.dtype):
        return np.take(series.to_numpy(), idx)
    return series.array.take(idx)


def require_columns(df: pd.DataFrame, columns=REQUIRED_COLUMNS, where: str | None = None):
    """Raise InputError naming the file and the missing columns."""
    missing = [c for c in columns if c not in df.columns]
    if missing:
        src = where or df.attrs.get("path") or df.attrs.get("source") or "catalogue"
        raise InputError(
            f"{src}: missing required column(s) {', '.join(missing)}; expected the calibrator "
            f"catalogue schema (at least {', '.join(columns)})"
        )


def source_coordinates(df: pd.DataFrame) -> pd.DataFrame:
    """Ecliptic and galactic coordinates (deg) for the catalogue rows.

    Uses the catalogue's ``elon_deg/elat_deg`` and ``glon_deg/glat_deg`` when present,
    otherwise transforms ``ra_deg/dec_deg`` (FK5 J2000) with astropy, in the frames the
    catalogue builder uses (ecliptic: ``BarycentricTrueEcliptic``, equinox J2000).
    """
    import pandas as pd

    out = pd.DataFrame(index=df.index)
    for col, values in _coordinate_arrays(df).items():
        out[col] = values
    return out


def _coordinate_arrays(df: pd.DataFrame) -> dict:
    """:func:`source_coordinates` as float arrays (the catalogue's own when it has them)."""
    cols = ("elon_deg", "elat_deg", "glon_deg", "glat_deg")
    out = {}
    need_ecl = not {"elon_deg", "elat_deg"} <= set(df.columns)
    need_gal = not {"glon_deg", "glat_deg"} <= set(df.columns)
    if need_ecl or need_gal:
        import astropy.units as u
        from astropy.coordinates import FK5, BarycentricTrueEcliptic, SkyCoord

        c = SkyCoord(
            ra=df["ra_deg"].to_numpy(float) * u.deg,
            dec=df["dec_deg"].to_numpy(float) * u.deg,
            frame=FK5(equinox="J2000"),
        )
        if need_ecl:
            e = c.transform_to(BarycentricTrueEcliptic(equinox="J2000"))
            out["elon_deg"], out["elat_deg"] = e.lon.deg, e.lat.deg
        if need_gal:
            g = c.galactic
            out["glon_deg"], out["glat_deg"] = g.l.deg, g.b.deg
    for col in cols:
        if col not in out:
            out[col] = df[col].to_numpy(float)
    return {c: out[c] for c in cols}


def with_coordinates(df: pd.DataFrame) -> pd.DataFrame:
    """``df`` with ``elon_deg, elat_deg, glon_deg, glat_deg`` (added when missing).

    A catalogue used for many strategies (a sweep) gets its coordinates once this way;
    :func:`compute_crossings` then reads them instead of transforming ``ra/dec`` again.
    """
    cols = ("elon_deg", "elat_deg", "glon_deg", "glat_deg")
    if set(cols) <= set(df.columns):
        return df
    coords = source_coordinates(df)
    out = df.copy()
    for c in cols:
        out[c] = coords[c].to_numpy(float)
    out.attrs = dict(df.attrs)
    return out


def row_geometry_rad(instrument, reach_arcmin: float | None = None) -> tuple[float, float]:
    """``(Yc, reach)`` in radians: the row centre offset from the FRP scan and the reach.

    ``Yc`` is taken at roll 0; the reach is the largest half extent of the row about ``Yc``
    for ``|rho| <= 3 deg`` plus :data:`REACH_SIGMAS` beam sigma (or ``reach_arcmin``).
    """
    y0 = np.asarray(instrument.cross_scan_rad(0.0), dtype=np.float64)
    yc = 0.5 * (y0.max() + y0.min())
    if reach_arcmin is not None:
        reach = float(reach_arcmin) * ARCMIN
        if not np.isfinite(reach) or reach <= 0:
            raise InputError(f"reach_arcmin: got {reach_arcmin}; expected a positive number")
        return float(yc), reach
    half = max(
        float(np.max(np.abs(np.asarray(instrument.cross_scan_rad(np.deg2rad(r))) - yc)))
        for r in REACH_RHO_DEG
    )
    sigma = float(np.max(np.asarray(instrument.sigma_rad)))
    return float(yc), half + REACH_SIGMAS * sigma


def _drift(strategy):
    """``(lon0_rad, dlon_rad per ring)`` of a built-in strategy's longitude drift, or None
    when it is slower than ~0.002 deg per ring (the closed form's edges are then no longer
    good to far better than a ring)."""
    p = strategy.params
    dlon = np.deg2rad(float(p["rate_deg_per_day"]) * strategy.ring_hours / 24.0)
    if abs(dlon) < 3e-5:
        return None
    return float(np.deg2rad(float(p["start_lon_deg"]))), float(dlon)


def _ecliptic_motion(strategy, Z):
    """``(lon0_rad, dlon_rad per ring)`` when the spin axis is the ecliptic one, else None.

    Only the built-in classes qualify (a subclass may move the axis differently), with a
    zero latitude and a drift fast enough for the closed form (:func:`_drift`).
    """
    if type(strategy) not in (scanning.Ecliptic, scanning.Sinusoidal):
        return None
    if type(strategy) is scanning.Sinusoidal and float(strategy.params["amplitude_deg"]) != 0:
        return None
    if np.any(Z[:, 2]):
        return None
    return _drift(strategy)


def _sinusoidal_motion(strategy):
    """``(lon0_rad, dlon_rad per ring, amplitude_rad)`` of the built-in sinusoidal strategy
    (its longitude is the ecliptic drift's), or None when the drift is too slow for the
    closed form (:func:`_drift`)."""
    drift = _drift(strategy)
    if drift is None:
        return None
    return (*drift, float(np.deg2rad(float(strategy.params["amplitude_deg"]))))


def find_passages(
    P, Z, target_rad, reach_rad, *, strategy=None, coarse_rings=None, progress=None, task=None
):
    """Every passage of the sources ``P`` under the trajectory ``Z``.

    Returns ``(src, ring, d, n_rings)`` sorted by source then ring: the index into ``P``,
    the ring of minimum ``|D|`` (earliest on ties), its ``D = omega - target`` (rad) and the
    number of consecutive crossing rings.  The runs come from the closed form for the
    ecliptic spin axis, from a stepped search along the trajectory for the sinusoidal one
    (:mod:`planner.passages_sinusoidal`), from a bracketed root find on the coarse
    trajectory otherwise (:mod:`planner.passages`); ``coarse_rings`` (default: from the
    trajectory's curvature) forces the bracketed search and changes only the speed.
    """
    return find_passages_and_pairs(
        P,
        Z,
        target_rad,
        reach_rad,
        strategy=strategy,
        coarse_rings=coarse_rings,
        progress=progress,
        task=task,
    )[:4]


def find_passages_and_pairs(
    P,
    Z,
    target_rad,
    reach_rad,
    *,
    strategy=None,
    coarse_rings=None,
    progress=None,
    task=None,
    lon_rad=None,
):
    """:func:`find_passages` plus the pair of rings of each passage.

    Returns ``(src, ring, d, n_rings, ring2, bracketed)``; ``ring2`` and ``bracketed`` are
    :func:`planner.passages.pair_rings` (the search has most of them at hand).  ``lon_rad``
    (optional) holds the ecliptic longitudes ``P`` was made from: the closed form of the
    ecliptic spin axis then skips an ``arctan2`` per source (speed only).
    """
    c_lo, c_hi = passages.band(target_rad, reach_rad)
    if len(P) == 0:
        e = np.zeros(0, np.int64)
        return e, e, np.zeros(0), e, e, np.zeros(0, bool)
    motion = _ecliptic_motion(strategy, Z) if strategy is not None else None
    if motion is not None and coarse_rings is None:
        # chunks of sources: the closed form's work arrays stay small (memory follows
        # the passages found, not sources x revolutions)
        parts = []
        for s0 in range(0, len(P), ECLIPTIC_CHUNK):
            part = passages.ecliptic_passages(
                P[s0 : s0 + ECLIPTIC_CHUNK],
                Z,
                motion[0],
                motion[1],
                c_lo,
                c_hi,
                target_rad,
                None if lon_rad is None else lon_rad[s0 : s0 + ECLIPTIC_CHUNK],
            )
            parts.append((part[0] + s0, *part[1:]))
            if progress is not None:
                progress.advance(task, min(ECLIPTIC_CHUNK, len(P) - s0))
        if len(parts) == 1:
            src, first, last, ring, d, ring2, bracketed = parts[0]
        else:
            src, first, last, ring, d, ring2, bracketed = (
                np.concatenate(x) for x in zip(*parts, strict=True)
            )
        return src, ring, d, last - first + 1, ring2, bracketed
    if coarse_rings is None and type(strategy) is scanning.Sinusoidal:
        # a stepped search along the trajectory: a few ring evaluations per passage
        # instead of coarse samples of the whole mission (planner.passages_sinusoidal)
        src, first, last, ring, d, ring2, bracketed = passages_sinusoidal.stepped_passages(
            P, Z, c_lo, c_hi, target_rad, _sinusoidal_motion(strategy)
        )
        if progress is not None:
            progress.advance(task, len(P))
        return src, ring, d, last - first + 1, ring2, bracketed
    m = coarse_rings if coarse_rings is not None else passages.auto_coarse_rings(Z, c_lo, c_hi)
    runs = passages.bracketed_runs(P, Z, c_lo, c_hi, m, progress, task)
    src, first, last = runs[:3]
    ring, d, ring2, bracketed = passages.best_rings(P, Z, *runs, target_rad, c_lo, c_hi, pairs=True)
    rest = np.flatnonzero(~bracketed)
    if len(rest):
        ring2[rest], bracketed[rest] = passages.pair_rings(
            P, Z, src[rest], ring[rest], d[rest], target_rad
        )
    return src, ring, d, last - first + 1, ring2, bracketed


def mission_rings(t_days, Z) -> dict:
    """Per-ring arrays of a mission, gathered by :func:`passage_columns`.

    ``time_days`` and ``week`` per ring; per pair of consecutive rings the phase frame
    (``n``, ``e1``) and the step (``step_arcmin``). The pair of a passage is always two
    consecutive rings, so these are computed once per ring pair of the mission and
    gathered, not once per passage.
    """
    t = np.asarray(t_days, float)
    n_pair, e1_pair, step_rad = _pair_geometry(Z)
    rings = {
        "n": n_pair,
        "e1": e1_pair,
        "step_arcmin": step_rad / ARCMIN,
        "time_days": t,
        "week": np.floor(t / 7.0).astype(np.int64),
    }
    if not (n_pair[:, :2].any() or e1_pair[:, 2].any()):
        # the other terms of the dot products are exact zeros: the same floats, fewer gathers
        rings.update(nz=n_pair[:, 2].copy(), e1x=e1_pair[:, 0].copy(), e1y=e1_pair[:, 1].copy())
        # n is the pole itself (+-1 exactly): |p . n| is |p_z|, no gather
        rings["n_is_pole"] = bool(np.all(np.abs(rings["nz"]) == 1.0))
    return rings


#: The passage columns of the table (:func:`passage_columns`) and their types.
PASSAGE_COLUMNS = {
    "source_index": np.int64,
    "ring": np.int64,
    "ring2": np.int64,
    "time_days": np.float64,
    "week": np.int64,
    "phase_deg": np.float64,
    "cross_scan_arcmin": np.float64,
    "row_offset_arcmin": np.float64,
    "step_arcmin": np.float64,
    "passage_rings": np.int64,
    "bracketed": np.bool_,
}


def chunk_passages(
    P,
    rows,
    Z,
    target,
    reach,
    strategy,
    coarse_rings,
    progress=None,
    task=None,
    lon_rad=None,
):
    """``(source, ring, d, n_rings, ring2, bracketed)`` of the catalogue rows ``rows``.

    :func:`find_passages_and_pairs` on those rows, ``source`` mapped back to the catalogue
    rows; the first half of :func:`passage_columns`.  A passage cut by the mission's start
    or end is left out when its pair is not in the mission: its ring of minimum ``|D|`` is
    the first or last ring and ``D`` keeps its sign to the one neighbour (the row centre
    passes the source before the first ring or after the last, and the ring that would
    bracket it is outside the mission).
    """
    rows = np.asarray(rows, dtype=np.int64)
    if len(rows) and rows[-1] - rows[0] + 1 == len(rows) and (np.diff(rows) == 1).all():
        pick = slice(int(rows[0]), int(rows[-1]) + 1)  # a range: a view, no copy
    else:
        pick = rows
    src, k_b, d_b, n_rings, k2, bracketed = find_passages_and_pairs(
        P[pick],
        Z,
        target,
        reach,
        strategy=strategy,
        coarse_rings=coarse_rings,
        progress=progress,
        task=task,
        lon_rad=None if lon_rad is None else lon_rad[pick],
    )
    cut = ~bracketed & ((k_b == 0) | (k_b == len(Z) - 1))
    if cut.any():
        keep = np.flatnonzero(~cut)
        src, k_b, d_b, n_rings, k2, bracketed = (
            np.take(x, keep) for x in (src, k_b, d_b, n_rings, k2, bracketed)
        )
    return np.take(rows, src), k_b, d_b, n_rings, k2, bracketed


def columns_of_passages(P, found, rings, yc, out=None):
    """The :data:`PASSAGE_COLUMNS` of the passages ``found`` (:func:`chunk_passages`).

    ``out`` (optional) holds one array per column, of the passages' length, to write into
    (a slice of the whole table's columns: no concatenation afterwards); otherwise the
    columns are new arrays.
    """
    s_b, k_b, d_b, n_rings, k2, bracketed = found
    direct = {
        "source_index": s_b,
        "ring": k_b,
        "ring2": k2,
        "passage_rings": n_rings,
        "bracketed": bracketed,
    }
    if out is None:
        out = {c: np.asarray(x, dtype=PASSAGE_COLUMNS[c]) for c, x in direct.items()}
        out.update({c: np.empty(len(s_b), t) for c, t in PASSAGE_COLUMNS.items() if c not in out})
    else:
        for c, x in direct.items():
            out[c][...] = x
    ka = np.minimum(k_b, k2)
    # (gathers into a given array: mode="clip" writes it unbuffered; every index is valid)
    # psi = atan2(|p . n|, |p . e1|): the phase folded to 0..90 deg
    Ps = np.take(P, s_b, axis=0)
    if "nz" in rings:  # spin axes in the ecliptic: n along the pole, e1 in the ecliptic
        pn = Ps[:, 2].copy() if rings["n_is_pole"] else Ps[:, 2] * np.take(rings["nz"], ka)
        pe = Ps[:, 0] * np.take(rings["e1x"], ka) + Ps[:, 1] * np.take(rings["e1y"], ka)
    else:
        pn = np.einsum("ij,ij->i", Ps, np.take(rings["n"], ka, axis=0))
        pe = np.einsum("ij,ij->i", Ps, np.take(rings["e1"], ka, axis=0))
    psi = out["phase_deg"]
    np.arctan2(np.abs(pn, out=pn), np.abs(pe, out=pe), out=psi)
    np.rad2deg(psi, out=psi)
    np.take(rings["time_days"], k_b, out=out["time_days"], mode="clip")
    np.take(rings["week"], k_b, out=out["week"], mode="clip")
    np.take(rings["step_arcmin"], ka, out=out["step_arcmin"], mode="clip")
    np.divide(np.add(d_b, yc, out=out["cross_scan_arcmin"]), ARCMIN, out=out["cross_scan_arcmin"])
    np.divide(d_b, ARCMIN, out=out["row_offset_arcmin"])
    return out


def passage_columns(
    P,
    rows,
    Z,
    target,
    reach,
    strategy,
    coarse_rings,
    rings,
    yc,
    progress=None,
    task=None,
    lon_rad=None,
):
    """Output columns of the passages of the catalogue rows ``rows`` (no catalogue column).

    ``P`` holds the unit vectors of the sources, ``rows`` the ones to search, ``target``
    and ``reach`` the row geometry in radians (``alpha + Yc`` and the reach), ``yc`` the
    row centre; the sweep calls it directly to skip the catalogue columns.

    ``rings`` holds per-ring arrays (time, week) and per ring pair (phase frame, step):
    gathered here, so each column is made once, chunk by chunk, while it is in cache.
    ``lon_rad`` (optional): the longitudes ``P`` was made from (see
    :func:`find_passages_and_pairs`).  :func:`chunk_passages` then
    :func:`columns_of_passages`.
    """
    found = chunk_passages(
        P, rows, Z, target, reach, strategy, coarse_rings, progress, task, lon_rad
    )
    return columns_of_passages(P, found, rings, yc)


def compute_crossings(
    catalog_df: pd.DataFrame,
    strategy,
    instrument,
    *,
    mission_days: float = scanning.MISSION_DAYS,
    start=None,
    reach_arcmin: float | None = None,
    coarse_rings: int | None = None,
    progress=None,
) -> pd.DataFrame:
    """Every passage of every catalogue source under the row of a scanning strategy.

    Parameters
    ----------
    catalog_df : DataFrame, astropy Table or path
        Calibrator catalogue (needs ``name, class, ra_deg, dec_deg`` and the flux of the
        instrument's channel(s), e.g. ``s857_jy``; uses
        ``elon_deg, elat_deg, glon_deg, glat_deg`` when present, which must be the
        coordinates of ``ra_deg/dec_deg``), checked as
        :func:`planner.availability.plan_weekly` checks it
        (:func:`planner.availability.catalog_frame`; once per catalogue content in a
        process).  Rows without a finite positive flux are skipped (counted in
        ``attrs``).  ``snr`` is :func:`planner.channels.source_snr` (``attrs["channel"]``
        names the channel).
    strategy : ScanningStrategy or str
        A strategy object or anything :func:`planner.scanning.load_strategy` reads.
    instrument : Instrument or str
        Needs ``boresight_deg``, ``noise_jy``, ``cross_scan_rad(rho_rad)``, ``sigma_rad``
        (a preset name or instrument TOML path is loaded).
    mission_days : float
        Mission length; rings are hourly (the strategy's ``ring_hours``).
    start : str or astropy Time, optional
        Mission start date; sets the strategy's ``start_lon_deg`` to the anti-Sun longitude.
    reach_arcmin : float, optional
        Override the crossing reach (default: row half extent + 3 sigma).
    coarse_rings : int, optional
        Spacing (rings) of the coarse trajectory of the bracketed root find; forces that
        search even for the ecliptic and sinusoidal spin axes (speed only; the passages do
        not depend on it).  Default: the closed form for the ecliptic spin axis, the
        stepped search for the sinusoidal one, else a spacing chosen from the
        trajectory's curvature.
    progress : (rich Progress, task id), optional
        Advanced by the number of sources processed.

    Returns
    -------
    DataFrame
        One row per passage, columns :data:`OUTPUT_COLUMNS` (``ring`` = ring of minimum
        ``|D|``; ``ring2`` = the other ring of the pair used; ``cross_scan_arcmin`` =
        ``C = omega - alpha`` at ``ring``; ``row_offset_arcmin`` = ``C - Yc``).
        ``attrs`` holds ``n_rings``, ``mission_days``, ``reach_arcmin``, ``row_centre_arcmin``,
        ``strategy`` (dict), ``n_sources``.

    Examples
    --------
    >>> from planner.instrument import Instrument  # doctest: +SKIP
    >>> x = compute_crossings(cat, "ecliptic", Instrument.load("planck-hfi-857"))  # doctest: +SKIP
    """
    from planner import params
    from planner.availability import catalog_frame
    from planner.instrument import PLANNING_ATTRIBUTES, as_instrument

    mission_days = params.mission_days(mission_days)
    reach_arcmin = params.number(
        reach_arcmin,
        "reach_arcmin",
        unit="arcmin",
        lo=0,
        lo_open=True,
        optional=True,
        expected="a positive number of arcmin",
    )
    coarse_rings = params.number(
        coarse_rings,
        "coarse_rings",
        lo=1,
        integer=True,
        optional=True,
        expected="a whole number of rings >= 1",
    )
    coarse_rings = None if coarse_rings is None else int(coarse_rings)
    instrument = as_instrument(instrument, "instrument", needs=PLANNING_ATTRIBUTES)
    # the checks plan_weekly makes (columns, values, ecliptic/galactic columns consistent
    # with ra/dec): paid once per catalogue content in a process (catalog_frame)
    catalog_df, _ = catalog_frame(catalog_df, "catalog_df")
    if not isinstance(strategy, scanning.ScanningStrategy):
        strategy = scanning.load_strategy(strategy)
    strategy = strategy.at_start(start)
    return crossings_table(
        catalog_df,
        strategy,
        instrument,
        mission_days=mission_days,
        reach_arcmin=reach_arcmin,
        coarse_rings=coarse_rings,
        progress=progress,
    )


def crossings_table(
    catalog_df: pd.DataFrame,
    strategy,
    instrument,
    *,
    mission_days: float = scanning.MISSION_DAYS,
    reach_arcmin: float | None = None,
    coarse_rings: int | None = None,
    progress=None,
) -> pd.DataFrame:
    """:func:`compute_crossings` of inputs already checked (no checks but the columns').

    Parameters
    ----------
    catalog_df : DataFrame
        A catalogue that passed :func:`planner.availability.catalog_frame`, or a frame made
        from one keeping its checks true (plan_weekly's row subset and galactic spread).
    strategy : ScanningStrategy
        At its start date (``at_start`` applied).
    instrument : Instrument
    mission_days, reach_arcmin, coarse_rings, progress
        Plain values, as :func:`compute_crossings` takes them once checked.

    Returns
    -------
    DataFrame
        As :func:`compute_crossings`.
    """
    import pandas as pd

    from planner import channels as _channels

    _channels.require_flux_columns(catalog_df, instrument, positions=True)
    noise = float(instrument.noise_jy)
    if not np.isfinite(noise) or noise <= 0:
        raise InputError(f"instrument {instrument.name}: noise_jy={noise}; expected > 0")

    t = strategy.ring_times_days(mission_days)
    Z = strategy.ring_axes(mission_days)
    coords = _coordinate_arrays(catalog_df)
    lon, lat = coords["elon_deg"], coords["elat_deg"]
    if not (np.isfinite(lon).all() and np.isfinite(lat).all()):
        row = int(np.flatnonzero(~(np.isfinite(lon) & np.isfinite(lat)))[0])
        raise InputError(
            f"{catalog_df.attrs.get('path', 'catalogue')}: row {row + 1}: non-finite position; "
            "expected finite ra_deg/dec_deg"
        )
    lon_rad = np.deg2rad(lon)
    P = scanning.lonlat_to_vec(lon_rad, np.deg2rad(lat))
    alpha = np.deg2rad(float(instrument.boresight_deg))
    yc, reach = row_geometry_rad(instrument, reach_arcmin)
    task = None
    if progress is not None:
        progress, task = progress

    # Sources without a usable flux in the instrument's channel(s) (NaN, <= 0) cannot
    # calibrate: skipped, while source_index keeps pointing at the catalogue rows.
    snr = _channels.source_snr(catalog_df, instrument)
    usable = np.flatnonzero(np.isfinite(snr))
    K = len(Z)
    rings = mission_rings(t, Z)
    # Chunks of sources holding about the same number of passages whatever the mission
    # length: every work array stays small, so the cost per passage does not grow with
    # the catalogue or the mission.
    chunk = max(4096, int(SOURCES_PER_CHUNK_YEAR * scanning.MISSION_DAYS / float(mission_days)))
    if coarse_rings is None and type(strategy) is scanning.Sinusoidal:
        # the stepped search holds a few numbers per source whatever the mission length,
        # and each of its steps is a dozen array operations: many sources at once
        chunk = max(chunk, passages_sinusoidal.SOURCES_PER_CHUNK)
    # First the passages of every chunk (small arrays), then the table's columns, each
    # chunk's written straight into its slice of them (no concatenation of columns).
    found = [
        chunk_passages(
            P,
            usable[c0 : c0 + chunk],
            Z,
            alpha + yc,
            reach,
            strategy,
            coarse_rings,
            progress,
            task,
            lon_rad,
        )
        for c0 in range(0, len(usable), chunk)
    ]
    n_passages = sum(len(f[0]) for f in found)
    cols = {c: np.empty(n_passages, t) for c, t in PASSAGE_COLUMNS.items()}
    at = 0
    while found:
        f = found.pop(0)
        n = len(f[0])
        columns_of_passages(P, f, rings, yc, out={c: x[at : at + n] for c, x in cols.items()})
        at += n
    s_b = cols["source_index"]
    # the catalogue's columns, gathered once for all passages
    cols["name"] = _take_column(catalog_df["name"], s_b)
    cols["class"] = _take_column(catalog_df["class"], s_b)
    cols["snr"] = np.take(snr, s_b)
    cols["ra_deg"] = np.take(catalog_df["ra_deg"].to_numpy(float), s_b)
    cols["dec_deg"] = np.take(catalog_df["dec_deg"].to_numpy(float), s_b)
    for c in ("glon_deg", "glat_deg", "elon_deg", "elat_deg"):
        cols[c] = np.take(coords[c], s_b)
    out = pd.DataFrame(
        {c: cols[c] for c in OUTPUT_COLUMNS},
        columns=OUTPUT_COLUMNS,
        # every column is a fresh array: no copy into consolidated blocks (a 2-million
        # passage table spent more time there than in the search)
        copy=False,
    )
    out.attrs.update(
        {
            "n_rings": int(K),
            "mission_days": float(mission_days),
            "reach_arcmin": reach / ARCMIN,
            "row_centre_arcmin": yc / ARCMIN,
            "strategy": strategy.to_dict(),
            "n_sources": int(len(catalog_df)),
            "n_sources_skipped_no_flux": int(len(catalog_df) - len(usable)),
            "channel": _channels.channel_label(instrument),
        }
    )
    return out


__all__ = [
    "OUTPUT_COLUMNS",
    "REQUIRED_COLUMNS",
    "compute_crossings",
    "crossings_table",
    "find_passages",
    "find_passages_and_pairs",
    "with_coordinates",
    "phase_folded_rad",
    "require_columns",
    "row_geometry_rad",
    "source_coordinates",
]
