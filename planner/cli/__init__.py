"""The ``pointcal`` command line: thin wrappers over library functions.

The root command, its error handling and ``main`` live in :mod:`planner.cli.root`; this
package file stays light (it imports nothing), so that the console script
(:mod:`planner.cli.entry`) can import the CLI inside its own Ctrl-C handler. ``main`` and
``app`` are looked up in :mod:`planner.cli.root` on first use.

Examples
--------
>>> from planner.cli import main  # doctest: +SKIP
>>> main(["--version"])  # doctest: +SKIP
"""

from __future__ import annotations

_ROOT_NAMES = ("app", "main")


def __getattr__(name: str):
    if name in _ROOT_NAMES:
        from planner.cli import root

        return getattr(root, name)
    raise AttributeError(f"module 'planner.cli' has no attribute {name!r}")


__all__ = ["app", "main"]
