"""Ring geometry on the sphere (docs/science.md §2.3): cross-scan positions, phases and ``S12``.

All functions take unit vectors with the xyz axis LAST (shape ``(..., 3)``) or angles in
the unit their parameter's name gives (``_rad``: radians, ``_deg``: degrees), and broadcast
over leading axes. An angle may also be an astropy Quantity of any angle unit (converted);
a Quantity of another kind raises :class:`~catalog.errors.InputError` naming the parameter.

Conventions (binding):

* ``omega`` is the angular distance of a source ``p`` from a spin axis ``z``
  (``cos omega = p . z``); its cross-scan position relative to the scan circle of opening
  angle ``alpha`` is ``C = omega - alpha``: positive ``C`` = away from the spin axis.
* For two rings with spin axes ``z1``, ``z2`` (``phi`` apart), ``S12 = omega_2 - omega_1``.
* The phase ``psi`` of a source is its position angle along ring 1's scan circle measured
  about ``z1`` from the plane through ``z1`` and ``z2``: with ``n = z1 x z2 / |z1 x z2|`` and
  ``e1 = z1 x n`` (in that plane, pointing away from ``z2``),
  ``psi = atan2(p . n, p . e1)``. Then ``S12 ~ +phi cos(psi)`` (signed) and the scan circles
  cross near ``psi = +-90 deg``. :func:`fold_phase_rad` folds it to ``[0, pi/2]``.
"""

from __future__ import annotations

import numpy as np

from catalog.quantities import value_in


def _unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _dot(a, b) -> np.ndarray:
    return np.sum(np.asarray(a) * np.asarray(b), axis=-1)


def radec_to_vec(ra_deg, dec_deg) -> np.ndarray:
    """Unit vectors (..., 3) from longitude/latitude in degrees (any equatorial-like frame).

    Examples
    --------
    >>> radec_to_vec(90.0, 0.0).round(12)
    array([0., 1., 0.])
    """
    ra = np.radians(np.asarray(value_in(ra_deg, "deg", "ra_deg"), dtype=float))
    dec = np.radians(np.asarray(value_in(dec_deg, "deg", "dec_deg"), dtype=float))
    ra, dec = np.broadcast_arrays(ra, dec)
    return np.stack([np.cos(dec) * np.cos(ra), np.cos(dec) * np.sin(ra), np.sin(dec)], axis=-1)


def vec_to_radec(v) -> tuple[np.ndarray, np.ndarray]:
    """Longitude in [0, 360) and latitude (degrees) of vectors (..., 3).

    Examples
    --------
    >>> [float(np.round(a, 9)) for a in vec_to_radec(radec_to_vec(10.0, -20.0))]
    [10.0, -20.0]
    """
    v = np.asarray(v, dtype=float)
    ra = np.degrees(np.arctan2(v[..., 1], v[..., 0])) % 360.0
    dec = np.degrees(np.arctan2(v[..., 2], np.hypot(v[..., 0], v[..., 1])))
    return ra, dec


def angle_between_rad(a, b) -> np.ndarray:
    """Angle between vectors (..., 3), accurate at all angles (atan2 of |a x b| and a . b).

    Examples
    --------
    >>> float(angle_between_rad([1, 0, 0], [0, 1, 0]))  # doctest: +ELLIPSIS
    1.5707963...
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), _dot(a, b))


def omega_rad(p, z) -> np.ndarray:
    """Angular distance ``omega`` of source ``p`` from spin axis ``z`` (radians)."""
    return angle_between_rad(p, z)


def cross_scan_rad(p, z, alpha_rad) -> np.ndarray:
    """Cross-scan position ``C = omega - alpha`` of ``p`` for a ring with spin axis ``z``.

    Positive ``C``: the source lies on the side of the scan circle away from the spin axis.

    Examples
    --------
    >>> p = radec_to_vec(0.0, 5.0)   # 85 deg from the pole, 5 deg from the equator
    >>> float(np.degrees(cross_scan_rad(p, [0, 0, 1], np.radians(80.0)))).__round__(9)
    5.0
    """
    return omega_rad(p, z) - np.asarray(value_in(alpha_rad, "rad", "alpha_rad"), dtype=float)


def s12_exact_rad(p, z1, z2) -> np.ndarray:
    """Exact cross-scan separation of two rings at the source: ``S12 = omega_2 - omega_1``.

    Examples
    --------
    >>> z1, z2 = radec_to_vec(0.0, 0.0), radec_to_vec(1.0, 0.0)
    >>> p = radec_to_vec(-85.0, 0.0)   # in the plane of z1, z2, on z1's far side
    >>> float(np.degrees(s12_exact_rad(p, z1, z2))).__round__(9)
    1.0
    """
    return omega_rad(p, z2) - omega_rad(p, z1)


def ring_frame(z1, z2) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors ``(n, e1)`` of the phase frame of ring 1 (see module docstring).

    ``n = z1 x z2 / |z1 x z2|`` (normal to the plane through z1, z2) and ``e1 = z1 x n``.
    """
    n = _unit(np.cross(z1, z2))
    e1 = np.cross(np.asarray(z1, dtype=float), n)
    return n, e1


def phase_rad(p, z1, z2) -> np.ndarray:
    """Phase ``psi`` of ``p`` along ring 1's scan circle from the plane through z1, z2.

    Signed, in (-pi, pi]; ``psi = 0`` on the side of ``z1`` away from ``z2`` (where
    ``S12 = +phi``). Use :func:`fold_phase_rad` for the 0-90 deg folded phase.

    Examples
    --------
    >>> z1, z2 = radec_to_vec(0.0, 0.0), radec_to_vec(1.0, 0.0)
    >>> float(np.degrees(phase_rad(radec_to_vec(-85.0, 0.0), z1, z2))).__round__(9)
    0.0
    """
    n, e1 = ring_frame(z1, z2)
    return np.arctan2(_dot(p, n), _dot(p, e1))


def fold_phase_rad(psi_rad) -> np.ndarray:
    """Fold a phase to ``[0, pi/2]`` (symmetric about the plane and about its normal).

    Examples
    --------
    >>> np.degrees(fold_phase_rad(np.radians([-30.0, 120.0, 200.0, 300.0]))).round(9)
    array([30., 60., 20., 60.])
    """
    a = np.mod(np.abs(np.asarray(value_in(psi_rad, "rad", "psi_rad"), dtype=float)), np.pi)
    return np.minimum(a, np.pi - a)


def fold_phase_deg(psi_deg) -> np.ndarray:
    """:func:`fold_phase_rad` in degrees."""
    psi_deg = value_in(psi_deg, "deg", "psi_deg")
    return np.degrees(fold_phase_rad(np.radians(psi_deg)))


def point_on_ring(z1, z2, omega_rad_, psi_rad) -> np.ndarray:
    """The direction at distance ``omega`` from ``z1`` and phase ``psi`` (inverse of
    :func:`omega_rad` + :func:`phase_rad`), shape (..., 3).

    Examples
    --------
    >>> z1, z2 = radec_to_vec(0.0, 0.0), radec_to_vec(1.0, 0.0)
    >>> p = point_on_ring(z1, z2, np.radians(85.0), np.radians(30.0))
    >>> float(np.degrees(phase_rad(p, z1, z2))).__round__(9)
    30.0
    """
    n, e1 = ring_frame(z1, z2)
    z1 = np.asarray(z1, dtype=float)
    om = np.asarray(value_in(omega_rad_, "rad", "omega_rad_"), dtype=float)[..., None]
    ps = np.asarray(value_in(psi_rad, "rad", "psi_rad"), dtype=float)[..., None]
    return np.cos(om) * z1 + np.sin(om) * (np.cos(ps) * e1 + np.sin(ps) * n)


def spin_axes_pair(phi_rad) -> tuple[np.ndarray, np.ndarray]:
    """Two spin axes ``phi`` apart in the x-z plane, symmetric about +z: shapes (..., 3).

    ``z1`` is tilted towards -x, ``z2`` towards +x; their plane is y = 0.
    """
    h = 0.5 * np.asarray(value_in(phi_rad, "rad", "phi_rad"), dtype=float)
    zero = np.zeros_like(h)
    z1 = np.stack([-np.sin(h), zero, np.cos(h)], axis=-1)
    z2 = np.stack([np.sin(h), zero, np.cos(h)], axis=-1)
    return z1, z2


def s12_at_phase_rad(phi_rad, alpha_rad, psi_rad, c1_rad=0.0) -> np.ndarray:
    """Exact ``S12`` for a source at cross-scan ``C_1`` from ring 1 and phase ``psi``.

    Builds the spin axes (``phi`` apart) and the source (``omega_1 = alpha + C_1`` from
    ``z1`` at phase ``psi``) as vectors and returns ``omega_2 - omega_1``; broadcasts.
    This is the function a simulation calls on (phi, psi, C_1) grids.

    Examples
    --------
    >>> s = s12_at_phase_rad(np.radians(2.5 / 60), np.radians(85.0), 0.0)
    >>> float(np.degrees(s) * 60).__round__(6)
    2.5
    """
    z1, z2 = spin_axes_pair(phi_rad)
    alpha_rad = value_in(alpha_rad, "rad", "alpha_rad")
    c1_rad = value_in(c1_rad, "rad", "c1_rad")
    om1 = np.asarray(alpha_rad, dtype=float) + np.asarray(c1_rad, dtype=float)
    p = point_on_ring(z1, z2, om1, psi_rad)
    return omega_rad(p, z2) - om1


def s12_paper_rad(phi_rad, alpha_rad, psi_rad) -> np.ndarray:
    """The 2003 study's ``S12``: the distance between the same-phase points of two circles.

    ``cos S12 = cos(phi)(cos^2 alpha + sin^2 alpha cos^2 psi) + sin^2 alpha sin^2 psi``,
    evaluated in the cancellation-free form
    ``sin(S12/2) = sin(phi/2) sqrt(cos^2 alpha + sin^2 alpha cos^2 psi)``.
    Always >= 0; tends to ``phi cos(alpha)`` (not 0) at ``psi = 90 deg`` because it
    includes an in-scan part. Kept for comparison (``--s12 paper``).

    Examples
    --------
    >>> float(s12_paper_rad(0.01, 0.3, 0.0)).__round__(12)
    0.01
    """
    phi = np.asarray(value_in(phi_rad, "rad", "phi_rad"), dtype=float)
    a = np.asarray(value_in(alpha_rad, "rad", "alpha_rad"), dtype=float)
    ps = np.asarray(value_in(psi_rad, "rad", "psi_rad"), dtype=float)
    k = np.sqrt(np.cos(a) ** 2 + np.sin(a) ** 2 * np.cos(ps) ** 2)
    return 2.0 * np.arcsin(np.clip(np.sin(0.5 * np.abs(phi)) * k, -1.0, 1.0))


def s12_first_order_rad(phi_rad, psi_rad) -> np.ndarray:
    """First-order cross-scan separation ``phi |cos psi|``.

    Examples
    --------
    >>> float(s12_first_order_rad(0.01, np.pi / 3)).__round__(12)
    0.005
    """
    phi = np.asarray(value_in(phi_rad, "rad", "phi_rad"), dtype=float)
    return phi * np.abs(np.cos(np.asarray(value_in(psi_rad, "rad", "psi_rad"), dtype=float)))


def beta_delta_rad(phi_rad, alpha_rad, psi_rad) -> tuple[np.ndarray, np.ndarray]:
    """The 2003 study's angle ``beta`` between the two rings' cross-scan directions.

    ``cos beta = cos(pi - phi)(cos^2 psi cos^2 alpha + sin^2 alpha) - cos^2 alpha sin^2 psi``
    and ``delta = (pi - beta) / 2``; ``2 delta`` is the angle between the cross-scan
    directions at the same-phase points of the two circles.

    Returns
    -------
    beta, delta : ndarray (radians)
    """
    phi = np.asarray(value_in(phi_rad, "rad", "phi_rad"), dtype=float)
    a = np.asarray(value_in(alpha_rad, "rad", "alpha_rad"), dtype=float)
    ps = np.asarray(value_in(psi_rad, "rad", "psi_rad"), dtype=float)
    cb = (
        np.cos(np.pi - phi) * (np.cos(ps) ** 2 * np.cos(a) ** 2 + np.sin(a) ** 2)
        - np.cos(a) ** 2 * np.sin(ps) ** 2
    )
    beta = np.arccos(np.clip(cb, -1.0, 1.0))
    return beta, 0.5 * (np.pi - beta)


def beta_correction_rad(phi_rad, alpha_rad, psi_rad) -> np.ndarray:
    """Size of the study's ``beta`` correction to ``S12 ~ C2 - C1``: ``|S12| (1 - cos delta)``.

    Uses the first-order ``S12 = phi |cos psi|``; below 1 arcsec for ``phi <= 1 deg``.
    """
    _, delta = beta_delta_rad(phi_rad, alpha_rad, psi_rad)
    return s12_first_order_rad(phi_rad, psi_rad) * (1.0 - np.cos(delta))
