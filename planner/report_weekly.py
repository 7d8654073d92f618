"""The weekly availability report (``report.html`` of ``pointcal plan weekly``)."""

from __future__ import annotations

import html
import os
import warnings
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from catalog.atomic import atomic_write_text
from planner.report_html import (
    _COLOURS,
    MAP_NSIDE,
    N_WORST_WEEKS,
    _figure,
    _fmt,
    _get,
    _is_synthetic,
    _page,
    _plain,
    _png,
    _table,
    kv_html,
    phase_columns,
    strategy_text,
    usable_map,
)

# --------------------------------------------------------------------------------------
# weekly report figures
# --------------------------------------------------------------------------------------
#: Named calibrators listed per week in the report (all of them are in crossings.parquet).
N_PER_WEEK = 100
#: The requirement drawn on the weekly plot: at least one usable calibrator a week.
WEEKLY_REQUIREMENT = 1.0


def mission_dates(start, days) -> list[str] | None:
    """Calendar dates (UTC, ``YYYY-MM-DD``) of mission days counted from ``start``.

    None when there is no start date (the plan then counts days from an unnamed day 0).

    Examples
    --------
    >>> mission_dates("2009-08-13", [0.0, 7.0, 365.25])
    ['2009-08-13', '2009-08-20', '2010-08-13']
    >>> mission_dates(None, [0.0]) is None
    True
    """
    if start is None or str(start).strip() == "":
        return None
    from astropy.time import Time, TimeDelta

    try:
        t0 = Time(str(start), scale="utc")
    except ValueError:
        return None
    t = t0 + TimeDelta(np.asarray(days, float), format="jd")
    return [str(x)[:10] for x in np.atleast_1d(t.utc.iso)]


#: The requirement line and the marks of weeks below it (a colour no bar has).
REQUIREMENT_COLOUR = "#7b2cbf"


def _fig_weekly(
    weekly: pd.DataFrame, dates: list[str] | None = None, synthetic: bool = False
) -> bytes:
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    fig, ax = plt.subplots(figsize=(10, 4.0))
    weeks = weekly["week"].to_numpy() if "week" in weekly else np.arange(len(weekly))
    gal = weekly["galactic"].to_numpy(float) if "galactic" in weekly else np.zeros(len(weekly))
    ext = (
        weekly["extragalactic"].to_numpy(float)
        if "extragalactic" in weekly
        else np.zeros(len(weekly))
    )
    b1 = ax.bar(weeks, gal, width=0.85, color=_COLOURS["galactic"], label="galactic")
    b2 = ax.bar(
        weeks, ext, width=0.85, bottom=gal, color=_COLOURS["extragalactic"], label="extragalactic"
    )
    if "complete" in weekly:
        # a partial (e.g. 1.25-day last) week is drawn faded: it is not a full week's count
        for ok, p1, p2 in zip(weekly["complete"].astype(bool), b1, b2, strict=True):
            if not ok:
                for p in (p1, p2):
                    p.set_alpha(0.35)
                    p.set_hatch("//")
    # Linear below one, logarithmic above: the requirement line sits a quarter up the axis
    # instead of hugging the x axis under weeks of a hundred calibrators.
    ax.set_yscale("symlog", linthresh=1.0, linscale=0.6)
    ax.axhline(
        WEEKLY_REQUIREMENT,
        color=REQUIREMENT_COLOUR,  # (not the galactic bars' red)
        lw=1.8,
        ls="--",
        zorder=5,
        label="requirement: 1 usable calibrator / week",
    )
    total = gal + ext
    low = total < WEEKLY_REQUIREMENT
    if "complete" in weekly:  # a partial week is not "a week below one" (as the headline)
        low &= weekly["complete"].to_numpy(bool)
    if low.any():
        ax.plot(
            weeks[low], np.full(low.sum(), 0.08), "v", color=REQUIREMENT_COLOUR, ms=6, zorder=6,
            label="week below one",
        )  # fmt: skip
    ax.set_ylim(0, max(2.0, float(np.nanmax(total, initial=1.0)) * 1.6))
    ax.set_xlabel("mission week")
    # weeks are whole numbers: no 0.5-week ticks on a short mission's chart
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel("expected usable calibrators")
    ax.set_xlim(weeks.min() - 0.8 if len(weeks) else -1, weeks.max() + 0.8 if len(weeks) else 1)
    handles, labels = ax.get_legend_handles_labels()
    if "complete" in weekly and not weekly["complete"].all():
        from matplotlib.patches import Patch

        handles.append(Patch(facecolor="#bbbbbb", alpha=0.35, hatch="//", label="partial week"))
        labels.append("partial week")
    ax.legend(
        handles, labels, loc="upper center", bbox_to_anchor=(0.5, -0.14), frameon=False,
        ncol=len(handles), fontsize=9,
    )  # fmt: skip
    ax.grid(axis="y", alpha=0.3, which="both")
    if dates is not None and len(weeks):
        step = max(1, int(round(len(weeks) / 6)))
        ticks = weeks[::step]
        top = ax.secondary_xaxis("top")
        top.set_xticks(ticks)
        top.set_xticklabels([dates[int(i)] for i in range(0, len(weeks), step)], fontsize=8)
        top.set_xlabel("week starting (UTC)", fontsize=9)
    return _png(fig, synthetic)


def _fig_phase(weekly: pd.DataFrame, synthetic: bool = False) -> bytes | None:
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    cols = phase_columns(weekly)
    if not cols:
        return None
    names = [c[0] for c in cols]
    lo = np.array([c[1] for c in cols])
    hi = np.array([c[2] for c in cols])
    data = weekly[names].to_numpy(float)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10.5, 3.8), gridspec_kw={"width_ratios": [1, 1.6]})
    a1.bar((lo + hi) / 2, data.sum(axis=0), width=(hi - lo) * 0.9, color="#6b8e23")
    a1.set_xlabel("phase psi (deg, folded 0-90)")
    a1.set_ylabel("expected usable calibrators, mission")
    a1.set_xlim(lo.min(), hi.max())
    a1.grid(axis="y", alpha=0.3)
    weeks = weekly["week"].to_numpy() if "week" in weekly else np.arange(len(weekly))
    w0 = weeks.min() - 0.5 if len(weeks) else 0
    w1 = weeks.max() + 0.5 if len(weeks) else 1
    im = a2.imshow(
        data.T,
        origin="lower",
        aspect="auto",
        cmap="viridis",
        extent=(w0, w1, lo.min(), hi.max()),
    )
    a2.set_xlabel("mission week")
    a2.xaxis.set_major_locator(MaxNLocator(integer=True))
    a2.set_ylabel("phase (deg)")
    fig.colorbar(im, ax=a2, label="expected usable / week / bin")
    fig.tight_layout()
    return _png(fig, synthetic)


def _snr_values(crossings: pd.DataFrame) -> np.ndarray | None:
    for col in ("snr", "snr_857"):
        if col in crossings.columns:
            return pd.to_numeric(crossings[col], errors="coerce").to_numpy(float)
    return None


def snr_histogram(crossings: pd.DataFrame, edges) -> tuple[np.ndarray, np.ndarray]:
    """Per SNR bin: passages with ``P_use > 0`` and their expected usable number (sum P_use).

    Examples
    --------
    >>> x = pd.DataFrame({"snr": [6.0, 12.0, 15.0, 3.0], "p_use": [0.5, 1.0, 0.25, 0.0]})
    >>> n, w = snr_histogram(x, [1, 10, 100])
    >>> n.tolist(), w.tolist()
    ([1, 2], [0.5, 1.25])
    """
    snr = _snr_values(crossings)
    p = pd.to_numeric(crossings["p_use"], errors="coerce").to_numpy(float)
    ok = np.isfinite(snr) & np.isfinite(p) & (p > 0)
    n, _ = np.histogram(snr[ok], bins=edges)
    w, _ = np.histogram(snr[ok], bins=edges, weights=p[ok])
    return n.astype(np.int64), w


def _fig_snr(crossings: pd.DataFrame, channel: str, synthetic: bool = False) -> bytes | None:
    import matplotlib.pyplot as plt

    snr = _snr_values(crossings)
    if snr is None or "p_use" not in crossings:
        return None
    p = pd.to_numeric(crossings["p_use"], errors="coerce").to_numpy(float)
    ok = np.isfinite(snr) & (snr > 0) & (p > 0)
    if not ok.any():
        return None
    lo = max(1.0, float(np.nanmin(snr[ok])) * 0.9)
    hi = float(np.nanmax(snr[ok])) * 1.1
    edges = np.geomspace(lo, max(hi, lo * 2), 31)
    n, w = snr_histogram(crossings, edges)
    fig, ax = plt.subplots(figsize=(10, 3.4))
    ax.stairs(n, edges, color="#7a8294", lw=1.2, label="passages with P_use > 0")
    ax.stairs(w, edges, fill=True, color="#4f81bd", alpha=0.8, label="expected usable (sum P_use)")
    ax.set_xscale("log")
    ax.set_xlabel(f"SNR at {channel} (peak amplitude / binned-ring noise)")
    ax.set_ylabel("passages per bin")
    ax.grid(alpha=0.3, which="both")
    ax.legend(frameon=False, fontsize=9)
    return _png(fig, synthetic)


def _split_at_wrap(lon_deg: np.ndarray, lat_deg: np.ndarray):
    """A great circle as one curve that does not cross the map edge (l = 180 deg).

    A great circle other than a meridian has one latitude per longitude, so ordering its
    points by longitude in [-180, 180) draws it without a jump across the map.
    """
    lon = (np.asarray(lon_deg) + 180.0) % 360.0 - 180.0
    order = np.argsort(lon)
    return [(lon[order], np.asarray(lat_deg)[order])]


def _ecliptic_in_galactic(n: int = 721) -> tuple[np.ndarray, np.ndarray]:
    """Galactic (l, b) in degrees of the ecliptic (J2000)."""
    import astropy.units as u
    from astropy.coordinates import BarycentricTrueEcliptic, SkyCoord

    lam = np.linspace(0.0, 360.0, n)
    c = SkyCoord(
        lon=lam * u.deg, lat=np.zeros(n) * u.deg, frame=BarycentricTrueEcliptic(equinox="J2000")
    ).galactic
    return c.l.deg, c.b.deg


def _fig_map(crossings: pd.DataFrame, title: str, synthetic: bool = False) -> bytes:
    import healpy as hp
    import matplotlib.pyplot as plt

    m = usable_map(crossings)
    shown = np.where(m > 0, m, hp.UNSEEN)
    kw = {}
    if np.any(m > 0):
        kw = {"min": 0.0, "max": float(np.percentile(m[m > 0], 99))}
    # healpy makes its own figure (it warns when handed an existing one); take it back.
    with warnings.catch_warnings():
        # healpy's own use of deprecated matplotlib colormap setters: not ours to fix.
        warnings.simplefilter("ignore", PendingDeprecationWarning)
        hp.mollview(
            shown,
            title=title,
            unit="sum of P_use per pixel",
            coord="G",
            cmap="inferno_r",
            badcolor="#e6e9ef",
            bgcolor="white",
            format="%.3g",
            **kw,
        )
        # the map's own axes draw the overlays: healpy's module-level graticule, projplot
        # and projtext redraw the whole figure after each call (~0.1 s each, 1.3 s here)
        ax = plt.gca()
        ax.graticule(dpar=30, dmer=60, alpha=0.4)
        lon = np.linspace(-179.9, 179.9, 361)
        ax.projplot(lon, np.zeros_like(lon), "-", color="#2a9d8f", lw=1.6, lonlat=True)
        for el, eb in _split_at_wrap(*_ecliptic_in_galactic()):
            ax.projplot(el, eb, "--", color="#1d4ed8", lw=1.6, lonlat=True)
        for l_deg in (120, 60, 0, -60, -120):
            ax.projtext(
                l_deg, -4, f"{l_deg % 360:g}°", lonlat=True, fontsize=8, ha="center", va="top"
            )
        for b_deg in (-60, -30, 30, 60):
            ax.projtext(179.5, b_deg, f"{b_deg:+g}°", lonlat=True, fontsize=8, ha="left")
    fig = plt.gcf()
    fig.text(0.5, 0.16, "galactic longitude l (increasing to the left)", ha="center", fontsize=9)
    fig.text(0.0, 0.55, "galactic latitude b", rotation=90, va="center", fontsize=9)
    fig.text(
        0.5,
        0.0,
        "solid green: galactic plane (b = 0); dashed blue: ecliptic",
        ha="center",
        fontsize=9,
    )
    return _png(fig, synthetic)


# --------------------------------------------------------------------------------------
# weekly report
# --------------------------------------------------------------------------------------
def _summary_stats(weekly: pd.DataFrame, col: str) -> dict:
    v = weekly[col].to_numpy(float) if col in weekly else np.zeros(0)
    if v.size == 0:
        return {"total": 0.0, "weekly_min": None, "weekly_max": None, "weekly_mean": None}
    return {
        "total": float(v.sum()),
        "weekly_min": float(v.min()),
        "weekly_max": float(v.max()),
        "weekly_mean": float(v.mean()),
    }


def _complete(weekly: pd.DataFrame) -> pd.DataFrame:
    """The complete weeks (``complete`` column), or all weeks when there is none."""
    if "complete" in weekly and weekly["complete"].astype(bool).any():
        return weekly[weekly["complete"].astype(bool)]
    return weekly


def _provenance_html(prov: Mapping, summary: Mapping) -> str:
    """The inputs as a readable table (nested tables for strategy and settings)."""
    first = (
        "sky",
        "label",
        "channel",
        "flux_columns",
        "catalog",
        "catalog_source",
        "galaxy_sed_model",
    )
    ordered = {k: prov[k] for k in first if k in prov}
    ordered.update({k: v for k, v in prov.items() if k not in ordered})
    if "sky" not in ordered and summary.get("sky") is not None:
        ordered = {"sky": summary["sky"], **ordered}
    if "strategy" not in ordered and summary.get("strategy") is not None:
        ordered["strategy"] = summary["strategy"]
    return f"<figure>{kv_html(ordered)}</figure>"


def _week_label(week: int, dates: list[str] | None, end_dates: list[str] | None) -> str:
    if dates is None:
        return f"week {week}"
    return f"week {week} ({dates[week]} to {end_dates[week]})"


def _week_details(
    crossings: pd.DataFrame, weekly: pd.DataFrame, start, dates, end_dates, channel: str
) -> str:
    """Per week, the named calibrators with P_use > 0: one collapsible block a week."""
    need = {"week", "name", "p_use"}
    if not need <= set(crossings.columns) or "week" not in weekly:
        return "<p>The crossings table has no per-passage names; see crossings.parquet.</p>"
    snr = _snr_values(crossings)
    x = pd.DataFrame(
        {
            "week": crossings["week"].to_numpy(np.int64),
            "name": crossings["name"].astype(str).to_numpy(),
            "cls": crossings["class"].astype(str).to_numpy()
            if "class" in crossings
            else np.full(len(crossings), ""),
            "day": pd.to_numeric(crossings.get("time_days", np.nan), errors="coerce"),
            "snr": snr if snr is not None else np.full(len(crossings), np.nan),
            "phase": pd.to_numeric(crossings.get("phase_deg", np.nan), errors="coerce"),
            "p": pd.to_numeric(crossings["p_use"], errors="coerce").to_numpy(float),
        }
    )
    x = x[x["p"] > 0].sort_values(["week", "p"], ascending=[True, False], kind="stable")
    groups = dict(tuple(x.groupby("week", sort=True)))
    header = ["calibrator", "class", "day", "SNR (" + channel + ")", "phase (deg)", "P_use"]
    if dates is not None:
        header[2] = "date"
    out = []
    for _, w in weekly.iterrows():
        week = int(w["week"])
        g = groups.get(week)
        n = 0 if g is None else len(g)
        total = float(w.get("total", 0.0))
        partial = not bool(w.get("complete", True))
        if partial:
            flag = f" &mdash; a partial week ({float(w.get('days', 0.0)):.2f} days)"
        else:
            flag = " &mdash; below one" if total < 1.0 else ""
        n_all = int(w["n_passages"]) if "n_passages" in w and pd.notna(w["n_passages"]) else None
        of_all = f" of {n_all:,} in all" if n_all is not None else ""
        summary = (
            f"<summary><b>{html.escape(_week_label(week, dates, end_dates))}</b>: "
            f"{total:.2f} expected usable from {n:,} passage{'s' if n != 1 else ''} with "
            f"P_use &gt; 0{of_all}{flag}</summary>"
        )
        if g is None:
            out.append(f"<details>{summary}<p>No usable passage.</p></details>")
            continue
        shown = g.head(N_PER_WEEK)
        if dates is not None:
            day_txt = mission_dates(start, shown["day"].to_numpy(float)) or []
        else:
            day_txt = [_fmt(d, 1) for d in shown["day"]]
        rows = [
            [
                html.escape(r.name_),
                html.escape(r.cls),
                day_txt[k] if k < len(day_txt) else "",
                _fmt(r.snr, 1),
                _fmt(r.phase, 1),
                _fmt(r.p, 3),
            ]
            for k, r in enumerate(shown.rename(columns={"name": "name_"}).itertuples())
        ]
        more = (
            f"<p>{n - N_PER_WEEK} more passages with a smaller P_use are in crossings.parquet.</p>"
            if n > N_PER_WEEK
            else ""
        )
        out.append(f"<details>{summary}{_table(header, rows, left=3)}{more}</details>")
    return "".join(out)


def render_weekly_report(result) -> str:
    """HTML text of the weekly availability report of ``result`` (a ``WeeklyResult``).

    See :func:`write_weekly_report`, which writes it to a file atomically.
    """
    weekly = _get(result, "weekly")
    crossings = _get(result, "crossings")
    summary = dict(_get(result, "summary", {}) or {})
    prov = dict(_get(result, "provenance", {}) or {})
    if weekly is None:
        weekly = pd.DataFrame(columns=["week", "galactic", "extragalactic", "total"])
    if crossings is None:
        crossings = pd.DataFrame(columns=["glon_deg", "glat_deg", "p_use"])
    synthetic = _is_synthetic(prov, summary)
    settings = prov.get("settings") if isinstance(prov.get("settings"), Mapping) else {}
    start = settings.get("start", prov.get("start"))
    channel = str(summary.get("channel") or prov.get("channel") or "857 GHz")
    dates = end_dates = None
    if "start_day" in weekly and len(weekly):
        sd = weekly["start_day"].to_numpy(float)
        dd = weekly["days"].to_numpy(float) if "days" in weekly else np.full(sd.size, 7.0)
        dates = mission_dates(start, sd)
        # the last day each week holds (a week of 7 days from 08-13 ends on 08-19)
        end_dates = mission_dates(start, sd + dd - 1e-6)

    tot = _summary_stats(_complete(weekly), "total")
    tot["total"] = _summary_stats(weekly, "total")["total"]
    for k in ("total", "weekly_min", "weekly_max", "weekly_mean"):
        if summary.get(k) is not None:
            tot[k] = summary[k]
    below = summary.get("weeks_below_one")
    if below is None and "total" in weekly:
        below = int((_complete(weekly)["total"].to_numpy(float) < 1.0).sum())

    strat = prov.get("strategy", summary.get("strategy")) or {}
    strat_text = strategy_text(strat)
    rho = summary.get("rho_deg", prov.get("rho_deg"))
    req = summary.get("requirement_arcmin", prov.get("requirement_arcmin"))
    inst = prov.get("instrument")
    inst_name = (
        inst.get("name") if isinstance(inst, Mapping) else (inst or prov.get("instrument_name"))
    )
    when = f"from {dates[0]}" if dates else "from mission day 0 (no start date given)"
    subtitle = html.escape(
        f"strategy {strat_text}; roll angle rho = {_plain(rho)} deg; roll-error requirement "
        f"{_plain(req)} arcmin; instrument {inst_name or 'unknown'}, channel {channel}; "
        f"{len(weekly)} weeks {when}; sky {prov.get('sky', summary.get('sky', 'unknown'))}"
    )

    cards = [
        ("total expected usable", _fmt(tot["total"], 1)),
        ("weekly minimum", _fmt(tot["weekly_min"])),
        ("weekly mean", _fmt(tot["weekly_mean"])),
        ("weekly maximum", _fmt(tot["weekly_max"])),
        ("weeks below one", _fmt(below if below is None else int(below))),
    ]
    body = [
        '<p class="links">Data beside this page: <a href="weekly.csv">weekly.csv</a> '
        "(one row per week) &middot; "
        '<a href="crossings.parquet">crossings.parquet</a> (one row per passage, with its '
        'SNR and P_use) &middot; <a href="summary.json">summary.json</a> &middot; '
        '<a href="provenance.json">provenance.json</a></p>'
    ]
    body.append('<div class="cards">')
    body += [
        f'<div class="card"><div class="v">{v}</div><div class="k">{k}</div></div>'
        for k, v in cards
    ]
    body.append("</div>")
    if len(weekly) and "complete" in weekly and not weekly["complete"].all():
        part = weekly[~weekly["complete"].astype(bool)]
        n_full = int(weekly["complete"].astype(bool).sum())
        body.append(
            f"<p>The total counts every passage of the mission, the partial week"
            f"{'s' if len(part) > 1 else ''} included ("
            + ", ".join(
                f"week {int(r['week'])}: {float(r.get('days', 0.0)):.2f} days, "
                f"{float(r['total']):.2f}"
                for _, r in part.iterrows()
            )
            + (
                f"); the weekly minimum, mean and maximum are over the {n_full} complete "
                f"week{'s' if n_full != 1 else ''}.</p>"
                if n_full
                # (no complete week: the figures describe the partial one, see _complete)
                else "); the mission is shorter than a week: the weekly minimum, mean and "
                "maximum describe its partial week.</p>"
            )
        )

    rows = []
    for cls in ("galactic", "extragalactic", "total"):
        s = summary.get(cls) if cls != "total" else summary
        st = _summary_stats(_complete(weekly), cls)
        st["total"] = _summary_stats(weekly, cls)["total"]
        if isinstance(s, Mapping):
            st.update({k: s[k] for k in st if s.get(k) is not None})
        rows.append(
            [
                cls,
                _fmt(st["total"], 1),
                _fmt(st["weekly_min"]),
                _fmt(st["weekly_mean"]),
                _fmt(st["weekly_max"]),
            ]
        )
    body.append(_table(["class", "total", "weekly min", "weekly mean", "weekly max"], rows))

    body.append("<h2>Weekly availability</h2>")
    body.append(
        _figure(
            _fig_weekly(weekly, dates, synthetic),
            "weekly bar chart",
            "Expected number of usable calibrators per week (sum of P_use over the passages "
            "of that week), galactic and extragalactic stacked; the axis is linear below one "
            "and logarithmic above, so on the logarithmic part the two segments' heights are "
            "not in proportion to their numbers (the table above, weekly.csv and the week "
            "blocks below give them). Violet dashed line: the requirement of one usable "
            "calibrator a week; violet triangles: weeks below it. Faded, hatched: a partial week (left out "
            "of the weekly statistics)."
            + (" Top axis: the date each week starts." if dates else ""),
        )
    )
    ph = _fig_phase(weekly, synthetic)
    body.append("<h2>Availability by phase</h2>")
    if ph is not None:
        body.append(
            _figure(
                ph,
                "availability by phase",
                "Left: mission total per 10&deg; phase bin (phase folded to 0&ndash;90&deg;, "
                "measured from the plane through the two spin-axis positions). Right: per week "
                "and phase bin.",
            )
        )
    else:
        body.append("<p>No phase-bin columns in the weekly table.</p>")

    snr_png = _fig_snr(crossings, channel, synthetic)
    body.append("<h2>SNR of the usable passages</h2>")
    if snr_png is not None:
        body.append(
            _figure(
                snr_png,
                "SNR distribution of usable passages",
                f"SNR in the planned channel ({html.escape(channel)}) of the passages with "
                "P_use &gt; 0: their number per bin (grey outline) and their expected usable "
                "number, the sum of P_use (blue); logarithmic bins.",
            )
        )
    else:
        body.append("<p>No usable passage, or no SNR column in the crossings.</p>")

    body.append("<h2>Where the usable calibrators are</h2>")
    body.append(
        _figure(
            _fig_map(
                crossings, f"usable calibrators, {strat_text} (galactic coordinates)", synthetic
            ),
            "HEALPix map of usable calibrators",
            f"HEALPix map (NSIDE {MAP_NSIDE}, galactic coordinates, Mollweide, l = 0 at the "
            "centre, longitude increasing to the left, graticule every 60&deg; in l and "
            "30&deg; in b): sum of P_use over all passages of the sources in each pixel; the "
            "colour scale saturates at the 99th percentile of the non-empty pixels. Grey: no "
            "usable passage. Solid green: the galactic plane; dashed blue: the ecliptic.",
        )
    )

    body.append("<h2>Worst weeks</h2>")
    if len(weekly) and "total" in weekly:
        full = _complete(weekly)
        if len(full) < len(weekly):
            body.append(
                "<p>Complete weeks only (the partial last week is left out, as in the "
                "weekly minimum / mean / maximum).</p>"
            )
        worst = full.sort_values(["total", "week"] if "week" in full else ["total"]).head(
            N_WORST_WEEKS
        )
        wrows = []
        for i, r in worst.iterrows():
            pos = weekly.index.get_loc(i)
            wrows.append(
                [
                    _fmt(int(r["week"])) if "week" in r else "",
                    (f"{dates[pos]} to {end_dates[pos]}" if dates else _fmt(r.get("start_day"), 1)),
                    _fmt(r.get("galactic")),
                    _fmt(r.get("extragalactic")),
                    _fmt(r.get("total")),
                ]
            )
        head = ["week", "dates (UTC)" if dates else "start day"]
        body.append(_table(head + ["galactic", "extragalactic", "total"], wrows, left=2))
    else:
        body.append("<p>No weeks.</p>")

    body.append("<h2>Calibrators week by week</h2>")
    body.append(
        "<p>Open a week to see its calibrators: name, class, date of the passage, SNR in "
        f"the planned channel ({html.escape(channel)}), phase and P_use, most useful first "
        f"(at most {N_PER_WEEK} a week).</p>"
    )
    body.append(_week_details(crossings, weekly, start, dates, end_dates, channel))

    body.append("<h2>Inputs and provenance</h2>")
    body.append(_provenance_html(prov, summary))
    return _page("pointcal weekly calibrator availability", subtitle, "".join(body), synthetic)


def write_weekly_report(result, path: str | os.PathLike) -> Path:
    """Write the self-contained HTML report of a weekly plan, atomically.

    Parameters
    ----------
    result : WeeklyResult
        With ``weekly`` (columns ``week, start_day, galactic, extragalactic, total`` and
        ``phase_LO_HI`` bins), ``crossings`` (with ``p_use`` and ``glon_deg/glat_deg`` or
        ``ra_deg/dec_deg``), ``summary`` (summary.json dict) and ``provenance`` (dict).
    path : path-like
        The HTML file to write (its folder is created).

    Returns
    -------
    Path
        ``path``.

    Examples
    --------
    >>> write_weekly_report(result, "reports/ecliptic/report.html")  # doctest: +SKIP
    """
    from catalog.errors import InputError  # noqa: PLC0415

    missing = [
        k for k in ("weekly", "crossings", "summary", "provenance") if not hasattr(result, k)
    ]
    if missing:
        raise InputError(
            f"result: got {type(result).__name__}, without {', '.join(missing)}; expected the "
            "WeeklyResult that plan_weekly returns"
        )
    p = Path(path)
    if p.is_dir() or p.suffix.lower() not in (".html", ".htm"):
        raise InputError(
            f"path: {p} is {'a folder' if p.is_dir() else 'not an .html file'}; expected the "
            "report's file name, e.g. reports/ecliptic/report.html (write_weekly_outputs "
            "takes a folder and writes the report there with the tables)"
        )
    text = render_weekly_report(result)
    return atomic_write_text(p, text)
