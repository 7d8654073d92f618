"""Dust SED models: greybodies and the two-component galaxy model (docs/science.md §1.4).

Conventions
-----------
A greybody is ``S_nu = N * nu^beta * B_nu(T)``. To keep the normalisation ``N`` of order
the flux itself, frequencies are measured in units of ``NU_REF_HZ = 1 THz`` and the constant
``2 h NU_REF^3 / c^2`` of the Planck function is absorbed into ``N``::

    S_nu [Jy] = N [Jy] * x^(beta + 3) / (exp(h nu / k T) - 1),   x = nu / NU_REF_HZ

so that ``N = (2 h NU_REF^3 / c^2) * NU_REF^beta * Omega`` for a source of effective solid
angle ``Omega`` (``N`` is roughly the Rayleigh-Jeans 300 um flux times ``h NU_REF / k T``).
The shape in frequency is exactly ``nu^beta B_nu(T)``; only the constant is rescaled.

IRAS bands are evaluated monochromatically at their nominal wavelengths 12, 25, 60, 100 um
(``nu = c / lambda``); the solvers take the IRAS fluxes as quoted (for a nu^-1 spectrum,
i.e. not colour-corrected: see docs/sed.md for why and how large the correction would be).

Parameters carry their unit in their name (``nu_hz``, ``t_k``, ``s_jy``) or docstring
(``s60``: Jy); each may also be an astropy Quantity of a compatible unit, converted to that
unit (``857 * u.GHz``, ``300 * u.mJy``); a Quantity of another kind (a wavelength where a
frequency is expected: no spectral equivalency is applied) raises
:class:`~catalog.errors.InputError` naming the parameter.

All solvers are vectorised over sources: the 1-D root finds (temperature from a flux
ratio, warm temperature of the two-component model) run as array iterations, with no
Python loop over sources.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import constants as _const

from catalog.quantities import value_in, values_in

H_PLANCK = _const.h
K_BOLTZMANN = _const.k
C_LIGHT = _const.c
#: Reference frequency of the SED normalisation (Hz).
NU_REF_HZ = 1.0e12
#: h / k in K s: exponent of the Planck function is HK * nu / T.
HK = H_PLANCK / K_BOLTZMANN

#: Nominal IRAS band frequencies (Hz) at 12, 25, 60, 100 um.
IRAS_NU_HZ = {12: C_LIGHT / 12e-6, 25: C_LIGHT / 25e-6, 60: C_LIGHT / 60e-6, 100: C_LIGHT / 100e-6}
#: Planck HFI band centres (Hz).
PLANCK_NU_HZ = {353: 353e9, 545: 545e9, 857: 857e9}

#: Fixed cold temperature of the galaxy model (K).
T_COLD_K = 20.9
#: Warm temperatures above this are treated as "no physical solution" (dust sublimates
#: well below it; the bracket of the root find needs a finite end).
T_WARM_MAX_K = 5000.0
#: Coldest temperature the greybody inversion accepts (K).
T_MIN_K = 2.0

# Reason codes of a failed solve (``reason`` arrays of the fit results).
REASON_OK = 0
REASON_BAD_FLUX = 1  # a flux is non-finite or <= 0
REASON_COLD_COLOUR = 2  # S60/S100 at or below the colour of the fixed cold component
REASON_S25_LOW = 3  # even an all-warm (N_c = 0) model over-predicts S25
REASON_S25_HIGH = 4  # S25 needs T_w > T_WARM_MAX_K
REASON_RATIO_RANGE = 5  # S60/S100 outside the range any greybody of this beta can give
REASON_NAMES = {
    REASON_OK: "ok",
    REASON_BAD_FLUX: "non_positive_or_missing_flux",
    REASON_COLD_COLOUR: "s60_s100_colder_than_cold_component",
    REASON_S25_LOW: "s25_below_all_warm_prediction",
    REASON_S25_HIGH: "s25_needs_t_warm_above_max",
    REASON_RATIO_RANGE: "s60_s100_outside_greybody_range",
}


def _log_expm1(x):
    """log(exp(x) - 1) without overflow for large x (x > 0)."""
    x = np.asarray(x, dtype=float)
    if x.size and x.min() > 0.0 and x.max() <= 30.0:
        # the usual case (every x small, none 0 or NaN): the same values as below, without
        # the two masked passes, which cost more than the transcendental functions on
        # the few hundred values of a likelihood evaluation
        return np.log(np.expm1(x))
    big = x > 30.0
    with np.errstate(over="ignore", divide="ignore"):
        small_val = np.log(np.expm1(np.where(big, 1.0, x)))
    return np.where(big, x + np.log1p(-np.exp(-np.where(big, x, 30.0))), small_val)


def greybody_jy(nu_hz, n, t_k, beta):
    """Greybody flux density ``N x^beta B_nu(T)`` in Jy (normalisation of the module doc).

    Parameters
    ----------
    nu_hz : array_like or Quantity
        Frequency (Hz, or a Quantity of any frequency unit).
    n : array_like or Quantity
        Normalisation ``N`` (Jy; see the module docstring).
    t_k : array_like or Quantity
        Temperature (K).
    beta : float or array_like
        Emissivity index.

    Returns
    -------
    ndarray
        Flux density (Jy), broadcast over the inputs.

    Examples
    --------
    >>> s = greybody_jy(857e9, 1.0, 20.0, 2.0)  # doctest: +SKIP
    """
    nu = np.asarray(value_in(nu_hz, "Hz", "nu_hz"), dtype=float)
    t = np.asarray(value_in(t_k, "K", "t_k"), dtype=float)
    n = value_in(n, "Jy", "n")
    x = nu / NU_REF_HZ
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        return (
            np.asarray(n, dtype=float)
            * x ** (np.asarray(beta, dtype=float) + 3.0)
            / np.expm1(HK * nu / t)
        )


def _log_shape(nu_hz, inv_t, beta):
    """log of the greybody shape ``x^(beta+3) / expm1(h nu / k T)`` at 1/T = ``inv_t``."""
    x = nu_hz / NU_REF_HZ
    return (beta + 3.0) * np.log(x) - _log_expm1(HK * nu_hz * inv_t)


def _dlog_shape(nu_hz, inv_t):
    """d/d(1/T) of :func:`_log_shape`: ``-(h nu/k) / (1 - exp(-h nu/kT))``."""
    a = HK * nu_hz * inv_t
    return -(HK * nu_hz) / (-np.expm1(-a))


# ------------------------------------------------------------------ single greybody
@dataclass(frozen=True)
class GreybodyFit:
    """Single-greybody solutions, one entry per source.

    Attributes
    ----------
    n : ndarray
        Normalisation N (Jy; module convention), NaN where ``ok`` is False.
    t_k : ndarray
        Temperature (K), NaN where ``ok`` is False.
    ok : ndarray of bool
        A physical solution exists.
    reason : ndarray of int
        ``REASON_*`` code (``REASON_NAMES`` gives the text).
    beta : float
        Emissivity index used.
    chi2 : ndarray or None
        Chi-square of a weighted fit (``fit_greybody``); None for exact solves.
    """

    n: np.ndarray
    t_k: np.ndarray
    ok: np.ndarray
    reason: np.ndarray
    beta: float
    chi2: np.ndarray | None = None

    def predict_jy(self, nu_hz) -> np.ndarray:
        """Predicted flux density (Jy) at ``nu_hz`` (scalar: one per source)."""
        return greybody_jy(nu_hz, self.n, self.t_k, self.beta)


@lru_cache(maxsize=32)
def _ratio_table(nu_a_hz: float, nu_b_hz: float, beta: float):
    """Dense table of log(S_a/S_b) of a greybody against 1/T, for the initial guess."""
    inv_t = np.geomspace(1.0 / 1.0e6, 1.0 / T_MIN_K, 4096)
    log_r = _log_shape(nu_a_hz, inv_t, beta) - _log_shape(nu_b_hz, inv_t, beta)
    # log_r falls monotonically with 1/T for nu_a > nu_b; np.interp wants rising x.
    return log_r[::-1].copy(), inv_t[::-1].copy()


def temperature_from_ratio(ratio, nu_a_hz, nu_b_hz, beta, *, n_newton=3):
    """Temperature of a greybody with ``S(nu_a)/S(nu_b) = ratio`` (``nu_a > nu_b``).

    Table inversion followed by Newton steps on ``log ratio`` in ``1/T`` (vectorised).

    Parameters
    ----------
    ratio : array_like
        Flux ratio ``S(nu_a) / S(nu_b)`` (a dimensionless Quantity such as Jy / mJy is
        converted to a pure number).
    nu_a_hz, nu_b_hz : float
        Frequencies (Hz, or Quantities of any frequency unit).
    beta : float
        Emissivity index.

    Returns
    -------
    t_k : ndarray
        Temperature (K), NaN where no greybody of this ``beta`` has that ratio.
    ok : ndarray of bool
    """
    ratio = np.asarray(value_in(ratio, "1", "ratio"), dtype=float)
    nu_a_hz = value_in(nu_a_hz, "Hz", "nu_a_hz")
    nu_b_hz = value_in(nu_b_hz, "Hz", "nu_b_hz")
    with np.errstate(divide="ignore", invalid="ignore"):
        log_r = np.log(ratio)
    tab_lr, tab_inv_t = _ratio_table(float(nu_a_hz), float(nu_b_hz), float(beta))
    # The hot (Rayleigh-Jeans) limit of the ratio is (nu_a/nu_b)^(beta+2): unreachable.
    log_r_max = (beta + 2.0) * np.log(nu_a_hz / nu_b_hz)
    ok = np.isfinite(log_r) & (log_r < log_r_max) & (log_r > tab_lr[0])
    lr = np.where(ok, log_r, tab_lr[-1])
    inv_t = np.interp(lr, tab_lr, tab_inv_t)
    for _ in range(n_newton):
        f = _log_shape(nu_a_hz, inv_t, beta) - _log_shape(nu_b_hz, inv_t, beta) - lr
        df = _dlog_shape(nu_a_hz, inv_t) - _dlog_shape(nu_b_hz, inv_t)
        inv_t = np.clip(inv_t - f / df, 1e-9, 1.0 / T_MIN_K)
    with np.errstate(divide="ignore"):
        t = np.where(ok, 1.0 / inv_t, np.nan)
    return t, ok


def solve_greybody(s60, s100, *, beta=2.3) -> GreybodyFit:
    """Exact single greybody through S60 and S100 (Jy): the ratio fixes T, then N.

    Parameters
    ----------
    s60, s100 : array_like
        IRAS 60 and 100 um flux densities (Jy, or Quantities of any flux-density unit).
    beta : float
        Emissivity index (2.3 for galactic sources).

    Returns
    -------
    GreybodyFit
        ``ok`` False (NaN parameters) where a flux is not positive or the ratio is outside
        what a greybody can produce (``S60/S100 >= (5/3)^(beta+2)``).

    Examples
    --------
    >>> fit = solve_greybody([10.0], [20.0])  # doctest: +SKIP
    >>> fit.t_k, fit.predict_jy(857e9)  # doctest: +SKIP
    """
    s60 = np.asarray(value_in(s60, "Jy", "s60"), float)
    s100 = np.asarray(value_in(s100, "Jy", "s100"), float)
    s60, s100 = np.broadcast_arrays(s60, s100)
    good = np.isfinite(s60) & np.isfinite(s100) & (s60 > 0) & (s100 > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(good, s60 / s100, np.nan)
    t, ok_t = temperature_from_ratio(ratio, IRAS_NU_HZ[60], IRAS_NU_HZ[100], beta)
    ok = good & ok_t
    n = np.where(ok, s100 / greybody_jy(IRAS_NU_HZ[100], 1.0, np.where(ok, t, 30.0), beta), np.nan)
    reason = np.where(ok, REASON_OK, np.where(good, REASON_RATIO_RANGE, REASON_BAD_FLUX))
    return GreybodyFit(n=n, t_k=np.where(ok, t, np.nan), ok=ok, reason=reason, beta=float(beta))


def fit_greybody(s_jy, e_jy, nu_hz, *, beta=2.3, n_iter=30) -> GreybodyFit:
    """Weighted least-squares greybody through several bands (e.g. 25, 60, 100 um).

    Vectorised Levenberg-Marquardt in (log N, 1/T), started from the exact solution through
    the two lowest-frequency bands given (60 and 100 um for IRAS). Bands with a non-finite flux or
    error, or error <= 0, get zero weight.

    Parameters
    ----------
    s_jy, e_jy : array_like, shape (n_bands, n_sources)
        Fluxes and 1-sigma errors (Jy, or Quantities of any flux-density unit).
    nu_hz : sequence of float, length n_bands
        Band frequencies (Hz; a frequency Quantity, or a list of them, is converted); the last two (lowest frequencies, e.g. 60 and 100 um) seed the fit.
    beta : float
        Emissivity index.

    Returns
    -------
    GreybodyFit
        With ``chi2`` filled.

    Examples
    --------
    >>> nu = [IRAS_NU_HZ[25], IRAS_NU_HZ[60], IRAS_NU_HZ[100]]  # doctest: +SKIP
    >>> fit = fit_greybody([[1.0], [10.0], [20.0]], [[0.1], [1.0], [2.0]], nu)  # doctest: +SKIP
    """
    s = np.atleast_2d(np.asarray(value_in(s_jy, "Jy", "s_jy"), float))
    e = np.atleast_2d(np.asarray(value_in(e_jy, "Jy", "e_jy"), float))
    nu = np.asarray(values_in(nu_hz, "Hz", "nu_hz"), float).reshape(-1, 1)
    order = np.argsort(nu[:, 0])  # ascending frequency: [0] = 100 um, [1] = 60 um
    i_lo, i_hi = order[0], order[1]
    with np.errstate(divide="ignore", invalid="ignore"):
        t0, ok0 = temperature_from_ratio(s[i_hi] / s[i_lo], nu[i_hi, 0], nu[i_lo, 0], beta)
    good_w = np.isfinite(s) & np.isfinite(e) & (e > 0)
    w = np.where(good_w, 1.0 / np.where(good_w, e, 1.0) ** 2, 0.0)
    s_f = np.where(good_w, s, 0.0)
    inv_t = np.where(ok0, 1.0 / np.where(ok0, t0, 30.0), 1.0 / 30.0)
    log_shape = _log_shape(nu, inv_t, beta)
    # Best N for fixed T is linear: N = sum(w s g) / sum(w g^2).
    g = np.exp(log_shape)
    log_n = np.log(np.clip((w * s_f * g).sum(0) / (w * g * g).sum(0), 1e-300, None))
    lam = np.full(inv_t.shape, 1e-3)

    def chi2_of(log_n_, inv_t_):
        model = np.exp(log_n_ + _log_shape(nu, inv_t_, beta))
        return (w * (model - s_f) ** 2).sum(0), model

    chi2, model = chi2_of(log_n, inv_t)
    for _ in range(n_iter):
        # Jacobian of the model wrt (log N, 1/T).
        j0 = model
        j1 = model * _dlog_shape(nu, inv_t)
        r = s_f - model
        a00 = (w * j0 * j0).sum(0)
        a01 = (w * j0 * j1).sum(0)
        a11 = (w * j1 * j1).sum(0)
        b0 = (w * j0 * r).sum(0)
        b1 = (w * j1 * r).sum(0)
        a00d, a11d = a00 * (1 + lam), a11 * (1 + lam)
        det = a00d * a11d - a01 * a01
        with np.errstate(divide="ignore", invalid="ignore"):
            d0 = (a11d * b0 - a01 * b1) / det
            d1 = (a00d * b1 - a01 * b0) / det
        d0 = np.where(np.isfinite(d0), d0, 0.0)
        d1 = np.where(np.isfinite(d1), d1, 0.0)
        new_inv_t = np.clip(inv_t + d1, 1.0 / 1.0e6, 1.0 / T_MIN_K)
        new_log_n = log_n + d0
        new_chi2, new_model = chi2_of(new_log_n, new_inv_t)
        better = new_chi2 <= chi2
        log_n = np.where(better, new_log_n, log_n)
        inv_t = np.where(better, new_inv_t, inv_t)
        chi2 = np.where(better, new_chi2, chi2)
        model = np.where(better, new_model, model)
        lam = np.where(better, lam * 0.3, lam * 10.0)
    n_used = good_w.sum(0)
    ok = ok0 & (n_used >= 2) & np.isfinite(chi2)
    reason = np.where(ok, REASON_OK, REASON_RATIO_RANGE)
    return GreybodyFit(
        n=np.where(ok, np.exp(log_n), np.nan),
        t_k=np.where(ok, 1.0 / inv_t, np.nan),
        ok=ok,
        reason=reason,
        beta=float(beta),
        chi2=np.where(ok, chi2, np.nan),
    )


# ------------------------------------------------------------------ two components
@dataclass(frozen=True)
class TwoComponentFit:
    """Two-component (warm + cold, both beta = 2) galaxy solutions, one entry per source.

    Attributes
    ----------
    n_warm, t_warm_k, n_cold : ndarray
        Warm normalisation (Jy), warm temperature (K), cold normalisation (Jy); NaN where
        ``ok`` is False.
    ok : ndarray of bool
        A physical solution (N_w >= 0, N_c >= 0, T_c < T_w <= T_WARM_MAX_K) exists.
    reason : ndarray of int
        ``REASON_*`` code.
    t_cold_k, beta : float
        The fixed cold temperature and the emissivity index.
    """

    n_warm: np.ndarray
    t_warm_k: np.ndarray
    n_cold: np.ndarray
    ok: np.ndarray
    reason: np.ndarray
    t_cold_k: float | np.ndarray = T_COLD_K
    beta: float = 2.0

    def predict_jy(self, nu_hz) -> np.ndarray:
        """Predicted total flux density (Jy) at ``nu_hz``."""
        return greybody_jy(nu_hz, self.n_warm, self.t_warm_k, self.beta) + greybody_jy(
            nu_hz, self.n_cold, self.t_cold_k, self.beta
        )


def _safe_newton(fdf, x0, a, b, fa, fb, *, rtol=1e-11, ftol=1e-13, maxiter=60):
    """Vectorised Newton iteration kept inside a sign-change bracket (bisection fallback).

    ``fdf(x, idx)`` returns ``(f, df/dx)`` at ``x`` for the sources ``idx`` (only sources
    still iterating are evaluated). ``fa`` and ``fb`` must have opposite signs (or be 0).
    Converged when the Newton step is below ``rtol * |x|``.
    """
    a, b, fa, fb = a.copy(), b.copy(), fa.copy(), fb.copy()
    x = np.clip(x0, np.minimum(a, b), np.maximum(a, b)).astype(float)
    x = np.where(fa == 0, a, np.where(fb == 0, b, x))
    active = np.flatnonzero((fa != 0) & (fb != 0))
    for _ in range(maxiter):
        if active.size == 0:
            break
        xa = x[active]
        f, df = fdf(xa, active)
        # Shrink the bracket with the sign of f at the current point.
        left = np.sign(f) == np.sign(fa[active])
        aa = np.where(left, xa, a[active])
        bb = np.where(left, b[active], xa)
        a[active], b[active] = aa, bb
        fa[active] = np.where(left, f, fa[active])
        fb[active] = np.where(left, fb[active], f)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = f / df
        xn = xa - step
        lo, hi = np.minimum(aa, bb), np.maximum(aa, bb)
        out = ~np.isfinite(xn) | (xn <= lo) | (xn >= hi)
        xn = np.where(out, 0.5 * (aa + bb), xn)
        x[active] = np.where(f == 0, xa, xn)
        # |f| <= ftol: f is a log flux ratio, so this is a relative flux error of ftol.
        done = (
            (np.abs(f) <= ftol)
            | (~out & (np.abs(step) <= rtol * np.abs(xa)))
            | (hi - lo <= rtol * hi)
        )
        x[active] = np.where(np.abs(f) <= ftol, xa, x[active])
        active = active[~done]
    return x


def _two_comp_eval(inv_tw, s25, s60, s100, cold, nus):
    """log(P25/S25) and its derivative wrt 1/T_w for the two-component family."""
    a25, a60, a100 = cold
    (nu25, x25), (nu60, x60), (nu100, x100) = nus
    e25, e60, e100 = (np.expm1(HK * nu * inv_tw) for nu in (nu25, nu60, nu100))
    w25, w60, w100 = x25 / e25, x60 / e60, x100 / e100
    # d log w / d(1/T) = -(h nu / k) * (1 + 1/(e^a - 1))
    d25, d60, d100 = (
        -HK * nu * (1.0 + 1.0 / e) for nu, e in ((nu25, e25), (nu60, e60), (nu100, e100))
    )
    det = w60 * a100 - w100 * a60
    n_w = (s60 * a100 - s100 * a60) / det
    n_c = (s100 * w60 - s60 * w100) / det
    ddet = a100 * w60 * d60 - a60 * w100 * d100
    dn_w = -n_w * ddet / det
    dn_c = ((s100 * w60 * d60 - s60 * w100 * d100) - n_c * ddet) / det
    p25 = n_w * w25 + n_c * a25
    dp25 = dn_w * w25 + n_w * w25 * d25 + dn_c * a25
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.log(np.clip(p25, 1e-300, None) / s25)
    return f, dp25 / p25, n_w, n_c


def solve_two_component(
    s25, s60, s100, *, t_cold_k=T_COLD_K, beta=2.0, x0_inv_t=None, rtol=1e-11
) -> TwoComponentFit:
    """Exact warm + cold greybody solution through S25, S60, S100 (Jy).

    ``S_nu = N_w x^beta B(T_w) + N_c x^beta B(T_c)`` with ``T_c`` fixed. For a given
    ``T_w`` the 60/100 um equations are linear in ``N_w, N_c``; the 25 um equation then
    fixes ``T_w`` (a 1-D root find, vectorised). The admissible ``T_w`` run from ``T*`` (the
    single-greybody temperature of S60/S100, where ``N_c = 0``) to ``T_WARM_MAX_K``; a source
    whose S25 is outside the range of S25 predicted over that interval has no physical
    solution and is reported (``ok`` False, ``reason``), never forced.

    Parameters
    ----------
    s25, s60, s100 : array_like
        IRAS flux densities (Jy, as quoted; or Quantities of any flux-density unit).
    t_cold_k : float or array_like
        Cold temperature (K, or a temperature Quantity) (20.9 K, as in the 2003 study); an array (per source) serves observed-frame
        fits of redshifted galaxies (``T_c / (1 + z)``).
    beta : float
        Emissivity index of both components (2).
    x0_inv_t : array_like, optional
        Starting guess of ``1/T_w`` per source (1/K), e.g. a previous solution (the Monte
        Carlo starts from the central solution); the default is the bracket midpoint.
    rtol : float
        Relative tolerance on ``1/T_w``.

    Returns
    -------
    TwoComponentFit

    Examples
    --------
    >>> fit = solve_two_component([1.0], [10.0], [20.0])  # doctest: +SKIP
    >>> fit.t_warm_k, fit.n_cold, fit.predict_jy(857e9)  # doctest: +SKIP
    """
    s25, s60, s100 = np.broadcast_arrays(
        *(
            np.asarray(value_in(v, "Jy", name), float)
            for v, name in ((s25, "s25"), (s60, "s60"), (s100, "s100"))
        )
    )
    t_cold_k = value_in(t_cold_k, "K", "t_cold_k")
    x0_inv_t = value_in(x0_inv_t, "1/K", "x0_inv_t")
    shape = s25.shape
    s25, s60, s100 = s25.ravel(), s60.ravel(), s100.ravel()
    nu25, nu60, nu100 = IRAS_NU_HZ[25], IRAS_NU_HZ[60], IRAS_NU_HZ[100]
    scalar_tc = np.ndim(t_cold_k) == 0
    tc = np.broadcast_to(np.asarray(t_cold_k, float), shape).ravel()
    inv_tc = 1.0 / tc
    a25, a60, a100 = (np.exp(_log_shape(nu, inv_tc, beta)) for nu in (nu25, nu60, nu100))

    good = (
        np.isfinite(s25) & np.isfinite(s60) & np.isfinite(s100) & (s25 > 0) & (s60 > 0) & (s100 > 0)
    )
    reason = np.where(good, REASON_OK, REASON_BAD_FLUX)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(good, s60 / s100, np.nan)
    # T*: the all-warm end of the family (N_c = 0).
    t_star, ok_star = temperature_from_ratio(ratio, nu60, nu100, beta)
    cold_ok = ok_star & (t_star > tc) & (ratio > a60 / a100)
    reason = np.where(good & ~cold_ok, REASON_COLD_COLOUR, reason)

    nus = tuple((nu, (nu / NU_REF_HZ) ** (beta + 3.0)) for nu in (nu25, nu60, nu100))
    idx = np.flatnonzero(cold_ok)
    cold = (a25[idx], a60[idx], a100[idx])
    args = (s25[idx], s60[idx], s100[idx])
    inv_hi = 1.0 / t_star[idx]  # N_c = 0 end (coldest admissible warm component)
    inv_lo = np.full(idx.size, 1.0 / T_WARM_MAX_K)
    f_hi = _two_comp_eval(inv_hi, *args, cold, nus)[0]
    f_lo = _two_comp_eval(inv_lo, *args, cold, nus)[0]
    # f falls with 1/T_w (hotter warm dust -> more 25 um); a root needs a sign change.
    low = f_hi > 0  # even the all-warm model over-predicts S25
    high = f_lo < 0  # S25 needs hotter dust than T_WARM_MAX_K
    reason[idx[low]] = REASON_S25_LOW
    reason[idx[high & ~low]] = REASON_S25_HIGH
    sel = ~(low | high)
    idx_s = idx[sel]
    sub = tuple(v[sel] for v in args)
    cold_s = tuple(v[sel] for v in cold)
    if x0_inv_t is None:
        start = 0.5 * (inv_lo[sel] + inv_hi[sel])
    else:
        start = np.broadcast_to(np.asarray(x0_inv_t, float), shape).ravel()[idx_s]
        start = np.where(np.isfinite(start), start, 0.5 * (inv_lo[sel] + inv_hi[sel]))

    def fdf(x, act):
        f, df, _, _ = _two_comp_eval(x, *(v[act] for v in sub), tuple(v[act] for v in cold_s), nus)
        return f, df

    inv_tw = _safe_newton(fdf, start, inv_lo[sel], inv_hi[sel], f_lo[sel], f_hi[sel], rtol=rtol)
    t_w = np.full(s25.shape, np.nan)
    n_w = np.full(s25.shape, np.nan)
    n_c = np.full(s25.shape, np.nan)
    _, _, nw_s, nc_s = _two_comp_eval(inv_tw, *sub, cold_s, nus)
    # Round-off at the N_c = 0 end can give -1e-17: clip to the constraint boundary.
    t_w[idx_s] = 1.0 / inv_tw
    n_w[idx_s] = np.maximum(nw_s, 0.0)
    n_c[idx_s] = np.maximum(nc_s, 0.0)
    ok = reason == REASON_OK
    return TwoComponentFit(
        n_warm=n_w.reshape(shape),
        t_warm_k=t_w.reshape(shape),
        n_cold=n_c.reshape(shape),
        ok=ok.reshape(shape),
        reason=reason.reshape(shape),
        t_cold_k=float(t_cold_k) if scalar_tc else tc.reshape(shape),
        beta=float(beta),
    )


def warm_only_fallback(s60, s100, *, beta=2.0, t_cold_k=T_COLD_K) -> TwoComponentFit:
    """The ``N_c = 0`` member of the two-component family: one beta=2 greybody (S60/S100).

    Used for galaxies whose 25 um flux is an upper limit. Requires ``T > t_cold_k`` like the
    full model (otherwise the source is reported as having no physical solution).
    ``s60``, ``s100`` (Jy) and ``t_cold_k`` (K) may be Quantities of compatible units.
    """
    s60 = value_in(s60, "Jy", "s60")
    s100 = value_in(s100, "Jy", "s100")
    t_cold_k = value_in(t_cold_k, "K", "t_cold_k")
    g = solve_greybody(s60, s100, beta=beta)
    ok = g.ok & (g.t_k > np.asarray(t_cold_k, float))
    reason = np.where(g.ok & ~ok, REASON_COLD_COLOUR, g.reason)
    return TwoComponentFit(
        n_warm=np.where(ok, g.n, np.nan),
        t_warm_k=np.where(ok, g.t_k, np.nan),
        n_cold=np.where(ok, 0.0, np.nan),
        ok=ok,
        reason=reason,
        t_cold_k=t_cold_k if np.ndim(t_cold_k) else float(t_cold_k),
        beta=float(beta),
    )
