"""Shared fixtures: isolated caches, and the validation data in ../shared/data."""

from __future__ import annotations

import os

import pytest

from catalog.paths import development_shared_data, shared_data_dir


def pytest_configure(config):  # noqa: ARG001 - pytest's hook signature
    # the tool reads validation data only where POINTCAL_SHARED_DATA says; the suite of a
    # development checkout points it at the data beside the checkout
    if not os.environ.get("POINTCAL_SHARED_DATA"):
        dev = development_shared_data()
        if dev is not None:
            os.environ["POINTCAL_SHARED_DATA"] = str(dev)


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path_factory, monkeypatch):
    # Tests never read or write the user's real cache (downloads, usability models).
    monkeypatch.setenv("POINTCAL_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))
    monkeypatch.setenv("MPLBACKEND", "Agg")


@pytest.fixture(scope="session")
def shared_data():
    """The shared validation-data folder; skips the test with the reason when absent."""
    root = shared_data_dir()
    if root is None:
        pytest.skip("validation data not found (set POINTCAL_SHARED_DATA to the folder holding it)")
    return root
