"""Strategy identity for sweeps: parameters, file-safe keys, the sinusoidal grid.

A strategy's key names its part file and its rows in every sweep table; strategies whose
crossings are the same (a sinusoidal strategy of amplitude 0 is the ecliptic whatever its
``n`` and ``phi``) share a canonical key and are computed once.
"""

from __future__ import annotations

import re
from collections.abc import Iterable

import numpy as np

_KEY_SAFE = re.compile(r"[^A-Za-z0-9._-]+")


def _num(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v)).lower()
    if isinstance(v, (int, float, np.integer, np.floating)):
        # short where that is exact, every digit otherwise: a key names one strategy
        # (six digits made phase 123.4561 and 123.4564 one key, and --resume reused one
        # for the other)
        x = float(v)
        short = f"{x:g}"
        return short if float(short) == x and "e+" not in short else repr(x)
    return str(v)


def strategy_params(strategy) -> dict:
    """Plain parameter dict of a strategy (``params`` attribute), minus the ``force`` flag."""
    params = dict(getattr(strategy, "params", {}) or {})
    params.pop("force", None)
    return params


def strategy_name(strategy) -> str:
    """The strategy's ``name`` (class name when it has none)."""
    return str(getattr(strategy, "name", type(strategy).__name__))


#: Parameters always named in a strategy's key, even at their default value.
_KEY_ALWAYS = {"sinusoidal": ("amplitude_deg", "periods", "phase_deg")}


def strategy_key(strategy) -> str:
    """A file-name-safe, unique, readable key of a strategy and its parameters.

    Parameters equal to the class default (``PARAMS``) are left out of the key, except the
    defining ones of the sinusoidal family (``amplitude_deg, periods, phase_deg``).

    Examples
    --------
    >>> class S:
    ...     name = "sinusoidal"
    ...     params = {"amplitude_deg": 2.5, "periods": 1, "phase_deg": 30.0, "ring_hours": 1.0}
    ...     PARAMS = {"ring_hours": 1.0}
    >>> strategy_key(S())
    'sinusoidal__amplitude_deg-2.5__periods-1__phase_deg-30'
    """
    return _key(strategy, strategy_params(strategy))


def _key(strategy, params: dict) -> str:
    name = strategy_name(strategy)
    defaults = dict(getattr(type(strategy), "PARAMS", {}) or {})
    always = _KEY_ALWAYS.get(name, ())
    parts = [name]
    for k, v in sorted(params.items()):
        if k not in always and k in defaults and _num(defaults[k]) == _num(v):
            continue
        parts.append(f"{k}-{_num(v)}")
    sha = (getattr(strategy, "source", None) or {}).get("sha256")
    if sha:
        # a user's code is part of the strategy: --resume must not reuse a part computed
        # before the file was edited, and two files of one class name are two strategies
        parts.append(f"code-{str(sha)[:12]}")
    return _KEY_SAFE.sub("_", "__".join(parts))


def canonical_key(strategy) -> str:
    """Key of the strategy whose crossings equal this one's.

    A sinusoidal strategy with ``A = 0`` is the ecliptic baseline whatever its ``n`` and
    ``phi``, so all of them share the crossings of ``A = 0, n = 1, phi = 0``: a grid with
    ``A = 0`` computes them once (and still writes one row per grid point).

    Examples
    --------
    >>> from planner.scanning import Sinusoidal
    >>> canonical_key(Sinusoidal(0, 4, 30)) == canonical_key(Sinusoidal(0, 1, 0))
    True
    """
    params = strategy_params(strategy)
    if strategy_name(strategy) == "sinusoidal" and float(params.get("amplitude_deg", 1)) == 0:
        params = {**params, "periods": 1.0, "phase_deg": 0.0}
    return _key(strategy, params)


def sinusoidal_grid(
    amplitudes_deg: Iterable[float],
    periods: Iterable[float],
    phases_deg: Iterable[float],
    *,
    force: bool = False,
    dedupe_phase: bool = True,
) -> list:
    """Every :class:`planner.scanning.Sinusoidal` of the grid ``A x n x phi``.

    Strategies are built (and so validated: ``A > 10 deg`` is refused unless ``force``)
    before anything is computed. With ``dedupe_phase`` (default) phases equal modulo
    360 deg are kept once (``0:360:30`` gives 0..330), since ``phi`` and ``phi + 360``
    are the same strategy. Duplicate values in any list are dropped.

    Examples
    --------
    >>> len(sinusoidal_grid([0, 5], [1, 2], [0, 180, 360]))  # doctest: +SKIP
    8
    """
    from planner.scanning import Sinusoidal

    def uniq(vals):
        # (one value is a list of one)
        return list(dict.fromkeys(float(v) for v in np.atleast_1d(np.asarray(vals, dtype=float))))

    phases = uniq(phases_deg)
    if dedupe_phase:
        seen, kept = set(), []
        for p in phases:
            r = round(p % 360.0, 9)
            if r not in seen:
                seen.add(r)
                kept.append(p)
        phases = kept
    out = []
    for a in uniq(amplitudes_deg):
        for n in uniq(periods):
            for p in phases:
                out.append(Sinusoidal(a, n, p, force=force))
    return out


def strategy_labels(strategy, key: str | None = None) -> dict:
    """The label columns of a strategy's rows, in their order: ``strategy_key, strategy``
    and its parameters sorted by name (scalars). ``key``: its :func:`strategy_key` when
    the caller has it already."""
    params = strategy_params(strategy)
    return {
        "strategy_key": strategy_key(strategy) if key is None else key,
        "strategy": strategy_name(strategy),
        **dict(sorted(params.items())),
    }
