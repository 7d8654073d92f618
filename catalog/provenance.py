"""Which pointcal made an output: the version and, from a git checkout, the commit.

Every output's provenance (the catalogue's metadata, ``provenance.json`` of a weekly plan,
the simulation's and the sweep's, ``run.json``) carries :func:`version_info`, so a result
can be matched to a release (and, in development, to a commit).
"""

from __future__ import annotations

import os
import subprocess
from functools import lru_cache
from pathlib import Path

#: Folder holding the ``catalog`` and ``planner`` packages: a checkout for an editable
#: install, ``site-packages`` for a wheel.
_ROOT = Path(__file__).resolve().parent.parent


def pointcal_version() -> str:
    """The installed distribution's version, or ``"unknown"`` when it is not installed."""
    try:
        from importlib.metadata import PackageNotFoundError, version

        return version("pointcal")
    except PackageNotFoundError:
        return "unknown"


@lru_cache(maxsize=1)
def git_commit() -> str | None:
    """The commit of the checkout the packages are imported from, or None.

    Only a source checkout (a ``.git`` entry beside ``pyproject.toml`` above the packages)
    has one; an installed wheel gives None. A dirty tree gets ``"+dirty"`` appended.
    """
    if not ((_ROOT / ".git").exists() and (_ROOT / "pyproject.toml").is_file()):
        return None
    try:
        head = subprocess.run(
            ["git", "-C", str(_ROOT), "rev-parse", "HEAD"],
            capture_output=True, text=True, timeout=10, check=True,
        ).stdout.strip()  # fmt: skip
        dirty = subprocess.run(
            ["git", "-C", str(_ROOT), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True, text=True, timeout=10, check=True,
            # (status refreshes the index under a lock: a commit at that moment would fail)
            env={**os.environ, "GIT_OPTIONAL_LOCKS": "0"},
        ).stdout.strip()  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return None  # no git executable, or not a repository after all
    if len(head) != 40:
        return None
    return head + ("+dirty" if dirty else "")


def version_info() -> dict[str, str | None]:
    """``{"pointcal_version": ..., "git_commit": ...}`` for an output's provenance.

    Examples
    --------
    >>> sorted(version_info())
    ['git_commit', 'pointcal_version']
    """
    return {"pointcal_version": pointcal_version(), "git_commit": git_commit()}


def galaxy_sed_model(attrs) -> str | None:
    """The galaxy SED model a catalogue was built with, from its ``attrs`` (or provenance).

    ``"calibrated"`` or ``"paper"`` for a catalogue pointcal built (its
    ``provenance["sed"]["galaxies"]["model"]``); None when the table does not say (a
    user's own file).

    Examples
    --------
    >>> galaxy_sed_model({"provenance": {"sed": {"galaxies": {"model": "paper"}}}})
    'paper'
    >>> galaxy_sed_model({}) is None
    True
    """
    prov = attrs.get("provenance", attrs) if hasattr(attrs, "get") else {}
    sed = prov.get("sed") if hasattr(prov, "get") else None
    if isinstance(sed, dict):
        model = (sed.get("galaxies") or {}).get("model")
        return None if model is None else str(model)
    return None
