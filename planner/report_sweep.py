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
    _png,
    _table,
)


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


def _canvas_png(fig) -> bytes:
    """PNG of what the figure's Agg canvas holds now (no new drawing)."""
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.asarray(fig.canvas.buffer_rgba())).save(buf, format="png")
    return buf.getvalue()


def _grid(sub: pd.DataFrame, value: str) -> pd.DataFrame:
    """``value`` over (amplitude rows, phase columns), the mean where a cell has several
    rows: ``pivot_table(index="amplitude_deg", columns="phase_deg", values=value)`` for
    finite values, without its groupby (60 of them per report)."""
    v = pd.to_numeric(sub[value], errors="coerce").to_numpy(float)
    a = sub["amplitude_deg"].to_numpy(float)
    p = sub["phase_deg"].to_numpy(float)
    ok = np.isfinite(v) & np.isfinite(a) & np.isfinite(p)
    a_ax, ia = np.unique(a[ok], return_inverse=True)
    p_ax, ip = np.unique(p[ok], return_inverse=True)
    cell = ia * p_ax.size + ip
    total = np.bincount(cell, weights=v[ok], minlength=a_ax.size * p_ax.size)
    count = np.bincount(cell, minlength=a_ax.size * p_ax.size)
    with np.errstate(invalid="ignore"):
        z = (total / count).reshape(a_ax.size, p_ax.size)
    return pd.DataFrame(z, index=pd.Index(a_ax), columns=pd.Index(p_ax))


class _HeatFigure:
    """The heat-map figure of :func:`_fig_heat_pair`, laid out once and redrawn per pair.

    Every (rho, requirement) pair of a sweep has the same grid of strategies, so the axes,
    ticks, labels and colour bars (most of matplotlib's cost) are built for the first pair
    only; the next pairs change the images, the cell values and the titles.
    """

    METRICS = (("weekly_min", "weekly minimum"), ("weekly_mean", "weekly mean"))

    def __init__(self):
        self.fig = None
        self.signature = None

    def close(self) -> None:
        import matplotlib.pyplot as plt

        if self.fig is not None:
            plt.close(self.fig)
        self.fig, self.signature = None, None

    def render(self, sl: pd.DataFrame, lims: Mapping[str, tuple], rho: float, req: float):
        periods = np.unique(sl["periods"].to_numpy(float))
        grids = {}
        for row, (value, _) in enumerate(self.METRICS):
            for col, n in enumerate(periods):
                sub = sl[np.isclose(sl["periods"].to_numpy(float), n)]
                grids[row, col] = _grid(sub, value)
        signature = (
            tuple(periods),
            tuple((tuple(g.index), tuple(g.columns)) for g in grids.values()),
            tuple(tuple(lims[v]) for v, _ in self.METRICS),
        )
        if signature != self.signature:
            self.close()
            self._build(periods, grids, lims)
            self.signature = signature
        fig = self.fig
        # the static parts (axes, ticks, labels, colour bars) from the first drawing; only
        # the images (which cover their axes), the cell values and the title are drawn again
        fig.canvas.restore_region(self.background)
        for (row, col), piv in grids.items():
            z = piv.to_numpy(float)
            im = self.images[row, col]
            im.set_data(z)
            ax = im.axes
            ax.draw_artist(im)
            for sp in ax.spines.values():
                ax.draw_artist(sp)
            vmin, vmax = lims[self.METRICS[row][0]]
            mid = 0.5 * (vmin + vmax)
            for (i, j), t in self.cells[row, col].items():
                v = z[i, j]
                t.set_text(f"{v:.3g}" if np.isfinite(v) else "")
                t.set_color("white" if v < mid else "black")
                ax.draw_artist(t)
        fig.draw_artist(self.title_band)
        self.title.set_text(f"rho = {rho:g} deg, requirement {req:g} arcmin")
        fig.draw_artist(self.title)
        return _canvas_png(fig)

    def _build(self, periods, grids, lims) -> None:
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(
            2,
            len(periods),
            figsize=(4.2 * len(periods) + 1.2, 6.4),
            squeeze=False,
            layout="constrained",
        )
        self.images, self.cells = {}, {}
        for row, (value, label) in enumerate(self.METRICS):
            vmin, vmax = lims[value]
            for col, n in enumerate(periods):
                ax = axes[row, col]
                piv = grids[row, col]
                a = piv.index.to_numpy(float)
                p = piv.columns.to_numpy(float)
                z = piv.to_numpy(float)
                self.images[row, col] = ax.imshow(
                    z,
                    origin="lower",
                    aspect="auto",
                    cmap="viridis",
                    interpolation="nearest",
                    vmin=vmin,
                    vmax=vmax,
                )
                cells = {}
                if z.size <= 160:  # small grids: print the value in each cell
                    for i, j in np.ndindex(z.shape):
                        cells[i, j] = ax.text(
                            j, i, "", ha="center", va="center", fontsize=6 if z.shape[1] > 8 else 7
                        )
                self.cells[row, col] = cells
                ax.set_xticks(range(len(p)))
                ax.set_xticklabels(
                    [f"{v:g}" for v in p], rotation=90 if len(p) > 8 else 0, fontsize=7
                )
                ax.set_yticks(range(len(a)))
                ax.set_yticklabels([f"{v:g}" for v in a], fontsize=7)
                if row == 1:
                    ax.set_xlabel("phase phi (deg)")
                if col == 0:
                    ax.set_ylabel(f"{label}\namplitude A (deg)")
                ax.set_title(f"{label}, n = {n:g} per year", fontsize=9)
            fig.colorbar(
                self.images[row, 0],
                ax=list(axes[row]),
                label="usable calibrators / week",
                shrink=0.9,
            )
        self.title = fig.suptitle("rho = 0 deg, requirement 0 arcmin", fontsize=10)
        fig.set_dpi(96)
        # lay out and draw once (a title of the usual size), then keep the positions; the
        # images are redrawn whole for every pair, and the title's band (nothing else is
        # there) is painted over with the figure's colour before the next title
        fig.canvas.draw()
        fig.set_layout_engine("none")
        box = self.title.get_window_extent()
        inv = fig.transFigure.inverted()
        (_, y0), (_, y1) = inv.transform([(0, box.y0 - 2), (0, box.y1 + 2)])
        self.title_band = plt.Rectangle(
            (0, y0),
            1,
            y1 - y0,
            transform=fig.transFigure,
            facecolor=fig.get_facecolor(),
            edgecolor="none",
            figure=fig,
        )
        self.background = fig.canvas.copy_from_bbox(fig.bbox)
        self.fig = fig


def _fig_heat_pair(
    sl: pd.DataFrame, lims: Mapping[str, tuple], rho: float, req: float, canvas=None
) -> bytes:
    """Heat maps over (phase, amplitude) of weekly min and mean, one column per n.

    ``canvas`` (a ``_HeatFigure``) is reused from one call to the next when given.
    """
    if canvas is not None:
        return canvas.render(sl, lims, rho, req)
    own = _HeatFigure()
    try:
        return own.render(sl, lims, rho, req)
    finally:
        own.close()


def _fig_curves(
    curves: Mapping[str, np.ndarray],
    labels: Mapping[str, str],
    kinds: Mapping[str, str] | None = None,
) -> bytes:
    """Weekly totals of a few strategies; ``kinds[key]`` is best / worst / baseline."""
    import matplotlib.pyplot as plt

    kinds = dict(kinds or {})
    style = {
        "best": {"cmap": plt.get_cmap("Blues"), "ls": "-"},
        "worst": {"cmap": plt.get_cmap("Reds"), "ls": "--"},
    }
    count = {"best": 0, "worst": 0}
    n_kind = {k: sum(1 for v in kinds.values() if v == k) for k in count}
    fig, ax = plt.subplots(figsize=(10, 4.2))
    for key, y in curves.items():
        y = np.asarray(y, float)
        kind = kinds.get(key, "best")
        if kind == "baseline":
            ax.plot(np.arange(y.size), y, color="k", lw=2.2, label=labels.get(key, key))
            continue
        st = style.get(kind, style["best"])
        i = count.get(kind, 0)
        count[kind] = i + 1
        shade = 0.95 - 0.45 * i / max(n_kind.get(kind, 1) - 1, 1)
        ax.plot(
            np.arange(y.size),
            y,
            lw=1.6,
            ls=st["ls"],
            color=st["cmap"](shade),
            label=labels.get(key, key),
        )
    ax.axhline(1.0, color="k", lw=0.8, ls=":")
    ax.set_yscale("log")
    ax.set_xlabel("mission week")
    ax.set_ylabel("expected usable calibrators (log scale)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, frameon=False, ncol=2, loc="upper center", bbox_to_anchor=(0.5, -0.14))
    return _png(fig)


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
        "<p>For each roll angle and requirement: the minimum, maximum and average over all "
        "strategies of the <b>weekly minimum</b> and of the <b>weekly average</b> number of "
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
    if have_grid:
        body.append("<h2>Heat maps over amplitude and phase</h2>")
        body.append(
            "<p>Each cell is one sinusoidal strategy (A, phi) at the given n; the A = 0 row is "
            "the ecliptic baseline, the same strategy whatever n and phi (computed once). "
            "One colour scale per quantity, from 0 to the largest value of the whole sweep, "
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
        canvas = _HeatFigure()
        try:
            for k, (r, q) in enumerate(order):
                sub = sweep_df[
                    np.isclose(sweep_df["rho_deg"].to_numpy(float), r)
                    & np.isclose(sweep_df["requirement_arcmin"].to_numpy(float), q)
                ]
                fig = _figure(
                    _fig_heat_pair(sub, lims, r, q, canvas=canvas),
                    f"heat maps rho={r:g} requirement={q:g}",
                    f"rho = {r:g} deg, requirement {q:g}': weekly minimum (top) and weekly mean "
                    "(bottom) of the expected usable calibrators, one column per n.",
                )
                summary_line = (
                    f"<summary>rho = {r:g} deg, requirement {q:g}' &mdash; weekly minimum "
                    f"{_fmt(sub['weekly_min'].min())} to {_fmt(sub['weekly_min'].max())}</summary>"
                )
                body.append(
                    f'<details class="heat"{" open" if k == 0 else ""}>{summary_line}{fig}</details>'
                )
        finally:
            canvas.close()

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
                _fig_curves(curves, labels, kinds),
                "weekly curves",
                f"Expected usable calibrators per week (total; log scale, so the weekly minima "
                f"show), rho = {rho:g} deg, requirement {req:g}'. Blue, solid: the "
                f"{len(cbest)} best; red, dashed: the {len(cworst)} worst; black: the ecliptic "
                "baseline. Dotted: one per week.",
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
