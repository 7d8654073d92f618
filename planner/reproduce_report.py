"""Markdown and self-contained HTML renderings of a :class:`planner.reproduce.Reproduction`.

The HTML uses the style of the other pointcal reports (:mod:`planner.report_html`): inline CSS,
figures inlined as PNG ``data:`` URIs, nothing loaded from anywhere.
"""

from __future__ import annotations

import html
import math
from datetime import UTC, datetime

import numpy as np

from planner import report_html as _report
from planner.reproduce_compare import shown_text

_VERDICT_CSS = """
.v-reproduced{background:#d8f0dc;color:#185c27;font-weight:600}
.v-within-noise{background:#fdf1cf;color:#6b4d00;font-weight:600}
.v-differs{background:#f8d7d5;color:#8a1c15;font-weight:600}
td.reason{text-align:left;color:#3b4252;font-size:0.9em;max-width:430px}
.note{color:#5a6273;font-size:0.9em}
"""

SYNTHETIC_TEXT = (
    "these counts come from the offline synthetic IRAS-like sky (a model of the sky "
    "calibrated to published catalogue statistics), not from the real IRAS Point Source "
    "Catalog; run with --catalog FILE for a real catalogue."
)


def _value_text(x, decimals) -> str:
    """A value as printed: the study's digits for published values, two more for ours."""
    if x is None:
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, (int, np.integer)):
        return f"{int(x)}"
    if isinstance(x, str):
        return x
    xf = float(x)
    if not math.isfinite(xf):
        return "–"
    d = 3 if decimals is None else int(decimals)
    return f"{xf:.{d}f}"


def _row_cells(r) -> list[str]:
    d = r.decimals
    ours_d = None if d is None else d + 2 if d > 0 else 1
    if isinstance(r.ours, (int, np.integer)) and isinstance(r.published, (int, np.integer)):
        ours_d = 0  # counts: an integer difference
    ours_text = _value_text(r.ours, ours_d)
    if d is not None and d > 0 and isinstance(r.ours, float) and math.isfinite(r.ours):
        # as many digits as it takes for the text to round like the value (3.7498, not 3.750)
        ours_text = shown_text(r.ours, d)
    diff = "–" if r.difference is None else _value_text(r.difference, ours_d)
    if r.difference is not None and r.difference > 0:
        diff = "+" + diff
    noise = "–" if r.noise is None else f"{r.noise:.3g}"
    verdict = r.verdict if r.kind == "computed" else f"{r.verdict} ({r.kind})"
    return [
        r.key, r.unit or "–", _value_text(r.published, d), ours_text, diff, noise, verdict,
        r.reason,
    ]  # fmt: skip


HEADER = ["value", "unit", "published", "ours", "difference", "± sigma", "verdict", "reason"]


def kinds_text(rep) -> str:
    """The headline's note on what its verdicts count."""
    kc = rep.kind_counts()
    return (
        f"The verdicts count the {kc['computed']} published values this run computes. "
        f"Shown beside them, not counted: {kc['input']} inputs (values taken from the study, "
        "e.g. the binned-ring noise and the thresholds SNR x noise, or, on the synthetic "
        "sky, the PSC's row count it is made with) and "
        f"{kc['step check']} step checks (a published value recomputed from another of the "
        "study's own published numbers, e.g. the roll requirement from the printed pointing "
        "requirement)."
    )


def _subtitle(rep) -> str:
    p = rep.provenance
    st = p.get("simulation_settings", {})
    return (
        f"pointcal {p.get('pointcal_version', 'unknown')}; sky {p.get('sky')}; SED model "
        f"{p.get('sed_model')}; two-ring simulation {p.get('instrument')}, criterion "
        f"{st.get('criterion')}, {st.get('realisations')} realisations, seed {st.get('seed')}"
    )


# ------------------------------------------------------------------------------------------
# Markdown
# ------------------------------------------------------------------------------------------
def _md_escape(text: str) -> str:
    return str(text).replace("|", "\\|")


def render_markdown(rep) -> str:
    """The ``reproduction.md`` text of ``rep``."""
    p = rep.provenance
    lines = [
        "# Reproduction of the 2003 study's published tables",
        "",
        f"{p.get('published_reference', '')}.",
        "",
        _subtitle(rep) + ".",
        "",
    ]
    if rep.synthetic:
        lines += [f"**SYNTHETIC SKY** — {SYNTHETIC_TEXT}", ""]
    vc = rep.verdict_counts()
    lines += [
        "Verdicts: " + ", ".join(f"{k} {v}" for k, v in vc.items()) + ".",
        "",
        kinds_text(rep),
        "",
        "*reproduced*: our value, rounded to the digits the study prints, equals it; "
        "*within noise*: the difference is within 2 standard errors (Monte Carlo or Poisson) "
        "plus half a unit of the last printed digit; *differs*: otherwise.",
        "",
    ]
    for t in rep.tables:
        lines += [f"## {t.title}", "", t.description, ""]
        lines.append("| " + " | ".join(HEADER) + " |")
        lines.append("|" + "---|" * len(HEADER))
        for r in t.rows:
            lines.append("| " + " | ".join(_md_escape(c) for c in _row_cells(r)) + " |")
        lines.append("")
        for n in t.notes:
            lines += [f"*{_md_escape(n)}*", ""]
    lines += ["## Provenance", ""]
    for k in (
        "pointcal_version",
        "created_utc",
        "sky",
        "sed_model",
        "catalog",
        "catalog_rows",
        "instrument",
        "instrument_hash",
        "simulation_settings_hash",
        "elapsed_s",
    ):
        lines.append(f"- {k}: {p.get(k)}")
    lines.append("")
    return "\n".join(lines)


# ------------------------------------------------------------------------------------------
# HTML
# ------------------------------------------------------------------------------------------
def _fig_area(rep) -> bytes | None:
    """Area available and rms roll error against roll angle, published rho = 0 marked."""
    res = rep.simulation
    if res is None:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from catalog.published import load_published

    pub = load_published()
    area = res.area_percent
    roll = res.roll_rms_arcmin
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10.5, 4.0))
    cmap = matplotlib.colormaps["viridis"]
    n = len(res.snr)
    for i, s in enumerate(res.snr):
        c = cmap(i / max(n - 1, 1))
        ax1.plot(res.rho_deg, area[i], "-o", ms=3, color=c, label=f"SNR {s:g} (ours)")
        ax2.plot(res.rho_deg, roll[i], "-o", ms=3, color=c, label=f"SNR {s:g}")
    for s, a in zip(pub["area"]["snr"], pub["area"]["percent"], strict=True):
        j = np.nonzero(np.isclose(res.snr, s))[0]
        c = cmap(int(j[0]) / max(n - 1, 1)) if j.size else "k"
        ax1.plot([pub["area"]["rho_deg"]], [a], "*", ms=12, color=c, mec="k")
    ax1.plot([], [], "*", color="w", mec="k", ms=12, label="published, rho = 0")
    lo, hi = pub["qualitative"]["usable_roll_range_deg"]
    for x in (lo, hi):
        ax1.axvline(x, color="#b3261e", ls=":", lw=1)
    ax1.set_xlabel("roll angle rho (deg)")
    ax1.set_ylabel("% area available")
    ax1.set_ylim(-2, 102)
    ax1.legend(fontsize=7)
    ax1.set_title("area available (dotted: published range ends)", fontsize=9)
    ax2.axhline(pub["qualitative"]["roll_error_below_arcmin"], color="#b3261e", ls="--", lw=1)
    ax2.set_yscale("log")
    ax2.set_xlabel("roll angle rho (deg)")
    ax2.set_ylabel("rms roll error (arcmin)")
    ax2.set_title("roll error (dashed: 4.4')", fontsize=9)
    ax2.legend(fontsize=7)
    for ax in (ax1, ax2):
        ax.grid(alpha=0.25)
    fig.tight_layout()
    return _report._png(fig)


def _html_table(rows) -> str:
    th = "".join(f"<th>{html.escape(h)}</th>" for h in HEADER)
    body = []
    for r in rows:
        c = [html.escape(x) for x in _row_cells(r)]
        cls = "v-" + r.verdict.replace(" ", "-")
        body.append(
            f'<tr><td class="l">{c[0]}</td><td class="l">{c[1]}</td><td>{c[2]}</td>'
            f"<td>{c[3]}</td><td>{c[4]}</td><td>{c[5]}</td>"
            f'<td class="l {cls}">{c[6]}</td><td class="reason">{c[7]}</td></tr>'
        )
    return f"<table><tr>{th}</tr>{''.join(body)}</table>"


def render_html(rep) -> str:
    """The self-contained ``reproduction.html`` text of ``rep``."""
    p = rep.provenance
    title = "Reproduction of the 2003 study's published tables"
    banner = ""
    if rep.synthetic:
        banner = (
            '<div class="banner">SYNTHETIC SKY <span>&mdash; '
            f"{html.escape(SYNTHETIC_TEXT)}</span></div>"
        )
    vc = rep.verdict_counts()
    cards = "".join(
        f'<div class="card"><div class="v">{v}</div><div class="k">{html.escape(k)}</div></div>'
        for k, v in vc.items()
    )
    parts = [
        f'<p class="sub">{html.escape(p.get("published_reference", ""))}</p>',
        f'<div class="cards">{cards}</div>',
        f'<p class="note">{html.escape(kinds_text(rep))}</p>',
        '<p class="note"><b>reproduced</b>: our value, rounded to the digits the study '
        "prints, equals it; <b>within noise</b>: the difference is within 2 standard errors "
        "(Monte Carlo or Poisson) plus half a unit of the last printed digit; "
        "<b>differs</b>: otherwise.</p>",
    ]
    png = _fig_area(rep)
    if png is not None:
        parts.append(
            _report._figure(
                png,
                "area available and roll error against roll angle",
                "Our two-ring simulation: area available (left; stars: the published values "
                "at rho = 0) and rms roll error (right) against roll angle, per SNR.",
            )
        )
    nav = " &middot; ".join(
        f'<a href="#{html.escape(t.id)}">{html.escape(t.title)}</a>' for t in rep.tables
    )
    parts.insert(2, f'<p class="note">{nav}</p>')
    for t in rep.tables:
        parts.append(f'<h2 id="{html.escape(t.id)}">{html.escape(t.title)}</h2>')
        parts.append(f'<p class="note">{html.escape(t.description)}</p>')
        parts.append(_html_table(t.rows))
        for n in t.notes:
            parts.append(f'<p class="note"><i>{html.escape(n)}</i></p>')
    prov_rows = [
        [html.escape(str(k)), f"<code>{html.escape(str(v))}</code>"]
        for k, v in p.items()
        if k not in ("catalog_provenance", "simulation_settings")
    ]
    prov_rows.append(
        [
            "simulation_settings",
            f"<pre>{html.escape(_report._json_text(p.get('simulation_settings')))}</pre>",
        ]
    )
    parts.append("<h2>Provenance</h2>" + _report._table(["key", "value"], prov_rows, left=2))
    stamp = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{html.escape(title)}</title><style>{_report._CSS}{_VERDICT_CSS}</style>"
        f'</head><body><main><h1>{html.escape(title)}</h1><p class="sub">'
        f"{html.escape(_subtitle(rep))}</p>{banner}{''.join(parts)}"
        f"<footer>Written by pointcal on {stamp}. Self-contained page: every image is "
        "inline, nothing is loaded from elsewhere.</footer></main></body></html>\n"
    )
