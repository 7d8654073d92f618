"""Classes the CLI needs before any command runs, in a module that imports nothing.

:class:`CacheNotWritten` belongs to :mod:`planner.usability` (and is imported from there),
but the CLI's root installs its handler before any command runs, and importing
:mod:`planner.usability` for it took numpy into ``pointcal --help`` (~0.2 s of CPU).
"""

from __future__ import annotations


class CacheNotWritten(UserWarning):
    """The usability model could not be put in the cache (the run goes on without)."""


# its public home: what reprs, pickles and -W filters name
CacheNotWritten.__module__ = "planner.usability"
