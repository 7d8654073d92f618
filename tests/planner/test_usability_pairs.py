"""UsabilityModel.for_pairs: the copy a sweep sends to its workers gives the same P_use."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from planner.usability import OutsideGridError, UsabilityModel


def random_model(seed=7, wide=True):
    rng = np.random.default_rng(seed)
    snr = np.geomspace(5.0, 4000.0, 24)
    psi = np.arange(1.0, 90.0, 4.0)
    rho = np.arange(-4.0, 4.01, 0.5)
    req = np.round(np.arange(0.1, 15.01, 0.1), 10)
    shape = (snr.size, psi.size, rho.size, req.size)
    extra = {}
    if wide:
        g = np.array([1.1, 1.2, 1.3, 1.45, 1.6])
        extra = {
            "gap_ext_ratio": g,
            "grid_ext": rng.uniform(0, 1, (snr.size, g.size, rho.size, req.size)),
        }
    return UsabilityModel(
        snr,
        psi,
        rho,
        req,
        rng.uniform(0, 1, shape),
        settings={"n": 1},
        settings_hash="h",
        instrument_name="test",
        instrument_hash="i",
        requirement_arcmin=4.4,
        step_arcmin=2.5,
        area_frac=rng.uniform(0, 1, shape[:3]),
        **extra,
    )


@pytest.mark.parametrize("wide", [True, False])
@pytest.mark.parametrize(
    "rhos,reqs",
    [
        ([-1.0, 0.0, 2.0], [4.4, 4.0, 3.7, 3.4, 3.0]),  # on nodes (the benchmark's grid)
        ([-2.3, 0.71, 3.05], [1.17, 4.43, 9.99, None]),  # between nodes; the default
        ([-4.0, 4.0], [0.1, 15.0]),  # the ends of both axes
        ([0.25], [7.77]),
    ],
)
def test_same_p_use_bit_for_bit_from_a_smaller_table(rhos, reqs, wide):
    m = random_model(wide=wide)
    small = m.for_pairs(rhos, reqs)
    rng = np.random.default_rng(11)
    n = 20000
    snr = np.exp(rng.uniform(np.log(2.0), np.log(9000.0), n))  # below, inside, above
    psi = rng.uniform(-200.0, 400.0, n)
    step = rng.uniform(0.5, 8.0, n)  # gaps wider than the nominal table's too
    want = m.evaluate_many(snr, psi, rhos, reqs, step_arcmin=step)
    got = small.evaluate_many(snr, psi, rhos, reqs, step_arcmin=step)
    np.testing.assert_array_equal(got, want)
    assert (want > 0).any() and (want == 0).any()
    # only the nodes around the asked values are kept
    assert small.grid.size < m.grid.size / 4
    assert len(pickle.dumps(small)) < len(pickle.dumps(m)) / 4
    for axis, values in ((small.rho_deg, rhos), (small.requirement_axis_arcmin, reqs)):
        for v in values:
            v = 4.4 if v is None else v
            assert axis[0] <= v <= axis[-1]
    assert small.settings_hash == m.settings_hash
    assert small.detect_sigma == m.detect_sigma and small.step_arcmin == m.step_arcmin


def test_values_it_was_not_made_for_are_outside_its_grid():
    m = random_model()
    small = m.for_pairs([0.0], [4.4])
    with pytest.raises(OutsideGridError):
        small.evaluate_many([100.0], [30.0], [3.0], [4.4])
    with pytest.raises(OutsideGridError):
        m.for_pairs([9.0], [4.4])  # outside the model itself: refused at once


def test_the_reduced_tables_are_kept_per_roll_and_requirement_list():
    # evaluate_many keeps the table reduced to the asked (roll, requirement) pairs: a second
    # call, another list in between and a pickled copy all give the first call's values,
    # and each one equals the one-pair call
    m = random_model()
    rng = np.random.default_rng(3)
    n = 5000
    snr = np.exp(rng.uniform(np.log(2.0), np.log(9000.0), n))
    psi = rng.uniform(0.0, 90.0, n)
    step = rng.uniform(0.5, 8.0, n)
    a = ([-1.0, 0.0, 2.0], [4.4, 3.0])
    b = ([0.7], [9.3, 1.1])
    first = m.evaluate_many(snr, psi, *a, step_arcmin=step)
    other = m.evaluate_many(snr, psi, *b, step_arcmin=step)
    np.testing.assert_array_equal(m.evaluate_many(snr, psi, *a, step_arcmin=step), first)
    copy = pickle.loads(pickle.dumps(m))
    assert "_pair_tables" not in copy.__dict__
    np.testing.assert_array_equal(copy.evaluate_many(snr, psi, *a, step_arcmin=step), first)
    for (rhos, reqs), got in ((a, first), (b, other)):
        for i, r in enumerate(rhos):
            for j, q in enumerate(reqs):
                want = m(snr, psi, r, requirement_arcmin=q, step_arcmin=step)
                np.testing.assert_allclose(got[i, j], want, rtol=0, atol=1e-12)


def test_a_pickled_model_evaluates_many_without_scipy_interpolate():
    # a sweep's worker unpickles the model and calls evaluate_many only: scipy.interpolate
    # (about a second of imports per worker) is never needed (nor by __call__, since)
    import subprocess
    import sys

    m = random_model()
    want = m.evaluate_many([50.0, 7.0, 900.0], [10.0, 30.0, 80.0], [0.0], [4.4])
    code = (
        "import pickle, sys\n"
        "m = pickle.loads(sys.stdin.buffer.read())\n"
        "p = m.evaluate_many([50.0, 7.0, 900.0], [10.0, 30.0, 80.0], [0.0], [4.4])\n"
        "sys.stdout.write(repr(p.tolist()) + '|' + str('scipy.interpolate' in sys.modules))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], input=pickle.dumps(m), capture_output=True, check=True
    ).stdout.decode()
    values, imported = out.split("|")
    assert imported == "False"
    np.testing.assert_array_equal(np.array(eval(values)), want)  # noqa: S307 - our own repr
    # and __call__ still agrees (to float rounding: it sums in another order)
    np.testing.assert_allclose(m([50.0, 7.0, 900.0], [10.0, 30.0, 80.0], 0.0)[None, None], want)
