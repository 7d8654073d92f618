"""Shared pieces of the HTML reports: page frame, CSS, tables, inline PNG figures, map.

Every figure is inlined as a base64 ``data:`` URI: PNG bytes rendered with matplotlib
(Agg), or SVG written directly (the sweep report's, :mod:`planner.report_svg`); the CSS is
inline too. A report therefore loads nothing from anywhere: it can
be mailed, archived or opened offline and always looks the same.

The sky map is in **galactic coordinates** (HEALPix, ``NSIDE = 16``, RING ordering): the
calibrator population is concentrated on the galactic plane, which a galactic projection
shows as a horizontal band, so gaps in coverage of the plane are easy to see.
"""

from __future__ import annotations

import base64
import html
import io
import math
import re
from collections.abc import Mapping
from datetime import UTC, datetime

import numpy as np
import pandas as pd

from catalog.jsonutil import dumps_json

#: HEALPix resolution of the calibrator map (3072 pixels of ~3.7 deg).
MAP_NSIDE = 16
#: How many of the worst weeks are listed.
N_WORST_WEEKS = 8
#: How many of the best and of the worst strategies get a weekly curve in the sweep report.
N_CURVES = 3

_PHASE_COL = re.compile(r"^phase_(\d+)_(\d+)$")

_CSS = """
body{font-family:-apple-system,"Segoe UI",Helvetica,Arial,sans-serif;margin:0;
 background:#f4f5f7;color:#1d2330;line-height:1.45}
main{max-width:1080px;margin:0 auto;padding:24px 28px 48px}
h1{font-size:1.7em;margin:0.2em 0 0.1em}h2{font-size:1.2em;margin:1.6em 0 0.5em;
 border-bottom:2px solid #d9dde5;padding-bottom:4px}
.sub{color:#5a6273;margin:0 0 1em}
.banner{background:#b3261e;color:#fff;font-weight:700;padding:10px 16px;border-radius:6px;
 letter-spacing:0.04em;margin:12px 0}
.banner span{font-weight:400;letter-spacing:0}
.cards{display:flex;flex-wrap:wrap;gap:12px;margin:12px 0}
.card{background:#fff;border-radius:8px;padding:12px 16px;min-width:120px;flex:1;
 box-shadow:0 1px 3px rgba(0,0,0,0.08)}
.card .v{font-size:1.6em;font-weight:700}.card .k{color:#5a6273;font-size:0.85em}
figure{background:#fff;border-radius:8px;padding:12px;margin:12px 0;
 box-shadow:0 1px 3px rgba(0,0,0,0.08)}
figure img{max-width:100%;height:auto;display:block;margin:0 auto}
figcaption{color:#5a6273;font-size:0.9em;margin-top:6px}
table{border-collapse:collapse;background:#fff;box-shadow:0 1px 3px rgba(0,0,0,0.08);
 font-size:0.92em;margin:8px 0}
th,td{padding:5px 10px;border-bottom:1px solid #e6e9ef;text-align:right;vertical-align:top}
th{background:#eef1f6;text-align:left}td.l{text-align:left}
code,pre{font-family:"SFMono-Regular",Menlo,Consolas,monospace;font-size:0.88em}
pre{white-space:pre-wrap;word-break:break-all;margin:0}
footer{color:#7a8294;font-size:0.85em;margin-top:32px}
table.kv{box-shadow:none;margin:0;font-size:1em}table.kv th{background:none;
 font-weight:600;white-space:nowrap;padding:2px 10px 2px 0}table.kv td{padding:2px 0}
details{background:#fff;border-radius:6px;margin:4px 0;padding:4px 12px;
 box-shadow:0 1px 2px rgba(0,0,0,0.06)}summary{cursor:pointer;padding:3px 0}
"""

_COLOURS = {"galactic": "#c0504d", "extragalactic": "#4f81bd", "total": "#1d2330"}


# --------------------------------------------------------------------------------------
# small helpers
# --------------------------------------------------------------------------------------
def _get(obj, name, default=None):
    """Field ``name`` of a result object or mapping (results may be dataclasses or dicts)."""
    if isinstance(obj, Mapping):
        return obj.get(name, default)
    return getattr(obj, name, default)


#: The mark of a figure made from the synthetic sky (a figure copied into another
#: document keeps it; the page's banner does not travel with it).
SYNTHETIC_MARK = "SYNTHETIC SKY"


def _png(fig, synthetic: bool = False) -> bytes:
    import matplotlib.pyplot as plt

    if synthetic:
        fig.text(
            0.005, 0.995, SYNTHETIC_MARK, color="#b3261e", fontsize=9, fontweight="bold",
            ha="left", va="top",
        )  # fmt: skip
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=96, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def _img(image: bytes, alt: str) -> str:
    """An ``<img>`` with ``image`` inline: PNG bytes, or an SVG document (``<svg ...``)."""
    kind = "svg+xml" if image.lstrip()[:4] in (b"<svg", b"<?xm") else "png"
    b64 = base64.b64encode(image).decode("ascii")
    return f'<img alt="{html.escape(alt)}" src="data:image/{kind};base64,{b64}">'


def _figure(image: bytes, alt: str, caption: str) -> str:
    return f"<figure>{_img(image, alt)}<figcaption>{caption}</figcaption></figure>"


def _fmt(x, nd: int = 2) -> str:
    if x is None:
        return "&ndash;"
    if isinstance(x, (bool, np.bool_)):
        return str(bool(x))
    if isinstance(x, (int, np.integer)):
        return f"{int(x):,}"
    try:
        xf = float(x)
    except (TypeError, ValueError):
        return html.escape(str(x))
    if not math.isfinite(xf):
        return "&ndash;"
    return f"{xf:,.{nd}f}"


def _json_text(obj) -> str:
    return dumps_json(obj)


def _table(header: list[str], rows: list[list], left: int = 1) -> str:
    """An HTML table; the first ``left`` columns are left-aligned text, the rest numbers."""
    th = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = []
    for r in rows:
        cells = []
        for i, v in enumerate(r):
            if i < left:
                cells.append(f'<td class="l">{v}</td>')
            else:
                cells.append(f"<td>{v}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><tr>{th}</tr>{''.join(body)}</table>"


def _page(title: str, subtitle: str, body: str, synthetic: bool) -> str:
    banner = ""
    if synthetic:
        banner = (
            '<div class="banner">SYNTHETIC SKY <span>&mdash; these numbers come from the '
            "offline synthetic IRAS-like sky, not from the real IRAS Point Source Catalog. "
            "Re-run with network access (or a local PSC file) for real counts.</span></div>"
        )
    stamp = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body><main>"
        f'<h1>{html.escape(title)}</h1><p class="sub">{subtitle}</p>{banner}{body}'
        f"<footer>Written by pointcal on {stamp}. Self-contained page: every image is "
        "inline, nothing is loaded from elsewhere.</footer></main></body></html>\n"
    )


def strategy_text(strategy) -> str:
    """A strategy as a report names it: its name and the parameters that set it apart
    (a built-in class's defaults left out; e.g. ``sinusoidal (amplitude_deg 7.5, periods
    2, phase_deg 30)``).

    Examples
    --------
    >>> strategy_text({"name": "ecliptic", "params": {"start_lon_deg": 0.0}})
    'ecliptic'
    >>> strategy_text({"name": "sinusoidal", "params": {"amplitude_deg": 7.5, "periods": 2.0,
    ...                "phase_deg": 30.0, "force": False}})
    'sinusoidal (amplitude_deg 7.5, periods 2, phase_deg 30)'
    """
    if not isinstance(strategy, Mapping):
        return str(strategy)
    from planner.scanning import BUILTIN_CLASSES  # noqa: PLC0415

    name = str(strategy.get("name", "strategy"))
    cls = BUILTIN_CLASSES.get(str(strategy.get("class", name)))
    defaults = dict(getattr(cls, "PARAMS", {}) or {})
    always = ("amplitude_deg", "periods", "phase_deg") if cls is not None else ()
    shown = []
    for k, v in (strategy.get("params") or {}).items():
        if k == "force" or (k not in always and k in defaults and defaults[k] == v):
            continue
        shown.append(
            f"{k} {v:g}" if isinstance(v, int | float) and not isinstance(v, bool) else f"{k} {v}"
        )
    return f"{name} ({', '.join(shown)})" if shown else name


def _is_synthetic(*dicts) -> bool:
    for d in dicts:
        if not isinstance(d, Mapping):
            continue
        if str(d.get("sky", "")).lower() == "synthetic" or d.get("synthetic") is True:
            return True
    return False


def phase_columns(weekly: pd.DataFrame) -> list[tuple[str, float, float]]:
    """The ``phase_LO_HI`` columns of a weekly table as ``(name, lo_deg, hi_deg)``, sorted.

    Examples
    --------
    >>> phase_columns(pd.DataFrame(columns=["week", "phase_10_20", "phase_00_10"]))
    [('phase_00_10', 0.0, 10.0), ('phase_10_20', 10.0, 20.0)]
    """
    out = []
    for c in weekly.columns:
        m = _PHASE_COL.match(str(c))
        if m:
            out.append((str(c), float(m.group(1)), float(m.group(2))))
    return sorted(out, key=lambda t: t[1])


def _galactic_lonlat(crossings: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    if {"glon_deg", "glat_deg"} <= set(crossings.columns):
        return (
            crossings["glon_deg"].to_numpy(float),
            crossings["glat_deg"].to_numpy(float),
        )
    if {"ra_deg", "dec_deg"} <= set(crossings.columns):
        import astropy.units as u
        from astropy.coordinates import SkyCoord

        c = SkyCoord(
            crossings["ra_deg"].to_numpy(float) * u.deg,
            crossings["dec_deg"].to_numpy(float) * u.deg,
            frame="icrs",
        ).galactic
        return c.l.deg, c.b.deg
    return np.zeros(0), np.zeros(0)


def usable_map(crossings: pd.DataFrame, nside: int = MAP_NSIDE) -> np.ndarray:
    """HEALPix map (galactic, RING) of the expected usable crossings: sum of ``p_use``.

    Examples
    --------
    >>> df = pd.DataFrame({"glon_deg": [0.0, 0.0], "glat_deg": [0.0, 0.0], "p_use": [0.5, 0.25]})
    >>> float(usable_map(df, nside=4).sum())
    0.75
    """
    import healpy as hp

    npix = hp.nside2npix(nside)
    lon, lat = _galactic_lonlat(crossings)
    if lon.size == 0:
        return np.zeros(npix)
    w = crossings["p_use"].to_numpy(float) if "p_use" in crossings.columns else np.ones(lon.size)
    ok = np.isfinite(lon) & np.isfinite(lat) & np.isfinite(w)
    pix = hp.ang2pix(nside, lon[ok], lat[ok], lonlat=True)
    return np.bincount(pix, weights=w[ok], minlength=npix).astype(float)


def _plain(x) -> str:
    if x is None:
        return "?"
    try:
        return f"{float(x):g}"
    except (TypeError, ValueError):
        return str(x)


def _scalar_html(v) -> str:
    if v is None:
        return "&ndash;"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return f"{int(v):,}" if abs(int(v)) >= 10000 else str(int(v))
    if isinstance(v, (float, np.floating)):
        return "&ndash;" if not math.isfinite(float(v)) else f"{float(v):.6g}"
    text = str(v)
    # hashes, paths and identifiers read best in monospace
    if "/" in text or (len(text) >= 8 and re.fullmatch(r"[0-9a-f]+", text)):
        return f"<code>{html.escape(text)}</code>"
    return html.escape(text)


def kv_html(value) -> str:
    """A readable HTML rendering of a JSON-like value: mappings as key/value tables.

    Nested mappings become nested tables, lists of plain values a comma list, lists of
    mappings one table each; no raw JSON is shown.

    Examples
    --------
    >>> kv_html({"a_b": 1, "c": {"d": [1, 2]}})
    '<table class="kv"><tr><th>a b</th><td class="l">1</td></tr><tr><th>c</th><td class="l"><table class="kv"><tr><th>d</th><td class="l">1, 2</td></tr></table></td></tr></table>'
    """
    if isinstance(value, Mapping):
        if not value:
            return "&ndash;"
        rows = "".join(
            f"<tr><th>{html.escape(str(k).replace('_', ' '))}</th>"
            f'<td class="l">{kv_html(v)}</td></tr>'
            for k, v in value.items()
        )
        return f'<table class="kv">{rows}</table>'
    if isinstance(value, (list, tuple)):
        if not value:
            return "&ndash;"
        if all(not isinstance(v, (Mapping, list, tuple)) for v in value):
            return ", ".join(_scalar_html(v) for v in value)
        return "".join(kv_html(v) for v in value)
    return _scalar_html(value)
