"""The verdict logic of the reproduction report: one published number against ours.

``reproduced``
    our value, rounded to the digits the study prints, is the published value
    (``|ours - published| <= 0.5`` unit of the last printed digit);
``within noise``
    not that, but the difference is within ``NSIGMA`` (2) standard errors of the Monte
    Carlo (area) or Poisson (counts) noise, plus the rounding half-unit;
``differs``
    otherwise; the reason says by how much (and, where known, why).

Examples
--------
>>> compare_value(4.4, 4.377, decimals=1).status
'reproduced'
>>> compare_value(32.11, 33.0, decimals=2, noise=0.5).status
'within noise'
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: Verdicts, best first.
VERDICTS = ("reproduced", "within noise", "differs")
#: What a row is (:attr:`Row.kind`); only "computed" rows are counted in the verdicts.
ROW_KINDS = ("computed", "input", "step check")
#: Standard errors allowed for "within noise".
NSIGMA = 2.0


# ------------------------------------------------------------------------------------------
# verdict logic
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Verdict:
    """A verdict (one of :data:`VERDICTS`) and its reason in one line."""

    status: str
    reason: str


def _num_text(x: float, decimals: int) -> str:
    return f"{x:.{max(int(decimals), 0)}f}"


def shown_text(x: float, decimals: int) -> str:
    """``x`` with two decimals more than the study prints, or as many more as it takes
    for the printed text to round like ``x`` itself (3.74982 to one decimal is 3.7, but
    its three-decimal text 3.750 would read as 3.8).

    Examples
    --------
    >>> shown_text(3.74982, 1), shown_text(0.1698, 2)
    ('3.7498', '0.1698')
    """
    d = max(int(decimals), 0)
    target = _num_text(round(float(x), d) + 0.0, d)
    for extra in range(2, 10):
        text = _num_text(float(x), d + extra)
        if _num_text(round(float(text), d) + 0.0, d) == target:
            return text
    return repr(float(x))


def _g(x: float) -> str:
    """Integral values as integers (245889, -48), others to four significant digits."""
    return str(int(x)) if float(x).is_integer() else f"{x:.4g}"


def compare_value(
    published: float,
    ours: float | None,
    *,
    decimals: int,
    noise: float | None = None,
    nsigma: float = NSIGMA,
    note: str = "",
) -> Verdict:
    """Verdict on one published number against ours.

    Parameters
    ----------
    published : float
        The value as the study prints it.
    ours : float or None
        Our value (None / NaN: not computed).
    decimals : int
        Decimals the study prints (0 for counts); sets the rounding half-unit
        ``0.5 x 10**-decimals``.
    noise : float, optional
        One standard error of the comparison (Monte Carlo or Poisson); None when our
        number is exact (a formula).
    nsigma : float
        Standard errors allowed for "within noise".
    note : str
        Appended to the reason of a "differs" verdict (a known cause).

    Returns
    -------
    Verdict

    Examples
    --------
    >>> compare_value(0.16, 0.1698, decimals=2).reason
    'ours 0.1698 rounds to 0.17, published 0.16 (+0.0098, +6.1 %)'
    >>> compare_value(59, 54, decimals=0, noise=10.6).status
    'within noise'
    """
    pub = float(published)
    half = 0.5 * 10.0 ** (-int(decimals))
    if ours is None or not math.isfinite(float(ours)):
        return Verdict("differs", "not computed: " + (note or "no usable value"))
    o = float(ours)
    diff = o - pub
    # a little slack for binary floating point at exact half-units (4.45 vs 4.4)
    tol = half * (1.0 + 1e-9) + 1e-12
    shown = shown_text(o, int(decimals)) if decimals > 0 else _g(o)
    rounded = _num_text(round(o, int(decimals)) + 0.0, decimals)
    pub_text = _num_text(pub, decimals)
    if abs(diff) <= tol:
        return Verdict("reproduced", f"ours {shown} rounds to the published {pub_text}")
    rel = f", {100.0 * diff / abs(pub):+.1f} %" if pub != 0 else ""
    dtext = (
        f"{diff:+.{int(decimals) + 2}f}" if decimals > 0 else ("+" if diff > 0 else "") + _g(diff)
    )
    if noise is not None and math.isfinite(noise) and noise > 0:
        if abs(diff) <= nsigma * float(noise) + tol:
            return Verdict(
                "within noise",
                f"ours {shown} vs published {pub_text}: {dtext} is within {nsigma:g} sigma "
                f"(sigma = {float(noise):.3g})",
            )
        base = (
            f"ours {shown} vs published {pub_text}: {dtext}{rel}, "
            f"{abs(diff) / float(noise):.1f} sigma (sigma = {float(noise):.3g})"
        )
    else:
        base = f"ours {shown} rounds to {rounded}, published {pub_text} ({dtext}{rel})"
    return Verdict("differs", base + (f"; {note}" if note else ""))


def compare_check(holds: bool | None, *, ours_text: str, undecided: bool = False) -> Verdict:
    """Verdict on a qualitative statement of the study.

    Parameters
    ----------
    holds : bool or None
        Whether the statement holds for our numbers (None: cannot be evaluated).
    ours_text : str
        Our numbers, in one line.
    undecided : bool
        The statement holds or fails only by less than the Monte Carlo noise:
        "within noise".

    Examples
    --------
    >>> compare_check(True, ours_text="a = 2").status
    'reproduced'
    >>> compare_check(False, ours_text="a = 2", undecided=True).status
    'within noise'
    """
    if holds is None:
        return Verdict("differs", f"cannot be evaluated: {ours_text}")
    if undecided:
        return Verdict("within noise", f"{ours_text} (the difference is within the noise)")
    if holds:
        return Verdict("reproduced", f"holds: {ours_text}")
    return Verdict("differs", f"does not hold: {ours_text}")


def poisson_sigma(n_published: float, n_ours: float) -> float:
    """Standard error of the difference of two independent Poisson counts.

    ``sqrt(n_published + n_ours)``, at least 1 (two empty samples still differ by one
    source now and then).

    Examples
    --------
    >>> poisson_sigma(9, 16)
    5.0
    >>> poisson_sigma(0, 0)
    1.0
    """
    return max(math.sqrt(max(float(n_published), 0.0) + max(float(n_ours), 0.0)), 1.0)


def area_percent_sigma(area_frac, phase_weight, n_samples: int) -> np.ndarray:
    """Monte Carlo standard error (percentage points) of a phase-averaged area.

    Each phase bin's usable fraction ``a`` is a mean of ``n_samples`` yes/no outcomes
    (positions x realisations), binomial variance ``a (1 - a) / n``; the bins are averaged
    with weights ``w``: ``sigma = 100 sqrt(sum_f w_f^2 a_f (1 - a_f) / n)``.

    Parameters
    ----------
    area_frac : ndarray (..., phase)
        Usable fraction per phase bin.
    phase_weight : ndarray (phase,)
        Normalised area weights of the bins.
    n_samples : int
        Samples per bin.

    Examples
    --------
    >>> round(float(area_percent_sigma(np.array([0.5]), np.array([1.0]), 100)), 6)
    5.0
    """
    a = np.asarray(area_frac, dtype=float)
    w = np.asarray(phase_weight, dtype=float)
    var = np.sum(w**2 * a * (1.0 - a), axis=-1) / max(int(n_samples), 1)
    return 100.0 * np.sqrt(var)


# ------------------------------------------------------------------------------------------
# tables
# ------------------------------------------------------------------------------------------
@dataclass
class Row:
    """One published value beside ours."""

    key: str
    published: Any
    ours: Any
    difference: float | None
    noise: float | None
    verdict: str
    reason: str
    unit: str = ""
    decimals: int | None = None
    #: "computed" (counted in the headline), or shown beside it: "input" (a value this
    #: run takes from the study, e.g. the binned-ring noise, and what follows from it
    #: alone) or "step check" (a published value recomputed again from another of the
    #: study's own published numbers, which checks one step of the chain)
    kind: str = "computed"


@dataclass
class Table:
    """One published table (or group of qualitative results) and our numbers."""

    id: str
    title: str
    description: str
    rows: list[Row]
    notes: list[str] = field(default_factory=list)

    def verdict_counts(self) -> dict[str, int]:
        """How many computed rows (``kind == "computed"``) got each verdict."""
        return {
            v: sum(r.verdict == v and r.kind == "computed" for r in self.rows) for v in VERDICTS
        }

    def kind_counts(self) -> dict[str, int]:
        """How many rows of each :data:`ROW_KINDS`."""
        return {k: sum(r.kind == k for r in self.rows) for k in ROW_KINDS}


def make_row(key, published, ours, *, decimals, noise=None, unit="", note="") -> Row:
    """A :class:`Row` with the verdict of :func:`compare_value`."""
    v = compare_value(published, ours, decimals=decimals, noise=noise, note=note)
    ok = ours is not None and math.isfinite(float(ours))
    return Row(
        key=key,
        published=published,
        ours=float(ours) if ok else None,
        difference=float(ours) - float(published) if ok else None,
        noise=None if noise is None else float(noise),
        verdict=v.status,
        reason=v.reason,
        unit=unit,
        decimals=int(decimals),
    )


def check_row(key, published, ours, verdict: Verdict, unit="") -> Row:
    """A :class:`Row` of a qualitative check with its :func:`compare_check` verdict."""
    return Row(key, published, ours, None, None, verdict.status, verdict.reason, unit, None)
