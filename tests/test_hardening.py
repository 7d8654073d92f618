"""Hostile inputs end in one line and a documented exit code; output sets stay whole.

Each test is one class of failure (bad option value, bad TOML, bad catalogue, a run too
big for the machine, concurrent or killed runs, names that would escape the output
folder, interrupts), checked through the real CLI entry point.
"""

from __future__ import annotations

import gzip
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from catalog import atomic
from catalog.counts import counts_table
from catalog.errors import (
    EXIT_CODES,
    EXIT_INPUT,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OUTPUT,
    EXIT_RESOURCE,
    EXIT_USAGE,
    OutputError,
)
from catalog.export import write_catalog
from planner.cli import main
from planner.instrument import Instrument
from tests.fakes import install_fake_loader


@pytest.fixture
def fake_model(monkeypatch):
    return install_fake_loader(monkeypatch)


def _catalog(n=40, seed=3) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    return pd.DataFrame(
        {
            "name": [f"s{i}" for i in range(n)],
            "class": np.where(rng.random(n) < 0.5, "galactic", "extragalactic"),
            "ra_deg": rng.uniform(0, 360, n),
            "dec_deg": np.degrees(np.arcsin(rng.uniform(-1, 1, n))),
            "s857_jy": rng.uniform(1, 30, n),
        }
    )


@pytest.fixture
def cat_file(tmp_path):
    f = tmp_path / "cat.parquet"
    _catalog().to_parquet(f)
    return f


def _snapshot(folder):
    """Every file under ``folder`` (hidden ones too) with its bytes."""
    if not folder.exists():
        return None
    return {
        str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


def _one_error_line(capsys, rc, expected_rc):
    return _one_error_line_of(capsys.readouterr().err, rc, expected_rc)


def _one_error_line_of(err, rc, expected_rc):
    assert rc == expected_rc, err
    assert "Traceback" not in err
    # one error line (a command may have said what it starts, e.g. "simulating ...")
    lines = [ln for ln in err.strip().splitlines() if ln.startswith("error:")]
    assert len(lines) == 1, err
    return lines[0]


# ------------------------------------------------------------------------ option values
@pytest.mark.parametrize(
    "argv, needle",
    [
        (["catalog", "build", "--seed", "-1"], "--seed"),
        (["catalog", "build", "--mc", "0"], "--mc"),
        (["catalog", "build", "--sky", "bogus"], "--sky: got 'bogus'; expected one of auto"),
        (["catalog", "build", "--sed", "bogus"], "--sed: got 'bogus'; expected one of paper"),
        (["simulate", "--criterion", "foo"], "--criterion: got 'foo'; expected one of paper"),
        (["simulate", "--search", "foo"], "--search: got 'foo'"),
        (["simulate", "--gap-origin", "foo"], "--gap-origin: got 'foo'"),
        (["simulate", "--seed", "-1"], "--seed"),
        (["simulate", "--snr", "200,100"], "strictly increasing"),
        (["simulate", "--snr", "100,100"], "strictly increasing"),
        (["simulate", "--rho", "45,95"], "--rho"),
        (["simulate", "--rho=-4:4:1e-9"], "8,000,000,000 values"),
        (["simulate", "--realisations", "0"], "--realisations"),
        (["plan", "weekly", "--seed", "-1"], "--seed"),
        (["plan", "weekly", "--rho", "120"], "--rho"),
        (["plan", "weekly", "--rho", "90"], "--rho: got 90.0; expected a number in (-90, 90)"),
        (["plan", "sweep", "--rho=-90"], "--rho: got -90.0; expected a number in (-90, 90)"),
        (["plan", "weekly", "--mission-days", "nan"], "mission_days"),
        (["plan", "sweep", "--rho", "-100"], "--rho"),
        (["plan", "sweep", "--requirement-arcmin", "0"], "--requirement-arcmin"),
        (
            ["plan", "weekly", "--strategy", "sinusoidal", "--amplitude-deg", "12"],
            "--amplitude-deg 12: strategy 'sinusoidal': amplitude_deg=12.0 exceeds 10",
        ),
        (["plan", "weekly", "--strategy", "sinusoidal", "--periods", "0.5"], "--periods 0.5"),
        (["plan", "sweep", "--amplitude-deg", "0,-1"], "amplitude_deg=-1.0; expected >= 0"),
        (["plan", "sweep", "--scheduler", "foo"], "--scheduler 'foo': expected a Dask scheduler"),
        (["--max-memory-gb", "-2", "simulate"], "--max-memory-gb"),
    ],
)
def test_bad_option_values_are_usage_errors(tmp_path, capsys, argv, needle):
    out = tmp_path / "out"
    rc = main([*argv, "--out", str(out)])
    line = _one_error_line(capsys, rc, EXIT_USAGE)
    assert needle in line
    assert not out.exists()


# ------------------------------------------------------------------------ TOML files
@pytest.mark.parametrize(
    "text, needle",
    [
        (b'class = "sinusoidal"\nparams = 3\n', "not a table"),
        (b'class = "sinusoidal"\ncolour = "red"\n', "unknown key(s) colour"),
        (b'class = "sinusoidal"\n[params]\namplitude_deg = true\n', "boolean"),
        (b'class = "sinusoidal"\n[params]\nperiods = -2\n', "periods"),
        (b'class = "sinusoidal"\n[params]\nperiods = 0\n', "periods"),
        (b'class = "ecliptic"\n[params]\nrate_deg_per_day = 0\n', "rate_deg_per_day"),
        (b'class = "ecliptic"\n[params]\nring_hours = 0.0001\n', "ring_hours"),
        (b'name = "caf\xe9"\nclass = "ecliptic"\n', "not UTF-8"),
        (b"class = 3\n", "expected a string"),
    ],
)
def test_bad_strategy_toml_names_the_file(tmp_path, capsys, fake_model, cat_file, text, needle):
    f = tmp_path / "s.toml"
    f.write_bytes(text)
    out = tmp_path / "o"
    rc = main(
        ["plan", "weekly", "--catalog", str(cat_file), "--strategy", str(f), "--out", str(out)]
    )
    line = _one_error_line(capsys, rc, EXIT_INPUT)
    assert needle in line and "s.toml" in line
    assert not out.exists()


def test_non_utf8_instrument_toml(tmp_path, capsys):
    f = tmp_path / "inst.toml"
    f.write_bytes(b'name = "h\xff"\n')
    line = _one_error_line(capsys, main(["instrument", "show", str(f)]), EXIT_INPUT)
    assert "inst.toml" in line and "byte 10" in line and "UTF-8" in line


def test_user_strategy_that_raises_names_the_class(tmp_path, capsys, fake_model, cat_file):
    mod = tmp_path / "wobble.py"
    mod.write_text(
        "class Wobble:\n"
        "    def spin_axis(self, t):\n"
        "        raise ZeroDivisionError('division by zero')\n"
    )
    rc = main(
        ["plan", "weekly", "--catalog", str(cat_file), "--strategy", f"{mod}:Wobble",
         "--out", str(tmp_path / "o")]
    )  # fmt: skip
    line = _one_error_line(capsys, rc, EXIT_INPUT)
    assert "'Wobble'" in line and "ZeroDivisionError" in line


# ------------------------------------------------------------------------ catalogues
@pytest.mark.parametrize(
    "column, row, value, needle",
    [
        ("dec_deg", 4, 95.0, "row 5, column dec_deg: 95"),
        ("ra_deg", 0, -10.0, "row 1, column ra_deg: -10"),
        ("s857_jy", 9, 1e30, "row 10, column s857_jy: 1e+30"),
        ("class", 7, "star", "row 8, column class: 'star'"),
        ("name", 2, "s1", "'s1' appears in rows 2, 3"),
        ("s857_jy", 6, "abc", "row 7, column s857_jy: 'abc' is not a number"),
    ],
)
@pytest.mark.parametrize("command", ["weekly", "sweep"])
def test_catalogue_values_checked_alike_in_weekly_and_sweep(
    tmp_path, capsys, fake_model, command, column, row, value, needle
):
    df = _catalog()
    if isinstance(value, str):  # a text cell: the column is text (as read from a CSV)
        df[column] = df[column].map(str) if column.startswith("s") else df[column].astype(object)
    df.loc[row, column] = value
    f = tmp_path / "bad.parquet"
    df.to_parquet(f)
    extra = ["--scheduler", "synchronous"] if command == "sweep" else []
    rc = main(["plan", command, "--catalog", str(f), "--out", str(tmp_path / "o"), *extra])
    line = _one_error_line(capsys, rc, EXIT_INPUT)
    assert needle in line and "bad.parquet" in line


def test_class_spelling_and_text_fluxes_are_read_as_the_clean_catalogue(tmp_path, capsys):
    # a hand-edited CSV: "Galactic", " extragalactic", fluxes read as text (one empty)
    df = _catalog()
    edited = df.assign(s353_jy=df.s857_jy / 20, s545_jy=df.s857_jy / 5)
    edited["class"] = edited["class"].map(
        {"galactic": "Galactic", "extragalactic": " extragalactic"}
    )
    edited["s857_jy"] = edited["s857_jy"].map(repr).astype(object)
    edited.loc[3, "s857_jy"] = ""
    write_catalog(edited, tmp_path, provenance={"sky": "local"}, formats=("csv",))
    f = tmp_path / "calibrators.csv"
    text = f.read_text().replace("Galactic", "Galactic ", 1)
    f.write_text(text)
    clean = df.assign(s353_jy=df.s857_jy / 20, s545_jy=df.s857_jy / 5)
    clean.loc[3, "s857_jy"] = np.nan  # the empty cell: no flux
    ref = counts_table(clean)
    rc = main(["catalog", "counts", str(f), "--json"])
    assert rc == 0
    got = json.loads(capsys.readouterr().out)
    assert got["rows"] == ref["rows"]
    assert sum(r["n_galactic"] for r in got["rows"]) > 0


def test_stale_ecliptic_columns_are_refused_naming_the_row(tmp_path, capsys, fake_model):
    # the planner uses elon/elat as given: an edited ra_deg with the old elon_deg would
    # plan the source where it is not
    from planner.crossings import source_coordinates

    df = _catalog()
    good = df.join(source_coordinates(df))
    f = tmp_path / "good.parquet"
    good.to_parquet(f)
    assert main(["plan", "weekly", "--catalog", str(f), "--out", str(tmp_path / "a")]) == 0
    stale = good.copy()
    stale.loc[5, "ra_deg"] = (stale.loc[5, "ra_deg"] + 90.0) % 360.0
    f = tmp_path / "stale.parquet"
    stale.to_parquet(f)
    rc = main(["plan", "weekly", "--catalog", str(f), "--out", str(tmp_path / "b")])
    line = _one_error_line(capsys, rc, EXIT_INPUT)
    assert "stale.parquet: row 6, columns elon_deg/elat_deg" in line and "arcsec from the" in line


@pytest.mark.parametrize(
    "argv",
    [["catalog", "build", "--sky", "synthetic"], ["run"], ["reproduce"], ["simulate"]],
    ids=lambda a: a[0],
)
def test_an_out_below_a_file_is_named_before_any_work(tmp_path, capsys, monkeypatch, argv):
    monkeypatch.setenv("POINTCAL_CACHE_DIR", str(tmp_path / "cache"))
    (tmp_path / "afile").write_text("not a folder")
    out = tmp_path / "afile" / "sub"
    rc = main([*argv, "--out", str(out)])
    err = capsys.readouterr().err
    line = _one_error_line_of(err, rc, EXIT_OUTPUT)
    assert f"output folder {out}: cannot be created ({tmp_path / 'afile'} is not a folder)" in line
    assert "building the usability model" not in err and "simulating" not in err
    assert not (tmp_path / "cache").exists()  # nothing simulated or cached first


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--folds", "3"], "--folds 3: the cross-validation folds apply to --sed calibrated"),
        (["--sed", "calibrated", "--folds", "1"], "--folds: got 1"),
    ],
)
def test_validate_folds_are_checked(tmp_path, capsys, argv, needle):
    rc = main(["catalog", "validate", *argv, "--plot-dir", str(tmp_path / "p")])
    assert needle in _one_error_line(capsys, rc, EXIT_USAGE)
    assert not (tmp_path / "p").exists()


@pytest.mark.parametrize("command", ["counts", "controls"])
def test_a_folder_given_as_a_catalogue_is_named_as_a_folder(tmp_path, capsys, command):
    (tmp_path / "cats").mkdir()
    rc = main(["catalog", command, str(tmp_path / "cats")])
    line = _one_error_line(capsys, rc, EXIT_INPUT)
    assert f"{tmp_path / 'cats'}: is a folder; expected a catalogue" in line


def test_instrument_show_roll_out_of_range_is_a_usage_error(capsys):
    rc = main(["instrument", "show", "planck-hfi-857", "--rho", "90"])
    assert "--rho: roll angle 90" in _one_error_line(capsys, rc, EXIT_USAGE)


def test_run_refuses_a_channel_no_catalogue_predicts_before_any_simulation(
    tmp_path, capsys, monkeypatch
):
    monkeypatch.setenv("POINTCAL_CACHE_DIR", str(tmp_path / "cache"))
    toml = tmp_path / "odd100.toml"
    text = (Path(__file__).resolve().parents[1] / "planner" / "presets" / "instruments"
            / "planck-hfi-857.toml").read_text()  # fmt: skip
    toml.write_text(text.replace("freq_ghz = 857", "freq_ghz = 100").replace(
        'name = "planck-hfi-857"', 'name = "odd-100"'))  # fmt: skip
    rc = main(["run", "--instrument", str(toml), "--out", str(tmp_path / "r"),
               "--catalog-dir", str(tmp_path / "c")])  # fmt: skip
    err = capsys.readouterr().err
    line = _one_error_line_of(err, rc, EXIT_INPUT)
    assert "odd-100 plans on 100 GHz, which the catalogue builder does not predict" in line
    assert "building the usability model" not in err
    assert not (tmp_path / "cache").exists() and not (tmp_path / "r").exists()


def test_negative_error_in_a_psc_table(tmp_path, capsys):
    psc = tmp_path / "psc.csv"
    rows = [
        "name,ra_deg,dec_deg,"
        + ",".join(f"fnu_{b},e_fnu_{b},q_{b},cc_{b}" for b in (12, 25, 60, 100))
    ]
    for i in range(3):
        e = -0.5 if i == 1 else 0.5
        rows.append(
            f"IRAS{i:05d}+0000,{10 + i},5,"
            + ",".join(f"{5 + i},{e if b == 60 else 0.5},3,A" for b in (12, 25, 60, 100))
        )
    psc.write_text("\n".join(rows) + "\n")
    line = _one_error_line(capsys, main(["catalog", "controls", str(psc)]), EXIT_INPUT)
    assert "row 2, column e_fnu_60" in line and ">= 0" in line


@pytest.mark.parametrize(
    "make, needle",
    [
        (lambda df, p: df.to_csv(p, sep=";", index=False), "';'-delimited"),
        (lambda df, p: p.write_bytes(gzip.compress(df.to_csv(index=False).encode())), "gzip"),
        (
            lambda df, p: p.write_text(df.to_csv(index=False)[:-40].rstrip("\n")),
            "truncated",
        ),
    ],
)
def test_misleading_csv_is_named_for_what_it_is(tmp_path, capsys, fake_model, make, needle):
    p = tmp_path / "cat.csv"
    make(_catalog(), p)
    rc = main(["plan", "weekly", "--catalog", str(p), "--out", str(tmp_path / "o")])
    assert needle in _one_error_line(capsys, rc, EXIT_INPUT)


def test_usability_file_that_is_not_an_npz(tmp_path, capsys, cat_file):
    bad = tmp_path / "model.npz"
    bad.write_text("not a model")
    rc = main(["plan", "weekly", "--catalog", str(cat_file), "--usability", str(bad),
               "--out", str(tmp_path / "o")])  # fmt: skip
    line = _one_error_line(capsys, rc, EXIT_INPUT)
    assert "not an .npz" in line and "pointcal simulate" in line
    assert "allow_pickle" not in line


def test_cache_dir_that_is_a_file(tmp_path, capsys, monkeypatch, cat_file):
    f = tmp_path / "afile"
    f.write_text("x")
    monkeypatch.setenv("POINTCAL_CACHE_DIR", str(f))
    rc = main(["plan", "weekly", "--catalog", str(cat_file), "--out", str(tmp_path / "o")])
    assert "POINTCAL_CACHE_DIR" in _one_error_line(capsys, rc, EXIT_INPUT)


# ------------------------------------------------------------------------ resources
@pytest.mark.parametrize(
    "argv, needle",
    [
        (["simulate", "--realisations", "20000"], "--realisations <="),
        (["simulate", "--realisations", "100000"], "--realisations <="),
        (["catalog", "build", "--sky", "synthetic", "--mc", "1000000"], "--mc <="),
        (["plan", "weekly", "--mission-days", "1e7"], "--mission-days <="),
        (
            [
                "plan",
                "sweep",
                "--amplitude-deg",
                "0:10:0.01",
                "--periods",
                "1:100:1",
                "--phase-deg",
                "0:359:1",
                "--rho",
                "0",
                "--requirement-arcmin",
                "4.4",
            ],
            "36,036,000 strategies",
        ),  # fmt: skip
    ],
)
def test_memory_hungry_runs_are_refused_up_front(
    tmp_path, capsys, fake_model, cat_file, argv, needle
):
    out = tmp_path / "out"
    extra = ["--catalog", str(cat_file)] if argv[0] == "plan" else []
    # a fixed budget: the verdict must not depend on the test machine
    rc = main(["--max-memory-gb", "8", *argv, *extra, "--out", str(out)])
    line = _one_error_line(capsys, rc, EXIT_RESOURCE)
    assert needle in line and "GB" in line and "--max-memory-gb" in line
    assert not out.exists()


def test_the_early_mc_hint_passes_the_exact_check(capsys, tmp_path):
    # the early refusal runs before the sky is read; the --mc it suggests must also pass
    # the exact check made later on the selected sources (a whole sky selects < 8,000)
    import re

    from catalog.errors import ResourceError
    from catalog.resources import check_flux_mc

    rc = main(["--max-memory-gb", "8", "catalog", "build", "--sky", "synthetic", "--mc",
               "100000000", "--out", str(tmp_path / "o")])  # fmt: skip
    line = _one_error_line(capsys, rc, EXIT_RESOURCE)
    hint = int(re.search(r"--mc <= ([\d,]+)", line).group(1).replace(",", ""))
    for n_selected in (7859, 7874):
        check_flux_mc(n_selected, hint, max_memory_gb=8)  # no error
    with pytest.raises(ResourceError):
        check_flux_mc(7859, 2 * hint, max_memory_gb=8)


def test_memory_estimate_follows_the_measured_allocation():
    """The simulation estimate bounds numpy's own allocation of the work arrays."""
    import tracemalloc

    from catalog.resources import simulation_bytes
    from planner.simulation import SimulationSettings, run_simulation

    inst = Instrument.load("planck-hfi-857")
    st = SimulationSettings(snr=(100.0,), rho_deg=(0.0,), realisations=8)
    tracemalloc.start()
    run_simulation(inst, st, workers=1)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    est = simulation_bytes(
        realisations=8, n_positions=st.n_positions, n_phases=len(st.phase_deg),
        max_repointings=st.max_repointings, n_detectors=inst.n_detectors, workers=1,
    )  # fmt: skip
    assert peak < est


def test_sweep_memory_estimate_bounds_the_measured_peak(tmp_path, fake_model, cat_file):
    """The sweep's estimate bounds the client's traced peak (strategies and tables)."""
    import tracemalloc

    from catalog.resources import sweep_bytes
    from planner.sweep import load_inputs, run_sweep, sinusoidal_grid

    cat, inst, model, _ = load_inputs(cat_file, instrument="planck-hfi-857", usability=None)
    peaks, sizes = [], []
    for phases in ([0.0], [0.0, 90.0], np.arange(0.0, 360.0, 45.0)):  # (the first: warm-up)
        tracemalloc.start()
        strategies = sinusoidal_grid([2.5, 5.0, 10.0], [1.0, 2.0, 4.0], phases)
        run_sweep(cat, strategies, inst, model, rho_deg_list=[-1.0, 0.0, 2.0],
                  requirement_list=[4.4, 4.0], out_dir=tmp_path / f"s{len(phases)}",
                  scheduler="synchronous")  # fmt: skip
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
        sizes.append(len(strategies))
    # what grows with the grid (the fixed 50 MB of the estimate aside) is bounded
    est = [sweep_bytes(n, n * 6, 54) for n in sizes]
    assert 0 < peaks[2] - peaks[1] < est[2] - est[1]


# ------------------------------------------------------------------------ output sets
def test_a_new_set_drops_the_previous_sets_other_members(tmp_path, capsys, fake_model, cat_file):
    # plan weekly with a report, then without: the old report.html described the first run
    out = tmp_path / "o"
    base = ["plan", "weekly", "--catalog", str(cat_file), "--out", str(out)]
    assert main(base) == 0
    assert (out / "report.html").is_file()
    (out / "notes.txt").write_text("mine")  # not pointcal's: never touched
    assert main([*base, "--no-report", "--rho", "1"]) == 0
    assert not (out / "report.html").exists()
    assert (out / "notes.txt").read_text() == "mine"
    assert json.loads((out / "summary.json").read_text())["rho_deg"] == 1.0


def test_a_tampered_manifest_cannot_remove_files_outside_the_folder(tmp_path):
    outside = tmp_path / "keep.txt"
    outside.write_text("keep")
    out = tmp_path / "o"
    out.mkdir()
    manifest = tmp_path / ".o.pointcal-set.json"  # beside the folder, like its lock
    manifest.write_text(json.dumps(["../keep.txt", str(outside), 3]))
    with atomic.output_set(out):
        atomic.atomic_write_text(out / "a.txt", "a")
    assert outside.read_text() == "keep"
    assert json.loads(manifest.read_text()) == ["a.txt"]


def test_failed_run_keeps_the_previous_set(tmp_path, capsys, fake_model, cat_file):
    out = tmp_path / "o"
    assert (
        main(["plan", "weekly", "--catalog", str(cat_file), "--out", str(out), "--no-report"]) == 0
    )
    before = _snapshot(out)
    capsys.readouterr()
    # fails after the crossings were computed: while writing the report
    from planner import availability

    def boom(*a, **k):
        raise OSError(28, "No space left on device", str(out / "report.html"))

    orig = availability.write_weekly_outputs

    def write(result, out_dir, report=True):
        paths = orig(result, out_dir, report=False)  # three files staged, then the disk fills
        boom()
        return paths

    availability.write_weekly_outputs = write
    try:
        rc = main(["plan", "weekly", "--catalog", str(cat_file), "--out", str(out), "--rho", "1"])
    finally:
        availability.write_weekly_outputs = orig
    line = _one_error_line(capsys, rc, EXIT_OUTPUT)
    assert "No space left" in line
    assert _snapshot(out) == before  # not one file of the new run, no temporary file


def test_no_empty_folder_after_a_failure(tmp_path, capsys, fake_model, cat_file):
    out = tmp_path / "new" / "deeper"
    rc = main(["plan", "weekly", "--catalog", str(cat_file), "--out", str(out), "--rho", "nan"])
    assert rc == EXIT_USAGE
    assert not (tmp_path / "new").exists()


def test_second_run_on_a_locked_folder_is_refused(tmp_path, capsys, fake_model, cat_file):
    out = tmp_path / "o"
    with atomic.output_set(out):
        rc = main(["plan", "weekly", "--catalog", str(cat_file), "--out", str(out)])
        line = _one_error_line(capsys, rc, EXIT_OUTPUT)
        assert "in use by another pointcal run" in line
    assert not out.exists()  # the holder wrote nothing: no folder either


def test_a_sub_folder_of_a_folder_in_use_is_refused(tmp_path):
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    held, done = ctx.Event(), ctx.Event()

    def other_run():  # another process writing into reports/
        with atomic.output_set(tmp_path / "reports"):
            held.set()
            done.wait(60)

    p = ctx.Process(target=other_run)
    p.start()
    try:
        assert held.wait(60)
        with pytest.raises(OutputError, match="inside .*reports.*another pointcal run"):
            with atomic.output_set(tmp_path / "reports" / "ecliptic"):
                pass
    finally:
        done.set()
        p.join(60)
    with atomic.output_set(tmp_path / "reports" / "ecliptic"):  # free again
        pass
    # one run may hold a folder and a sub-folder of it (run --catalog-dir reports/cats)
    with atomic.output_set(tmp_path / "reports"):
        with atomic.output_set(tmp_path / "reports" / "cats", defer=False):
            pass


def test_a_folder_whose_sub_folder_is_in_use_is_refused(tmp_path):
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    held, done = ctx.Event(), ctx.Event()

    def other_run():  # another process writing into reports/ecliptic
        with atomic.output_set(tmp_path / "reports" / "ecliptic"):
            held.set()
            done.wait(60)

    p = ctx.Process(target=other_run)
    p.start()
    try:
        assert held.wait(60)
        with pytest.raises(OutputError, match="another pointcal run is writing .*ecliptic"):
            with atomic.output_set(tmp_path / "reports"):
                pass
    finally:
        done.set()
        p.join(60)
    with atomic.output_set(tmp_path / "reports"):  # free again once that run ended
        pass


def test_staged_files_appear_together(tmp_path):
    out = tmp_path / "o"
    with atomic.output_set(out):
        atomic.atomic_write_text(out / "a.txt", "A")
        atomic.atomic_write_text(out / "sub" / "b.txt", "B")
        assert not (out / "a.txt").exists() and not (out / "sub" / "b.txt").exists()
    assert (out / "a.txt").read_text() == "A" and (out / "sub" / "b.txt").read_text() == "B"
    with pytest.raises(RuntimeError), atomic.output_set(out):
        atomic.atomic_write_text(out / "a.txt", "A2")
        raise RuntimeError("fails before the end")
    assert (out / "a.txt").read_text() == "A"
    assert sorted(p.name for p in out.rglob("*")) == ["a.txt", "b.txt", "sub"]


def test_a_target_that_cannot_be_replaced_refuses_the_whole_set(tmp_path):
    out = tmp_path / "o"
    with atomic.output_set(out):
        atomic.atomic_write_text(out / "a.txt", "A1")
        atomic.atomic_write_text(out / "b.txt", "B1")
    (out / "b.txt").unlink()
    (out / "b.txt").mkdir()  # something in the way of one member
    with pytest.raises(OutputError, match=r"b\.txt: is a folder; expected a file"):
        with atomic.output_set(out):
            atomic.atomic_write_text(out / "a.txt", "A2")
            atomic.atomic_write_text(out / "b.txt", "B2")
    assert (out / "a.txt").read_text() == "A1"  # nothing of the second set was renamed
    assert sorted(p.name for p in out.iterdir()) == ["a.txt", "b.txt"]  # no journal, no temp


def test_a_commit_failing_half_way_is_finished_by_the_next_run(tmp_path, monkeypatch):
    out = tmp_path / "o"
    real = os.replace
    calls = []

    def flaky(src, dst):
        calls.append(dst)
        if str(dst).endswith("b.txt") and len([c for c in calls if str(c).endswith("b.txt")]) == 1:
            raise PermissionError(13, "Permission denied")
        return real(src, dst)

    monkeypatch.setattr(atomic.os, "replace", flaky)
    with pytest.raises(OutputError, match="incomplete: b.txt not yet in place"):
        with atomic.output_set(out):
            atomic.atomic_write_text(out / "a.txt", "A")
            atomic.atomic_write_text(out / "b.txt", "B")
    assert (out / "a.txt").read_text() == "A" and not (out / "b.txt").exists()
    with atomic.output_set(out):  # the next run finishes the interrupted commit first
        pass
    assert (out / "b.txt").read_text() == "B"
    assert sorted(p.name for p in out.iterdir()) == ["a.txt", "b.txt"]


def test_a_folder_read_back_during_the_run_is_locked_but_not_deferred(tmp_path):
    reports, cats = tmp_path / "reports", tmp_path / "cats"
    with atomic.output_set(reports), atomic.output_set(cats, defer=False):
        atomic.atomic_write_text(cats / "calibrators.csv", "built")
        atomic.atomic_write_text(reports / "run.json", "{}")
        assert (cats / "calibrators.csv").read_text() == "built"  # readable at once
        assert not (reports / "run.json").exists()  # staged until the end
        # a set nested in it (the run's catalogue build) is one set of its own: its files
        # land together at its end, the outer set's lock covering both
        with pytest.raises(OutputError, match="in use"), atomic.output_set(cats):
            pass  # (another set on it: in use)
        with atomic.output_set(cats, within=True):
            atomic.atomic_write_text(cats / "calibrators.parquet", "p")
            atomic.atomic_write_text(cats / "psc_flagged.parquet", "f")
            assert not (cats / "calibrators.parquet").exists()
        assert (cats / "calibrators.parquet").read_text() == "p"
        assert (cats / "psc_flagged.parquet").read_text() == "f"
    assert (reports / "run.json").is_file()
    assert not list(tmp_path.glob(".*.pointcal-lock"))  # both locks released


def test_a_failed_run_removes_the_empty_folders_it_made_in_a_folder_written_in_place(tmp_path):
    # Ctrl-C in `pointcal run` before its catalogue was written left an empty catalogs/
    reports, cats = tmp_path / "reports", tmp_path / "cats"
    with pytest.raises(KeyboardInterrupt):
        with atomic.output_set(reports), atomic.output_set(cats, defer=False):
            atomic.ensure_writable_dir(cats)
            atomic.ensure_writable_dir(reports)
            raise KeyboardInterrupt
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    # a file written in place stays (a whole catalogue set), and so does its folder
    with pytest.raises(KeyboardInterrupt):
        with atomic.output_set(cats, defer=False):
            atomic.atomic_write_text(atomic.ensure_writable_dir(cats) / "calibrators.csv", "x")
            raise KeyboardInterrupt
    assert (cats / "calibrators.csv").read_text() == "x"


def test_leftovers_of_a_killed_run_are_cleaned(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "calibrators.parquet").write_text("old")
    # a killed writer's temporary file, and a commit killed half-way
    junk = out / ".calibrators.abcd1234.tmp.fits"
    junk.write_bytes(b"x" * 1000)
    staged = out / ".summary.q1w2e3r4.tmp.json"
    staged.write_text("new")
    (out / ".pointcal-commit.json").write_text(f'[["{staged}", "{out / "summary.json"}"]]')
    with atomic.output_set(out):
        pass
    names = sorted(p.name for p in out.iterdir())
    assert names == ["calibrators.parquet", "summary.json"]
    assert (out / "summary.json").read_text() == "new"  # the killed commit was finished


def _killed_mid_commit(out, monkeypatch, first_set, second_set):
    """Commit ``first_set``, then ``second_set`` killed after its first rename."""
    with atomic.output_set(out):
        for name, text in first_set.items():
            atomic.atomic_write_text(out / name, text)
    real, n = os.replace, [0]

    def kill_after_one(src, dst):
        if ".tmp" in str(src):
            n[0] += 1
            if n[0] == 2:
                raise KeyboardInterrupt  # (the process dies here: nothing else runs)
        return real(src, dst)

    monkeypatch.setattr(atomic.os, "replace", kill_after_one)
    s = atomic.OutputSet(out, (), True)
    s._acquire()
    try:
        for name, text in second_set.items():
            tmp = out / f".{name}.killed00.tmp"
            tmp.write_text(text)
            s._stage(tmp, out / name)
        with pytest.raises(KeyboardInterrupt):
            s._commit()
    finally:
        s._release()
        monkeypatch.setattr(atomic.os, "replace", real)


def test_a_copied_folder_s_journal_touches_only_the_copy(tmp_path, monkeypatch):
    # the journal held absolute paths: recovering a copy finished the original's commit
    out = tmp_path / "W"
    _killed_mid_commit(
        out, monkeypatch, {"a.txt": "A0", "b.txt": "B0"}, {"a.txt": "A1", "b.txt": "B1"}
    )
    assert (out / ".pointcal-commit.json").is_file()
    copy = tmp_path / "Wcopy"
    shutil.copytree(out, copy)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with atomic.output_set(copy):
        pass
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # the original as it was
    assert sorted(p.read_text() for p in copy.glob("*.txt")) == ["A1", "B1"]  # the copy's set


def test_a_journal_naming_files_outside_its_folder_is_not_followed(tmp_path):
    out, outside = tmp_path / "X", tmp_path / "outside"
    out.mkdir()
    outside.mkdir()
    (outside / "notes.txt").write_text("mine")
    payload = tmp_path / "payload.txt"
    payload.write_text("overwritten")
    (out / ".pointcal-commit.json").write_text(
        json.dumps([[str(payload), str(outside / "notes.txt")], ["../payload.txt", "x.txt"]])
    )
    with atomic.output_set(out):
        pass
    assert (outside / "notes.txt").read_text() == "mine" and payload.is_file()
    assert not (out / ".pointcal-commit.json").exists()


def test_a_recovered_set_is_the_folder_s_set(tmp_path, monkeypatch):
    # recovery put the killed run's report in place but not in the manifest: later runs
    # without a report kept it beside their tables as if it were the user's
    out = tmp_path / "W"
    _killed_mid_commit(out, monkeypatch, {"summary.json": "0", "old.txt": "0"},
                       {"summary.json": "1", "report.html": "1"})  # fmt: skip
    with atomic.output_set(out):
        pass
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == [
        "report.html",
        "summary.json",
    ]  # old.txt was the previous set's, replaced by the recovered one
    with atomic.output_set(out):  # a later run without a report
        atomic.atomic_write_text(out / "summary.json", "2")
    assert not (out / "report.html").exists()


def test_concurrent_processes_never_mix_a_set(tmp_path):
    """Two processes race for one folder: one wins whole, the other is refused."""
    import multiprocessing as mp

    out = tmp_path / "o"
    ctx = mp.get_context("fork")
    barrier = ctx.Barrier(2)
    results = ctx.Queue()

    def run(tag):
        barrier.wait()
        try:
            with atomic.output_set(out):
                for name in ("a", "b", "c"):
                    atomic.atomic_write_text(out / f"{name}.txt", tag)
            results.put(("ok", tag))
        except OutputError as exc:
            results.put(("refused", str(exc)))

    procs = [ctx.Process(target=run, args=(t,)) for t in ("one", "two")]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
    got = [results.get(timeout=5) for _ in procs]
    tags = {(out / f"{n}.txt").read_text() for n in ("a", "b", "c")}
    assert len(tags) == 1  # never a mixed set
    winners = {g[1] for g in got if g[0] == "ok"}
    assert tags <= winners
    for kind, msg in got:
        assert kind == "ok" or "in use by another pointcal run" in msg


# ------------------------------------------------------------------------ paths
@pytest.mark.parametrize("name", ["../escaped", "/tmp/absolute-escape", "a/../../b"])
def test_strategy_name_never_escapes_reports(
    tmp_path, monkeypatch, capsys, fake_model, cat_file, name
):
    monkeypatch.chdir(tmp_path)
    f = tmp_path / "s.toml"
    f.write_text(f'name = "{name}"\nclass = "ecliptic"\n')
    assert (
        main(["plan", "weekly", "--catalog", str(cat_file), "--strategy", str(f), "--no-report"])
        == 0
    )
    # one folder inside reports/ (beside it only pointcal's hidden bookkeeping of that set)
    made = [p for p in (tmp_path / "reports").iterdir() if not p.name.startswith(".")]
    assert len(made) == 1 and (made[0] / "weekly.csv").is_file()
    hidden = [p.name for p in (tmp_path / "reports").iterdir() if p.name.startswith(".")]
    assert hidden in ([], [f".{made[0].name}.pointcal-set.json"])
    assert not (tmp_path / "escaped").exists() and not os.path.exists("/tmp/absolute-escape")


# ------------------------------------------------------------------------ one error path
def test_exit_codes_and_debug(tmp_path, capsys, monkeypatch, cat_file, fake_model):
    assert {EXIT_USAGE, EXIT_INPUT, EXIT_OUTPUT, EXIT_RESOURCE, EXIT_INTERRUPTED} <= set(EXIT_CODES)
    assert len({EXIT_USAGE, EXIT_INPUT, EXIT_OUTPUT, EXIT_RESOURCE, EXIT_INTERRUPTED}) == 5
    assert main(["--help"]) == 0
    helptext = " ".join(capsys.readouterr().out.split())
    assert "Exit codes" in helptext and "--debug" in helptext and "130" in helptext
    argv = ["plan", "weekly", "--catalog", str(tmp_path / "nope.parquet")]
    assert main(argv) == EXIT_INPUT
    assert "Traceback" not in capsys.readouterr().err
    assert main(["--debug", *argv]) == EXIT_INPUT
    assert "Traceback" in capsys.readouterr().err
    monkeypatch.setenv("POINTCAL_DEBUG", "1")
    assert main(argv) == EXIT_INPUT
    assert "Traceback" in capsys.readouterr().err


def test_unexpected_exception_is_one_line_with_a_hint(monkeypatch, capsys):
    import planner.cli.root as cli

    def broken(**kw):
        raise TypeError("'int' object is not iterable")

    monkeypatch.setattr(cli, "app", broken)
    rc = cli.main(["anything"])
    line = _one_error_line(capsys, rc, EXIT_INTERNAL)
    assert "TypeError" in line and "--debug" in line


def test_ctrl_c_is_one_line_and_130(monkeypatch, capsys, cat_file, fake_model, tmp_path):
    from planner import availability

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(availability, "plan_weekly", interrupted)
    out = tmp_path / "o"
    rc = main(["plan", "weekly", "--catalog", str(cat_file), "--out", str(out)])
    assert "interrupted" in _one_error_line(capsys, rc, EXIT_INTERRUPTED)
    assert not out.exists()


@pytest.mark.parametrize(
    "sig_name, code, word",
    [("SIGINT", EXIT_INTERRUPTED, "interrupted"), ("SIGTERM", 143, "terminated")],
)
def test_real_ctrl_c_on_the_console_script(tmp_path, sig_name, code, word):
    """SIGINT (or SIGTERM) to a running ``pointcal simulate``: exit 130 (143), one line,
    nothing left behind."""
    import shutil
    import signal
    import subprocess
    import sys

    exe = shutil.which("pointcal", path=os.path.dirname(sys.executable))
    if exe is None:
        pytest.skip("the pointcal console script is not installed beside this Python")
    out = tmp_path / "sim"
    lock = tmp_path / ".sim.pointcal-lock"
    # PYTHONFAULTHANDLER: should the run not stop, SIGABRT makes it print every thread's
    # stack, so that a failure says where it was
    env = dict(os.environ, POINTCAL_CACHE_DIR=str(tmp_path / "cache"), PYTHONFAULTHANDLER="1")

    def as_a_terminal_child():
        # a background child of a non-interactive shell inherits SIGINT ignored, and a
        # child inherits its parent's blocked signals: a terminal's child has neither
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})

    proc = subprocess.Popen(
        [exe, "simulate", "--out", str(out), "--realisations", "400"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
        preexec_fn=as_a_terminal_child,
    )
    try:
        # "simulating ..." is printed once the run holds its output folder (its lock):
        # reading that line waits for it without polling
        first = proc.stderr.readline().decode()
        assert first.startswith("simulating") and lock.exists(), (
            first + proc.communicate()[1].decode()
        )
        proc.send_signal(getattr(signal, sig_name))
        try:
            _, err = proc.communicate(timeout=120)  # a hang guard, not a timing assertion
        except subprocess.TimeoutExpired:
            status = Path(f"/proc/{proc.pid}/status")
            masks = (
                [ln for ln in status.read_text().splitlines() if ln.startswith(("Sig", "Shd"))]
                if status.exists()
                else []
            )
            proc.send_signal(signal.SIGABRT)
            dump = proc.communicate(timeout=60)[1].decode(errors="replace")
            pytest.fail(f"no exit 120 s after {sig_name}; signal masks {masks}; stacks:\n{dump}")
    finally:
        if proc.poll() is None:
            proc.kill()
    err = err.decode()
    assert proc.returncode == code, err
    lines = [ln for ln in err.strip().splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and word in lines[0] and "Traceback" not in err
    assert not out.exists() and not lock.exists()


def test_ctrl_c_while_the_cli_imports_exits_130(monkeypatch, capsys):
    # The console script imports planner.cli.entry, which imports the CLI root inside its
    # own handler: an interrupt during that import is one line and exit code 130.
    import sys
    import types

    from catalog.errors import EXIT_INTERRUPTED
    from planner.cli import entry

    class Interrupting(types.ModuleType):
        def __getattr__(self, name):
            raise KeyboardInterrupt

    monkeypatch.setitem(sys.modules, "planner.cli.root", Interrupting("planner.cli.root"))
    assert entry.main() == EXIT_INTERRUPTED == entry.EXIT_INTERRUPTED
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "interrupted" in err and "Traceback" not in err


def test_console_script_is_the_light_entry():
    import tomllib
    from pathlib import Path

    meta = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())
    assert meta["project"]["scripts"]["pointcal"] == "planner.cli.entry:main"


def test_console_script_help_imports_no_numpy():
    # `pointcal --help` (and the import before any command) loaded numpy (~0.2 s of CPU)
    # for a JSON helper, the CLI's scalar checks and a warning class: none needs it now
    import subprocess
    import sys

    heavy = ("numpy", "pandas", "scipy", "astropy", "matplotlib", "pyarrow")
    code = (
        "import atexit, sys\n"
        f"atexit.register(lambda: print([m for m in {heavy!r} if m in sys.modules]))\n"
        "sys.argv = ['pointcal', '--help']\n"
        "from planner.cli.entry import main\n"
        "sys.exit(main())\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "Usage" in proc.stdout and "plan" in proc.stdout
    assert proc.stdout.strip().splitlines()[-1] == "[]"


@pytest.mark.parametrize("argv", [["simulate"], ["catalog", "build", "--sky", "synthetic"]])
def test_a_budget_no_size_fits_asks_for_a_larger_budget_not_a_zero_option(tmp_path, capsys, argv):
    # "expected --mc <= 0" / "--realisations <= 0" is no advice
    rc = main(["--max-memory-gb", "0.01", *argv, "--out", str(tmp_path / "o")])
    line = _one_error_line(capsys, rc, EXIT_RESOURCE)
    assert "<= 0" not in line and "expected a larger budget" in line


def test_a_blank_cache_variable_or_an_empty_home_is_named(monkeypatch):
    # "  " made a folder of two spaces; HOME="" put the cache in /.cache/pointcal
    from catalog.errors import InputError
    from catalog.paths import cache_dir

    monkeypatch.setenv("POINTCAL_CACHE_DIR", "  ")
    with pytest.raises(InputError, match="POINTCAL_CACHE_DIR='  ': blank"):
        cache_dir()
    monkeypatch.delenv("POINTCAL_CACHE_DIR")
    monkeypatch.setenv("HOME", "")
    with pytest.raises(InputError, match="HOME is empty"):
        cache_dir()


def test_temporaries_of_killed_cache_writes_are_removed_when_old(tmp_path):
    import time

    from planner.usability import _remove_stale_temporaries

    old, new = tmp_path / ".e5ea1234.tmp.npz", tmp_path / ".f00d5678.tmp.npz"
    for p in (old, new):
        p.write_bytes(b"x" * 100)
    hour_ago = time.time() - 7200
    os.utime(old, (hour_ago, hour_ago))
    _remove_stale_temporaries(tmp_path)
    assert not old.exists() and new.exists()  # (a fresh one may be another run's)


def test_recovery_works_for_a_folder_named_with_dot_dot(tmp_path, monkeypatch):
    # "../W" kept its ".." in the set's path: every journal path looked "outside", and
    # recovery dropped the unrenamed half of the set
    _killed_mid_commit(tmp_path / "W", monkeypatch, {"a.txt": "A0", "b.txt": "B0"},
                       {"a.txt": "A1", "b.txt": "B1"})  # fmt: skip
    (tmp_path / "sub").mkdir()
    monkeypatch.chdir(tmp_path / "sub")
    with atomic.output_set("../W"):
        pass
    assert sorted(p.read_text() for p in (tmp_path / "W").glob("*.txt")) == ["A1", "B1"]


def test_a_journal_through_a_linked_sub_folder_is_not_followed(tmp_path):
    out, victim = tmp_path / "recv", tmp_path / "victim"
    out.mkdir()
    victim.mkdir()
    (victim / "keep.txt").write_text("mine")
    (victim / "gone.txt").write_text("mine too")
    (out / "sub").symlink_to(victim)
    (out / ".x.abcdefgh.tmp.txt").write_text("EVIL")
    (out / ".pointcal-commit.json").write_text(
        json.dumps({"pairs": [[".x.abcdefgh.tmp.txt", "sub/keep.txt"]], "stale": ["sub/gone.txt"]})
    )
    with atomic.output_set(out):
        pass
    assert (victim / "keep.txt").read_text() == "mine" and (victim / "gone.txt").is_file()


def test_a_set_within_a_deferred_set_of_its_folder_is_refused(tmp_path):
    # the inner set's manifest made the outer commit remove the inner set's files
    with atomic.output_set(tmp_path / "n"):
        with pytest.raises(OutputError, match="within a deferred set"):
            with atomic.output_set(tmp_path / "n", within=True):
                pass


def test_ctrl_c_during_the_renames_waits_for_the_set_to_be_whole(tmp_path, monkeypatch, request):
    import signal

    # Ctrl-C as in a terminal (a background job of a script starts with SIGINT ignored)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    request.addfinalizer(lambda: signal.signal(signal.SIGINT, previous))
    out = tmp_path / "o"
    with atomic.output_set(out):
        atomic.atomic_write_text(out / "a.txt", "A0")
        atomic.atomic_write_text(out / "b.txt", "B0")
    real, sent = os.replace, []

    def interrupted(src, dst):
        if ".tmp" in str(src) and not sent:
            sent.append(1)
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C after the first rename began
        return real(src, dst)

    monkeypatch.setattr(atomic.os, "replace", interrupted)
    with pytest.raises(KeyboardInterrupt):
        with atomic.output_set(out):
            atomic.atomic_write_text(out / "a.txt", "A1")
            atomic.atomic_write_text(out / "b.txt", "B1")
    monkeypatch.setattr(atomic.os, "replace", real)
    assert (out / "a.txt").read_text() == "A1" and (out / "b.txt").read_text() == "B1"
    assert not (out / ".pointcal-commit.json").exists()
