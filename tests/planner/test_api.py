"""The Python API a notebook user meets: the README snippet runs as written."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from planner import availability as av
from planner import usability
from planner.instrument import Instrument
from tests.fakes import quick_load_model

README = Path(__file__).resolve().parents[2] / "README.md"


def readme_python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


@pytest.fixture
def small_world(tmp_path, monkeypatch):
    """A small sky in catalogs/ and the real loader with the small simulation grid."""
    rng = np.random.default_rng(12)
    n = 300
    lon = rng.uniform(0, 360, n)
    lat = np.degrees(np.arcsin(rng.uniform(-1, 1, n)))
    (tmp_path / "catalogs").mkdir()
    pd.DataFrame(
        {
            "name": [f"s{i}" for i in range(n)],
            "class": np.where(rng.random(n) < 0.5, "galactic", "extragalactic"),
            "ra_deg": lon,
            "dec_deg": lat,
            "s857_jy": rng.uniform(2, 80, n),
            "s545_jy": rng.uniform(1, 40, n),
        }
    ).to_parquet(tmp_path / "catalogs" / "calibrators.parquet")
    calls = quick_load_model(monkeypatch, tmp_path / "cache", lambda inst, path, cover: path)
    monkeypatch.chdir(tmp_path)
    return calls


def test_readme_api_snippet_runs_as_written(small_world, capsys):
    blocks = readme_python_blocks()
    assert len(blocks) == 1 and "usability.load_model" in blocks[0]
    ns: dict = {}
    exec(compile(blocks[0], str(README), "exec"), ns)  # noqa: S102 - the README's own code
    out = capsys.readouterr().out.split()
    assert out[0] == "545" and out[1] == "GHz" and out[2] == "local"
    res, model = ns["res"], ns["model"]
    assert float(out[3]) == pytest.approx(res.summary["weekly_min"], abs=0.005)
    assert isinstance(ns["weekly"], pd.DataFrame) and len(ns["weekly"]) == 53
    assert 0.0 <= float(ns["p_use"]) <= 1.0
    assert model.instrument_hash == Instrument.load("planck-hfi-545").hash()
    assert small_world == [None]  # the snippet's load_model went through the loader


def test_plan_weekly_without_a_model_loads_the_instruments_model(small_world):
    inst = Instrument.load("planck-hfi-545")
    model = usability.load_model(inst)
    with_model = av.plan_weekly("catalogs/calibrators.parquet", "ecliptic", inst, model)
    without = av.plan_weekly("catalogs/calibrators.parquet", "ecliptic", "planck-hfi-545")
    pd.testing.assert_frame_equal(with_model.weekly, without.weekly)
    assert without.provenance["usability_settings_hash"] == model.settings_hash
    assert small_world == [None, None]


def test_plan_weekly_checks_the_catalogue_before_building_a_model(tmp_path, monkeypatch):
    def never(*a, **k):
        raise AssertionError("a model was loaded before the catalogue was checked")

    monkeypatch.setattr(usability, "load_model", never)
    f = tmp_path / "c.parquet"
    pd.DataFrame(
        {"name": ["a"], "class": ["galactic"], "ra_deg": [1.0], "dec_deg": [2.0]}
    ).to_parquet(f)
    with pytest.raises(av.InputError, match="s545_jy"):
        av.plan_weekly(f, "ecliptic", "planck-hfi-545")


def test_plan_weekly_without_a_model_extends_the_cached_grid_to_the_roll(small_world):
    from planner.instrument import Instrument as Inst

    inst = Inst.load("planck-hfi-545")
    quick = usability.quick_settings()
    rho = float(quick.rho_deg[-1]) + 1.0  # beyond the small grid
    res = av.plan_weekly("catalogs/calibrators.parquet", "ecliptic", inst, rho_deg=rho)
    widened = usability.covering_settings(quick, rho_deg=[rho])
    assert rho in widened.rho_deg and rho not in quick.rho_deg
    assert res.provenance["usability_settings_hash"] == widened.hash(inst)
    assert res.summary["rho_deg"] == rho
