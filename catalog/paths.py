"""Where pointcal finds the shared validation data and keeps its caches."""

from __future__ import annotations

import os
import re
from pathlib import Path

#: Repository root (the folder holding ``pyproject.toml``) for an editable install.
REPO_ROOT = Path(__file__).resolve().parent.parent


def shared_data_dir() -> Path | None:
    """Return the optional validation-data folder named by ``POINTCAL_SHARED_DATA``, or
    None when the variable is unset or names no folder.

    The data is read in place and never copied into the repository.  The tool looks
    nowhere else: where it is installed, or where it runs, says nothing about such a
    folder (the test suite and the developers' scripts point the variable at the
    checkout's neighbour themselves).
    """
    env = os.environ.get("POINTCAL_SHARED_DATA")
    if env and Path(env).is_dir():
        return Path(env)
    return None


def development_shared_data() -> Path | None:
    """The validation data beside a development checkout (``../shared/data``), or None:
    for the test suite, benchmarks and scripts only, never the tool itself."""
    p = REPO_ROOT.parent / "shared" / "data"
    return p if p.is_dir() else None


def shared_file(*parts: str) -> Path | None:
    """Path of a file under the shared data folder, or None when it is absent."""
    root = shared_data_dir()
    if root is None:
        return None
    p = root.joinpath(*parts)
    return p if p.exists() else None


def cache_dir() -> Path:
    """Folder for downloaded catalogues and cached usability models.

    ``POINTCAL_CACHE_DIR`` overrides it; the default is ``~/.cache/pointcal``.
    """
    from catalog.errors import InputError

    env = os.environ.get("POINTCAL_CACHE_DIR")
    if env is not None and env and not env.strip():
        raise InputError(
            f"POINTCAL_CACHE_DIR={env!r}: blank; expected a folder path (or unset it for "
            "~/.cache/pointcal)"
        )
    if not env and not os.environ.get("HOME", "x").strip():
        raise InputError(
            "HOME is empty, so there is no ~/.cache/pointcal; expected HOME set, or "
            "POINTCAL_CACHE_DIR naming the cache folder"
        )
    p = Path(env) if env else Path.home() / ".cache" / "pointcal"
    what = f"POINTCAL_CACHE_DIR={env}" if env else f"cache folder {p}"
    try:
        p.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise InputError(f"{what}: exists and is not a folder; expected a folder") from None
    except OSError as exc:
        raise InputError(
            f"{what}: cannot be created ({exc.strerror}); expected a writable folder"
        ) from None
    if not p.is_dir():
        raise InputError(f"{what}: exists and is not a folder; expected a folder")
    return p


_UNSAFE = re.compile(r"[^A-Za-z0-9._+=-]+")


def safe_name(name, default: str = "unnamed") -> str:
    """A file or folder name made from ``name`` (a strategy, a source) that cannot escape.

    Path separators, ``..``, leading dots, control and shell characters become ``_``; an
    absolute path becomes a plain name. The result is a single path component.

    Examples
    --------
    >>> safe_name("../escaped"), safe_name("/etc/passwd"), safe_name("my strategy")
    ('escaped', 'etc_passwd', 'my_strategy')
    """
    text = _UNSAFE.sub("_", str(name)).strip("._")
    text = re.sub(r"\.{2,}", ".", text)[:120]
    return text or default
