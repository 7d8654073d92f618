"""Shared pieces of the CLI: consoles, JSON output, progress bars, list parsing.

No numpy here (its few numbers are scalars, for :mod:`math`): every command module, and
so `pointcal --help`, imports this one.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from decimal import Decimal

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from catalog.errors import InputError, UsageError
from catalog.jsonutil import dumps_json

#: Human-facing messages go to stderr so that ``--json`` output on stdout stays clean.
err_console = Console(stderr=True)
out_console = Console()


def print_json(obj) -> None:
    """Print ``obj`` as JSON on stdout (nothing else goes to stdout in ``--json`` mode)."""
    print(dumps_json(obj))


@contextlib.contextmanager
def progress(enabled: bool = True) -> Iterator[Progress]:
    """A rich progress display on stderr (transient; disabled when not a terminal).

    Redrawn 4 times a second, not rich's default 10: each redraw costs ~1-3 ms of this
    process's CPU (~33 ms per second at 10 Hz on a loaded machine, ~14 at 4 Hz), taken
    from the work it reports on (a sweep's client shares the cores with its workers).
    """
    p = Progress(
        TextColumn("[progress.description]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=err_console,
        transient=True,
        refresh_per_second=4,
        disable=not enabled or not err_console.is_terminal,
    )
    with p:
        yield p


#: Largest list an option may expand to (a range with a tiny step is a typo, not a plan).
MAX_LIST_VALUES = 10_000


def parse_float_list(text: str, name: str) -> list[float]:
    """Parse ``"1,2,3"`` or an inclusive range ``"a:b:step"`` (or a mix, comma-separated).

    Raises
    ------
    InputError
        Naming the option ``name`` when an item is not a number or a range is malformed.
    """
    values: list[float] = []
    too_many = 0
    for item in str(text).split(","):
        item = item.strip()
        if not item:
            continue
        try:
            if ":" in item:
                parts = [float(x) for x in item.split(":")]
                if len(parts) != 3 or parts[2] <= 0 or parts[1] < parts[0]:
                    raise ValueError
                a, b, step = parts
                if not all(math.isfinite(x) for x in parts):
                    raise ValueError
                span = (b - a) / step  # (infinite for ends near the float limit)
                n = math.floor(span + 1e-9) + 1 if math.isfinite(span) else math.inf
                if n > MAX_LIST_VALUES:
                    too_many = n
                    raise ValueError
                # in decimal: 0:1:0.1 gives 0.3 as typed, not 0.30000000000000004 (the
                # value labels a sweep's rows and keys its part files)
                a_dec, step_dec = (Decimal(x.strip()) for x in item.split(":")[::2])
                values.extend(float(a_dec + i * step_dec) for i in range(n))
            else:
                values.append(float(item))
                if not math.isfinite(values[-1]):
                    raise ValueError
        except ValueError:
            if too_many:
                count = "too many" if too_many > 10**15 else f"{too_many:,}"
                raise UsageError(
                    f"{name}: {item!r} expands to {count} values; expected at most "
                    f"{MAX_LIST_VALUES:,} (use a coarser step)"
                ) from None
            raise UsageError(
                f"{name}: cannot read {item!r}; expected a number, a comma list, or an "
                "inclusive range a:b:step with b >= a and step > 0"
            ) from None
    if not values:
        raise UsageError(f"{name}: no values given")
    if len(values) > MAX_LIST_VALUES:
        raise UsageError(f"{name}: {len(values):,} values; expected at most {MAX_LIST_VALUES:,}")
    return values


def check_list(
    values: list[float],
    name: str,
    *,
    lo: float | None = None,
    hi: float | None = None,
    increasing: bool = False,
    unique: bool = False,
    lo_open: bool = False,
    hi_open: bool = False,
) -> list[float]:
    """Check a parsed list option: range ``[lo, hi]``, strictly increasing, unique.

    Raises
    ------
    UsageError
        Naming ``name``, the offending value and what was expected.
    """
    for v in values:
        check_number(v, name, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open)
    if increasing:
        for a, b in zip(values, values[1:], strict=False):
            if not b > a:
                raise UsageError(f"{name}: {a:g} then {b:g}; expected strictly increasing values")
    if unique:
        dupes = sorted({v for v in values if values.count(v) > 1})
        if dupes:
            raise UsageError(
                f"{name}: {', '.join(f'{d:g}' for d in dupes)} given more than once; "
                "expected each value once"
            )
    return values


def check_number(
    value,
    name: str,
    *,
    lo=None,
    hi=None,
    lo_open: bool = False,
    hi_open: bool = False,
    integer: bool = False,
):
    """Check one option value: finite, within ``[lo, hi]`` (an end excluded when open).

    The library's checker (:func:`planner.params.number`) under the option's name.

    Raises
    ------
    UsageError
        Naming the option, the value found and the range expected.
    """
    from planner import params

    try:
        params.number(
            value,
            name,
            lo=lo,
            hi=hi,
            lo_open=lo_open,
            hi_open=hi_open,
            integer=integer,
            optional=True,
        )
    except UsageError:
        raise
    except InputError as exc:
        raise UsageError(str(exc)) from None
    return value


@contextlib.contextmanager
def usage_errors() -> Iterator[None]:
    """An :class:`InputError` raised inside is a usage error: the library refused the value
    of an option (exit 2, as an option out of range)."""
    try:
        yield
    except UsageError:
        raise
    except InputError as exc:
        raise UsageError(str(exc)) from None


def check_choice(value: str | None, name: str, choices) -> str | None:
    """An option that takes one of a few words (None: the option was not given).

    Raises
    ------
    UsageError
        Naming the option, the value found and the words expected.
    """
    if value is not None and value not in choices:
        raise UsageError(f"{name}: got {value!r}; expected one of {', '.join(choices)}")
    return value


def check_seed(seed: int | None, name: str = "--seed") -> int | None:
    """A random seed must be a non-negative integer below 2**63 (numpy's range):
    :func:`planner.params.seed` under the option's name."""
    from planner import params

    if seed is not None:
        try:
            params.seed(seed, name)
        except InputError as exc:
            raise UsageError(str(exc)) from None
    return seed


def announce_model_build(
    instrument, settings=None, *, rho_deg=None, requirement_arcmin=None
) -> bool:
    """Say on stderr when no current usability model is cached and one will be simulated now.

    Returns True when a build is announced.  The simulation takes minutes; without this
    line a command would sit silent while it runs (the progress bar only shows on a
    terminal).  ``rho_deg`` / ``requirement_arcmin``: the values the command will query,
    which may widen the model's grid (another cache file, see
    :func:`planner.usability.covering_settings`).
    """
    from planner import usability
    from planner.channels import channel_label

    try:
        if rho_deg is not None or requirement_arcmin is not None:
            settings = usability.covering_settings(
                settings, rho_deg=rho_deg, requirement_arcmin=requirement_arcmin
            )
        path = usability.model_path(instrument, settings)
        # the file's stamp only: the loader that follows reads the whole model once
        if usability.has_current_model(instrument, settings):
            return False
    except Exception:  # noqa: BLE001 - a notice must never stop a command
        return False
    err_console.print(
        f"building the usability model for {instrument.name} ({channel_label(instrument)}): "
        f"a simulation of about half a minute on first use, cached in {path} for later runs",
        highlight=False,
        soft_wrap=True,
        emoji=False,
        markup=False,
    )
    return True


def load_model_announced(
    instrument, path=None, *, settings=None, progress=None, rho_deg=None, requirement_arcmin=None
):
    """:func:`planner.usability.load_model`, announcing a build (:func:`announce_model_build`).

    The rolls and requirements the command will query go to the loader, which extends a
    cached model to cover them and refuses a model file that does not.
    """
    from planner import usability

    cover = {"rho_deg": rho_deg, "requirement_arcmin": requirement_arcmin}
    if path is None:
        announce_model_build(instrument, settings, **cover)
    return usability.load_model(instrument, path, settings, progress=progress, **cover)
