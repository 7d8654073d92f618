"""``pointcal plan weekly`` and ``pointcal plan strategies`` through the real CLI entry."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from planner import usability
from planner.cli import main
from planner.instrument import Instrument
from tests.fakes import install_fake_loader


@pytest.fixture
def fake_model(monkeypatch):
    return install_fake_loader(monkeypatch)


@pytest.fixture
def catalog_file(tmp_path):
    rng = np.random.default_rng(3)
    n = 400
    lon = rng.uniform(0, 360, n)
    lat = np.degrees(np.arcsin(rng.uniform(-1, 1, n)))
    df = pd.DataFrame(
        {
            "name": [f"s{i}" for i in range(n)],
            "class": np.where(rng.random(n) < 0.5, "galactic", "extragalactic"),
            "ra_deg": lon,
            "dec_deg": lat,
            "s857_jy": rng.uniform(1, 30, n),
        }
    )
    f = tmp_path / "calibrators.parquet"
    df.to_parquet(f)
    return f


def test_plan_strategies_lists_presets(capsys):
    assert main(["plan", "strategies"]) == 0
    out = capsys.readouterr().out
    for word in ("ecliptic", "sinusoidal", "amplitude_deg", "periods", "phase_deg", "spin_axis"):
        assert word in out
    assert main(["plan", "strategies", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert {s["name"] for s in data["strategies"]} >= {"ecliptic", "sinusoidal"}


def test_plan_weekly_writes_outputs(tmp_path, capsys, fake_model, catalog_file):
    out = tmp_path / "rep"
    rc = main(
        [
            "plan",
            "weekly",
            "--catalog",
            str(catalog_file),
            "--strategy",
            "ecliptic",
            "--rho",
            "0",
            "--out",
            str(out),
            "--json",
            "--no-report",
        ]
    )
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    s = json.loads(cap.out)  # only JSON on stdout
    assert s == json.loads((out / "summary.json").read_text())
    assert s["strategy"]["name"] == "ecliptic" and s["sky"] == "local"
    w = pd.read_csv(out / "weekly.csv")
    assert w["total"].sum() == pytest.approx(s["total"])
    x = pd.read_parquet(out / "crossings.parquet")
    assert x["p_use"].sum() == pytest.approx(s["total"])
    assert fake_model == [None]  # default: the cached/built model for the instrument


def test_plan_weekly_sinusoidal_params_and_human_output(tmp_path, capsys, fake_model, catalog_file):
    out = tmp_path / "sin"
    rc = main(
        [
            "plan",
            "weekly",
            "--catalog",
            str(catalog_file),
            "--strategy",
            "sinusoidal",
            "--amplitude-deg",
            "7.5",
            "--periods",
            "2",
            "--phase-deg",
            "30",
            "--out",
            str(out),
            "--requirement-arcmin",
            "3.7",
            "--mission-days",
            "100",
            "--start",
            "2009-08-13",
            "--galactic-spread",
            "paper",
            "--snr-min",
            "5",
            "--no-report",
        ]
    )
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "expected usable calibrators" in cap.out
    assert "shorter than a week" not in cap.out
    s = json.loads((out / "summary.json").read_text())
    assert s["strategy"]["params"]["amplitude_deg"] == 7.5
    assert s["strategy"]["params"]["periods"] == 2.0
    assert s["requirement_arcmin"] == 3.7
    prov = json.loads((out / "provenance.json").read_text())
    assert prov["settings"]["galactic_spread"] == "paper" and prov["settings"]["snr_min"] == 5
    assert len(pd.read_csv(out / "weekly.csv")) == 15  # ceil(100 / 7)
    # the anti-Sun longitude on 2009-08-13 is ~320 deg
    assert abs(s["strategy"]["params"]["start_lon_deg"] - 320.3) < 1.0


def test_plan_weekly_report_html(tmp_path, capsys, fake_model, catalog_file):
    out = tmp_path / "html"
    rc = main(["plan", "weekly", "--catalog", str(catalog_file), "--out", str(out)])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert (out / "report.html").is_file()


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--strategy", "sinusoidal", "--amplitude-deg", "12"], "solar-panel"),
        (["--strategy", "sinusoidal", "--amplitude-deg", "12"], "--force"),
        (["--strategy", "helix"], "ecliptic"),
        (["--strategy", "ecliptic", "--amplitude-deg", "3"], "valid parameters"),
        (["--galactic-spread", "smear"], "galactic_spread"),
        (["--mission-days", "0"], "mission_days"),
        (["--start", "yesterday-ish"], "start"),
    ],
)
def test_plan_weekly_bad_input(tmp_path, capsys, fake_model, catalog_file, args, needle):
    rc = main(
        [
            "plan",
            "weekly",
            "--catalog",
            str(catalog_file),
            "--out",
            str(tmp_path / "o"),
            "--no-report",
            *args,
        ]
    )
    err = capsys.readouterr().err
    assert rc != 0
    assert needle in err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err  # one clear line
    assert not (tmp_path / "o").exists()  # no partial output, not even the folder


@pytest.mark.parametrize("days", ["-1", "0.05"])
def test_a_mission_too_short_is_a_usage_error_like_a_negative_one(
    tmp_path, capsys, fake_model, catalog_file, days
):
    # 0.05 d (fewer than two rings) was exit 4 (input) where -1 is exit 2 (usage)
    rc = main(["plan", "weekly", "--catalog", str(catalog_file), "--out", str(tmp_path / "o"),
               "--no-report", "--mission-days", days])  # fmt: skip
    assert rc == 2 and "mission_days" in capsys.readouterr().err


def test_plan_weekly_force_allows_large_amplitude(tmp_path, capsys, fake_model, catalog_file):
    rc = main(
        [
            "plan",
            "weekly",
            "--catalog",
            str(catalog_file),
            "--strategy",
            "sinusoidal",
            "--amplitude-deg",
            "12",
            "--force",
            "--out",
            str(tmp_path / "f"),
            "--no-report",
            "--mission-days",
            "30",
        ]
    )
    assert rc == 0, capsys.readouterr().err
    s = json.loads((tmp_path / "f" / "summary.json").read_text())
    assert s["strategy"]["params"]["amplitude_deg"] == 12.0 and s["strategy"]["params"]["force"]


def test_plan_weekly_missing_columns_and_model_mismatch(tmp_path, capsys, fake_model, catalog_file):
    bad = tmp_path / "bad.parquet"
    pd.read_parquet(catalog_file).drop(columns=["s857_jy"]).to_parquet(bad)
    rc = main(["plan", "weekly", "--catalog", str(bad), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc != 0 and "s857_jy" in err and str(bad) in err
    assert len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "o").exists()
    model_file = tmp_path / "other.npz"
    model_file.write_bytes(b"")
    rc = main(
        [
            "plan",
            "weekly",
            "--catalog",
            str(catalog_file),
            "--out",
            str(tmp_path / "o"),
            "--usability",
            str(model_file),
        ]
    )
    err = capsys.readouterr().err
    assert rc != 0 and "instrument" in err
    assert len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "o").exists()


def test_missing_usability_file(tmp_path, capsys, catalog_file):
    # the real loader (no fake): a missing model file is one clear error line
    rc = main(
        [
            "plan",
            "weekly",
            "--catalog",
            str(catalog_file),
            "--out",
            str(tmp_path / "o"),
            "--usability",
            str(tmp_path / "nope.npz"),
        ]
    )
    err = capsys.readouterr().err
    assert rc != 0 and "nope.npz" in err and "not found" in err


@pytest.fixture(scope="module")
def quick_model_file(tmp_path_factory):
    """A real (quick-grid) usability model saved as a file, and the model."""
    tmp = tmp_path_factory.mktemp("quick")
    inst = Instrument.load("planck-hfi-857")
    model = usability.get_or_build(inst, usability.quick_settings(), cache_dir=tmp / "c")
    return model.save(tmp / "quick.npz"), model


def test_plan_weekly_with_saved_real_model(tmp_path, capsys, catalog_file, quick_model_file):
    f, model = quick_model_file
    out = tmp_path / "real"
    rc = main(
        [
            "plan",
            "weekly",
            "--catalog",
            str(catalog_file),
            "--usability",
            str(f),
            "--out",
            str(out),
            "--json",
        ]
    )
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    s = json.loads(cap.out)
    assert "provenance" not in s  # --json prints summary.json: exactly the issue-4 keys
    prov = json.loads((out / "provenance.json").read_text())
    assert prov["usability_settings_hash"] == model.settings_hash
    assert s["total"] == pytest.approx(pd.read_parquet(out / "crossings.parquet")["p_use"].sum())
    if (out / "report.html").exists():
        assert "data:image/png;base64" in (out / "report.html").read_text()
    # the same model with another instrument: refused (hash mismatch)
    rc = main(
        [
            "plan",
            "weekly",
            "--catalog",
            str(catalog_file),
            "--usability",
            str(f),
            "--instrument",
            "planck-hfi-2003-nominal",
            "--out",
            str(tmp_path / "x"),
        ]
    )
    err = capsys.readouterr().err
    assert rc != 0 and "instrument" in err
    assert not (tmp_path / "x" / "summary.json").exists()


def test_plan_weekly_does_not_import_scipy_interpolate(tmp_path, catalog_file, quick_model_file):
    # the usability model interpolates in numpy: importing scipy.interpolate cost every
    # `plan weekly` ~0.4 s of CPU (a fresh interpreter: this one has imported it already)
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from planner.cli import main\n"
        "rc = main(sys.argv[1:])\n"
        "print(rc, 'scipy.interpolate' in sys.modules)\n"
    )
    args = ["plan", "weekly", "--catalog", str(catalog_file), "--json"]
    args += ["--usability", str(quick_model_file[0]), "--out", str(tmp_path / "o")]
    proc = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, check=True
    )
    assert proc.stdout.splitlines()[-1] == "0 False", proc.stderr
    assert (tmp_path / "o" / "report.html").exists()  # the report's figures included


def test_a_mission_shorter_than_a_week_says_its_figures_are_the_partial_week(
    tmp_path, capsys, fake_model, catalog_file
):
    out = tmp_path / "short"
    argv = ["plan", "weekly", "--catalog", str(catalog_file), "--mission-days", "3",
            "--no-report", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    assert "shorter than a week: the weekly figures describe its one partial week" in (
        capsys.readouterr().out
    )
    s = json.loads((out / "summary.json").read_text())
    assert s["weekly_min"] == s["weekly_max"] == pytest.approx(s["total"])


@pytest.mark.parametrize("text", ["-1e308:1e308:1", "0:1:1e-300", "0:1e6:1"])
def test_a_range_too_long_to_expand_is_a_usage_error(text):
    # ends near the float limit made the count infinite: an internal error, not a message
    from catalog.errors import UsageError
    from planner.cli._common import MAX_LIST_VALUES, parse_float_list

    with pytest.raises(UsageError, match=rf"--rho: .* expected at most {MAX_LIST_VALUES:,}"):
        parse_float_list(text, "--rho")
    assert parse_float_list("0:1:0.5", "--rho") == [0.0, 0.5, 1.0]
    # exactly the limit, with an end off the step grid: accepted
    assert len(parse_float_list("0:9999.5:1", "--rho")) == MAX_LIST_VALUES
