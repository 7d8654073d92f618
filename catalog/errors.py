"""User-facing errors and the exit codes of the ``pointcal`` command.

Every error a user can cause (bad option, bad file, unreachable service, full disk, a run
too large for the machine) is raised as a :class:`PointcalError` subclass whose message is
one line naming the file / row (1-based) / column / parameter, what was found and what was
expected. The CLI prints that line and exits with the class's code; no traceback unless
``pointcal --debug`` (or ``POINTCAL_DEBUG=1``) asks for one.

Exit codes
----------
====  ===============================================================================
0     success
1     unexpected internal error (a bug: please report it with ``--debug`` output)
2     usage: unknown option, or an option value out of range (:class:`UsageError`)
3     service: a remote service (VizieR, a Dask scheduler) is unreachable
4     input: a file, table, row, column, TOML key or environment variable is bad
5     output: the output folder cannot be written, is locked by another run, disk full
6     resource: the run would need more memory than the budget (``--max-memory-gb``)
130   interrupted (Ctrl-C)
====  ===============================================================================
"""

from __future__ import annotations

#: Exit code -> meaning, as documented in ``pointcal --help`` and docs/errors.md.
EXIT_CODES: dict[int, str] = {
    0: "success",
    1: "unexpected internal error (a bug; rerun with --debug and report it)",
    2: "usage: unknown option or an option value out of range",
    3: "service: a remote service (VizieR, a Dask scheduler) is unreachable",
    4: "input: a bad file, table row/column, TOML key or environment variable",
    5: "output: --out cannot be written, is in use by another run, or disk full",
    6: "resource: the run would exceed the memory budget (--max-memory-gb)",
    130: "interrupted (Ctrl-C)",
    143: "terminated (SIGTERM, e.g. a batch system's time limit)",
}
EXIT_INTERNAL = 1
EXIT_USAGE = 2
EXIT_SERVICE = 3
EXIT_INPUT = 4
EXIT_OUTPUT = 5
EXIT_RESOURCE = 6
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143


class PointcalError(Exception):
    """Base class of errors meant for the user (one clear line, no traceback)."""

    exit_code = EXIT_INPUT


class InputError(PointcalError, ValueError):
    """A file, table, row, column or parameter is not what was expected."""

    exit_code = EXIT_INPUT


class UsageError(InputError):
    """A command-line option has a value outside what the command accepts."""

    exit_code = EXIT_USAGE


class ServiceError(PointcalError):
    """A remote service (VizieR, a Dask scheduler) is unreachable or answered badly."""

    exit_code = EXIT_SERVICE


class OutputError(PointcalError):
    """An output location cannot be written (or is in use by another run)."""

    exit_code = EXIT_OUTPUT


class ResourceError(PointcalError):
    """A run would need more memory (or time) than the budget allows."""

    exit_code = EXIT_RESOURCE


class Interrupted(PointcalError):
    """The user interrupted the run (Ctrl-C); the message says what was kept."""

    exit_code = EXIT_INTERRUPTED
