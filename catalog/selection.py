"""Calibrator selection and the stellar control sample (docs/science.md §1.2-1.3).

Every cut is recorded as a boolean column (True = the source PASSES that cut) so a user
can see why a source was dropped:

- ``cut_cc60``: 60 um correlation grade A;
- ``cut_cc100``: 100 um correlation grade A or B;
- ``cut_limits``: neither S60 nor S100 is an upper limit (quality 2 or 3 in both);
- ``cut_colour``: ``log10(S100/S60) > -0.3`` (spectra falling steeply to long wavelengths
  are dropped; a non-positive or missing flux fails);
- ``selected``: all four pass.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from catalog.errors import InputError

#: Colour limit of the calibrator selection: log10(S100/S60) must exceed it to be selected.
COLOUR_LIMIT_100_60 = -0.3
#: Stellar colour cuts (upper bounds on the log flux ratios) and flux floor.
STELLAR_LOG_100_60_MAX = -0.3
STELLAR_LOG_60_25_MAX = -0.3
STELLAR_LOG_25_12_MAX = 0.2
STELLAR_S100_MIN_JY = 2.0

CUT_COLUMNS: tuple[str, ...] = ("cut_cc60", "cut_cc100", "cut_limits", "cut_colour")
GRADES: tuple[str, ...] = ("A", "B", "C", "D", "E")


def _require(df: pd.DataFrame, cols, what: str) -> None:
    missing = [c for c in cols if c not in df.columns]
    if missing:
        raise InputError(
            f"{what}: missing column(s) {', '.join(missing)}; expected the normalised PSC "
            "columns fnu_*, q_*, cc_* (see catalog.ingest)"
        )


def _grade(df: pd.DataFrame, col: str) -> np.ndarray:
    return df[col].astype(str).str.strip().str.upper().to_numpy(dtype=object)


def _log_ratio(num, den) -> np.ndarray:
    """log10(num/den), NaN where either flux is non-positive or missing."""
    num = np.asarray(num, dtype=float)
    den = np.asarray(den, dtype=float)
    ok = (num > 0) & (den > 0)
    out = np.full(num.shape, np.nan)
    np.log10(num / np.where(ok, den, 1.0), out=out, where=ok)
    return out


def apply_cuts(df: pd.DataFrame) -> pd.DataFrame:
    """Apply the calibrator cuts (docs/science.md §1.3) and record each as a boolean column.

    Parameters
    ----------
    df : pandas.DataFrame or astropy.table.Table
        Normalised PSC table (needs ``fnu_60, fnu_100, q_60, q_100, cc_60, cc_100``); a
        Table is converted (:func:`catalog.checks.as_frame`).

    Returns
    -------
    pandas.DataFrame
        A copy of ``df`` (same index, attrs kept) with ``cut_cc60, cut_cc100, cut_limits,
        cut_colour`` (True = passes) and ``selected`` (all pass).

    Raises
    ------
    InputError
        ``df`` is neither a DataFrame nor a Table, or lacks a needed column.

    Examples
    --------
    >>> import pandas as pd
    >>> row = dict(fnu_60=1.0, fnu_100=2.0, q_60=3, q_100=3, cc_60="A", cc_100="B")
    >>> bool(apply_cuts(pd.DataFrame([row]))["selected"].iloc[0])
    True
    """
    from catalog.checks import as_frame

    df = as_frame(df, "apply_cuts(df)", path_ok=False)
    _require(df, ("fnu_60", "fnu_100", "q_60", "q_100", "cc_60", "cc_100"), "apply_cuts")
    out = df.copy()
    cc60 = _grade(df, "cc_60")
    cc100 = _grade(df, "cc_100")
    q60 = pd.to_numeric(df["q_60"], errors="coerce").to_numpy(dtype=float)
    q100 = pd.to_numeric(df["q_100"], errors="coerce").to_numpy(dtype=float)
    out["cut_cc60"] = cc60 == "A"
    out["cut_cc100"] = (cc100 == "A") | (cc100 == "B")
    # q = 1 is an upper limit; 2 (moderate) and 3 (high) are detections.
    out["cut_limits"] = np.isin(q60, (2.0, 3.0)) & np.isin(q100, (2.0, 3.0))
    with np.errstate(invalid="ignore"):
        out["cut_colour"] = _log_ratio(df["fnu_100"], df["fnu_60"]) > COLOUR_LIMIT_100_60
    sel = np.ones(len(df), dtype=bool)
    for c in CUT_COLUMNS:
        out[c] = out[c].astype(bool)
        sel &= out[c].to_numpy()
    out["selected"] = sel
    out.attrs = dict(df.attrs)
    return out


def stellar_mask(df: pd.DataFrame) -> np.ndarray:
    """Boolean mask of the stellar control sample (stellar colour cuts, S100 >= 2 Jy).

    The cuts use the fluxes as quoted (upper limits included, as in the original study);
    a row with a non-positive or missing flux in any band is not a control star.
    ``df`` is a DataFrame or an astropy Table.
    """
    from catalog.checks import as_frame

    df = as_frame(df, "stellar_mask(df)", path_ok=False)
    _require(df, ("fnu_12", "fnu_25", "fnu_60", "fnu_100"), "stellar_mask")
    with np.errstate(invalid="ignore"):
        m = (
            (_log_ratio(df["fnu_100"], df["fnu_60"]) <= STELLAR_LOG_100_60_MAX)
            & (_log_ratio(df["fnu_60"], df["fnu_25"]) <= STELLAR_LOG_60_25_MAX)
            & (_log_ratio(df["fnu_25"], df["fnu_12"]) <= STELLAR_LOG_25_12_MAX)
            & (pd.to_numeric(df["fnu_100"], errors="coerce").to_numpy(float) >= STELLAR_S100_MIN_JY)
        )
    return m


def stellar_controls(df: pd.DataFrame) -> dict:
    """The stellar control sample (docs/science.md §1.2) and its correlation grades.

    Parameters
    ----------
    df : pandas.DataFrame or astropy.table.Table
        A PSC table (all rows: the calibrator cuts remove the stars, so run this on the
        whole input or on ``psc_flagged.parquet``, not on ``calibrators.*``).

    Returns
    -------
    dict
        ``{"count": N, "grade_60": {"A": .., ..., "E": ..}, "grade_100": {...}}``; other
        grade strings found are counted under their own key.

    Examples
    --------
    >>> import pandas as pd
    >>> star = dict(fnu_12=200.0, fnu_25=46.0, fnu_60=8.0, fnu_100=2.9, cc_60="A", cc_100="B")
    >>> stellar_controls(pd.DataFrame([star]))["grade_100"]["B"]
    1
    """
    from catalog.checks import as_frame

    df = as_frame(df, "stellar_controls(df)", path_ok=False)
    _require(df, ("cc_60", "cc_100"), "stellar_controls")
    m = stellar_mask(df)
    result: dict = {"count": int(m.sum())}
    for band in (60, 100):
        grades = _grade(df, f"cc_{band}")[m]
        counts = {g: 0 for g in GRADES}
        vals, n = np.unique(grades.astype(str), return_counts=True)
        for v, k in zip(vals, n, strict=True):
            counts[str(v)] = int(k)
        result[f"grade_{band}"] = counts
    return result
