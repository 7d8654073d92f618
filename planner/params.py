"""Checks of the plain parameters of the public functions (numbers, lists, seeds).

One checker per kind of value, shared by the library and the CLI: a library function
refuses a bad value naming its Python parameter (``rho_deg``), and a CLI command passes
the option's name (``--rho``) to the same checker (``planner.cli._common``), so the two
always accept the same values.

Conventions:

- A number parameter takes a plain number (int, float, numpy scalar or 0-d array) or an
  astropy Quantity in a compatible unit (converted with :func:`catalog.quantities.value_in`).
  A list or array, even of one value, is refused: a scalar parameter plans one value, and
  a one-element list is as often a slip for a list function as a deliberate scalar.
  Booleans and strings are refused (``"1"`` is a string, not a number).
- A list parameter takes a sequence, a numpy array or a Quantity array; a single number
  is read as a list of one (as :func:`catalog.quantities.values_in`); a string is refused.
- A seed is an ``int`` (or numpy integer) in ``[0, 2**63)``, numpy's range.

Every refusal is an :class:`catalog.errors.InputError` of one line naming the parameter,
the value found and what was expected.
"""

from __future__ import annotations

import numbers

import numpy as np

from catalog.errors import InputError
from catalog.quantities import value_in, values_in

#: Seeds are below this (numpy's ``SeedSequence`` takes any non-negative int, the CLI and
#: the provenance files store an int64).
SEED_LIMIT = 2**63


def _range_text(lo, hi, lo_open: bool, hi_open: bool) -> str:
    return (
        ("(" if lo_open else "[")
        + ("-inf" if lo is None else f"{lo:g}")
        + ", "
        + ("inf)" if hi is None else f"{hi:g}" + (")" if hi_open else "]"))
    )


def _shown(value) -> str:
    """A value as an error message shows it (a long array cut short)."""
    if isinstance(value, np.ndarray) and value.size > 6:
        return f"array of shape {value.shape}"
    if isinstance(value, list | tuple) and len(value) > 6:
        return f"{type(value).__name__} of {len(value)} values"
    return repr(value)


def number(
    value,
    name: str,
    *,
    unit: str | None = None,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
    integer: bool = False,
    optional: bool = False,
    expected: str | None = None,
) -> float | None:
    """One number, finite and within ``[lo, hi]`` (an end excluded when open).

    Parameters
    ----------
    value : number, numpy scalar, 0-d array or astropy Quantity
        The value given.
    name : str
        The parameter (or CLI option) named in the error message.
    unit : str, optional
        The unit the parameter's name gives (``"deg"`` for ``rho_deg``): a Quantity is
        converted to it; without one, only a dimensionless Quantity is accepted.
    lo, hi, lo_open, hi_open
        The accepted range.
    integer : bool
        The value must be a whole number (returned as a float all the same).
    optional : bool
        None is accepted (and returned).
    expected : str, optional
        What the message says was expected (default: "a number in [lo, hi]").

    Returns
    -------
    float or None

    Raises
    ------
    InputError
        ``<name>: got <value>; expected ...``.

    Examples
    --------
    >>> number(2, "rho_deg", unit="deg", lo=-90, hi=90)
    2.0
    >>> number([2.0], "rho_deg")
    Traceback (most recent call last):
    ...
    catalog.errors.InputError: rho_deg: got [2.0] (a list); expected a single number
    """
    kind = "an integer" if integer else "a number"
    ranged = (
        f" in {_range_text(lo, hi, lo_open, hi_open)}" if lo is not None or hi is not None else ""
    )
    want = expected or f"{kind}{ranged}"
    if value is None:
        if optional:
            return None
        raise InputError(f"{name}: got None; expected {want}")
    v = value
    if hasattr(v, "unit") and hasattr(v, "to_value"):
        v = value_in(v, unit if unit is not None else "", name)
    if isinstance(v, bool | np.bool_) or isinstance(v, str | bytes):
        raise InputError(f"{name}: got {value!r}; expected {want}")
    if isinstance(v, np.ndarray) and v.ndim == 0:
        v = v[()]
    if isinstance(v, list | tuple | np.ndarray):
        what = "an array" if isinstance(v, np.ndarray) else f"a {type(v).__name__}"
        one = f"a single number ({want})" if expected or ranged else "a single number"
        raise InputError(f"{name}: got {_shown(value)} ({what}); expected {one}")
    if not isinstance(v, numbers.Real) or isinstance(v, bool | np.bool_):
        raise InputError(f"{name}: got {_shown(value)} ({type(value).__name__}); expected {want}")
    try:
        x = float(v)
    except OverflowError:  # (an int beyond the float range)
        raise InputError(f"{name}: got a {len(str(v))}-digit number; expected {want}") from None
    bad = not np.isfinite(x)
    bad = bad or (lo is not None and (x <= lo if lo_open else x < lo))
    bad = bad or (hi is not None and (x >= hi if hi_open else x > hi))
    bad = bad or (integer and x != np.floor(x))
    if bad:
        raise InputError(f"{name}: got {value!r}; expected {want}")
    return x


def number_list(
    values,
    name: str,
    *,
    unit: str | None = None,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
    what: str = "value",
) -> list[float]:
    """A non-empty list of numbers, each as :func:`number` checks it.

    ``values`` is a sequence, a numpy array or a Quantity (array or scalar); a single
    number is a list of one.  ``what`` names one item in the message for an empty list
    (``"roll angle"``).

    Raises
    ------
    InputError
        Naming ``name``: not a list of numbers, empty, or an item out of range (the item's
        position is given).

    Examples
    --------
    >>> import astropy.units as u
    >>> number_list([30, 60] * u.arcmin, "rho_deg_list", unit="deg")
    [0.5, 1.0]
    >>> number_list(0.0, "rho_deg_list")
    [0.0]
    """
    unit_text = f" in {unit}" if unit else ""
    if values is None or isinstance(values, str | bytes | dict):
        raise InputError(
            f"{name}: got {_shown(values)}; expected a list of numbers{unit_text} (or an "
            "array or astropy Quantity)"
        )
    if isinstance(values, np.ndarray) and values.ndim > 1:
        raise InputError(f"{name}: got an array of shape {values.shape}; expected a flat list")
    items = values_in(values, unit if unit is not None else "", name)
    if isinstance(items, np.ndarray):
        items = list(items)
    if len(items) == 0:
        raise InputError(f"{name}: no {what} given; expected at least one value{unit_text}")
    out = []
    for i, v in enumerate(items):
        try:
            out.append(number(v, name, unit=unit, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open))
        except InputError as exc:
            raise InputError(f"{exc} (item {i} of {len(items)})") from None
    return out


def mission_days(value, name: str = "mission_days") -> float:
    """A mission length: a positive number of days (a time Quantity converted)."""
    return number(value, name, unit="day", lo=0, lo_open=True, expected="a positive number of days")


def seed(value, name: str = "seed") -> int:
    """A random seed: an int (or numpy integer) in ``[0, 2**63)``.

    Raises
    ------
    InputError
        ``<name>: got <value>; expected a non-negative integer below 2**63``.

    Examples
    --------
    >>> seed(np.int64(7))
    7
    """
    ok = isinstance(value, numbers.Integral) and not isinstance(value, bool | np.bool_)
    if not ok or not 0 <= int(value) < SEED_LIMIT:
        raise InputError(f"{name}: got {value!r}; expected a non-negative integer below 2**63")
    return int(value)


__all__ = ["SEED_LIMIT", "mission_days", "number", "number_list", "seed"]
