"""The ``pointcal`` command: thin wrappers over library functions.

Each sub-module owns one command group and exposes ``register(root)``. Every failure ends
here as one line on stderr and a documented exit code (:data:`catalog.errors.EXIT_CODES`);
``--debug`` or ``POINTCAL_DEBUG=1`` shows the traceback as well.
"""

from __future__ import annotations

import contextlib
import errno
import os
import signal
import sys
import traceback

import typer

from catalog.errors import (
    EXIT_CODES,
    EXIT_INPUT,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OUTPUT,
    EXIT_RESOURCE,
    EXIT_TERMINATED,
    EXIT_USAGE,
    Interrupted,
    PointcalError,
)
from planner.cli import _help

_EXIT_HELP = "\b\nExit codes:\n" + "\n".join(f"  {k:>3}  {v}" for k, v in EXIT_CODES.items())

app = typer.Typer(
    name="pointcal",
    help="Plan the pointing calibration of a spinning sky survey from IRAS point sources.\n\n"
    "Errors are one line on stderr; --debug (or POINTCAL_DEBUG=1) adds the traceback.\n\n"
    + _EXIT_HELP,
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

#: Set by ``--debug`` (or ``POINTCAL_DEBUG=1``): print tracebacks of failures.
_DEBUG = {"on": False}


def _version(value: bool) -> None:
    if value:
        from importlib.metadata import version

        typer.echo(f"pointcal {version('pointcal')}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version."
    ),
    debug: bool = typer.Option(
        False, "--debug", help="Show the Python traceback of a failure (or POINTCAL_DEBUG=1)."
    ),
    max_memory_gb: float = typer.Option(
        None,
        "--max-memory-gb",
        help="Memory budget of a run (GB; or POINTCAL_MAX_MEMORY_GB). Runs estimated to "
        "need more are refused before they start. Default: half the machine's memory.",
    ),
) -> None:
    """Plan the pointing calibration of a spinning sky survey from IRAS point sources."""
    if debug:
        _DEBUG["on"] = True
    if max_memory_gb is not None:
        from catalog.resources import memory_budget_bytes

        memory_budget_bytes(max_memory_gb)  # a bad value is a usage error here
        os.environ["POINTCAL_MAX_MEMORY_GB"] = repr(float(max_memory_gb))


def _register_all() -> None:
    from planner.cli import (
        catalog_cmd,
        instrument_cmd,
        plan_cmd,
        reproduce_cmd,
        requirements_cmd,
        run_cmd,
        simulate_cmd,
    )

    for mod in (
        catalog_cmd,
        instrument_cmd,
        requirements_cmd,
        simulate_cmd,
        plan_cmd,
        run_cmd,
        reproduce_cmd,
    ):
        mod.register(app)
    _one_line_short_helps(app)


def _one_line_short_helps(typer_app: typer.Typer) -> None:
    """Each command's line in a command list: the first paragraph of its docstring on one
    line (the list kept the docstring's own line breaks: "HFI channel (Knox's" / "formula")."""
    import inspect

    for info in typer_app.registered_commands:
        doc = info.help or inspect.getdoc(info.callback) or ""
        if info.short_help is None and doc:
            info.short_help = " ".join(doc.split("\n\n", 1)[0].split())
    for group in typer_app.registered_groups:
        _one_line_short_helps(group.typer_instance)


_register_all()
_help.flags_without_placeholder()


def _debug_on() -> bool:
    env = os.environ.get("POINTCAL_DEBUG", "").strip().lower()
    return _DEBUG["on"] or env not in ("", "0", "false", "no", "off")


def _say(text: str) -> None:
    from rich.markup import escape

    from planner.cli._common import err_console

    # One line: a message that spans lines (a wrapped library error) is joined.
    line = " ".join(str(text).split())
    err_console.print(
        f"[bold red]error:[/] {escape(line)}", highlight=False, soft_wrap=True, emoji=False
    )


def _is_interrupt(exc: BaseException) -> bool:
    """Ctrl-C, however a library wrapped it (click's Abort, a Dask CancelledError...)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, KeyboardInterrupt):
            return True
        exc = exc.__cause__ or exc.__context__
    return False


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread: every Ctrl-C clean-up (output sets rolled back,
    workers stopped) runs for it too."""


_TERMINATED = {"on": False}


def _on_sigterm(signum, frame) -> None:  # noqa: ARG001 - the signal handler's signature
    _TERMINATED["on"] = True
    raise Terminated()


def _interrupted() -> int:
    if _TERMINATED["on"]:
        _say("terminated (SIGTERM); no partial output set was left")
        return EXIT_TERMINATED
    _say("interrupted (Ctrl-C); no partial output set was left")
    return EXIT_INTERRUPTED


def _fail(exc: BaseException) -> int:
    """Print one line for ``exc`` (and its traceback under --debug); return the exit code."""
    if _debug_on():
        traceback.print_exception(exc, file=sys.stderr)
    if isinstance(exc, PointcalError):
        _say(str(exc))
        if isinstance(exc, Interrupted) and _TERMINATED["on"]:
            # a command's own interruption message (a sweep's, with its --resume hint)
            # after SIGTERM: a batch system's time limit is not a user's Ctrl-C
            return EXIT_TERMINATED
        return int(exc.exit_code)
    if _is_interrupt(exc):
        return _interrupted()
    if isinstance(exc, MemoryError):
        _say(
            f"out of memory ({exc or 'allocation failed'}); reduce the run's size or raise "
            "--max-memory-gb only if the machine has the memory"
        )
        return EXIT_RESOURCE
    if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EROFS):
        where = f" writing {exc.filename}" if exc.filename else ""
        _say(f"cannot write output{where}: {exc.strerror}; the previous output set is untouched")
        return EXIT_OUTPUT
    if isinstance(exc, OSError) and exc.filename:
        # a file the run could not open (permissions, a folder where a file was expected)
        _say(f"{exc.filename}: {exc.strerror or exc}; expected a readable file or folder")
        return EXIT_INPUT
    hint = "" if _debug_on() else "; run with --debug (or POINTCAL_DEBUG=1) for the traceback"
    _say(f"internal error: {type(exc).__name__}: {exc}{hint}")
    return EXIT_INTERNAL


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``pointcal`` console script; returns the exit code."""
    _DEBUG["on"] = False
    saved_budget = os.environ.get("POINTCAL_MAX_MEMORY_GB")
    if argv is None:  # the console script: a SIGTERM cleans up as Ctrl-C does
        _TERMINATED["on"] = False
        signal.signal(signal.SIGTERM, _on_sigterm)
    import warnings

    try:
        with warnings.catch_warnings():
            # the library's own notes (a cache it could not write) as one plain line
            # (from the module that defines it: planner.usability would import numpy
            # before `--help` needs anything)
            from planner._light import CacheNotWritten

            # (shown as a note even under PYTHONWARNINGS=error: it is not a failure)
            warnings.simplefilter("always", CacheNotWritten)
            shown = warnings.showwarning

            def note(message, category, *args, **kw):
                if issubclass(category, CacheNotWritten):
                    from planner.cli._common import err_console

                    err_console.print(f"note: {message}", highlight=False, soft_wrap=True)
                else:
                    shown(message, category, *args, **kw)

            warnings.showwarning = note
            rc = _main(argv)
        if argv is None and rc in (EXIT_INTERRUPTED, EXIT_TERMINATED):
            # The console script after Ctrl-C: the output sets are already rolled back and
            # the line printed; skip the interpreter's exit handlers (a Dask cluster's
            # would wait for its workers for many seconds) and stop now.
            with contextlib.suppress(Exception):
                sys.stdout.flush()
                sys.stderr.flush()
            os._exit(rc)
        return rc
    finally:
        # --max-memory-gb lasts one command (main() is called many times in tests)
        if saved_budget is None:
            os.environ.pop("POINTCAL_MAX_MEMORY_GB", None)
        else:
            os.environ["POINTCAL_MAX_MEMORY_GB"] = saved_budget


#: Options that name a file or folder: an empty value (a script's unset variable) is
#: refused, not read as the current folder.
PATH_OPTIONS = ("--out", "--catalog-dir", "--plot-dir", "--plot", "--catalog", "--psc",
                "--pscz", "--usability", "--dustpedia", "--hatlas")  # fmt: skip


def _empty_path_option(argv: list[str]) -> str | None:
    """The first path option of ``argv`` given an empty value, else None."""
    for i, a in enumerate(argv):
        name, eq, value = a.partition("=")
        if name in PATH_OPTIONS and ((eq and not value.strip()) or (
            not eq and i + 1 < len(argv) and not argv[i + 1].strip()
        )):  # fmt: skip
            return name
    return None


def _main(argv: list[str] | None) -> int:
    empty = _empty_path_option(list(sys.argv[1:] if argv is None else argv))
    if empty is not None:
        folder = empty in ("--out", "--catalog-dir", "--plot-dir")
        hint = f"a folder (for this folder: {empty} .)" if folder else "a file path"
        _say(f"{empty}: empty value; expected {hint}")
        return EXIT_USAGE
    try:
        # In non-standalone mode typer returns the exit code (e.g. 130 for Ctrl-C).
        rc = app(args=argv, standalone_mode=False)
        if isinstance(rc, int):
            if rc == EXIT_INTERRUPTED:  # typer turned Ctrl-C into this code, silently
                return _interrupted()
            return rc
    except SystemExit as exc:  # typer/click exits (e.g. --help) pass through
        return int(exc.code or 0) if not isinstance(exc.code, str) else 1
    except KeyboardInterrupt as exc:
        return _fail(exc)
    except Exception as exc:
        # Usage errors: typer >= 0.29 bundles its own click, older typer uses click itself,
        # so recognise both by behaviour rather than by class.
        if not isinstance(exc, PointcalError):
            if hasattr(exc, "show") and isinstance(getattr(exc, "exit_code", None), int):
                # click's usage error, as one line with where to look for help
                ctx = getattr(exc, "ctx", None)
                where = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
                fmt = getattr(exc, "format_message", None)
                msg = str(fmt() if fmt else exc).strip()
                if msg:  # (empty: a group called bare, whose help was just shown)
                    _say(f"{msg}{where}")
                return exc.exit_code
            if type(exc).__name__ == "Abort" and not _is_interrupt(exc):
                return 1
        return _fail(exc)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
