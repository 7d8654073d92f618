"""The distribution holds exactly the two packages and every run-time data file."""

from __future__ import annotations

import tomllib
from importlib.metadata import distribution
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def test_installed_top_level_is_catalog_and_planner():
    names = sorted(distribution("pointcal").read_text("top_level.txt").split())
    assert names == ["catalog", "planner"]


def test_every_data_file_is_package_data():
    # A data file the globs miss would be absent from the wheel (and only a user would
    # notice): each non-Python file inside a package folder must match a pattern.
    cfg = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    globs = cfg["package-data"]
    for pkg in ("catalog", "planner"):
        root = REPO / pkg
        shipped = {p for pat in globs.get(pkg, []) for p in root.glob(pat) if p.is_file()}
        data = {
            p
            for p in root.rglob("*")
            if p.is_file() and p.suffix not in (".py", ".pyc") and "__pycache__" not in p.parts
        }
        assert data - shipped == set(), f"{pkg}: not package data: {sorted(data - shipped)}"
    assert (REPO / "catalog" / "data" / "bandpasses" / "SOURCE.md") in {
        p for pat in globs["catalog"] for p in (REPO / "catalog").glob(pat)
    }


def test_the_tool_reads_validation_data_only_where_the_variable_says(tmp_path, monkeypatch):
    # it looked beside the checkout and beside the current folder (../shared/data) too:
    # run-time code that knew the development machine's layout
    from catalog import paths

    (tmp_path / "work" / "shared" / "data").mkdir(parents=True)
    (tmp_path / "work" / "run").mkdir()
    monkeypatch.chdir(tmp_path / "work" / "run")  # ../shared/data exists here
    monkeypatch.delenv("POINTCAL_SHARED_DATA", raising=False)
    assert paths.shared_data_dir() is None
    monkeypatch.setenv("POINTCAL_SHARED_DATA", str(tmp_path / "work" / "shared" / "data"))
    assert paths.shared_data_dir() == tmp_path / "work" / "shared" / "data"
    monkeypatch.setenv("POINTCAL_SHARED_DATA", str(tmp_path / "nowhere"))
    assert paths.shared_data_dir() is None
