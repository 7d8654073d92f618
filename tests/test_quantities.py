"""Astropy Quantities at the public edge: converted to the unit of the parameter's name."""

from __future__ import annotations

import astropy.units as u
import numpy as np
import pytest

from catalog.errors import InputError
from catalog.quantities import value_in, values_in
from planner import requirements as rq
from planner.instrument import Instrument
from planner.simulation import SimulationSettings
from tests.planner.test_usability import _model


def test_value_in_converts_refuses_and_passes_plain_numbers_through():
    assert value_in(90 * u.arcmin, "deg", "rho_deg") == pytest.approx(1.5)
    assert value_in(2.0, "deg", "rho_deg") == 2.0
    np.testing.assert_allclose(value_in([1.0, 2.0] * u.deg, "arcmin", "x"), [60.0, 120.0])
    assert values_in([1 * u.deg, 30 * u.arcmin], "deg", "x") == pytest.approx([1.0, 0.5])
    assert values_in(1 * u.deg, "deg", "x") == [1.0]
    with pytest.raises(InputError, match="rho_deg: got .*s.*expected a quantity convertible"):
        value_in(3 * u.s, "deg", "rho_deg")


def test_the_model_reads_quantities_in_their_units():
    m = _model([5.0, 50.0, 100.0, 200.0, 400.0], [-1.0, 0.0, 1.0], [3.0, 4.4, 6.0])
    plain = m(60.0, 30.0, 0.5, requirement_arcmin=4.0, step_arcmin=3.0)
    q = m(60.0, (np.pi / 6) * u.rad, 30 * u.arcmin, requirement_arcmin=240 * u.arcsec,
          step_arcmin=0.05 * u.deg)  # fmt: skip
    assert q == pytest.approx(plain, abs=1e-12)
    many = m.evaluate_many([60.0], [30.0], [30 * u.arcmin], [4.0 * u.arcmin])
    assert many[0, 0, 0] == pytest.approx(m(60.0, 30.0, 0.5, requirement_arcmin=4.0))


def test_settings_and_requirements_take_quantities_and_numpy_scalars():
    inst = Instrument.load("planck-hfi-857")
    ref = SimulationSettings().hash(inst)
    assert SimulationSettings(seed=2003.0).hash(inst) == ref
    assert SimulationSettings(realisations=np.int64(32)).hash(inst) == ref
    st = SimulationSettings(rho_deg=[-60, 0, 60] * u.arcmin)
    assert st.rho_deg == (-1.0, 0.0, 1.0)
    with pytest.raises(InputError, match="rho_deg: expected strictly increasing"):
        SimulationSettings(rho_deg=(2, 0, -1))
    # 10.19" over r = 2.0944 deg (the 143 GHz roll requirement, ~4.65')
    expected = (10.19 / 60.0) / np.radians(2.0944)
    assert rq.roll_requirement_arcmin(10.19 * u.arcsec, 2.0944) == pytest.approx(expected)
    assert rq.roll_requirement_arcmin(10.19 / 60, 2.0944 * u.deg) == pytest.approx(expected)
    assert rq.pointing_bias(1000, 0.34 * u.arcmin) == pytest.approx(
        rq.pointing_bias(1000, np.radians(0.34 / 60))
    )


def test_plan_weekly_and_crossings_take_quantities():
    from planner import crossings as cx
    from planner.availability import plan_weekly
    from tests.fakes import random_calibrators

    inst = Instrument.load("planck-hfi-857")
    m = _model([5.0, 50.0, 100.0, 200.0, 400.0], [-1.0, 0.0, 1.0], [3.0, 4.4, 6.0])
    m.instrument_hash = inst.hash()
    cat = random_calibrators(300, seed=5)
    plain = plan_weekly(cat, "ecliptic", inst, m, rho_deg=0.5, requirement_arcmin=4.0,
                        mission_days=30.0)  # fmt: skip
    q = plan_weekly(cat, "ecliptic", inst, m, rho_deg=30 * u.arcmin,
                    requirement_arcmin=240 * u.arcsec, mission_days=720 * u.hour)  # fmt: skip
    assert q.summary["total"] == pytest.approx(plain.summary["total"], rel=1e-12)
    a = cx.compute_crossings(cat, "ecliptic", inst, mission_days=30.0, reach_arcmin=6.0)
    b = cx.compute_crossings(cat, "ecliptic", inst, mission_days=30 * u.day,
                             reach_arcmin=0.1 * u.deg)  # fmt: skip
    assert len(a) == len(b) and (a["ring"].to_numpy() == b["ring"].to_numpy()).all()
