"""Predicted / measured when the measured fluxes exist only above a catalogue's limit.

The DustPedia Planck fluxes come from a compact-source catalogue: a galaxy has a Planck
value in a band only where the catalogue detected it there. Every usable galaxy has a
prediction, but the median of predicted / measured over the galaxies *with* a value is
conditioned on the measured flux: near the catalogue's limit only the galaxies that
scatter up (noise, or more submm emission than their IRAS colours say) are in the set,
so predicted / measured comes out low however good the model. This module scores a
model on all its galaxies instead, the ones without a value counting as "below the
catalogue's limit":

- :func:`fit_selection`: the catalogue's detection probability as a function of the
  band's flux, ``P(entry | F) = A Phi((F - T) / w)`` (a noise-limited threshold ``T`` of
  width ``w``, a plateau ``A`` for galaxies missing whatever their flux), fitted by
  maximum likelihood to whether each galaxy has an entry, with ``F`` estimated from a
  measurement that is *not* flux-limited (DustPedia's Herschel SPIRE aperture fluxes, which
  exist for nearly every galaxy, negative values included). It does not depend on any SED
  model.
- :func:`censored_ratio`: the log-normal population of ``ln(predicted / measured)``,
  ``N(mu, s)``, fitted by maximum likelihood to the galaxies with a value (their ratio)
  and those without (the probability that the catalogue missed them, given the
  prediction): a censored (Tobit) regression with the catalogue's selection. Its median
  ``exp(mu)`` and 16-84 % range ``exp(mu -+ s)`` are what the plain statistics would be
  if every galaxy had been measured.

Both are vectorised (a quadrature grid over the scatter).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from catalog.errors import InputError

#: Nodes (standard normal, +-7 sigma) and weights of the expectation over the log-normal
#: scatter: a fine uniform grid rather than Gauss-Hermite, because the detection
#: probability can be a near step (a sharp catalogue limit), which few nodes miss.
_Z = np.linspace(-7.0, 7.0, 561)
_ZW = np.exp(-0.5 * _Z**2)
_ZW = _ZW / _ZW.sum()
#: Fewest galaxies with a value for a censored fit (two parameters and their scatter).
MIN_ENTRIES = 5


def _phi(x):
    from scipy.special import ndtr

    return ndtr(x)


def _log_phi(x):
    from scipy.special import log_ndtr

    return log_ndtr(x)


@dataclass(frozen=True)
class Selection:
    """Detection probability ``A Phi((F - T) / w)`` of a catalogue in one band (Jy)."""

    plateau: float
    threshold_jy: float
    width_jy: float
    n_galaxies: int
    n_entries: int

    def prob(self, flux_jy) -> np.ndarray:
        """Probability that a galaxy of flux ``flux_jy`` has an entry."""
        return self.plateau * _phi((np.asarray(flux_jy, float) - self.threshold_jy)
                                   / self.width_jy)  # fmt: skip

    def as_dict(self) -> dict:
        """Plain numbers (for reports)."""
        return {"plateau": self.plateau, "threshold_jy": self.threshold_jy,
                "width_jy": self.width_jy, "n_galaxies": self.n_galaxies,
                "n_entries": self.n_entries}  # fmt: skip


def fit_selection(flux_jy, has_entry) -> Selection:
    """Maximum-likelihood detection probability from galaxies with and without an entry.

    Parameters
    ----------
    flux_jy : array_like
        Each galaxy's flux in the band, estimated independently of the catalogue (may be
        negative: a noisy measurement of a faint galaxy); NaN galaxies are ignored.
    has_entry : array_like of bool
        Whether the catalogue has a value for the galaxy.

    Returns
    -------
    Selection

    Examples
    --------
    >>> rng = np.random.default_rng(1)
    >>> f = 10 ** rng.uniform(-1.5, 1, 4000)
    >>> sel = fit_selection(f, rng.random(4000) < 0.9 * (f > 0.4))
    >>> round(sel.threshold_jy, 1), round(sel.plateau, 1)
    (0.4, 0.9)
    """
    from scipy.optimize import minimize

    f, hit = np.asarray(flux_jy, float), np.asarray(has_entry, bool)
    ok = np.isfinite(f)
    f, hit = f[ok], hit[ok]
    if hit.sum() < MIN_ENTRIES or (~hit).sum() < MIN_ENTRIES:
        raise InputError(
            f"catalogue selection: got {int(hit.sum())} galaxies with an entry and "
            f"{int((~hit).sum())} without; expected at least {MIN_ENTRIES} of each"
        )
    scale = float(np.median(np.abs(f[hit])))

    def nll(x):
        a = 1.0 / (1.0 + np.exp(-x[0]))
        z = (f / scale - x[1]) / np.exp(x[2])
        with np.errstate(divide="ignore"):
            lp = np.log(a) + _log_phi(z)
            lq = np.log1p(-a * _phi(z))
        return -float(np.sum(np.where(hit, lp, lq)))

    x0 = np.array([2.0, float(np.min(f[hit])) / scale + 0.1, np.log(0.2)])
    res = minimize(nll, x0, method="Nelder-Mead",
                   options={"xatol": 1e-6, "fatol": 1e-8, "maxiter": 4000})  # fmt: skip
    res = minimize(nll, res.x, method="Nelder-Mead",
                   options={"xatol": 1e-6, "fatol": 1e-8, "maxiter": 4000})  # fmt: skip
    a, t, w = 1.0 / (1.0 + np.exp(-res.x[0])), res.x[1] * scale, np.exp(res.x[2]) * scale
    return Selection(float(a), float(t), float(w), int(f.size), int(hit.sum()))


def censored_ratio(pred_jy, meas_jy, has_entry, selection: Selection) -> dict:
    """Population median and 16-84 % range of predicted / measured, censoring included.

    Parameters
    ----------
    pred_jy : array_like
        Predictions (Jy, positive) of the galaxies scored (with and without an entry).
    meas_jy : array_like
        Measured fluxes (Jy); used where ``has_entry`` (and positive).
    has_entry : array_like of bool
        Whether the catalogue has a value.
    selection : Selection
        The catalogue's detection probability (:func:`fit_selection`).

    Returns
    -------
    dict
        ``median``, ``p16``, ``p84`` (of predicted / measured in the population),
        ``median_lo``, ``median_hi`` (1-sigma range of the median, from the curvature
        of the likelihood), ``n_entries``, ``n_censored``; the medians are None with fewer
        than :data:`MIN_ENTRIES` entries.

    Notes
    -----
    ``r = ln(pred / F)`` is ``N(mu, s)``. A galaxy with a value contributes the density of
    its ``r``; one without contributes ``1 - E[P(entry | pred e^-r)]``, the chance that
    the catalogue missed it. (The density of an entry's ``r`` is not divided by its
    chance of selection: that is what makes the plain median biased.)
    """
    from scipy.optimize import minimize

    p = np.asarray(pred_jy, float)
    m = np.asarray(meas_jy, float)
    hit = np.asarray(has_entry, bool)
    ok = np.isfinite(p) & (p > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        use_hit = ok & hit & np.isfinite(m) & (m > 0)
        r_hit = np.log(p[use_hit] / m[use_hit])
    p_miss = p[ok & ~hit]
    out = {"n_entries": int(use_hit.sum()), "n_censored": int(p_miss.size)}
    if r_hit.size < MIN_ENTRIES:
        return {**out, "median": None, "p16": None, "p84": None, "median_lo": None,
                "median_hi": None}  # fmt: skip
    a, t, w = selection.plateau, selection.threshold_jy, selection.width_jy
    lp_miss = np.log(p_miss)[:, None]

    def nll(x):
        mu, s = x[0], np.exp(x[1])
        lh = -0.5 * ((r_hit - mu) / s) ** 2 - np.log(s)
        flux = np.exp(lp_miss - mu - s * _Z[None, :])
        miss = 1.0 - a * (_phi((flux - t) / w) @ _ZW)
        with np.errstate(divide="ignore"):
            return -float(lh.sum() + np.log(np.maximum(miss, 1e-300)).sum())

    x0 = np.array([float(np.median(r_hit)), np.log(max(float(np.std(r_hit)), 0.05))])
    res = minimize(nll, x0, method="Nelder-Mead",
                   options={"xatol": 1e-7, "fatol": 1e-9, "maxiter": 4000})  # fmt: skip
    mu, ln_s = res.x
    s = float(np.exp(ln_s))
    # 1-sigma of mu from the curvature (s profiled out through the 2x2 Hessian).
    h = 1e-3
    f0 = nll(res.x)
    hess = np.empty((2, 2))
    for i in range(2):
        for j in range(2):
            ei, ej = np.eye(2)[i] * h, np.eye(2)[j] * h
            hess[i, j] = (nll(res.x + ei + ej) - nll(res.x + ei - ej)
                          - nll(res.x - ei + ej) + nll(res.x - ei - ej)) / (4 * h * h)  # fmt: skip
    del f0
    try:
        sd_mu = float(np.sqrt(np.linalg.inv(hess)[0, 0]))
    except np.linalg.LinAlgError:
        sd_mu = float("nan")
    return {**out, "median": float(np.exp(mu)), "p16": float(np.exp(mu - s)),
            "p84": float(np.exp(mu + s)), "median_lo": float(np.exp(mu - sd_mu)),
            "median_hi": float(np.exp(mu + sd_mu))}  # fmt: skip
