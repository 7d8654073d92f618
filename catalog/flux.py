"""Predicted Planck HFI fluxes (353/545/857 GHz) of IRAS sources, with Monte Carlo errors.

Model per source (docs/science.md §1.4; the treatment of upper limits is ours, see docs/sed.md):

- ``class == "extragalactic"`` (PSCz galaxies): two components, beta = 2, T_c = 20.9 K,
  solved exactly from S25, S60, S100 (:func:`catalog.sed.solve_two_component`).
  *25 um upper limit* (``q_25 == 1``, or S25 missing / <= 0): fall back to the ``N_c = 0``
  member of the family, one beta = 2 greybody through S60/S100 (``sed_flag =
  "s25_upper_limit"``). Among the two-component solutions compatible with the limit it has
  the least cold dust, so its submm prediction is the *lower* end of the range; the upper
  end (solving with S25 = the limit) is reported in ``s*_max_jy``. When even the warm-only
  model over-predicts the 25 um limit, no two-component solution is compatible:
  ``sed_flag = "no_physical_solution"``.
- ``sed_model="calibrated"``: galaxies take the data-calibrated model of
  :mod:`catalog.sed_calibrated` instead (``sed_model = "calibrated"``): a central
  prediction with an uncertainty (IRAS errors propagated, plus the fitted intrinsic
  scatter) for 25 um detections and upper limits alike (the flag still says which).
- ``class == "galactic"``: one greybody, beta = 2.3, exact from S60/S100.
- S60 or S100 an upper limit (``q == 1``), missing or <= 0: no prediction
  (``sed_model = "none"``, ``sed_flag = "input_upper_limit"`` / ``"bad_input_flux"``).

IRAS fluxes are used as quoted (nu^-1 convention) unless ``iras_colour=True``, which
colour-corrects them with each source's own model (IRAS transmission curves).

Uncertainties: a seeded Monte Carlo over the IRAS errors (Gaussian, ``e_fnu_*`` in Jy),
vectorised over sources x realisations in chunks of ``CHUNK_SOURCES`` sources (small
chunks keep the temporaries in cache; memory stays bounded).
``s*_err_jy`` = half the 16-84 percentile range of the realisations that have a physical
solution (robust to the long tails the temperature gives); ``mc_ok_frac`` is the fraction
of realisations that had one (errors need at least ``MIN_MC_OK`` of them, else NaN).
``mc_ok_frac`` describes the draws, not the uncertainty: with ``n_mc < MIN_MC_OK`` it can
be 1.0 while every ``s*_err_jy`` is NaN. For every source of a Monte Carlo model,
``s*_err_jy`` is NaN exactly when ``mc_ok_frac * n_mc < MIN_MC_OK``
(:func:`catalog.build.flux_uncertainty_record` says so for a build).
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np
import pandas as pd

from catalog import sed
from catalog.errors import InputError

FREQS_GHZ = (353, 545, 857)
CHUNK_SOURCES = 500
#: Monte Carlo draws with a physical solution an uncertainty needs (fewer: NaN).
MIN_MC_OK = 10
BETA_GALACTIC = 2.3
BETA_GALAXY = 2.0
#: IRAS colour correction: fixed-point iteration (fit -> K from the fit -> correct -> refit)
#: until the factors change by less than CC_TOL (cold sources need ~10 passes).
N_CC_MAX = 40
CC_TOL = 1e-10

SED_CHOICES = ("paper", "calibrated")

FLAG_OK = "ok"
FLAG_S25_LIMIT = "s25_upper_limit"
FLAG_NO_SOLUTION = "no_physical_solution"
FLAG_INPUT_LIMIT = "input_upper_limit"
FLAG_BAD_INPUT = "bad_input_flux"

_REQUIRED = (
    "fnu_25",
    "fnu_60",
    "fnu_100",
    "e_fnu_25",
    "e_fnu_60",
    "e_fnu_100",
    "q_25",
    "q_60",
    "q_100",
    "class",
)


# ------------------------------------------------------------------ fast MC kernels
@lru_cache(maxsize=8)
def _greybody_tables(beta: float):
    """log(S_nu / S100) at the Planck bands vs log(S60/S100), on a uniform grid.

    The greybody shape depends on T only and T on the 60/100 ratio only, so the Monte
    Carlo needs just a table look-up per realisation. Grid: 40,001 points; linear
    interpolation error < 1e-7 relative.
    """
    nu60, nu100 = sed.IRAS_NU_HZ[60], sed.IRAS_NU_HZ[100]
    inv_t = np.concatenate([np.geomspace(1e-7, 1.0 / sed.T_MIN_K, 200_000)])
    lr = sed._log_shape(nu60, inv_t, beta) - sed._log_shape(nu100, inv_t, beta)
    lr_max = (beta + 2.0) * np.log(nu60 / nu100)
    x = np.linspace(-40.0, lr_max - 1e-6, 40_001)
    inv_t_x = np.interp(x, lr[::-1], inv_t[::-1])
    # Polish the grid temperatures with Newton so the table itself is exact.
    for _ in range(3):
        f = sed._log_shape(nu60, inv_t_x, beta) - sed._log_shape(nu100, inv_t_x, beta) - x
        df = sed._dlog_shape(nu60, inv_t_x) - sed._dlog_shape(nu100, inv_t_x)
        inv_t_x = inv_t_x - f / df
    ys = [
        sed._log_shape(f * 1e9, inv_t_x, beta) - sed._log_shape(nu100, inv_t_x, beta)
        for f in FREQS_GHZ
    ]
    return x, np.stack(ys), inv_t_x


def _table_lookup(x, grid, tables):
    """Linear interpolation of several tables on a uniform ``grid`` (NaN outside)."""
    x0, dx = grid[0], grid[1] - grid[0]
    pos = (x - x0) / dx
    inside = np.isfinite(pos) & (pos >= 0) & (pos <= grid.size - 1)
    pos = np.where(inside, pos, 0.0)
    i0 = np.minimum(pos.astype(np.intp), grid.size - 2)
    frac = pos - i0
    out = []
    for tab in tables:
        y0 = tab[i0]
        v = y0 + frac * (tab[i0 + 1] - y0)
        out.append(np.where(inside, v, np.nan))
    return out


def _mc_greybody(s60, s100, e60, e100, beta, n_mc, rng, min_log_ratio=-np.inf):
    """MC realisations (n, n_mc, 3) of the Planck-band greybody predictions."""
    n = s60.size
    d60 = s60[:, None] + e60[:, None] * rng.standard_normal((n, n_mc))
    d100 = s100[:, None] + e100[:, None] * rng.standard_normal((n, n_mc))
    with np.errstate(divide="ignore", invalid="ignore"):
        lr = np.log(d60 / d100)
    bad = ~((d60 > 0) & (d100 > 0)) | ~(lr > min_log_ratio)
    lr[bad] = np.nan
    grid, tabs, _ = _greybody_tables(float(beta))
    ys = _table_lookup(lr, grid, tabs)
    return np.stack([d100 * np.exp(y) for y in ys], axis=-1)


def _mc_two_component(s, e, inv_t0, n_mc, rng):
    """MC realisations (n, n_mc, 3) of two-component predictions.

    Each realisation starts Newton from the central ``1/T_w``; realisations that do not
    converge to a physical root in 4 steps go to the bracketed solver.
    """
    n = s[0].size
    d = [
        sv[:, None] + ev[:, None] * rng.standard_normal((n, n_mc))
        for sv, ev in zip(s, e, strict=True)
    ]
    d25, d60, d100 = (v.ravel() for v in d)
    pos = (d25 > 0) & (d60 > 0) & (d100 > 0)
    nu25, nu60, nu100 = sed.IRAS_NU_HZ[25], sed.IRAS_NU_HZ[60], sed.IRAS_NU_HZ[100]
    beta = BETA_GALAXY
    inv_tc = 1.0 / sed.T_COLD_K
    cold = tuple(np.exp(sed._log_shape(nu, inv_tc, beta)) for nu in (nu25, nu60, nu100))
    nus = tuple((nu, (nu / sed.NU_REF_HZ) ** (beta + 3.0)) for nu in (nu25, nu60, nu100))
    x = np.repeat(inv_t0, n_mc)
    safe = np.where(pos, 1.0, np.nan)
    a25, a60, a100 = d25 * safe, d60 * safe, d100 * safe
    with np.errstate(all="ignore"):
        for _ in range(4):
            f, df, _, _ = sed._two_comp_eval(x, a25, a60, a100, cold, nus)
            x = x - f / df
        f, _, n_w, n_c = sed._two_comp_eval(x, a25, a60, a100, cold, nus)
        good = (
            pos
            & (np.abs(f) < 1e-9)
            & (n_w >= 0)
            & (n_c >= 0)
            & (x >= 1.0 / sed.T_WARM_MAX_K)
            & (x < inv_tc)
        )
    redo = np.flatnonzero(pos & ~good)
    t_w = np.where(good, 1.0 / x, np.nan)
    if redo.size:
        fit = sed.solve_two_component(d25[redo], d60[redo], d100[redo])
        t_w[redo] = fit.t_warm_k
        n_w[redo] = fit.n_warm
        n_c[redo] = fit.n_cold
    n_w = np.where(np.isfinite(t_w), n_w, np.nan)
    n_c = np.where(np.isfinite(t_w), n_c, np.nan)
    out = np.empty((n * n_mc, len(FREQS_GHZ)))
    for j, f_ghz in enumerate(FREQS_GHZ):
        nu = f_ghz * 1e9
        out[:, j] = sed.greybody_jy(nu, n_w, t_w, beta) + sed.greybody_jy(
            nu, n_c, sed.T_COLD_K, beta
        )
    return out.reshape(n, n_mc, len(FREQS_GHZ))


def _robust_sigma(real):
    """Half the 16-84 percentile range over realisations (axis 1), ignoring NaN.

    ``real`` has shape (n_sources, n_mc, n_bands); returns (sigma, n_valid), both
    (n_sources, n_bands). Sigma is NaN with fewer than ``MIN_MC_OK`` valid realisations.
    """
    srt = np.sort(real, axis=1)  # NaN sorts last
    k = np.isfinite(real).sum(axis=1)
    last = np.maximum(k - 1, 0)
    qs = []
    for q in (0.16, 0.84):
        pos = q * last
        i0 = np.floor(pos).astype(np.intp)
        i1 = np.minimum(i0 + 1, last)
        v0 = np.take_along_axis(srt, i0[:, None, :], axis=1)[:, 0]
        v1 = np.take_along_axis(srt, i1[:, None, :], axis=1)[:, 0]
        qs.append(v0 + (pos - i0) * (v1 - v0))
    sig = np.where(k >= MIN_MC_OK, 0.5 * (qs[1] - qs[0]), np.nan)
    return sig, k


# ------------------------------------------------------------------ public API
class GalaxyModels(NamedTuple):
    """Result of :func:`fit_galaxies`: the adopted fit, a flag per source, the upper bound."""

    fit: sed.TwoComponentFit
    flag: np.ndarray
    upper: sed.TwoComponentFit
    k: dict


def _pick_fit(ok, use_warm, warm, full, t_cold_k):
    """Per source: the warm-only fit where ``use_warm``, else the full one; NaN if not ok."""

    def pick(a, b):
        return np.where(ok, np.where(use_warm, a, b), np.nan)

    return sed.TwoComponentFit(
        n_warm=pick(warm.n_warm, full.n_warm),
        t_warm_k=pick(warm.t_warm_k, full.t_warm_k),
        n_cold=pick(warm.n_cold, full.n_cold),
        ok=np.asarray(ok, bool),
        reason=np.where(use_warm, warm.reason, full.reason),
        t_cold_k=t_cold_k,
        beta=BETA_GALAXY,
    )


def _iras_bandpasses():
    from catalog.bandpass import load_transmission_dat

    return {b: load_transmission_dat(f"IRAS_{b}") for b in (25, 60, 100)}


def iras_colour_factors(fit, bandpasses=None) -> dict[int, np.ndarray]:
    """IRAS colour factors ``K = S_quoted / S(nu_0)`` of fitted models, per band (25/60/100).

    ``S_quoted`` is the flux IRAS would quote for the model (nu^-1 convention, IRAS
    transmission curves from ChrisFit's ``Transmissions.dat``); the monochromatic flux is
    ``S_quoted / K``. ``fit`` is a :class:`~catalog.sed.TwoComponentFit` or
    :class:`~catalog.sed.GreybodyFit`; sources without a model get K = 1.

    Examples
    --------
    >>> k = iras_colour_factors(sed.solve_greybody([10.0], [20.0]))  # doctest: +SKIP
    """
    bps = _iras_bandpasses() if bandpasses is None else bandpasses
    out = {}
    for b, bp in bps.items():
        nu = sed.IRAS_NU_HZ[b]
        if isinstance(fit, sed.TwoComponentFit):
            tc = np.broadcast_to(np.asarray(fit.t_cold_k, float), np.shape(fit.t_warm_k))
            w = sed.greybody_jy(nu, fit.n_warm, fit.t_warm_k, fit.beta)
            c = sed.greybody_jy(nu, fit.n_cold, tc, fit.beta)
            with np.errstate(invalid="ignore", divide="ignore"):
                kk = (w * bp.greybody_factor(fit.t_warm_k, fit.beta)
                      + c * bp.greybody_factor(tc, fit.beta)) / (w + c)  # fmt: skip
        else:
            kk = bp.greybody_factor(fit.t_k, fit.beta)
        out[b] = np.where(np.isfinite(kk) & (kk > 0), kk, 1.0)
    return out


def fit_galaxies(
    s25, s60, s100, s25_is_limit, *, t_cold_k=sed.T_COLD_K, iras_colour=False
) -> GalaxyModels:
    """Two-component models of galaxies, with the 25 um upper-limit treatment of this module.

    Parameters
    ----------
    s25, s60, s100 : array_like
        IRAS fluxes (Jy). For a 25 um limit ``s25`` is the limit value (NaN if unknown).
    s25_is_limit : array_like of bool
        True where S25 is an upper limit (q_25 == 1), or missing.
    t_cold_k : float or array_like
        Cold temperature (observed frame for redshifted galaxies: 20.9 / (1 + z)).
    iras_colour : bool
        Colour-correct the quoted IRAS fluxes with the model itself (see
        :func:`iras_colour_factors`); the result's ``k`` holds the factors.

    Returns
    -------
    GalaxyModels
        ``fit`` (NaN where no model), ``flag`` ("ok" | "s25_upper_limit" |
        "no_physical_solution"), ``upper``: for limits, the solution with S25 = the limit
        (the largest cold component the limit allows), NaN elsewhere; ``k``: colour factors
        per IRAS band (ones without ``iras_colour``).

    Examples
    --------
    >>> gm = fit_galaxies([0.5], [5.0], [10.0], [False])  # doctest: +SKIP
    """
    s25, s60, s100, lim = np.broadcast_arrays(
        np.asarray(s25, float),
        np.asarray(s60, float),
        np.asarray(s100, float),
        np.asarray(s25_is_limit, bool),
    )
    tc = np.broadcast_to(np.asarray(t_cold_k, float), s25.shape)
    k = {b: np.ones(s25.shape) for b in (25, 60, 100)}
    if iras_colour:
        bps = _iras_bandpasses()
        for _ in range(N_CC_MAX):
            full = sed.solve_two_component(
                np.where(lim, np.nan, s25 / k[25]), s60 / k[60], s100 / k[100], t_cold_k=tc
            )
            warm = sed.warm_only_fallback(s60 / k[60], s100 / k[100], t_cold_k=tc)
            # The adopted model of each source sets its colour factors for the next pass.
            adopted = _pick_fit(np.where(lim, warm.ok, full.ok), lim, warm, full, tc)
            k_new = iras_colour_factors(adopted, bps)
            change = max(float(np.max(np.abs(k_new[b] / k[b] - 1), initial=0)) for b in k)
            k = k_new
            if change < CC_TOL:
                break
    s25, s60, s100 = s25 / k[25], s60 / k[60], s100 / k[100]
    full = sed.solve_two_component(np.where(lim, np.nan, s25), s60, s100, t_cold_k=tc)
    warm = sed.warm_only_fallback(s60, s100, t_cold_k=tc)
    upper = sed.solve_two_component(np.where(lim, s25, np.nan), s60, s100, t_cold_k=tc)
    # The warm-only fallback must itself respect a known 25 um limit.
    w25 = warm.predict_jy(sed.IRAS_NU_HZ[25])
    known = np.isfinite(s25) & (s25 > 0)
    warm_ok = warm.ok & ~(known & (w25 > s25 * (1 + 1e-9)))
    use_warm = lim & warm_ok
    ok = np.where(lim, warm_ok, full.ok)
    flag = np.where(ok, np.where(lim, FLAG_S25_LIMIT, FLAG_OK), FLAG_NO_SOLUTION).astype(object)

    fit = _pick_fit(ok, use_warm, warm, full, full.t_cold_k)
    up_ok = upper.ok & use_warm
    upper = sed.TwoComponentFit(
        n_warm=np.where(up_ok, upper.n_warm, np.nan),
        t_warm_k=np.where(up_ok, upper.t_warm_k, np.nan),
        n_cold=np.where(up_ok, upper.n_cold, np.nan),
        ok=up_ok,
        reason=upper.reason,
        t_cold_k=full.t_cold_k,
        beta=BETA_GALAXY,
    )
    return GalaxyModels(fit=fit, flag=flag, upper=upper, k=k)


def _check_input(df: pd.DataFrame) -> None:
    missing = [c for c in _REQUIRED if c not in df.columns]
    if missing:
        raise InputError(
            f"predict_fluxes: input table lacks column(s) {', '.join(missing)}; expected the "
            "normalised PSC columns fnu_*, e_fnu_*, q_* (Jy) and class"
        )
    from catalog.checks import normalised_classes

    normalised_classes(df["class"], "predict_fluxes")


def _col(df, name):
    try:
        return pd.to_numeric(df[name], errors="raise").to_numpy(dtype=float)
    except (ValueError, TypeError):
        raise InputError(f"predict_fluxes: column {name} is not numeric") from None


def predict_fluxes(
    df: pd.DataFrame,
    *,
    n_mc: int = 200,
    seed: int = 0,
    band: bool = False,
    iras_colour: bool = False,
    sed_model: str = "paper",
    calibrated_params=None,
):
    """Predict 353/545/857 GHz fluxes (Jy) with Monte Carlo uncertainties.

    Parameters
    ----------
    df : DataFrame
        Normalised PSC rows with ``fnu_25, fnu_60, fnu_100`` and ``e_fnu_*`` (Jy), ``q_*``
        and ``class`` ("galactic" | "extragalactic"); optionally ``cz`` (km/s, the PSCz
        velocity), used by the calibrated galaxy model for redshift and luminosity.
    n_mc : int
        Monte Carlo realisations per source (0: no errors, ``s*_err_jy`` NaN). An error
        needs at least :data:`MIN_MC_OK` realisations with a physical solution: below
        that (in particular for any ``n_mc < MIN_MC_OK``) ``s*_err_jy`` is NaN while
        ``mc_ok_frac`` still gives the fraction of realisations that had a solution.
    seed : int
        Seed of the Monte Carlo (results are reproducible for a given input and seed).
    band : bool
        Also give the colour-corrected band fluxes ``s*_band_jy`` over the Planck HFI
        bandpasses (needs the bandpass data; InputError when absent).
    iras_colour : bool
        Colour-correct the quoted IRAS fluxes with each source's own model (IRAS
        transmission curves; InputError when absent) before predicting; adds columns
        ``iras_k25, iras_k60, iras_k100``. Off by default (the 2003 method used the
        quoted fluxes); docs/sed.md gives the size of the effect. With
        ``sed_model="calibrated"`` it applies to the galactic sources only (the calibrated
        galaxy model was fitted to quoted fluxes).
    sed_model : {"paper", "calibrated"}
        Galaxy model: the 2003 two-component model, or the data-calibrated one
        (:mod:`catalog.sed_calibrated`; adds the column ``t_cold_k``; its errors are
        analytic, ``mc_ok_frac`` is NaN for its rows).
    calibrated_params : CalibratedParams, optional
        Parameters of the calibrated model (default: the shipped ones).

    Returns
    -------
    DataFrame
        Same index as ``df``: ``sed_model, sed_flag, t_warm_k, n_warm, n_cold, t_k, n_grey,
        s{353,545,857}_jy, s*_err_jy, mc_ok_frac, s*_max_jy`` (upper end for 25 um
        limits of the 2003 model) and with ``band`` ``s*_band_jy``.

    Examples
    --------
    >>> pred = predict_fluxes(psc_df, n_mc=200, seed=0)  # doctest: +SKIP
    >>> summarise_flags(pred)  # doctest: +SKIP
    """
    from catalog.checks import as_frame

    df = as_frame(df, "predict_fluxes")
    _check_input(df)
    if sed_model not in SED_CHOICES:
        raise InputError(
            f"sed_model: got {sed_model!r}; expected {' or '.join(map(repr, SED_CHOICES))}"
        )
    if (
        isinstance(n_mc, bool | np.bool_)
        or not isinstance(n_mc, int | np.integer | float | np.floating)
        or not np.isfinite(n_mc)
        or int(n_mc) != n_mc
        or n_mc < 0
    ):
        raise InputError(f"n_mc: got {n_mc!r}; expected a whole number >= 0")
    n_mc = int(n_mc)
    n = len(df)
    s25, s60, s100 = (_col(df, f"fnu_{b}") for b in (25, 60, 100))
    e25, e60, e100 = (np.nan_to_num(_col(df, f"e_fnu_{b}"), nan=0.0) for b in (25, 60, 100))
    e25, e60, e100 = (np.abs(v) for v in (e25, e60, e100))
    q25, q60, q100 = (_col(df, f"q_{b}") for b in (25, 60, 100))
    galaxy = df["class"].astype(str).str.strip().str.lower().to_numpy() == "extragalactic"

    model = np.full(n, "none", dtype=object)
    flag = np.full(n, FLAG_OK, dtype=object)
    cols = {
        k: np.full(n, np.nan)
        for k in ("t_warm_k", "n_warm", "n_cold", "t_k", "n_grey", "mc_ok_frac")
    }
    pred = np.full((n, 3), np.nan)
    err = np.full((n, 3), np.nan)
    pmax = np.full((n, 3), np.nan)

    good_in = np.isfinite(s60) & np.isfinite(s100) & (s60 > 0) & (s100 > 0)
    limit_in = (q60 == 1) | (q100 == 1)
    flag[~good_in] = FLAG_BAD_INPUT
    flag[good_in & limit_in] = FLAG_INPUT_LIMIT
    usable = good_in & ~limit_in
    s25_lim = (q25 == 1) | ~np.isfinite(s25) | ~(s25 > 0)

    # --- galactic: greybody beta 2.3
    g_idx = np.flatnonzero(usable & ~galaxy)
    kcol = {b: np.ones(n) for b in (25, 60, 100)}
    gfit = sed.solve_greybody(s60[g_idx], s100[g_idx], beta=BETA_GALACTIC)
    if iras_colour:
        bps = _iras_bandpasses()
        kg = {b: np.ones(g_idx.size) for b in (25, 60, 100)}
        for _ in range(N_CC_MAX):
            k_new = iras_colour_factors(gfit, bps)
            change = max(float(np.max(np.abs(k_new[b] / kg[b] - 1), initial=0)) for b in kg)
            kg = k_new
            gfit = sed.solve_greybody(
                s60[g_idx] / kg[60], s100[g_idx] / kg[100], beta=BETA_GALACTIC
            )
            if change < CC_TOL:
                break
        kg = iras_colour_factors(gfit, bps)
        for b in (25, 60, 100):
            kcol[b][g_idx] = kg[b]
    ok = gfit.ok
    model[g_idx[ok]] = "greybody"
    flag[g_idx[~ok]] = FLAG_NO_SOLUTION
    cols["t_k"][g_idx] = gfit.t_k
    cols["n_grey"][g_idx] = gfit.n
    for j, f in enumerate(FREQS_GHZ):
        pred[g_idx, j] = gfit.predict_jy(f * 1e9)
    g_ok = g_idx[ok]

    # --- galaxies: two components (warm-only fallback for 25 um limits)
    gal_idx = np.flatnonzero(usable & galaxy)
    t_cold = None
    if sed_model == "calibrated":
        t_cold = np.full(n, np.nan)
        cz = (
            pd.to_numeric(df["cz"], errors="coerce").to_numpy(float)
            if "cz" in df.columns
            else np.full(n, np.nan)
        )
        _calibrated_galaxies(
            gal_idx, s60, s100, e60, e100, s25_lim, calibrated_params, model, flag, cols,
            pred, err, t_cold, cz,
        )  # fmt: skip
        gal_idx = gal_idx[:0]  # nothing left for the 2003 model or its Monte Carlo
    gm = fit_galaxies(
        s25[gal_idx], s60[gal_idx], s100[gal_idx], s25_lim[gal_idx], iras_colour=iras_colour
    )
    for b in (25, 60, 100):
        kcol[b][gal_idx] = gm.k[b]
    ok = gm.fit.ok
    model[gal_idx[ok]] = "two_component"
    flag[gal_idx] = gm.flag
    cols["t_warm_k"][gal_idx] = gm.fit.t_warm_k
    cols["n_warm"][gal_idx] = gm.fit.n_warm
    cols["n_cold"][gal_idx] = gm.fit.n_cold
    for j, f in enumerate(FREQS_GHZ):
        pred[gal_idx, j] = gm.fit.predict_jy(f * 1e9)
        pmax[gal_idx, j] = gm.upper.predict_jy(f * 1e9)
    t_ok = gal_idx[ok & (gm.flag == FLAG_OK)]
    l_ok = gal_idx[ok & (gm.flag == FLAG_S25_LIMIT)]

    # Predictions exist only where a model was accepted.
    none = model == "none"
    pred[none] = np.nan
    for k in ("t_warm_k", "n_warm", "n_cold", "t_k", "n_grey"):
        cols[k][none] = np.nan

    # --- Monte Carlo (over the quoted fluxes and errors, scaled by the central colour
    # factors when colour-correcting: K is held fixed per source)
    s25, s60, s100 = s25 / kcol[25], s60 / kcol[60], s100 / kcol[100]
    e25, e60, e100 = e25 / kcol[25], e60 / kcol[60], e100 / kcol[100]
    if n_mc > 0:
        ss = np.random.SeedSequence(int(seed))
        groups = [
            ("greybody", g_ok),
            ("two_component", t_ok),
            ("warm_only", l_ok),
        ]
        for (kind, idx), child in zip(groups, ss.spawn(len(groups)), strict=True):
            rng = np.random.default_rng(child)
            for c0 in range(0, idx.size, CHUNK_SOURCES):
                ii = idx[c0 : c0 + CHUNK_SOURCES]
                if kind == "greybody":
                    real = _mc_greybody(
                        s60[ii], s100[ii], e60[ii], e100[ii], BETA_GALACTIC, n_mc, rng
                    )
                elif kind == "warm_only":
                    # Same constraint as the central solve: warmer than the cold component.
                    a = sed.greybody_jy(
                        np.array([sed.IRAS_NU_HZ[60], sed.IRAS_NU_HZ[100]]),
                        1.0,
                        sed.T_COLD_K,
                        BETA_GALAXY,
                    )
                    real = _mc_greybody(
                        s60[ii],
                        s100[ii],
                        e60[ii],
                        e100[ii],
                        BETA_GALAXY,
                        n_mc,
                        rng,
                        min_log_ratio=float(np.log(a[0] / a[1])),
                    )
                else:
                    real = _mc_two_component(
                        (s25[ii], s60[ii], s100[ii]),
                        (e25[ii], e60[ii], e100[ii]),
                        1.0 / cols["t_warm_k"][ii],
                        n_mc,
                        rng,
                    )
                sig, k = _robust_sigma(real)
                err[ii] = sig
                cols["mc_ok_frac"][ii] = k[:, 0] / n_mc

    out = pd.DataFrame(index=df.index)
    out["sed_model"] = pd.Series(model, index=df.index, dtype=str)
    out["sed_flag"] = pd.Series(flag, index=df.index, dtype=str)
    for k in ("t_warm_k", "n_warm", "n_cold", "t_k", "n_grey"):
        out[k] = cols[k]
    for j, f in enumerate(FREQS_GHZ):
        out[f"s{f}_jy"] = pred[:, j]
    for j, f in enumerate(FREQS_GHZ):
        out[f"s{f}_err_jy"] = err[:, j]
    out["mc_ok_frac"] = cols["mc_ok_frac"]
    for j, f in enumerate(FREQS_GHZ):
        out[f"s{f}_max_jy"] = pmax[:, j]
    if t_cold is not None:
        out["t_cold_k"] = t_cold
    if iras_colour:
        for b in (25, 60, 100):
            out[f"iras_k{b}"] = np.where(model != "none", kcol[b], np.nan)
    if band:
        beta_c = None
        if sed_model == "calibrated":
            beta_c = _calibrated(calibrated_params).as_dict()["beta"]
        bands = band_fluxes(out, calibrated_beta=beta_c)
        for f in FREQS_GHZ:
            out[f"s{f}_band_jy"] = bands[f]
    return out


def band_fluxes(pred: pd.DataFrame, *, calibrated_beta=None) -> dict[int, np.ndarray]:
    """Colour-corrected Planck band fluxes (Jy, nu^-1 quoting) from the SED parameters.

    Uses ``sed_model`` and ``t_warm_k, n_warm, n_cold`` / ``t_k, n_grey`` (and
    ``t_cold_k`` for calibrated rows, whose emissivity index is ``calibrated_beta``,
    default the shipped one) of a :func:`predict_fluxes` frame. Raises InputError when
    the bandpass data is missing.
    """
    from catalog.bandpass import load_planck_bandpass

    model = pred["sed_model"].astype(str).to_numpy()
    two = model == "two_component"
    grey = model == "greybody"
    cal = model == "calibrated"
    beta_c = None
    if cal.any():
        beta_c = _calibrated(None).as_dict()["beta"] if calibrated_beta is None else calibrated_beta
    out = {}
    for f in FREQS_GHZ:
        bp = load_planck_bandpass(f)
        v = np.full(len(pred), np.nan)
        tw = pred["t_warm_k"].to_numpy(float)[two]
        v[two] = bp.greybody_band_jy(pred["n_warm"].to_numpy(float)[two], tw, BETA_GALAXY) + (
            bp.greybody_band_jy(pred["n_cold"].to_numpy(float)[two], sed.T_COLD_K, BETA_GALAXY)
        )
        v[grey] = bp.greybody_band_jy(
            pred["n_grey"].to_numpy(float)[grey], pred["t_k"].to_numpy(float)[grey], BETA_GALACTIC
        )
        if cal.any():
            v[cal] = _calibrated_band(bp, pred, cal, beta_c)
        out[f] = v
    return out


def summarise_flags(pred_df: pd.DataFrame) -> dict:
    """Counts of SED models and flags in a :func:`predict_fluxes` frame (for build summaries).

    Returns
    -------
    dict
        ``{"n": ..., "models": {model: count}, "flags": {flag: count},
        "s25_upper_limit": count, "no_physical_solution": count}``.

    Examples
    --------
    >>> summarise_flags(predict_fluxes(df))["s25_upper_limit"]  # doctest: +SKIP
    """
    for c in ("sed_model", "sed_flag"):
        if c not in pred_df.columns:
            raise InputError(
                f"summarise_flags: column {c} missing; expected a predict_fluxes frame"
            )
    models = pred_df["sed_model"].astype(str).value_counts().to_dict()
    flags = pred_df["sed_flag"].astype(str).value_counts().to_dict()
    return {
        "n": int(len(pred_df)),
        "models": {str(k): int(v) for k, v in sorted(models.items())},
        "flags": {str(k): int(v) for k, v in sorted(flags.items())},
        "s25_upper_limit": int(flags.get(FLAG_S25_LIMIT, 0)),
        "no_physical_solution": int(flags.get(FLAG_NO_SOLUTION, 0)),
    }


# ------------------------------------------------------------------ calibrated galaxies
def _calibrated(params):
    from catalog import sed_calibrated

    return sed_calibrated.load_params() if params is None else params


def _calibrated_galaxies(idx, s60, s100, e60, e100, s25_lim, params, model, flag, cols, pred,
                         err, t_cold, cz):  # fmt: skip
    """Fill the rows ``idx`` with the calibrated model (central value and analytic error).

    ``cz`` (km/s; NaN when unknown) gives the redshift and the luminosity descriptor; a
    galaxy without one is taken at z = 0 with the reference luminosity.
    """
    from catalog import sed_calibrated

    p = _calibrated(params)
    nus = [f * 1e9 for f in FREQS_GHZ]
    z = cz[idx] / (sed.C_LIGHT / 1e3)
    known = np.isfinite(z) & (z > 0)
    z = np.where(known, z, 0.0)
    ell = sed_calibrated.log_lum60(
        s60[idx], np.where(known, sed_calibrated.luminosity_distance_mpc(z), np.nan)
    )
    fit = sed_calibrated.components(p, s60[idx], s100[idx], s25_lim[idx], z, ell)
    central, sig = sed_calibrated.predict_sigma_ln(
        p, nus, s60[idx], s100[idx], e60[idx], e100[idx], s25_lim[idx], z, ell
    )
    ok = fit.ok
    model[idx[ok]] = "calibrated"
    flag[idx] = np.where(ok, np.where(s25_lim[idx], FLAG_S25_LIMIT, FLAG_OK), FLAG_NO_SOLUTION)
    cols["t_warm_k"][idx] = fit.t_warm_k
    cols["n_warm"][idx] = fit.n_warm
    cols["n_cold"][idx] = fit.n_cold
    t_cold[idx] = fit.t_cold_k
    pred[idx] = central.T
    # Half the 16-84 % range of the log-normal prediction (the catalogue's error measure).
    err[idx] = (central * np.sinh(sig)).T


def _calibrated_band(bp, pred, rows, beta):
    n_w = pred["n_warm"].to_numpy(float)[rows]
    t_w = pred["t_warm_k"].to_numpy(float)[rows]
    warm = np.where(n_w > 0, bp.greybody_band_jy(n_w, np.where(n_w > 0, t_w, 30.0), beta), 0.0)
    cold = bp.greybody_band_jy(
        pred["n_cold"].to_numpy(float)[rows], pred["t_cold_k"].to_numpy(float)[rows], beta
    )
    return warm + cold
