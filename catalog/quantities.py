"""Astropy Quantities at the public edge: converted to the unit a parameter's name gives.

pointcal's parameters carry their unit in their name (``rho_deg``, ``requirement_arcmin``,
``mission_days``). A user may pass a plain number in that unit, or an astropy Quantity of
any compatible unit, which is converted here; a Quantity of an incompatible unit is
refused naming the parameter. Plain numbers and arrays pass through unchanged.

Examples
--------
>>> import astropy.units as u
>>> value_in(60 * u.arcmin, "deg", "rho_deg")
1.0
>>> value_in(2.5, "deg", "rho_deg")
2.5
"""

from __future__ import annotations

from catalog.errors import InputError


def value_in(x, unit: str, name: str):
    """``x`` in ``unit``: a Quantity converted (a float for a scalar, else an array).

    Raises
    ------
    InputError
        ``x`` is a Quantity whose unit cannot be converted to ``unit``.
    """
    if (
        getattr(x, "unit", None) is not None
        and hasattr(x, "quantity")
        and not hasattr(x, "to_value")
    ):
        x = x.quantity  # an astropy table Column with a unit: its values in that unit
    if x is None or not (hasattr(x, "unit") and hasattr(x, "to_value")):
        return x
    import astropy.units as u

    try:
        v = x.to_value(u.Unit(unit))
    except u.UnitConversionError:
        raise InputError(
            f"{name}: got {x!r}; expected a quantity convertible to {unit} (or a plain number "
            f"in {unit})"
        ) from None
    return float(v) if getattr(v, "ndim", 0) == 0 else v


def values_in(xs, unit: str, name: str):
    """A list of values (each possibly a Quantity), or one Quantity array, in ``unit``."""
    if xs is None:
        return xs
    if hasattr(xs, "unit") and hasattr(xs, "to_value"):
        v = value_in(xs, unit, name)
        return [v] if isinstance(v, float) else list(v)
    try:
        return [value_in(x, unit, name) for x in xs]
    except TypeError:  # a scalar where a list is expected
        return [value_in(xs, unit, name)]


__all__ = ["value_in", "values_in"]
