"""The two-ring estimators (docs/science.md §3): roll angle, cross-scan position, effective boresight.

Conventions (docs/science.md §3, derived in ``docs/two_ring.md``). Detector ``j`` sits at cross-scan
``Y_j`` from the FRP scan (``Instrument.cross_scan_rad(rho)``), with beam sigma
``sigma_j``. A source has cross-scan position ``C_1`` in ring 1 and ``C_2 = C_1 + S12`` in
ring 2. The signed offsets of detector ``j`` from the source are
``x_1j = Y_j - C_1`` and ``x_2j = C_2 - Y_j`` (so ``x_1j + x_2j = S12`` wherever the source
lies), and the peak amplitudes are ``A_ij = g_j A exp(-x_ij^2 / (2 sigma_j^2))``.

Then, per detector (the gain ``g_j`` cancels in the ratio)::

    x_2j - x_1j = (2 sigma_j^2 / S12) ln(A_1j / A_2j) = C_1 + C_2 - 2 Y_j

and for an aligned pair ``[a, b]`` ``C_sep = Y_b - Y_a = ((x2-x1)_a - (x2-x1)_b) / 2``.
With the pairs' nominal offsets ``du, dv`` (averaged), ``C_sep = du cos(rho) - dv sin(rho)``
so ``rho = gamma - arcsin(C_sep / R)``, ``R = hypot(du, dv)``, ``gamma = atan2(du, dv)``.
Averaging the first relation over the N detectors::

    C_1 = -S12/2 + (1/N) sum_j sigma_j^2 ln(A_1j/A_2j) / S12 + (1/N) sum_j Y_j.

Every function broadcasts: amplitudes are ``(..., N)``, per-ring scalars (``s12_rad``) are
``(...)``; per-detector constants (``sigma_rad``) are ``(N,)`` or ``(..., N)``. Amplitudes
<= 0 (noise) give NaN results, without warnings. An angle (a ``_rad`` or ``_deg``
parameter) may also be an astropy Quantity of any angle unit, converted to the unit of its
name; a Quantity of another kind raises :class:`~catalog.errors.InputError` naming it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from catalog.errors import InputError
from catalog.quantities import value_in

DEFAULT_PAIRS = ((0, 2), (1, 3))
ROLL_METHODS = ("aligned", "naive")


def check_rho_deg(rho_deg, name: str = "rho_deg") -> np.ndarray:
    """Validate roll angles (degrees) for user input: finite and ``|rho| < 90 deg``.

    Parameters
    ----------
    rho_deg : float or array_like
        Roll angle(s) (degrees, or an astropy Quantity of any angle unit).
    name : str
        The parameter's name in error messages.

    Raises
    ------
    InputError
        Naming ``name`` and the offending value (or a Quantity that is not an angle).

    Examples
    --------
    >>> check_rho_deg([-4, 0, 2.5]).tolist()
    [-4.0, 0.0, 2.5]
    """
    r = np.atleast_1d(np.asarray(value_in(rho_deg, "deg", name), dtype=float))
    bad = ~np.isfinite(r) | (np.abs(r) >= 90.0)
    if bad.any():
        raise InputError(
            f"{name}: roll angle {r[bad][0]:g} deg is out of range; expected |rho| < 90 deg"
        )
    return r


def _trail(x, name: str | None = None) -> np.ndarray:
    # A per-ring quantity (...) broadcast against per-detector arrays (..., N); an angle
    # (``name`` given) may be a Quantity, converted to radians.
    if name is not None:
        x = value_in(x, "rad", name)
    return np.asarray(x, dtype=float)[..., None]


def _rad(x, name: str) -> np.ndarray:
    return np.asarray(value_in(x, "rad", name), dtype=float)


def model_amplitudes(
    c1_rad, s12_rad, y_rad, sigma_rad, *, amplitude=1.0, gains=1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free peak amplitudes ``(A_1j, A_2j)`` of the forward model, (..., N) each.

    Parameters
    ----------
    c1_rad : array_like (...)
        Source cross-scan position in ring 1 (radians).
    s12_rad : array_like (...)
        ``S12 = C_2 - C_1`` (radians).
    y_rad : array_like (..., N) or (N,)
        Detector cross-scan positions ``Y_j``.
    sigma_rad : array_like (N,) or (..., N)
        Beam sigmas.
    amplitude : array_like (...)
        Source peak amplitude ``A``.
    gains : array_like (N,) or (..., N)
        Detector gains ``g_j``.

    Examples
    --------
    >>> a1, a2 = model_amplitudes(0.0, 1e-3, np.full(4, 5e-4), np.full(4, 5e-4))
    >>> bool(np.allclose(a1, a2))   # source midway between the rings: equal amplitudes
    True
    """
    c1 = _trail(c1_rad, "c1_rad")
    s12 = _trail(s12_rad, "s12_rad")
    y = _rad(y_rad, "y_rad")
    sig = _rad(sigma_rad, "sigma_rad")
    amp = _trail(amplitude) * np.asarray(gains, dtype=float)
    x1 = y - c1
    x2 = c1 + s12 - y
    a1 = amp * np.exp(-(x1**2) / (2 * sig**2))
    a2 = amp * np.exp(-(x2**2) / (2 * sig**2))
    # Same shape for both rings, so callers can stack/mask them together.
    return tuple(np.array(a) for a in np.broadcast_arrays(a1, a2))


def _log_ratio(amp1, amp2) -> np.ndarray:
    a1 = np.asarray(amp1, dtype=float)
    a2 = np.asarray(amp2, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.log(a1 / a2)
    return np.where((a1 > 0) & (a2 > 0), r, np.nan)


def offset_difference_rad(amp1, amp2, sigma_rad, s12_rad) -> np.ndarray:
    """Per-detector ``x_2j - x_1j = (2 sigma_j^2 / S12) ln(A_1j / A_2j)`` (radians).

    Examples
    --------
    >>> sig = np.full(4, 8e-4)
    >>> a1, a2 = model_amplitudes(-2e-4, 1e-3, np.zeros(4), sig)
    >>> offset_difference_rad(a1, a2, sig, 1e-3).round(12)   # = C1 + C2 - 2 Y
    array([0.0006, 0.0006, 0.0006, 0.0006])
    """
    sig = _rad(sigma_rad, "sigma_rad")
    with np.errstate(divide="ignore", invalid="ignore"):
        return 2.0 * sig**2 / _trail(s12_rad, "s12_rad") * _log_ratio(amp1, amp2)


def pair_separation_rad(diff_rad, pairs=DEFAULT_PAIRS) -> np.ndarray:
    """``C_sep``: mean over pairs ``[a, b]`` of ``Y_b - Y_a = (d_a - d_b) / 2``, shape (...).

    ``diff_rad`` is the output of :func:`offset_difference_rad` (..., N).
    """
    d = _rad(diff_rad, "diff_rad")
    a = np.array([p[0] for p in pairs])
    b = np.array([p[1] for p in pairs])
    return np.mean(0.5 * (d[..., a] - d[..., b]), axis=-1)


def roll_from_separation_rad(c_sep_rad, du_rad, dv_rad, *, method="aligned") -> np.ndarray:
    """Roll angle from the pairs' measured cross-scan separation ``C_sep`` (radians).

    ``method="aligned"`` (default): ``rho = gamma - arcsin(C_sep / R)`` with
    ``R = hypot(du, dv)``, ``gamma = atan2(du, dv)``, exact for the nominal offsets of an
    imperfectly aligned focal plane. ``method="naive"``: ``sin(rho) = -C_sep / dv``, the
    ideal-alignment formula (signed per the roll convention), which ignores ``du`` and so is biased by
    about ``-du/dv`` (~ -7' on the RIMO 857 GHz row).

    Examples
    --------
    >>> float(roll_from_separation_rad(-0.5 * 72, 0.0, 72.0))   # doctest: +ELLIPSIS
    0.5235987...
    """
    if method not in ROLL_METHODS:
        raise InputError(f"roll method {method!r}: expected one of {', '.join(ROLL_METHODS)}")
    c = _rad(c_sep_rad, "c_sep_rad")
    du_rad = value_in(du_rad, "rad", "du_rad")
    dv_rad = value_in(dv_rad, "rad", "dv_rad")
    if method == "naive":
        return np.arcsin(np.clip(-c / dv_rad, -1.0, 1.0))
    r = np.hypot(du_rad, dv_rad)
    gamma = np.arctan2(du_rad, dv_rad)
    return gamma - np.arcsin(np.clip(c / r, -1.0, 1.0))


def estimate_roll(
    amp1,
    amp2,
    sigma_rad,
    s12_rad,
    du_rad,
    dv_rad,
    pairs=DEFAULT_PAIRS,
    *,
    method="aligned",
) -> np.ndarray:
    """Roll angle ``rho`` from the peak amplitudes of one source in two rings (radians).

    Parameters
    ----------
    amp1, amp2 : array_like (..., N)
        Peak amplitudes in ring 1 and ring 2 (any gains; they cancel).
    sigma_rad : array_like (N,) or (..., N)
        Beam sigmas.
    s12_rad : array_like (...)
        Cross-scan separation of the rings at the source (``geometry.s12_exact_rad``).
    du_rad, dv_rad : float
        Nominal pair offsets (``Instrument.pair_offsets_rad()``).
    pairs : sequence of (a, b)
        Aligned pairs (``Instrument.pairs``).
    method : {"aligned", "naive"}
        See :func:`roll_from_separation_rad`.

    Returns
    -------
    ndarray (...)

    Examples
    --------
    >>> from planner.instrument import Instrument
    >>> inst = Instrument.load("planck-hfi-857")
    >>> rho = np.radians(1.5)
    >>> a1, a2 = model_amplitudes(-4e-4, 7e-4, inst.cross_scan_rad(rho), inst.sigma_rad)
    >>> du, dv = inst.pair_offsets_rad()
    >>> est = estimate_roll(a1, a2, inst.sigma_rad, 7e-4, du, dv, inst.pairs)
    >>> bool(abs(est - rho) < 1e-12)
    True
    """
    d = offset_difference_rad(amp1, amp2, sigma_rad, s12_rad)
    return roll_from_separation_rad(pair_separation_rad(d, pairs), du_rad, dv_rad, method=method)


def roll_variance_rad2(
    amp1,
    amp2,
    noise1,
    noise2,
    sigma_rad,
    s12_rad,
    du_rad,
    dv_rad,
    pairs=DEFAULT_PAIRS,
) -> np.ndarray:
    """Predicted variance of :func:`estimate_roll` (radians^2), by linear error propagation.

    ``var ln A_ij ~ (n_ij / A_ij)^2`` (independent noise ``n``), so
    ``var(x_2j - x_1j) = (2 sigma_j^2 / S12)^2 (n_1j^2/A_1j^2 + n_2j^2/A_2j^2)``; ``C_sep``
    is the mean over the P pairs of half a difference, and
    ``d rho / d C_sep = -1 / sqrt(R^2 - C_sep^2)``. Use it to rank candidate ring pairs
    (observed or predicted amplitudes); it is the small-noise limit (high SNR).

    Parameters
    ----------
    amp1, amp2 : array_like (..., N)
    noise1, noise2 : array_like, broadcastable to (..., N)
        Noise per amplitude (same units).

    Examples
    --------
    >>> sig = np.full(4, 8e-4)
    >>> a1, a2 = model_amplitudes(-5e-4, 1e-3, np.zeros(4), sig)
    >>> float(roll_variance_rad2(a1, a2, 0.01, 0.01, sig, 1e-3, 0.0, 0.02)) > 0
    True
    """
    a1 = np.asarray(amp1, dtype=float)
    a2 = np.asarray(amp2, dtype=float)
    sig = _rad(sigma_rad, "sigma_rad")
    s12_rad = value_in(s12_rad, "rad", "s12_rad")
    du_rad = value_in(du_rad, "rad", "du_rad")
    dv_rad = value_in(dv_rad, "rad", "dv_rad")
    k = 2.0 * sig**2 / _trail(s12_rad)
    with np.errstate(divide="ignore", invalid="ignore"):
        var_d = k**2 * ((np.asarray(noise1) / a1) ** 2 + (np.asarray(noise2) / a2) ** 2)
        var_d = np.where((a1 > 0) & (a2 > 0), var_d, np.nan)
    a = np.array([p[0] for p in pairs])
    b = np.array([p[1] for p in pairs])
    var_csep = np.sum(0.25 * (var_d[..., a] + var_d[..., b]), axis=-1) / len(pairs) ** 2
    c_sep = pair_separation_rad(offset_difference_rad(a1, a2, sig, s12_rad), pairs)
    r2 = du_rad**2 + dv_rad**2
    with np.errstate(divide="ignore", invalid="ignore"):
        return var_csep / np.maximum(r2 - c_sep**2, 0.0)


def cross_scan_position(
    amp1, amp2, sigma_rad, s12_rad, y_rad, *, form="exact"
) -> tuple[np.ndarray, np.ndarray]:
    """Source cross-scan positions ``(C_1, C_2)`` relative to the FRP scans (radians).

    ``C_1 = -S12/2 + mean_j(sigma_j^2 ln(A_1j/A_2j)) / S12 + mean_j(Y_j)``, ``C_2 = C_1 + S12``;
    ``y_rad`` are the detector positions at the (estimated) roll, (..., N) or (N,).
    ``form="printed"`` keeps the original study's printed form, which omits the ``1/S12``
    (evaluated in radians, for comparison only: it is dimensionally wrong, and its
    ``sigma^2 ln`` term is then negligible, so it returns the midpoint ``Ybar - S12/2``).

    Examples
    --------
    >>> y, sig = np.array([1e-3, 2e-3, 1e-3, 2e-3]), np.full(4, 8e-4)
    >>> a1, a2 = model_amplitudes(1.2e-3, 7e-4, y, sig)
    >>> [round(float(c), 12) for c in cross_scan_position(a1, a2, sig, 7e-4, y)]
    [0.0012, 0.0019]
    """
    if form not in ("exact", "printed"):
        raise InputError(f"form: expected 'exact' or 'printed', got {form!r}")
    sig = _rad(sigma_rad, "sigma_rad")
    s12 = _rad(s12_rad, "s12_rad")
    with np.errstate(divide="ignore", invalid="ignore"):
        term = np.mean(sig**2 * _log_ratio(amp1, amp2), axis=-1)
        if form == "exact":
            term = term / s12
    c1 = -0.5 * s12 + term + np.mean(_rad(y_rad, "y_rad"), axis=-1)
    return c1, c1 + s12


def effective_boresight(omega_rad, c_rad) -> np.ndarray:
    """Effective boresight angle ``alpha = omega - C`` from a source of known position.

    ``omega`` is the source's distance from the ring's spin axis, ``C`` its measured
    cross-scan position in that ring (radians).

    Examples
    --------
    >>> float(effective_boresight(1.5, 0.01))
    1.49
    """
    return _rad(omega_rad, "omega_rad") - _rad(c_rad, "c_rad")


# ------------------------------------------------------------- single ring
@dataclass(frozen=True)
class SingleRingFit:
    """Result of :func:`single_ring_fit`: amplitude, cross-scan position, chi^2, arrays (...)."""

    amplitude: np.ndarray
    c_rad: np.ndarray
    chi2: np.ndarray


def single_ring_fit(amp, sigma_rad, y_rad, *, noise=1.0, n_iter=50) -> SingleRingFit:
    """Fit a Gaussian beam ``A exp(-(Y_j - C)^2 / 2 sigma_j^2)`` to ONE ring's amplitudes.

    The single-ring alternative, for comparison: the detector positions
    ``y_rad`` (hence the roll) must be given; it fits ``A`` and ``C`` by Gauss-Newton
    (vectorised, 2 x 2 normal equations per fit, at most ``n_iter`` steps, stopping when
    every position step is below 1e-12 sigma) from an amplitude-weighted centroid start, and returns
    the chi^2 with the given per-detector ``noise`` (same units as ``amp``).

    Parameters
    ----------
    amp : array_like (..., N)
    sigma_rad, y_rad : array_like (N,) or (..., N)
    noise : float or array_like (..., N)
    n_iter : int

    Examples
    --------
    >>> y, sig = np.array([1e-3, 2e-3, 1e-3, 2e-3]), np.full(4, 8e-4)
    >>> a, _ = model_amplitudes(1.3e-3, 0.0, y, sig, amplitude=2.0)
    >>> f = single_ring_fit(a, sig, y)
    >>> round(float(f.c_rad), 10), round(float(f.amplitude), 10)
    (0.0013, 2.0)
    """
    y_rad = value_in(y_rad, "rad", "y_rad")
    sigma_rad = value_in(sigma_rad, "rad", "sigma_rad")
    a, y, sig, nz = np.broadcast_arrays(
        *(np.asarray(x, dtype=float) for x in (amp, y_rad, sigma_rad, noise))
    )
    w = 1.0 / nz**2
    # Start: amplitude-weighted centroid, amplitude = the largest sample.
    pos = np.clip(a, 0.0, None)
    tot = pos.sum(axis=-1)
    c = np.where(tot > 0, (pos * y).sum(axis=-1) / np.where(tot > 0, tot, 1.0), y.mean(-1))
    a0 = np.maximum(a.max(axis=-1), 1e-300)
    for _ in range(n_iter):
        dx = y - c[..., None]
        g = np.exp(-(dx**2) / (2 * sig**2))
        r = a - a0[..., None] * g
        j_a = g  # d model / d A
        j_c = a0[..., None] * g * dx / sig**2  # d model / d C
        haa = (w * j_a * j_a).sum(-1)
        hac = (w * j_a * j_c).sum(-1)
        hcc = (w * j_c * j_c).sum(-1)
        ba = (w * j_a * r).sum(-1)
        bc = (w * j_c * r).sum(-1)
        det = haa * hcc - hac**2
        ok = det > 0
        det = np.where(ok, det, 1.0)
        step_a = np.where(ok, (hcc * ba - hac * bc) / det, 0.0)
        step_c = np.where(ok, (haa * bc - hac * ba) / det, 0.0)
        # Damp steps larger than a beam sigma to keep Gauss-Newton inside its basin.
        lim = sig.mean(-1)
        step_c = np.clip(step_c, -lim, lim)
        a0 = a0 + step_a
        c = c + step_c
        if not np.any(np.abs(step_c) > 1e-12 * lim):
            break
    dx = y - c[..., None]
    chi2 = (w * (a - a0[..., None] * np.exp(-(dx**2) / (2 * sig**2))) ** 2).sum(-1)
    return SingleRingFit(amplitude=a0, c_rad=c, chi2=chi2)


def single_ring_chi2_profile(amp, sigma_rad, instrument, rho_grid_rad, *, noise=1.0):
    """chi^2 of the single-ring fit versus an assumed roll angle.

    Parameters
    ----------
    amp : array_like (..., N)
        One ring's amplitudes.
    instrument : planner.instrument.Instrument
    rho_grid_rad : array_like (M,)

    Returns
    -------
    SingleRingFit with arrays of shape (..., M).
    """
    a = np.asarray(amp, dtype=float)[..., None, :]
    y = instrument.cross_scan_rad(_rad(rho_grid_rad, "rho_grid_rad"))  # (M, N)
    nz = np.asarray(noise, dtype=float)
    if nz.ndim:
        nz = nz[..., None, :]
    return single_ring_fit(a, sigma_rad, y, noise=nz)
