"""Help texts: no emoji codes, flags shown as flags, the channel named; long steps announced."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import typer
from rich._emoji_codes import EMOJI
from typer.testing import CliRunner

from planner import usability
from planner.cli import app, main
from planner.instrument import Instrument

#: Every emoji rich could substitute for a ``:name:`` code.
EMOJI_CHARS = {c for v in EMOJI.values() for c in v if ord(c) > 0x2100}


def all_commands():
    def walk(cmd, path):
        yield path
        for name, sub in getattr(cmd, "commands", {}).items():
            yield from walk(sub, [*path, name])

    return list(walk(typer.main.get_command(app), []))


def help_text(path):
    res = CliRunner().invoke(app, [*path, "--help"], env={"COLUMNS": "200"})
    assert res.exit_code == 0, res.output
    return res.output


@pytest.mark.parametrize("path", all_commands(), ids=lambda p: " ".join(p) or "pointcal")
def test_help_has_no_emoji_and_no_value_placeholder_on_flags(path):
    out = help_text(path)
    assert not (set(out) & EMOJI_CHARS), sorted(set(out) & EMOJI_CHARS)
    assert "<bool>" not in out


def test_a_command_list_gives_each_command_one_unbroken_sentence():
    # the docstrings' own line breaks showed: "HFI channel (Knox's" / "formula, bins of 50"
    for path in all_commands():
        cmd = typer.main.get_command(app)
        for name in path:
            cmd = cmd.commands[name]
        for name, sub in getattr(cmd, "commands", {}).items():
            assert "\n" not in (sub.short_help or ""), (path, name)
    out = help_text([])
    line = next(x for x in out.splitlines() if "requirements" in x)
    assert "(Knox's formula, bins of 50" in line


def test_range_syntax_is_printed_literally():
    assert "FROM:TO:STEP" in help_text(["plan", "sweep"])
    assert "FROM:TO:STEP" in help_text(["instrument", "show"])


def test_flags_are_listed_without_a_type_and_options_keep_theirs():
    out = help_text(["plan", "weekly"])
    force = next(line for line in out.splitlines() if "--force" in line)
    rho = next(line for line in out.splitlines() if "--rho " in line)
    assert "<float>" in rho
    assert "<" not in force.split("--force", 1)[1].split("Allow", 1)[0]


def test_snr_min_help_names_the_instruments_channel():
    out = help_text(["plan", "weekly"])
    line = next(line for line in out.splitlines() if "--snr-min" in line)
    assert "857" not in line and "channel" in line


@pytest.fixture
def catalog_file(tmp_path):
    rng = np.random.default_rng(3)
    n = 200
    df = pd.DataFrame(
        {
            "name": [f"s{i}" for i in range(n)],
            "class": np.where(rng.random(n) < 0.5, "galactic", "extragalactic"),
            "ra_deg": rng.uniform(0, 360, n),
            "dec_deg": np.degrees(np.arcsin(rng.uniform(-1, 1, n))),
            "s857_jy": rng.uniform(1, 30, n),
            "s545_jy": rng.uniform(1, 30, n),
        }
    )
    f = tmp_path / "calibrators.parquet"
    df.to_parquet(f)
    return f


class ConstModel:
    requirement_arcmin = 4.4
    settings_hash = "const00000000001"

    def __init__(self, instrument):
        self.instrument_hash = instrument.hash()

    def __call__(self, snr, psi_deg, rho_deg, **kw):
        return np.full(np.shape(snr), 0.5)


def test_plan_weekly_says_when_it_builds_a_model(tmp_path, capsys, monkeypatch, catalog_file):
    monkeypatch.setenv("POINTCAL_CACHE_DIR", str(tmp_path / "empty-cache"))
    monkeypatch.setattr(usability, "load_model", lambda inst, *a, **k: ConstModel(inst))
    args = ["plan", "weekly", "--catalog", str(catalog_file), "--instrument", "planck-hfi-545"]
    assert main([*args, "--out", str(tmp_path / "a"), "--json", "--no-report"]) == 0
    err = capsys.readouterr().err
    assert "building the usability model for planck-hfi-545 (545 GHz)" in err
    assert str(tmp_path / "empty-cache") in err
    # a model file given: nothing is built, nothing announced
    inst = Instrument.load("planck-hfi-545")
    model_file = usability.model_path(inst, cache_dir=tmp_path / "m")
    model_file.parent.mkdir(parents=True)
    model_file.write_bytes(b"")
    assert main([*args, "--out", str(tmp_path / "b"), "--usability", str(model_file)]) == 0
    captured = capsys.readouterr()
    assert "building the usability model" not in captured.err
    assert "channel 545 GHz" in captured.out


def _current_model(inst, settings):
    """A small model that the cache takes as current for ``inst``/``settings``."""
    from planner.simulation import code_version

    return usability.UsabilityModel(
        [5.0, 50.0], [0.0, 90.0], [0.0, 1.0], [4.4], np.full((2, 2, 2, 1), 0.5),
        settings=settings.to_dict(), settings_hash=settings.hash(inst),
        instrument_name=inst.name, instrument_hash=inst.hash(), requirement_arcmin=4.4,
        step_arcmin=2.5, code_version=code_version(),
    )  # fmt: skip


def test_announce_model_build_only_when_the_model_is_not_cached(tmp_path, monkeypatch, capsys):
    from planner.cli._common import announce_model_build

    monkeypatch.setenv("POINTCAL_CACHE_DIR", str(tmp_path / "cache"))
    inst = Instrument.load("planck-hfi-857-545")
    quick = usability.quick_settings()
    assert announce_model_build(inst, quick) is True
    err = capsys.readouterr().err
    assert "building the usability model for planck-hfi-857-545 (857+545 GHz)" in err
    cached = usability.model_path(inst, quick)
    assert str(cached) in err.replace("\n", "")
    cached.parent.mkdir(parents=True)
    # a file that is not a current model (here: empty) is rebuilt, so announced
    cached.write_bytes(b"")
    assert announce_model_build(inst, quick) is True
    capsys.readouterr()
    _current_model(inst, quick).save(cached)
    assert announce_model_build(inst, quick) is False
    assert capsys.readouterr().err == ""
    # a cached model is read once, by the loader: the notice reads the file's stamp only
    # (reading the whole 5 MB default model twice cost a command ~0.2 s)
    from planner.cli._common import load_model_announced
    from tests.fakes import count_calls

    loads = count_calls(monkeypatch, usability.UsabilityModel, "load")
    assert load_model_announced(inst, settings=quick).settings_hash == quick.hash(inst)
    assert loads == [1]
    assert capsys.readouterr().err == ""
    # other settings are another cache file: announced again
    assert announce_model_build(inst, None) is True


def test_plan_weekly_asks_the_loader_for_the_roll_and_requirement(
    tmp_path, monkeypatch, catalog_file
):
    seen = []

    def loader(inst, path=None, settings=None, **kw):
        seen.append({"path": path, **kw})
        return ConstModel(inst)

    monkeypatch.setenv("POINTCAL_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(usability, "load_model", loader)
    args = ["plan", "weekly", "--catalog", str(catalog_file), "--rho", "2.5"]
    args += ["--requirement-arcmin", "3.3", "--out", str(tmp_path / "o"), "--no-report"]
    assert main(args) == 0
    assert len(seen) == 1
    assert seen[0]["rho_deg"] == [2.5] and seen[0]["requirement_arcmin"] == [3.3]
