"""``pointcal run`` end to end, offline, on the synthetic sky with the quick settings.

The first run builds a synthetic catalogue from a reduced sky (``N_ROWS`` PSC rows instead
of 245,889, 20 flux draws: the same code path, a fifth of the time) and the quick usability
model once for the module; the other tests reuse them.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from catalog.errors import InputError
from planner import run
from planner.simulation import code_version as sim_code_version

#: PSC rows of the synthetic sky built by the module's first run (~1,000 calibrators).
N_ROWS = 20_000


@pytest.fixture(scope="module")
def first_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("run")
    with pytest.MonkeyPatch.context() as mp:
        # module scope: the autouse per-test cache isolation is not active yet
        mp.setenv("POINTCAL_CACHE_DIR", str(root / "cache"))
        mp.setenv("MPLBACKEND", "Agg")
        info = run.run_main(
            root / "reports",
            sky="synthetic",
            quick=True,
            catalog_dir=root / "catalogs",
            n_rows=N_ROWS,
        )
    return root, info


def test_end_to_end_outputs(first_run):
    root, info = first_run
    out = root / "reports" / "ecliptic"
    for name in ("weekly.csv", "crossings.parquet", "summary.json", "report.html"):
        assert (out / name).is_file(), name
    assert info["report"] == str(out / "report.html")
    assert info["synthetic"] is True and info["sky"] == "synthetic"
    assert info["catalog"]["reused"] is False and "built" in info["catalog"]["reason"]
    prov = json.loads((out / "provenance.json").read_text())
    assert (
        prov["sky"] == "synthetic"
        and prov["settings"]["n_sources_in"] == info["catalog"]["n_sources"]
    )
    assert 0 < info["catalog"]["n_sources"] < N_ROWS
    # the sources planned are those with a predicted flux: the headline says both numbers
    import pandas as pd

    cat = pd.read_parquet(root / "catalogs" / "calibrators.parquet")
    n_flux = int((cat["s857_jy"] > 0).sum())
    assert info["catalog"]["n_sources_used"] == prov["settings"]["n_sources_used"] == n_flux
    from planner.run import headline_lines

    head = headline_lines(info)[0]
    n = info["catalog"]["n_sources"]
    assert f"{n:,} calibrators" in head
    assert (f"{n_flux:,} with a predicted" in head) == (n_flux != n)
    # the plan says which galaxy SED model the catalogue's fluxes came from
    assert prov["galaxy_sed_model"] == "paper"
    assert '<th>galaxy sed model</th><td class="l">paper</td>' in (out / "report.html").read_text()
    assert (root / "catalogs" / "calibrators.parquet").is_file()
    assert json.loads((root / "reports" / "run.json").read_text())["total"] == info["total"]
    assert "SYNTHETIC SKY" in (out / "report.html").read_text()
    # headline numbers recomputed independently from weekly.csv
    w = pd.read_csv(out / "weekly.csv")
    full = w[w["complete"]]
    assert info["total"] == pytest.approx(w["total"].sum())
    assert info["weekly_min"] == pytest.approx(full["total"].min())
    assert info["weekly_max"] == pytest.approx(full["total"].max())
    assert info["weekly_mean"] == pytest.approx(full["total"].mean())
    assert info["weeks_below_one"] == int((full["total"] < 1).sum())
    np.testing.assert_allclose(w["galactic"] + w["extragalactic"], w["total"])
    assert info["total"] > 0 and info["rho_deg"] == 0.0
    assert info["strategy"]["name"] == "ecliptic"


def test_second_run_reuses_catalogue_and_model(first_run, monkeypatch):
    root, info = first_run
    monkeypatch.setenv("POINTCAL_CACHE_DIR", str(root / "cache"))  # the cached model
    cat = root / "catalogs" / "calibrators.parquet"
    mtime = cat.stat().st_mtime_ns
    again = run.run_main(
        root / "again", sky="auto", quick=True, catalog_dir=root / "catalogs", n_rows=N_ROWS
    )
    assert again["catalog"]["reused"] is True and "reusing" in again["catalog"]["reason"]
    assert cat.stat().st_mtime_ns == mtime
    assert again["usability"]["settings_hash"] == info["usability"]["settings_hash"]
    # the model the run planned with was simulated by this code
    assert again["usability"]["code_version"] == info["usability"]["code_version"]
    assert info["usability"]["code_version"] == sim_code_version()
    assert again["total"] == pytest.approx(info["total"], rel=1e-12)


def test_cli_run_prints_report_and_synthetic_label(first_run, monkeypatch, capsys):
    from planner.cli import main

    root, info = first_run
    monkeypatch.setenv("POINTCAL_CACHE_DIR", str(root / "cache"))
    rc = main(
        [
            "run",
            "--sky",
            "synthetic",
            "--quick",
            "--out",
            str(root / "cli"),
            "--catalog-dir",
            str(root / "catalogs"),
            "--n-rows",
            str(N_ROWS),
        ]
    )
    out = capsys.readouterr().out
    assert rc == 0
    assert "SYNTHETIC SKY" in out
    assert f"report: {root / 'cli' / 'ecliptic' / 'report.html'}" in " ".join(out.split())
    assert f"{info['weekly_min']:.2f}" in out and "weeks below one" in out
    assert f"extragalactic: total {info['extragalactic']['total']:.1f}" in out
    rc = main(
        [
            "run",
            "--sky",
            "synthetic",
            "--quick",
            "--json",
            "--out",
            str(root / "cli"),
            "--catalog-dir",
            str(root / "catalogs"),
            "--n-rows",
            str(N_ROWS),
        ]
    )
    doc = json.loads(capsys.readouterr().out)
    assert rc == 0 and doc["synthetic"] is True and doc["total"] == pytest.approx(info["total"])


def test_catalogue_match_rules(first_run, tmp_path):
    root, _ = first_run
    cat = root / "catalogs" / "calibrators.parquet"
    assert run._catalog_matches(cat, "auto", N_ROWS)[0] is True
    assert run._catalog_matches(cat, "synthetic", N_ROWS)[0] is True
    ok, why = run._catalog_matches(cat, "synthetic")  # the full sky asked: rebuild
    assert ok is False and "full synthetic sky" in why
    ok, why = run._catalog_matches(cat, "iras")
    assert ok is False and "synthetic" in why
    assert run._catalog_matches(tmp_path / "none.parquet", "auto")[0] is False
    plain = tmp_path / "plain.parquet"
    pd.DataFrame({"name": ["a"]}).to_parquet(plain)
    ok, why = run._catalog_matches(plain, "auto")
    assert ok is False and "provenance" in why
    # a catalogue whose galaxies were predicted with another model than the default is
    # rebuilt
    import pyarrow.parquet as pq

    from catalog.build import DEFAULT_SED, SED_MODELS

    table = pq.read_table(cat)
    meta = dict(table.schema.metadata)
    prov = json.loads(meta[b"pointcal"])
    assert prov["sed"]["galaxies"]["model"] == DEFAULT_SED
    other = next(m for m in SED_MODELS if m != DEFAULT_SED)
    prov["sed"]["galaxies"]["model"] = other
    meta[b"pointcal"] = json.dumps(prov).encode()
    old = tmp_path / f"{other}.parquet"
    pq.write_table(table.replace_schema_metadata(meta), old)
    ok, why = run._catalog_matches(old, "auto", N_ROWS)
    assert ok is False and f"{other}-model galaxy fluxes" in why


def test_bad_sky(tmp_path, capsys):
    from planner.cli import main

    with pytest.raises(InputError, match="--sky"):
        run.run_main(tmp_path, sky="moon", catalog_dir=tmp_path / "c")
    rc = main(["run", "--sky", "moon", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc != 0 and "--sky" in err and "moon" in err


def test_cli_run_builds_into_a_new_catalogue_folder(first_run, monkeypatch, capsys, tmp_path):
    """The run reads back the catalogue it builds: that folder is locked, not deferred."""
    from planner.cli import main

    root, info = first_run
    monkeypatch.setenv("POINTCAL_CACHE_DIR", str(root / "cache"))
    cats = tmp_path / "fresh" / "catalogs"
    argv = ["run", "--sky", "synthetic", "--quick", "--json", "--out", str(tmp_path / "rep"),
            "--catalog-dir", str(cats), "--n-rows", str(N_ROWS)]  # fmt: skip
    assert main(argv) == 0, capsys.readouterr().err
    doc = json.loads(capsys.readouterr().out)
    assert doc["total"] == pytest.approx(info["total"])  # same sky, same plan
    assert (cats / "calibrators.parquet").is_file()
    assert not [p for p in (tmp_path / "rep").rglob(".*")]  # no staging leftovers


def test_run_warns_when_its_scans_are_wider_than_the_model_simulated(first_run, tmp_path):
    # an instrument whose step_arcmin is a fifth of the hourly ring's 2.46': its model's
    # widest simulated gap is ~0.8', so the plan's P_use is extrapolated; run said nothing
    root, _ = first_run
    text = Path(run.__file__).parent / "presets" / "instruments" / "planck-hfi-857.toml"
    toml = tmp_path / "fine-step.toml"
    toml.write_text(text.read_text().replace("step_arcmin = 2.5", "step_arcmin = 0.5"))
    assert "step_arcmin = 0.5" in toml.read_text()
    info = run.run_main(tmp_path / "reports", sky="synthetic", quick=True,
                        catalog_dir=root / "catalogs", instrument=str(toml), n_rows=N_ROWS)  # fmt: skip
    assert "scan gap wider than the usability model simulated" in (info["warning"] or "")
