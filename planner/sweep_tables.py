"""The sweep's tables: part files, the weekly long table, the per-row statistics, sweep.json.

Every strategy's result is an array ``(3, R, Q, W)`` (galactic, extragalactic, total per
roll x requirement x week, :mod:`planner.sweep_eval`) and, when its weekly counter said
so, which weeks are whole. This module turns those arrays into files and tables:

- part files (``parts/<key>.parquet``, the rows of the weekly table of the strategies of
  one batch: :mod:`planner.sweep_parts`);
- ``sweep_weekly.parquet``: the weekly long table of every strategy;
- ``sweep.parquet``: one row per strategy x rho x requirement (:data:`STAT_COLUMNS`),
  computed on the stacked arrays at once (:func:`summary_table`), the same numbers as
  :func:`summarise_weekly` on the long table;
- ``sweep.json``'s per-(rho, requirement) aggregates (:func:`aggregate`) and the inputs'
  fingerprint that guards a resume (:func:`inputs_fingerprint`).
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping

import numpy as np
import pandas as pd

from planner.sweep_eval import WEEKLY_COLUMNS
from planner.sweep_parts import _grid_columns

#: Statistic columns of a sweep.parquet row (besides strategy parameters, rho, requirement).
STAT_COLUMNS = (
    "total",
    "weekly_min",
    "weekly_max",
    "weekly_mean",
    "weeks_below_one",
    "galactic_total",
    "galactic_weekly_min",
    "galactic_weekly_max",
    "galactic_weekly_mean",
    "extragalactic_total",
    "extragalactic_weekly_min",
    "extragalactic_weekly_max",
    "extragalactic_weekly_mean",
)


# --------------------------------------------------------------------------------------
# tables from the stacked arrays
# --------------------------------------------------------------------------------------
def weekly_frame(labels: pd.DataFrame, counts: np.ndarray, complete: np.ndarray, rhos, reqs):
    """The weekly long table of strategies ``labels`` (one row each) from their stacked
    ``counts (S, 3, R, Q, W)`` and ``complete (S, R, Q, W)``."""
    n_s, _, n_r, n_q, n_weeks = counts.shape
    per = n_r * n_q * n_weeks
    lab = labels.iloc[np.repeat(np.arange(n_s), per)].reset_index(drop=True)
    cols = {c: lab[c] for c in lab.columns}
    cols.update(_grid_columns(n_s, rhos, reqs, n_weeks))
    cols["complete"] = np.asarray(complete, bool).reshape(-1)
    for i, c in enumerate(WEEKLY_COLUMNS):
        cols[c] = np.ascontiguousarray(counts[:, i]).reshape(-1)
    return pd.DataFrame(cols, copy=False)


def _stats(x: np.ndarray, use: np.ndarray) -> tuple[np.ndarray, ...]:
    """Sum over all weeks; min / max / mean over the weeks ``use`` (last axis)."""
    n_use = use.sum(axis=-1)
    return (
        x.sum(axis=-1),
        np.where(use, x, np.inf).min(axis=-1),
        np.where(use, x, -np.inf).max(axis=-1),
        np.where(use, x, 0.0).sum(axis=-1) / n_use,
    )


def summary_table(labels: pd.DataFrame, counts: np.ndarray, complete: np.ndarray, rhos, reqs):
    """sweep.parquet rows (strategy x rho x requirement) from the stacked arrays.

    The statistics of :func:`summarise_weekly`: ``total`` over every week; ``weekly_*`` and
    ``weeks_below_one`` over the complete weeks (every week when none is complete).
    """
    n_s, _, n_r, n_q, n_weeks = counts.shape
    complete = np.asarray(complete, bool)
    use = complete | ~complete.any(axis=-1, keepdims=True)
    lab = labels.iloc[np.repeat(np.arange(n_s), n_r * n_q)].reset_index(drop=True)
    cols = {c: lab[c] for c in lab.columns}
    cols["rho_deg"] = np.tile(np.repeat(np.asarray(rhos, float), n_q), n_s)
    cols["requirement_arcmin"] = np.tile(np.asarray(reqs, float), n_s * n_r)
    gal, ext, tot = (counts[:, i] for i in range(3))
    t_sum, t_min, t_max, t_mean = _stats(tot, use)
    cols.update(total=t_sum, weekly_min=t_min, weekly_max=t_max, weekly_mean=t_mean)
    cols["weeks_below_one"] = ((tot < 1.0) & use).sum(axis=-1).astype(np.int64)
    for name, x in (("galactic", gal), ("extragalactic", ext)):
        s = _stats(x, use)
        for stat, v in zip(("total", "weekly_min", "weekly_max", "weekly_mean"), s, strict=True):
            cols[f"{name}_{stat}"] = v
    flat = {k: (v.reshape(-1) if isinstance(v, np.ndarray) else v) for k, v in cols.items()}
    return pd.DataFrame(flat, copy=False)


class WeeklyCurves(Mapping):
    """``{strategy_key: {(rho_deg, requirement_arcmin): weekly totals}}`` over the stacked
    arrays, without building the long table (the report draws a few curves of it).

    Only whole weeks are given when the mission has any (a partial last week would draw a
    false dip), as the report does with the long table.
    """

    def __init__(self, keys, counts, complete, rhos, reqs):
        self._row = {k: i for i, k in enumerate(keys)}
        self._counts, self._complete = counts, np.asarray(complete, bool)
        self._pairs = {
            (float(r), float(q)): (i, j) for i, r in enumerate(rhos) for j, q in enumerate(reqs)
        }

    def __getitem__(self, key):
        s = self._row[key]
        out = {}
        for pair, (i, j) in self._pairs.items():
            y, c = self._counts[s, 2, i, j], self._complete[s, i, j]
            out[pair] = y[c] if c.any() else y
        return out

    def __iter__(self):
        return iter(self._row)

    def __len__(self) -> int:
        return len(self._row)


# --------------------------------------------------------------------------------------
# from the long table
# --------------------------------------------------------------------------------------
def summarise_weekly(weekly: pd.DataFrame) -> pd.DataFrame:
    """sweep.parquet rows from the weekly long table (one row per strategy x rho x req).

    ``total`` is the mission sum over all weeks; ``weekly_min/max/mean`` and
    ``weeks_below_one`` (weeks with fewer than one expected usable calibrator) are over
    the complete weeks (``complete`` column; all weeks when none is complete), the same
    convention as ``summary.json`` of ``pointcal plan weekly``. ``galactic_*`` and
    ``extragalactic_*`` likewise per class.
    """
    weekly = weekly.copy()
    if "complete" not in weekly:
        weekly["complete"] = True
    id_cols = [c for c in weekly.columns if c not in ("week", "complete", *WEEKLY_COLUMNS)]
    any_complete = weekly.groupby(id_cols, sort=False, dropna=False)["complete"].transform("any")
    use = weekly["complete"].to_numpy(bool) | ~any_complete.to_numpy(bool)
    g_all = weekly.groupby(id_cols, sort=False, dropna=False)
    g = weekly[use].groupby(id_cols, sort=False, dropna=False)
    out = g["total"].agg(weekly_min="min", weekly_max="max", weekly_mean="mean")
    out.insert(0, "total", g_all["total"].sum())
    below = weekly[use].assign(_b=weekly.loc[use, "total"] < 1.0)
    out["weeks_below_one"] = below.groupby(id_cols, sort=False, dropna=False)["_b"].sum()
    for cls in ("galactic", "extragalactic"):
        s = g[cls].agg(["min", "max", "mean"])
        out[f"{cls}_total"] = g_all[cls].sum()
        out[f"{cls}_weekly_min"] = s["min"]
        out[f"{cls}_weekly_max"] = s["max"]
        out[f"{cls}_weekly_mean"] = s["mean"]
    out = out.reset_index()
    out["weeks_below_one"] = out["weeks_below_one"].astype(np.int64)
    return out


def _strategy_record(row: pd.Series, param_cols: list[str]) -> dict:
    rec = {"strategy_key": row["strategy_key"], "strategy": row["strategy"]}
    for c in param_cols:
        v = row[c]
        rec[c] = float(v) if isinstance(v, (int, float, np.integer, np.floating)) else v
    rec["weekly_min"] = float(row["weekly_min"])
    rec["weekly_mean"] = float(row["weekly_mean"])
    rec["total"] = float(row["total"])
    return rec


def distinct_strategies(sl: pd.DataFrame) -> pd.DataFrame:
    """Rows of one (rho, requirement) slice with identical A = 0 strategies kept once.

    A sinusoidal strategy of amplitude 0 is the ecliptic whatever its n and phi (the sweep
    computes it once and gives every grid point the same numbers); listing each copy would
    fill a ranking with one strategy.  A = 0 rows whose statistics differ are all kept.

    Examples
    --------
    >>> df = pd.DataFrame({"amplitude_deg": [0.0, 0.0, 5.0], "periods": [1.0, 2.0, 1.0],
    ...                    "weekly_min": [2.0, 2.0, 3.0]})
    >>> distinct_strategies(df)["periods"].tolist()
    [1.0, 1.0]
    """
    if "amplitude_deg" not in sl:
        return sl
    zero = np.isclose(pd.to_numeric(sl["amplitude_deg"], errors="coerce").to_numpy(float), 0.0)
    stats = [c for c in ("total", "weekly_min", "weekly_max", "weekly_mean") if c in sl]
    if zero.sum() <= 1 or not stats:
        return sl
    dup = sl[zero].duplicated(subset=stats, keep="first")
    drop = sl[zero].index[dup.to_numpy()]
    return sl.drop(index=drop)


def aggregate(table: pd.DataFrame) -> list[dict]:
    """Per (rho, requirement): min / max / mean over strategies of weekly_min and weekly_mean.

    Best / worst strategy: highest / lowest weekly minimum (ties broken by weekly mean).
    Identical A = 0 strategies count once (:func:`distinct_strategies`).
    """
    param_cols = [
        c
        for c in table.columns
        if c not in ("strategy_key", "strategy", "rho_deg", "requirement_arcmin", *STAT_COLUMNS)
    ]
    out = []
    for (rho, req), sub in table.groupby(["rho_deg", "requirement_arcmin"], sort=True):
        sub = distinct_strategies(sub)
        ranked = sub.sort_values(["weekly_min", "weekly_mean"], ascending=False)
        out.append(
            {
                "rho_deg": float(rho),
                "requirement_arcmin": float(req),
                "n_strategies": int(len(sub)),
                "weekly_min": {
                    "min": float(sub["weekly_min"].min()),
                    "max": float(sub["weekly_min"].max()),
                    "mean": float(sub["weekly_min"].mean()),
                },
                "weekly_mean": {
                    "min": float(sub["weekly_mean"].min()),
                    "max": float(sub["weekly_mean"].max()),
                    "mean": float(sub["weekly_mean"].mean()),
                },
                "best": _strategy_record(ranked.iloc[0], param_cols),
                "worst": _strategy_record(ranked.iloc[-1], param_cols),
            }
        )
    return out


# --------------------------------------------------------------------------------------
# fingerprints (resume safety)
# --------------------------------------------------------------------------------------
def _catalog_fingerprint(catalog: pd.DataFrame) -> str:
    # positions and every channel's flux: a sweep planned on 545 GHz depends on s545_jy
    names = ("name", "ra_deg", "dec_deg", "class", "snr_857", "s353_jy", "s545_jy", "s857_jy")
    cols = [c for c in names if c in catalog.columns]
    h = hashlib.sha256()
    h.update(str(len(catalog)).encode())
    if cols:
        h.update(pd.util.hash_pandas_object(catalog[cols], index=False).to_numpy().tobytes())
    return h.hexdigest()[:16]


def safe_call(obj, name):
    """``obj.name()`` (or the attribute), None when it fails: a fingerprint never stops a
    sweep."""
    f = getattr(obj, name, None)
    try:
        return f() if callable(f) else f
    except Exception:  # noqa: BLE001 - a fingerprint must never stop a sweep
        return None


def inputs_fingerprint(
    catalog, instrument, model, rho_deg_list, requirement_list, mission_days, start
) -> dict:
    """What a part file depends on besides its strategy (stored in parts/manifest.json)."""
    from catalog.provenance import pointcal_version
    from planner.crossings import CROSSINGS_VERSION

    return {
        # the code that found the passages (another version may find other ones)
        "crossings_code_version": f"pointcal {pointcal_version()}, crossings {CROSSINGS_VERSION}",
        "catalog": _catalog_fingerprint(catalog),
        "instrument": safe_call(instrument, "hash") or str(getattr(instrument, "name", "")),
        "usability_settings_hash": str(getattr(model, "settings_hash", "")),
        # the same settings simulated by other code is another model
        "usability_code_version": str(getattr(model, "code_version", "")),
        "rho_deg": [float(r) for r in rho_deg_list],
        "requirement_arcmin": [float(r) for r in requirement_list],
        "mission_days": float(mission_days),
        "start": None if start is None else str(start),
    }
