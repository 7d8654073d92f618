"""Censored scoring of predicted / measured against a flux-limited catalogue."""

from __future__ import annotations

import numpy as np
import pytest

from catalog import censored
from catalog.errors import InputError


def _population(mu, s, n=3000, seed=3, sel=(0.9, 0.3, 0.05)):
    """Galaxies predicted at ``pred``; true flux ``pred / exp(r)``, ``r ~ N(mu, s)``.

    A catalogue with detection probability ``A Phi((F - T) / w)`` decides which have a
    value; the measured value carries 3 % noise.
    """
    from scipy.special import ndtr

    rng = np.random.default_rng(seed)
    pred = 10 ** rng.uniform(-1.7, 0.5, n)
    flux = pred / np.exp(mu + s * rng.standard_normal(n))
    a, t, w = sel
    hit = rng.random(n) < a * ndtr((flux - t) / w)
    meas = np.where(hit, flux * (1 + 0.03 * rng.standard_normal(n)), np.nan)
    return pred, flux, meas, hit


def test_selection_recovers_a_known_catalogue_limit():
    _, flux, _, hit = _population(0.0, 0.4)
    sel = censored.fit_selection(flux, hit)
    assert sel.threshold_jy == pytest.approx(0.3, abs=0.02)
    assert sel.width_jy == pytest.approx(0.05, abs=0.02)
    assert sel.plateau == pytest.approx(0.9, abs=0.03)
    assert sel.n_entries == int(hit.sum()) and sel.n_galaxies == hit.size
    assert sel.prob(10.0) == pytest.approx(sel.plateau) and sel.prob(-1.0) < 1e-6


@pytest.mark.parametrize("mu", [0.0, np.log(0.7)])
def test_censored_median_is_unbiased_where_the_plain_median_is_not(mu):
    pred, flux, meas, hit = _population(mu, 0.4)
    sel = censored.Selection(0.9, 0.3, 0.05, hit.size, int(hit.sum()))
    # galaxies predicted near the limit: the ones with a value scattered up
    near = pred < 0.5
    plain = np.median(pred[near & hit] / meas[near & hit])
    assert plain < 0.85 * np.exp(mu)
    got = censored.censored_ratio(pred[near], meas[near], hit[near], sel)
    assert got["median"] == pytest.approx(np.exp(mu), rel=0.06)
    assert got["median_lo"] < got["median"] < got["median_hi"]
    assert got["p84"] / got["p16"] == pytest.approx(np.exp(0.8), rel=0.1)
    assert got["n_entries"] + got["n_censored"] == near.sum()


def test_without_censoring_it_is_the_log_normal_fit():
    rng = np.random.default_rng(5)
    pred = np.full(400, 2.0)
    meas = pred / np.exp(0.1 + 0.3 * rng.standard_normal(400))
    sel = censored.Selection(1.0, 1e-6, 1e-6, 400, 400)
    got = censored.censored_ratio(pred, meas, np.ones(400, bool), sel)
    r = np.log(pred / meas)
    assert np.log(got["median"]) == pytest.approx(r.mean(), abs=1e-4)
    assert np.log(got["p84"] / got["p16"]) / 2 == pytest.approx(r.std(), rel=1e-3)


def test_too_few_entries():
    sel = censored.Selection(1.0, 0.3, 0.05, 10, 3)
    got = censored.censored_ratio(np.ones(10), np.full(10, np.nan), np.zeros(10, bool), sel)
    assert got["median"] is None and got["n_censored"] == 10
    with pytest.raises(InputError, match="at least"):
        censored.fit_selection(np.ones(10), np.zeros(10, bool))
