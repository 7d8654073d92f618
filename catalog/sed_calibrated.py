"""A data-calibrated galaxy dust SED: cold share and temperature follow colour and luminosity.

Model (all temperatures in the rest frame; a galaxy at redshift ``z`` is evaluated in the
observed frame with every temperature divided by ``1 + z``, which is exact for greybodies)::

    S_nu = N_w x^beta B(T_w) + N_c x^beta B(T_c)        (module convention of catalog.sed)

- colour variable ``u = ln(T* / 30 K)``, with ``T*`` the beta = 2 colour temperature of
  S60/S100 (rest frame): a descriptor of how warm the galaxy looks to IRAS;
- luminosity variable ``ell = log10(nu L_nu(60 um) / 1e10 L_sun)`` (:func:`log_lum60`;
  ``ell = 0`` when the distance is unknown);
- cold temperature ``T_c = T0 * exp(g u + d_T L + h_T ell)``, where ``L`` = 1 for a galaxy
  with only a 25 um upper limit, 0 for a detection;
- the cold component's share of S100 is ``f = f_max * logistic(a0 + a1 u + d_f L + h_f
  ell)``, where ``f_max`` is the largest share that leaves a physical warm remainder (the
  remainder's 60/100 colour reaches that of a ``sed.T_WARM_MAX_K`` greybody);
- the warm component takes the rest of S60 and S100 exactly (its temperature from the
  remainder's 60/100 ratio). A galaxy colder than its own cold component (S60/S100 at or
  below the cold colour) is one greybody at its own 60/100 temperature.

S25 enters only through ``L``, and the shipped fit holds ``d_T = d_f = 0``
(:data:`DEFAULT_FIXED`): once the luminosity is in the model, whether a galaxy was detected
at 25 um adds nothing (in a nearby sample it mostly marks the faint, low-luminosity
galaxies; in a deeper one the survey's depth). A 25 um upper limit gets a central
prediction and an uncertainty like any other galaxy.

Parameters ``theta`` (order :data:`PARAM_NAMES`: beta, ln T0, g, d_T, a0, a1, d_f,
ln sigma_amp, ln sigma_shape, h_T, h_f, kappa) are fitted by maximum likelihood
(:func:`fit_params`) to measured submm fluxes: per galaxy the vector of
``ln(measured / predicted)`` over the bands it has is Gaussian with a covariance made of
the measurement errors, the IRAS 60/100 um errors propagated through the model (shared by
all bands of a galaxy) and an intrinsic scatter (``sigma_amp``, common to the bands of a
galaxy; ``sigma_shape``, independent per band). ``kappa`` (``aperture_per_arcmin``) is a
term of the training data, not of the SED: the quoted IRAS fluxes of a galaxy of extent
``a`` arcmin miss a fraction of its emission, its total flux being ``exp(kappa a)`` times
more; a point source (every catalogue calibrator) has ``a = 0``. The same covariance gives
the prediction's uncertainty (:func:`predict_sigma_ln`).

The shipped parameters (``catalog/data/sed_calibrated.toml``, written by
``scripts/fit_sed_calibrated.py``) state the sample and fit they come from.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from functools import cache, lru_cache
from importlib import resources

import numpy as np

from catalog import sed
from catalog.errors import InputError

PARAM_NAMES = (
    "beta",
    "ln_t0_k",
    "t_slope",
    "t_s25_limit",
    "share0",
    "share_slope",
    "share_s25_limit",
    "ln_sigma_amp",
    "ln_sigma_shape",
    "t_lum",
    "share_lum",
    "aperture_per_arcmin",
)
#: Starting point of every fit (fixed, so a cross-validation fold never starts from a
#: solution that saw its held-out galaxies): the 2003 model's beta and T_c, no colour
#: or luminosity dependence, an even cold share, 14 % intrinsic scatter.
THETA_START = np.array(
    [2.0, np.log(sed.T_COLD_K), 0.0, 0.0, 0.0, 0.0, 0.0, -2.0, -2.0, 0.0, 0.0, 0.0]
)
#: Parameters the shipped fit holds at their start value (0): with the luminosity terms in
#: the model, the 25 um-limit offsets fit to ~0 and do not raise the cross-validated
#: likelihood (docs/sed.md); they stay available for comparison (``fit_params(fixed=())``).
DEFAULT_FIXED = ("t_s25_limit", "share_s25_limit")
#: Floor of the intrinsic scatters (natural log): keeps the likelihood finite when the
#: measurement errors already explain the scatter.
LN_SIGMA_FLOOR = -7.0
#: Variance (ln units) given to a missing band, which marginalises it out of a galaxy's
#: likelihood (its log-determinant share is removed exactly).
_VAR_MISSING = 1e6
_T_REF_K = 30.0
#: Reference luminosity of the luminosity descriptor ``ell`` (nu L_nu at 60 um, L_sun):
#: a typical PSCz galaxy (S60 ~ 1 Jy at ~100 Mpc), so ``ell = 0`` is the catalogue's own
#: population and the value taken when a galaxy's distance is unknown.
L60_REF_LSUN = 1e10
_MPC_M = 3.0856775814913673e22
_LSUN_W = 3.828e26
#: Flat Lambda-CDM used to turn a redshift into a luminosity distance (H0 in km/s/Mpc).
H0_KMS_MPC, OMEGA_M = 70.0, 0.3
_EPS = 1e-5
_NU60, _NU100 = sed.IRAS_NU_HZ[60], sed.IRAS_NU_HZ[100]


@dataclass(frozen=True)
class CalibratedParams:
    """Parameters of the calibrated model (see the module docstring) and their origin."""

    theta: np.ndarray
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        th = np.asarray(self.theta, float)
        if th.shape != (len(PARAM_NAMES),) or not np.all(np.isfinite(th)):
            raise InputError(
                f"calibrated SED parameters: got {th.tolist()}; expected "
                f"{len(PARAM_NAMES)} finite numbers ({', '.join(PARAM_NAMES)})"
            )
        object.__setattr__(self, "theta", th)

    def as_dict(self) -> dict:
        """Named parameters (plain floats)."""
        return {k: float(v) for k, v in zip(PARAM_NAMES, self.theta, strict=True)}


@cache
def _load_text() -> str:
    return resources.files("catalog").joinpath("data/sed_calibrated.toml").read_text("utf-8")


def load_params(text: str | None = None) -> CalibratedParams:
    """The shipped parameters (``catalog/data/sed_calibrated.toml``), or those of ``text``.

    Examples
    --------
    >>> p = load_params()
    >>> 1.0 < p.as_dict()["beta"] < 2.5
    True
    """
    doc = tomllib.loads(_load_text() if text is None else text)
    try:
        vals = doc["params"]
        theta = [float(vals[k]) for k in PARAM_NAMES]
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(
            f"calibrated SED parameters: section [params] lacks or mangles {exc}; expected "
            f"{', '.join(PARAM_NAMES)}"
        ) from None
    return CalibratedParams(np.array(theta), {k: v for k, v in doc.items() if k != "params"})


def params_toml(params: CalibratedParams, meta: dict) -> str:
    """TOML text of ``params`` with the ``meta`` table (string / number values)."""

    def val(v):
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        return repr(float(v)) if isinstance(v, float) else str(v)

    lines = ["# Calibrated galaxy SED parameters (catalog.sed_calibrated).", "[fit]"]
    lines += [f"{k} = {val(v)}" for k, v in meta.items()]
    lines += ["", "[params]"]
    lines += [f"{k} = {v!r}" for k, v in params.as_dict().items()]
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class CalibratedFit:
    """Per-source components of the calibrated model (observed frame).

    ``t_cold_k`` varies per source (unlike the 2003 model's fixed 20.9 K); ``ok`` is False
    (NaN components) where S60 or S100 is not positive or S60/S100 is hotter than any
    greybody.
    """

    n_warm: np.ndarray
    t_warm_k: np.ndarray
    n_cold: np.ndarray
    t_cold_k: np.ndarray
    ok: np.ndarray
    beta: float

    def predict_jy(self, nu_hz) -> np.ndarray:
        """Predicted flux density (Jy) at ``nu_hz`` (observed frame)."""
        with np.errstate(invalid="ignore", over="ignore"):
            warm = np.where(
                self.n_warm > 0, sed.greybody_jy(nu_hz, self.n_warm, self.t_warm_k, self.beta), 0.0
            )
            cold = sed.greybody_jy(nu_hz, self.n_cold, self.t_cold_k, self.beta)
        return np.where(self.ok, warm + cold, np.nan)


def _shape(nu_hz, t_k, beta):
    return np.exp(sed._log_shape(nu_hz, 1.0 / t_k, beta))


def luminosity_distance_mpc(z) -> np.ndarray:
    """Luminosity distance (Mpc) of redshift ``z`` in a flat Lambda-CDM (H0 = 70, Om = 0.3).

    Examples
    --------
    >>> round(float(luminosity_distance_mpc(0.05)), 0)
    222.0
    """
    from scipy.integrate import cumulative_trapezoid

    z = np.asarray(z, float)
    zmax = max(float(np.nanmax(z, initial=0.0)), 1e-6)
    grid = np.linspace(0.0, zmax, 2001)
    inv_e = 1.0 / np.sqrt(OMEGA_M * (1 + grid) ** 3 + 1 - OMEGA_M)
    dc = cumulative_trapezoid(inv_e, grid, initial=0.0) * sed.C_LIGHT / 1e3 / H0_KMS_MPC
    return (1 + z) * np.interp(z, grid, dc)


def log_lum60(s60_jy, dist_mpc) -> np.ndarray:
    """Luminosity descriptor ``ell = log10(nu L_nu(60 um) / L60_REF_LSUN)``.

    ``s60_jy`` is the quoted IRAS 60 um flux (Jy), ``dist_mpc`` the luminosity distance
    (Mpc); NaN where either is missing or not positive (the model then takes ``ell = 0``).
    """
    s60, d = np.asarray(s60_jy, float), np.asarray(dist_mpc, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        lum = 4 * np.pi * (d * _MPC_M) ** 2 * sed.IRAS_NU_HZ[60] * s60 * 1e-26 / _LSUN_W
        ok = np.isfinite(lum) & (lum > 0)
        return np.where(ok, np.log10(np.where(ok, lum, 1.0) / L60_REF_LSUN), np.nan)


#: Largest ratio array whose colour temperature :func:`_colour_temperature` keeps.
_COLOUR_CACHE_MAX = 1 << 16


def _colour_temperature(r):
    """The beta = 2 colour temperature ``T*`` of the 60/100 ratios ``r`` (read-only).

    It depends on the data alone, not on the parameters, and a fit asks for it for the
    same three flux arrays (the likelihood and its two finite-difference derivatives) in
    each of thousands of evaluations: the last few are kept (small arrays only).
    """
    r = np.ascontiguousarray(r, dtype=float)
    if r.size > _COLOUR_CACHE_MAX:
        return sed.temperature_from_ratio(r, _NU60, _NU100, 2.0)
    return _colour_temperature_of(r.tobytes(), r.shape)


@lru_cache(maxsize=8)
def _colour_temperature_of(key: bytes, shape: tuple):
    t, ok = sed.temperature_from_ratio(np.frombuffer(key).reshape(shape), _NU60, _NU100, 2.0)
    t.flags.writeable = False
    ok.flags.writeable = False
    return t, ok


def components(theta, s60, s100, s25_limit, z=0.0, log_lum=np.nan) -> CalibratedFit:
    """Warm and cold components of the model ``theta`` for each galaxy (vectorised).

    Parameters
    ----------
    theta : array_like or CalibratedParams
        Model parameters (order ``PARAM_NAMES``).
    s60, s100 : array_like
        IRAS fluxes (Jy; as quoted).
    s25_limit : array_like of bool
        True where S25 is only an upper limit.
    z : float or array_like
        Redshift (0 for nearby galaxies).
    log_lum : float or array_like
        Luminosity descriptor (:func:`log_lum60`); NaN (unknown distance) counts as 0.

    Returns
    -------
    CalibratedFit
    """
    th = theta.theta if isinstance(theta, CalibratedParams) else np.asarray(theta, float)
    beta, ln_t0, g, d_t, a0, a1, d_f = (float(v) for v in th[:7])
    h_t, h_f = float(th[9]), float(th[10])
    s60, s100, lim, z, ell = np.broadcast_arrays(
        np.asarray(s60, float), np.asarray(s100, float), np.asarray(s25_limit, bool),
        np.asarray(z, float), np.asarray(log_lum, float),
    )  # fmt: skip
    lim = lim.astype(float)
    ell = np.where(np.isfinite(ell), ell, 0.0)
    zz = 1.0 + np.where(np.isfinite(z), z, 0.0)
    good = np.isfinite(s60) & np.isfinite(s100) & (s60 > 0) & (s100 > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(good, s60 / s100, np.nan)
        t_star, ok_star = _colour_temperature(r)
        u = np.log(np.where(ok_star, t_star, _T_REF_K) * zz / _T_REF_K)
        tc = np.exp(ln_t0 + g * u + d_t * lim + h_t * ell) / zz
        tc = np.clip(tc, sed.T_MIN_K, sed.T_WARM_MAX_K / 2)
        rc = _shape(_NU60, tc, beta) / _shape(_NU100, tc, beta)
        t_max = sed.T_WARM_MAX_K / zz
        rmax = _shape(_NU60, t_max, beta) / _shape(_NU100, t_max, beta)
        f_max = np.clip((rmax - r) / (rmax - rc), 0.0, 1.0)
        f = f_max / (1.0 + np.exp(-(a0 + a1 * u + d_f * lim + h_f * ell)))
        # A galaxy as cold as (or colder than) its cold component: one greybody.
        cold_only = good & (r <= rc)
        t_own, ok_own = sed.temperature_from_ratio(r, _NU60, _NU100, beta)
        tc = np.where(cold_only, t_own, tc)
        f = np.where(cold_only, 1.0, f)
        n_c = f * s100 / _shape(_NU100, tc, beta)
        rw = np.where(cold_only, np.nan, (r - f * rc) / (1.0 - f))
        t_w, ok_w = sed.temperature_from_ratio(rw, _NU60, _NU100, beta)
        ok_w = ok_w & (f < 1.0)
        n_w = np.where(
            ok_w, (1.0 - f) * s100 / _shape(_NU100, np.where(ok_w, t_w, 30.0), beta), 0.0
        )
    ok = good & ok_star & np.where(cold_only, ok_own, ok_w)
    nan = np.nan
    return CalibratedFit(
        n_warm=np.where(ok, n_w, nan),
        t_warm_k=np.where(ok & ok_w, t_w, nan),
        n_cold=np.where(ok, n_c, nan),
        t_cold_k=np.where(ok, tc, nan),
        ok=ok,
        beta=beta,
    )


def predict_jy(theta, nu_hz, s60, s100, s25_limit, z=0.0, log_lum=np.nan) -> np.ndarray:
    """Predicted flux densities (Jy), shape ``(len(nu_hz), n_sources)``."""
    fit = components(theta, s60, s100, s25_limit, z, log_lum)
    return np.stack([fit.predict_jy(nu) for nu in np.atleast_1d(nu_hz)])


def _log_jacobian(theta, nu_hz, s60, s100, lim, z, p, ell=np.nan):
    """d ln S_nu / d ln S60 and d ln S100 (finite differences), shapes like ``p``.

    ``ell`` is held fixed: the distance, not the flux error, dominates its uncertainty.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        p60 = predict_jy(theta, nu_hz, s60 * (1 + _EPS), s100, lim, z, ell)
        p100 = predict_jy(theta, nu_hz, s60, s100 * (1 + _EPS), lim, z, ell)
        return np.log(p60 / p) / np.log1p(_EPS), np.log(p100 / p) / np.log1p(_EPS)


def _sigmas(theta):
    th = theta.theta if isinstance(theta, CalibratedParams) else np.asarray(theta, float)
    return np.exp(np.maximum(th[7:9], LN_SIGMA_FLOOR))


def predict_sigma_ln(theta, nu_hz, s60, s100, e60, e100, s25_limit, z=0.0, log_lum=np.nan):
    """Central prediction (Jy) and its 1-sigma uncertainty in ln S, per band and source.

    The uncertainty combines the IRAS 60/100 um errors propagated through the model and
    the fitted intrinsic scatter (``sigma_amp`` and ``sigma_shape`` in quadrature).

    Returns
    -------
    pred, sigma_ln : ndarray, shape (n_bands, n_sources)
    """
    s60, s100 = np.asarray(s60, float), np.asarray(s100, float)
    p = predict_jy(theta, nu_hz, s60, s100, s25_limit, z, log_lum)
    j60, j100 = _log_jacobian(theta, nu_hz, s60, s100, s25_limit, z, p, log_lum)
    sa, ss = _sigmas(theta)
    with np.errstate(divide="ignore", invalid="ignore"):
        var = (j60 * np.abs(e60) / s60) ** 2 + (j100 * np.abs(e100) / s100) ** 2 + sa**2 + ss**2
    return p, np.sqrt(var)


# ------------------------------------------------------------------ fitting
@dataclass(frozen=True)
class FitSample:
    """Galaxies with IRAS and measured submm fluxes, the input of :func:`fit_params`.

    ``meas_jy`` / ``err_jy`` have shape ``(n_bands, n_galaxies)``; a band a galaxy lacks
    is NaN. ``ids`` name the galaxies (the cross-validation tracks them). Optional:
    ``log_lum`` (:func:`log_lum60`), ``size_arcmin`` (the extent of a training galaxy
    whose quoted IRAS fluxes miss extended emission; NaN or 0 for a point source) and
    ``non_thermal`` (True where the submm fluxes carry non-dust emission: such galaxies
    are predicted and scored but never fitted).
    """

    ids: np.ndarray
    nu_hz: np.ndarray
    s60: np.ndarray
    s100: np.ndarray
    e60: np.ndarray
    e100: np.ndarray
    s25_limit: np.ndarray
    z: np.ndarray
    meas_jy: np.ndarray
    err_jy: np.ndarray
    log_lum: np.ndarray | None = None
    size_arcmin: np.ndarray | None = None
    non_thermal: np.ndarray | None = None

    def __post_init__(self):
        for name in ("log_lum", "size_arcmin"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, np.full(self.ids.shape, np.nan))
        if self.non_thermal is None:
            object.__setattr__(self, "non_thermal", np.zeros(self.ids.shape, bool))

    def __len__(self) -> int:
        return int(self.ids.size)

    def subset(self, idx) -> FitSample:
        """The galaxies ``idx`` (integer indices)."""
        idx = np.asarray(idx)
        return FitSample(
            ids=self.ids[idx], nu_hz=self.nu_hz, s60=self.s60[idx], s100=self.s100[idx],
            e60=self.e60[idx], e100=self.e100[idx], s25_limit=self.s25_limit[idx],
            z=self.z[idx], meas_jy=self.meas_jy[:, idx], err_jy=self.err_jy[:, idx],
            log_lum=self.log_lum[idx], size_arcmin=self.size_arcmin[idx],
            non_thermal=self.non_thermal[idx],
        )  # fmt: skip


def neg_log_likelihood(theta, sample: FitSample) -> float:
    """Minus the log-likelihood of ``sample`` under ``theta`` (constant terms dropped).

    Per galaxy, ``r = ln(measured / predicted)`` over the bands is Gaussian with covariance
    ``J C_iras J^T + sigma_amp^2 11^T + diag(sigma_shape^2 + (err/measured)^2)``; missing
    bands are marginalised out. Returns +inf where the model has no prediction for a
    galaxy with a measurement (such parameters are not admissible).
    """
    th = np.asarray(theta, float)
    m, em = sample.meas_jy, sample.err_jy
    good = np.isfinite(m) & (m > 0) & np.isfinite(em) & (em >= 0)
    with np.errstate(all="ignore"):
        args = (sample.nu_hz, sample.s60, sample.s100, sample.s25_limit, sample.z)
        p = predict_jy(th, *args, sample.log_lum)
        j60, j100 = _log_jacobian(th, *args, p, sample.log_lum)
        sa, ss = _sigmas(th)
        a = (j60 * sample.e60 / sample.s60).T  # (n, bands)
        b = (j100 * sample.e100 / sample.s100).T
        # The training galaxies' quoted IRAS fluxes miss the extended emission of large
        # galaxies: their total (and so submm) flux is exp(kappa * size) times more.
        size = np.where(np.isfinite(sample.size_arcmin), sample.size_arcmin, 0.0)
        r = np.where(good, np.log(m / p) - th[11] * size, 0.0).T
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(a[good.T]))
                and np.all(np.isfinite(b[good.T]))):  # fmt: skip
            return float("inf")
        a, b = np.where(good.T, a, 0.0), np.where(good.T, b, 0.0)
        nb = r.shape[1]
        cov = a[:, :, None] * a[:, None, :] + b[:, :, None] * b[:, None, :] + sa**2
        diag = np.where(good, (em / m) ** 2 + ss**2, _VAR_MISSING).T
        cov = cov + np.eye(nb)[None] * diag[:, :, None]
        try:
            chol = np.linalg.cholesky(cov)
        except np.linalg.LinAlgError:
            return float("inf")
        y = np.linalg.solve(chol, r[:, :, None])[:, :, 0]
        logdet = 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(1)
        logdet -= np.log(_VAR_MISSING) * (~good).sum(0)
    val = 0.5 * float((y**2).sum() + logdet.sum())
    return val if np.isfinite(val) else float("inf")


#: A Nelder-Mead restart that improves ln L by less than this ends the fit (far below
#: any difference the data can tell apart; see :func:`fit_params`).
CONVERGED_NLL = 1e-3
#: At most this many Nelder-Mead runs per fit (after the BFGS run).
MAX_RESTARTS = 12


def fit_params(
    sample: FitSample, *, start=None, max_evals: int = 8000, fixed=DEFAULT_FIXED
) -> CalibratedParams:
    """Maximum-likelihood parameters for ``sample`` (BFGS, then Nelder-Mead until converged).

    Parameters
    ----------
    sample : FitSample
        Training galaxies (only these are seen).
    start : array_like, optional
        Starting ``theta``; default :data:`THETA_START` (fixed, data-independent).
    max_evals : int
        Likelihood evaluations per Nelder-Mead run.
    fixed : iterable of str
        Parameters held at their ``start`` value (names of ``PARAM_NAMES``; default
        :data:`DEFAULT_FIXED`): fits a member of the family, e.g. ``()`` for all of them,
        or add ``"t_lum", "share_lum"`` for a model without the luminosity terms.

    Returns
    -------
    CalibratedParams
        With ``meta`` holding ``n_galaxies``, ``n_measurements``, ``neg_log_likelihood``.

    Examples
    --------
    >>> params = fit_params(sample)  # doctest: +SKIP
    """
    from scipy.optimize import minimize

    n_non_thermal = int(np.sum(sample.non_thermal))
    if n_non_thermal:
        sample = sample.subset(np.flatnonzero(~sample.non_thermal))
    if len(sample) < len(PARAM_NAMES):
        raise InputError(
            f"calibrated SED fit: got {len(sample)} galaxies; expected at least "
            f"{len(PARAM_NAMES)} (one per parameter)"
        )
    full = np.array(THETA_START if start is None else start, float)
    unknown = sorted(set(fixed) - set(PARAM_NAMES))
    if unknown:
        raise InputError(
            f"calibrated SED fit: fixed parameter(s) {', '.join(unknown)}; expected names "
            f"of {', '.join(PARAM_NAMES)}"
        )
    free = np.array([k not in set(fixed) for k in PARAM_NAMES])

    def nll(x):
        th = full.copy()
        th[free] = x
        return neg_log_likelihood(th, sample)

    x = full[free]
    # fatol 1e-4 in ln L: far below any difference the data can tell apart.
    opts = {"maxiter": max_evals, "maxfev": max_evals, "xatol": 1e-4, "fatol": 1e-4}
    # The likelihood is a long curved ridge: Nelder-Mead alone collapses its simplex far
    # from the optimum (two runs stopped 2.8 in ln L short on DustPedia), quasi-Newton
    # steps (BFGS, numerical gradient) follow the ridge. Nelder-Mead then restarts from
    # that optimum until a run no longer improves ln L by CONVERGED_NLL: it confirms the
    # optimum, or moves on where the gradient steps stalled (e.g. on a scatter's floor).
    best = minimize(nll, x, method="BFGS")
    x, n_evals = best.x, int(best.nfev)
    for _ in range(MAX_RESTARTS):
        res = minimize(nll, x, method="Nelder-Mead", options=opts)
        n_evals += int(res.nfev)
        improved = best.fun - res.fun > CONVERGED_NLL
        if res.fun < best.fun:
            x, best = res.x, res
        if not improved:
            break
    theta = full.copy()
    theta[free] = np.asarray(best.x, float)
    # Below the floor a scatter has no effect on the likelihood: store the floor.
    theta[7:9] = np.maximum(theta[7:9], LN_SIGMA_FLOOR)
    good = np.isfinite(sample.meas_jy) & (sample.meas_jy > 0)
    meta = {
        "n_galaxies": len(sample),
        "n_measurements": int(good.sum()),
        "neg_log_likelihood": float(best.fun),
        "n_evaluations": n_evals,
        "n_excluded_non_thermal": n_non_thermal,
    }
    if fixed:
        meta["fixed"] = ", ".join(k for k in PARAM_NAMES if k in set(fixed))
    return CalibratedParams(theta, meta)


@dataclass(frozen=True)
class CrossValidation:
    """Out-of-fold predictions of :func:`cross_validate`.

    ``pred_jy`` has the shape of ``sample.meas_jy``; ``fold`` gives each galaxy's fold;
    ``trained_on[k]`` are the ids of the galaxies fold ``k``'s model was fitted on;
    ``params[k]`` that model; ``held_out_nll[k]`` minus the log-likelihood of fold ``k``'s
    galaxies under it (their sum scores a model family on unseen galaxies). The
    predictions include the aperture term ``exp(aperture_per_arcmin * size_arcmin)``.
    """

    pred_jy: np.ndarray
    sigma_ln: np.ndarray
    fold: np.ndarray
    trained_on: list
    params: list
    held_out_nll: list = field(default_factory=list)


def cross_validate(sample: FitSample, *, k: int = 5, seed: int = 0, fit=fit_params, executor=None):
    """k-fold cross-validation: each galaxy is predicted by a model fitted without it.

    Folds are a seeded random partition of the galaxies. ``fit(sample) -> CalibratedParams``
    is the fitter (the default :func:`fit_params`). ``executor`` (optional, a
    :class:`concurrent.futures.Executor`, e.g. from :func:`fit_executor`) runs the k fits
    side by side; each fit is deterministic, so the result is the same either way.

    Returns
    -------
    CrossValidation
    """
    n = len(sample)
    if not 2 <= int(k) <= n:
        raise InputError(f"cross-validation folds: got {k}; expected 2 <= k <= {n} galaxies")
    rng = np.random.default_rng(int(seed))
    fold = np.empty(n, dtype=int)
    fold[rng.permutation(n)] = np.arange(n) % int(k)
    pred = np.full(sample.meas_jy.shape, np.nan)
    sig = np.full(sample.meas_jy.shape, np.nan)
    trained, params, nll = [], [], []
    train_sets = [sample.subset(np.flatnonzero(fold != j)) for j in range(int(k))]
    if executor is None:
        fitted = [fit(tr) for tr in train_sets]
    else:
        fitted = list(executor.map(fit, train_sets))
    for j, (tr, p) in enumerate(zip(train_sets, fitted, strict=True)):
        test = np.flatnonzero(fold == j)
        te = sample.subset(test)
        pj, sj = predict_sigma_ln(p, sample.nu_hz, te.s60, te.s100, te.e60, te.e100,
                                  te.s25_limit, te.z, te.log_lum)  # fmt: skip
        size = np.where(np.isfinite(te.size_arcmin), te.size_arcmin, 0.0)
        pj = pj * np.exp(p.theta[11] * size)
        nll.append(neg_log_likelihood(p.theta, te))
        pred[:, test], sig[:, test] = pj, sj
        trained.append(tr.ids.copy())
        params.append(p)
    return CrossValidation(pred, sig, fold, trained, params, nll)


def fit_executor(max_fits: int, processes: int | None = None):
    """A process pool for up to ``max_fits`` independent fits, or None to fit one by one.

    ``processes``: at most this many (default: the machine's cores); None is returned
    when that leaves one process (nothing to gain), or in a daemonic process (which may
    not start any). A fit is seconds to minutes of CPU on a few hundred galaxies, so a
    fresh interpreter per process costs little.

    Examples
    --------
    >>> pool = fit_executor(6)  # doctest: +SKIP
    >>> cv = cross_validate(sample, k=5, executor=pool)  # doctest: +SKIP
    """
    import multiprocessing
    import os
    from concurrent.futures import ProcessPoolExecutor

    if processes is not None and int(processes) < 1:
        raise InputError(f"processes: got {processes}; expected at least 1")
    n = min(int(max_fits), int(processes or os.cpu_count() or 1))
    if n < 2 or multiprocessing.current_process().daemon:
        # (a daemonic process, e.g. a pool's worker, may not start processes of its own)
        return None
    # spawn, not fork: the caller may hold threads (a progress bar, a plotting backend)
    return ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("spawn"))
