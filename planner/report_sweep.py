"""The strategy sweep report (``report.html`` of ``pointcal plan sweep``)."""

from __future__ import annotations

import html
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from catalog.atomic import atomic_write_text
from planner.report_html import (
    N_CURVES,
    _figure,
    _fmt,
    _is_synthetic,
    _json_text,
    _page,
    _png,  # noqa: F401 - the other reports' writer, kept importable from here
    _table,
)
from planner.sweep_tables import distinct_strategies


# --------------------------------------------------------------------------------------
# sweep report
# --------------------------------------------------------------------------------------
def choose_slice(sweep_df: pd.DataFrame, rho_deg=None, requirement_arcmin=None) -> tuple:
    """The (rho_deg, requirement_arcmin) shown in the sweep report's heat maps.

    Defaults: rho = 0 when swept (else the value nearest 0), requirement = 4.4 arcmin when
    swept (else the largest, i.e. the loosest).
    """
    rhos = np.unique(sweep_df["rho_deg"].to_numpy(float))
    reqs = np.unique(sweep_df["requirement_arcmin"].to_numpy(float))
    if rho_deg is None:
        rho_deg = float(rhos[np.argmin(np.abs(rhos))])
    if requirement_arcmin is None:
        hit = np.isclose(reqs, 4.4)
        requirement_arcmin = float(reqs[hit][0] if hit.any() else reqs.max())
    return float(rho_deg), float(requirement_arcmin)


def heat_limits(sweep_df: pd.DataFrame, value: str) -> tuple[float, float]:
    """Colour range of a heat map of ``value``: from 0 to the sweep's maximum.

    Starting at zero, a 1 % spread between strategies shows as a 1 % change of colour
    rather than the full colour range; one range for every (rho, requirement) pair and
    every n makes the maps comparable.

    Examples
    --------
    >>> heat_limits(pd.DataFrame({"weekly_min": [9.9, 10.0]}), "weekly_min")
    (0.0, 10.0)
    """
    v = pd.to_numeric(sweep_df[value], errors="coerce").to_numpy(float)
    top = float(np.nanmax(v)) if np.isfinite(v).any() else 1.0
    return 0.0, top if top > 0 else 1.0


#: The sweep table's columns the heat maps read.
_HEAT_COLUMNS = ("amplitude_deg", "periods", "phase_deg", "weekly_min", "weekly_mean")


def _float_columns(df, names) -> dict[str, np.ndarray]:
    """``{name: float array}`` of the columns ``names`` (non-numbers as NaN): the heat maps
    slice these arrays, not the table (a DataFrame row selection copies every column)."""
    return {c: np.asarray(pd.to_numeric(df[c], errors="coerce"), float) for c in names}


def _grid(sub, value: str) -> pd.DataFrame:
    """``value`` over (amplitude rows, phase columns), the mean where a cell has several
    rows: ``pivot_table(index="amplitude_deg", columns="phase_deg", values=value)`` for
    finite values, without its groupby (60 of them per report).  ``sub``: a DataFrame or
    a mapping of column arrays."""
    v = np.asarray(pd.to_numeric(sub[value], errors="coerce"), float)
    a = np.asarray(sub["amplitude_deg"], float)
    p = np.asarray(sub["phase_deg"], float)
    ok = np.isfinite(v) & np.isfinite(a) & np.isfinite(p)
    a_ax, ia = np.unique(a[ok], return_inverse=True)
    p_ax, ip = np.unique(p[ok], return_inverse=True)
    cell = ia * p_ax.size + ip
    total = np.bincount(cell, weights=v[ok], minlength=a_ax.size * p_ax.size)
    count = np.bincount(cell, minlength=a_ax.size * p_ax.size)
    with np.errstate(invalid="ignore"):
        z = (total / count).reshape(a_ax.size, p_ax.size)
    return pd.DataFrame(z, index=pd.Index(a_ax), columns=pd.Index(p_ax))


#: The two quantities of the heat maps (rows of the figure): column, label.
HEAT_METRICS = (("weekly_min", "weekly minimum"), ("weekly_mean", "weekly mean"))


def _fig_heat_pair(sl, lims: Mapping[str, tuple], rho: float, req: float) -> bytes:
    """Heat maps over (phase, amplitude) of weekly min and mean, one column per n (SVG).

    ``sl``: the rows of one (rho, requirement) pair, a DataFrame or a dict of the
    ``_HEAT_COLUMNS`` arrays.

    Each cell is one strategy (the mean where a cell has several rows), its colour on
    ``viridis`` over ``lims[value]``; small grids also print each cell's value.
    """
    from planner.report_svg import heat_pair_svg

    cols = sl if isinstance(sl, dict) else _float_columns(sl, _HEAT_COLUMNS)
    n_of = cols["periods"]
    periods = np.unique(n_of[np.isfinite(n_of)])
    panels = {}
    for col, n in enumerate(periods):
        at = np.isclose(n_of, n)
        sub = {c: v[at] for c, v in cols.items()}
        for row, (value, _) in enumerate(HEAT_METRICS):
            piv = _grid(sub, value)
            panels[row, col] = (
                piv.index.to_numpy(float),
                piv.columns.to_numpy(float),
                piv.to_numpy(float),
            )
    return heat_pair_svg(
        panels,
        [label for _, label in HEAT_METRICS],
        periods.tolist(),
        [tuple(lims[v]) for v, _ in HEAT_METRICS],
        f"rho = {rho:g} deg, requirement {req:g} arcmin",
    )


#: Line styles of the curves figure (px at 96 dpi: 1.6 pt = 2.1 px, 2.2 pt = 2.9 px).
_CURVE_PX = {"best": 2.1, "worst": 2.1, "baseline": 2.9}


def _fig_curves(
    curves: Mapping[str, np.ndarray],
    labels: Mapping[str, str],
    kinds: Mapping[str, str] | None = None,
) -> bytes:
    """Weekly totals of a few strategies (SVG); ``kinds[key]`` is best / worst / baseline.

    Best: blues, solid; worst: reds, dashed (darkest first); the baseline black.
    """
    from planner.report_svg import BLUES, REDS, curves_svg, sequential_colour

    kinds = dict(kinds or {})
    nodes = {"best": BLUES, "worst": REDS}
    count = {"best": 0, "worst": 0}
    n_kind = {k: sum(1 for v in kinds.values() if v == k) for k in count}
    styles = {}
    for key in curves:
        kind = kinds.get(key, "best")
        if kind == "baseline":
            styles[key] = ("#000000", _CURVE_PX["baseline"], "solid")
            continue
        kind = kind if kind in nodes else "best"
        i = count[kind]
        count[kind] = i + 1
        shade = 0.95 - 0.45 * i / max(n_kind.get(kind, 1) - 1, 1)
        styles[key] = (
            sequential_colour(nodes[kind], shade),
            _CURVE_PX[kind],
            "dashed" if kind == "worst" else "solid",
        )
    return curves_svg(
        curves,
        {k: labels.get(k, k) for k in curves},
        styles,
        xlabel="mission week",
        ylabel="expected usable calibrators (log scale)",
        hline=1.0,
    )


def _marked(svg: bytes, synthetic: bool) -> bytes:
    from planner.report_html import SYNTHETIC_MARK
    from planner.report_svg import with_mark

    return with_mark(svg, SYNTHETIC_MARK) if synthetic else svg


def _strategy_label(row) -> str:
    parts = [str(row.get("strategy", ""))]
    for k, unit in (("amplitude_deg", "A"), ("periods", "n"), ("phase_deg", "phi")):
        if k in row and pd.notna(row[k]):
            parts.append(f"{unit}={float(row[k]):g}")
    if "amplitude_deg" in row and pd.notna(row["amplitude_deg"]) and row["amplitude_deg"] == 0:
        return "ecliptic (sinusoidal A = 0: every n and phi)"
    return " ".join(p for p in parts if p)


def render_sweep_report(
    sweep_df: pd.DataFrame,
    sweep_summary: Mapping,
    weekly_curves: Mapping | pd.DataFrame | None,
    *,
    rho_deg=None,
    requirement_arcmin=None,
    n_best: int = 5,
) -> str:
    """HTML text of the sweep report; see :func:`write_sweep_report`."""
    summary = dict(sweep_summary or {})
    synthetic = _is_synthetic(summary, summary.get("provenance", {}))
    if sweep_df is None or len(sweep_df) == 0:
        body = "<p>The sweep has no rows.</p>"
        return _page("pointcal strategy sweep", "empty sweep", body, synthetic)
    rho, req = choose_slice(sweep_df, rho_deg, requirement_arcmin)
    sl = sweep_df[
        np.isclose(sweep_df["rho_deg"].to_numpy(float), rho)
        & np.isclose(sweep_df["requirement_arcmin"].to_numpy(float), req)
    ]
    n_strat = int(sweep_df["strategy_key"].nunique()) if "strategy_key" in sweep_df else len(sl)
    n_distinct = len(distinct_strategies(sl))  # (what the statistics across strategies count)
    subtitle = html.escape(
        f"{n_strat} strategies x {sweep_df['rho_deg'].nunique()} roll angles x "
        f"{sweep_df['requirement_arcmin'].nunique()} requirements; rankings at rho = "
        f"{rho:g} deg, requirement {req:g} arcmin; channel {summary.get('channel', '?')}; "
        f"sky {summary.get('sky', '?')}"
    )
    body = []
    # Aggregates table: one row per (rho, requirement).
    agg_rows = []
    for ent in summary.get("by_rho_requirement", []):
        wm, wa = ent.get("weekly_min", {}), ent.get("weekly_mean", {})
        agg_rows.append(
            [
                _fmt(ent.get("rho_deg"), 2),
                _fmt(ent.get("requirement_arcmin"), 2),
                _fmt(wm.get("min")),
                _fmt(wm.get("max")),
                _fmt(wm.get("mean")),
                _fmt(wa.get("min")),
                _fmt(wa.get("max")),
                _fmt(wa.get("mean")),
            ]
        )
    n_comp = summary.get("n_crossing_computations")
    if n_comp is not None:
        body.append(
            f"<p>{_fmt(summary.get('n_strategies', n_strat))} strategies, "
            f"{_fmt(n_comp)} crossing computations in this run: strategies with identical "
            "spin-axis paths (sinusoidal A = 0 at any n and phi is the ecliptic) are "
            "computed once.</p>"
        )
    body.append("<h2>Across strategies</h2>")
    body.append(
        "<p>For each roll angle and requirement: the minimum, maximum and average over the "
        f"{_fmt(n_distinct)} distinct strategies (the A = 0 grid points, all the ecliptic, "
        "once) of the <b>weekly minimum</b> and of the <b>weekly average</b> number of "
        "usable calibrators.</p>"
    )
    body.append(
        _table(
            [
                "rho (deg)",
                "requirement (')",
                "wk-min: min",
                "wk-min: max",
                "wk-min: mean",
                "wk-mean: min",
                "wk-mean: max",
                "wk-mean: mean",
            ],
            agg_rows,
            left=0,
        )
    )

    have_grid = {"amplitude_deg", "periods", "phase_deg"} <= set(sl.columns)
    has_a0 = "amplitude_deg" in sl and bool(
        np.isclose(pd.to_numeric(sl["amplitude_deg"], errors="coerce").to_numpy(float), 0.0).any()
    )
    if have_grid:
        body.append("<h2>Heat maps over amplitude and phase</h2>")
        a0_text = (
            "the A = 0 row is the ecliptic baseline, the same strategy whatever n and phi "
            "(computed once). "
            if has_a0
            else "(the grid has no A = 0: no ecliptic baseline). "
        )
        body.append(
            "<p>Each cell is one sinusoidal strategy (A, phi) at the given n; "
            + a0_text
            + "One colour scale per quantity, from 0 to the largest value of the whole sweep, "
            "shared by every n and every (rho, requirement): equal colours are equal "
            "numbers, and a 1 % difference between strategies looks like one. One block per "
            "(rho, requirement) pair of the sweep; the first is open.</p>"
        )
        lims = {v: heat_limits(sweep_df, v) for v in ("weekly_min", "weekly_mean")}
        pairs = (
            sweep_df[["rho_deg", "requirement_arcmin"]]
            .drop_duplicates()
            .sort_values(["rho_deg", "requirement_arcmin"], ascending=[True, False])
            .to_numpy(float)
        )
        order = sorted(
            pairs.tolist(), key=lambda t: not (np.isclose(t[0], rho) and np.isclose(t[1], req))
        )
        cols = _float_columns(sweep_df, ("rho_deg", "requirement_arcmin", *_HEAT_COLUMNS))
        for k, (r, q) in enumerate(order):
            at = np.isclose(cols["rho_deg"], r) & np.isclose(cols["requirement_arcmin"], q)
            sub = {c: v[at] for c, v in cols.items()}
            wmin = sub["weekly_min"][np.isfinite(sub["weekly_min"])]
            fig = _figure(
                _marked(_fig_heat_pair(sub, lims, r, q), synthetic),
                f"heat maps rho={r:g} requirement={q:g}",
                f"rho = {r:g} deg, requirement {q:g}': weekly minimum (top) and weekly mean "
                "(bottom) of the expected usable calibrators, one column per n.",
            )
            summary_line = (
                f"<summary>rho = {r:g} deg, requirement {q:g}' &mdash; weekly minimum "
                f"{_fmt(wmin.min() if wmin.size else None)} to "
                f"{_fmt(wmin.max() if wmin.size else None)}</summary>"
            )
            body.append(
                f'<details class="heat"{" open" if k == 0 else ""}>{summary_line}{fig}</details>'
            )

    ranked = distinct_strategies(sl).sort_values(["weekly_min", "weekly_mean"], ascending=False)
    best = ranked.head(n_best)
    worst = ranked.tail(n_best).iloc[::-1]
    cols = ["rank", "strategy", "weekly min (ranked by)", "weekly mean", "weekly max", "total"]
    rank_of = {k: i + 1 for i, k in enumerate(ranked.index)}

    def rows_of(df):
        return [
            [
                str(rank_of[i]),
                html.escape(_strategy_label(r)),
                f"<b>{_fmt(r['weekly_min'])}</b>",
                _fmt(r["weekly_mean"]),
                _fmt(r["weekly_max"]),
                _fmt(r["total"], 1),
            ]
            for i, r in df.iterrows()
        ]

    body.append(f"<h2>Best and worst strategies (rho = {rho:g} deg, {req:g}')</h2>")
    body.append(
        "<p><b>Best</b> means the highest <b>weekly minimum</b>: the expected number of usable "
        "calibrators in the strategy's worst complete week, the column the tables are ranked "
        "by; ties are broken by the weekly mean. The A = 0 strategies are one strategy (the "
        f"ecliptic) and are ranked once when their numbers agree. {len(ranked)} distinct strategies.</p>"
    )
    body.append('<div style="display:flex;flex-wrap:wrap;gap:16px">')
    body.append(f"<div><b>best</b>{_table(cols, rows_of(best), left=2)}</div>")
    body.append(f"<div><b>worst</b>{_table(cols, rows_of(worst), left=2)}</div></div>")

    # A few curves stay readable: the best and worst N_CURVES, and the ecliptic baseline.
    cbest, cworst = best.head(N_CURVES), worst.head(N_CURVES)
    base = sl.iloc[0:0]
    if "amplitude_deg" in sl:
        base = sl[np.isclose(sl["amplitude_deg"].to_numpy(float), 0.0)].head(1)
    curves = _select_curves(weekly_curves, pd.concat([cbest, base]), cworst, rho, req)
    if curves:
        labels, kinds = {}, {}
        best_keys = set(cbest.get("strategy_key", []))
        for _, r in pd.concat([cbest, cworst]).iterrows():
            key = r.get("strategy_key", _strategy_label(r))
            kinds[key] = "best" if key in best_keys else "worst"
            labels[key] = f"{kinds[key]}: {_strategy_label(r)}"
        for _, r in base.iterrows():
            key = r["strategy_key"]
            extra = f" (also {kinds[key]})" if key in kinds else ""
            kinds[key], labels[key] = "baseline", f"ecliptic baseline (A = 0){extra}"
        body.append("<h2>Weekly curves of the best and worst strategies</h2>")
        body.append(
            _figure(
                _marked(_fig_curves(curves, labels, kinds), synthetic),
                "weekly curves",
                f"Expected usable calibrators per week (total; log scale, so the weekly minima "
                f"show), rho = {rho:g} deg, requirement {req:g}'. Blue, solid: the "
                f"{len(cbest)} best; red, dashed: the {len(cworst)} worst"
                + ("; black: the ecliptic baseline" if len(base) else "")
                + ". Dotted: one per week.",
            )
        )

    body.append("<h2>sweep.json</h2>")
    body.append(
        "<details><summary>show the full sweep.json</summary>"
        f"<figure><pre>{html.escape(_json_text(summary))}</pre></figure></details>"
    )
    return _page("pointcal strategy sweep", subtitle, "".join(body), synthetic)


def _select_curves(weekly_curves, best, worst, rho, req) -> dict:
    """Weekly total curves for the best then worst strategy keys at (rho, req)."""
    if weekly_curves is None or "strategy_key" not in best:
        return {}
    keys = list(dict.fromkeys(list(best["strategy_key"]) + list(worst["strategy_key"])))
    out = {}
    if isinstance(weekly_curves, pd.DataFrame):
        w = weekly_curves
        if len(w) == 0:
            return {}
        w = w[
            np.isclose(w["rho_deg"].to_numpy(float), rho)
            & np.isclose(w["requirement_arcmin"].to_numpy(float), req)
        ]
        if "complete" in w and w["complete"].astype(bool).any():
            # a partial last week (1.25 d of a 365.25-d year) would draw a false dip
            w = w[w["complete"].astype(bool)]
        for k in keys:
            sub = w[w["strategy_key"] == k].sort_values("week")
            if len(sub):
                out[k] = sub["total"].to_numpy(float)
        return out
    for k in keys:
        v = weekly_curves.get(k)
        if isinstance(v, Mapping):
            v = v.get((rho, req))
        if v is not None:
            out[k] = np.asarray(v, float)
    return out


def write_sweep_report(
    sweep_df: pd.DataFrame,
    sweep_summary: Mapping,
    weekly_curves: Mapping | pd.DataFrame | None,
    path: str | os.PathLike,
    *,
    rho_deg: float | None = None,
    requirement_arcmin: float | None = None,
) -> Path:
    """Write the self-contained HTML report comparing the strategies of a sweep, atomically.

    Parameters
    ----------
    sweep_df : DataFrame
        ``sweep.parquet`` rows: ``strategy_key, strategy, amplitude_deg, periods, phase_deg,
        rho_deg, requirement_arcmin, total, weekly_min, weekly_max, weekly_mean, ...``.
    sweep_summary : dict
        ``sweep.json`` content (``by_rho_requirement`` list, ``sky``...).
    weekly_curves : DataFrame or dict or None
        Long table ``strategy_key, rho_deg, requirement_arcmin, week, total`` (as in
        ``sweep_weekly.parquet``), or ``{strategy_key: array of weekly totals}``.
    path : path-like
        The HTML file.
    rho_deg, requirement_arcmin : float, optional
        The slice shown in the heat maps and rankings (see :func:`choose_slice`).

    Examples
    --------
    >>> write_sweep_report(df, summary, weekly, "reports/sweep/report.html")  # doctest: +SKIP
    """
    text = render_sweep_report(
        sweep_df,
        sweep_summary,
        weekly_curves,
        rho_deg=rho_deg,
        requirement_arcmin=requirement_arcmin,
    )
    return atomic_write_text(path, text)
