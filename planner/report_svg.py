"""Vector figures for the sweep report, written as SVG text without a plotting library.

The sweep report's figures are a grid of flat-colour cells with tick labels (the heat maps)
and a few weekly curves on a log axis.  Written directly as SVG they cost a few
milliseconds each, where laying out and drawing them with matplotlib cost most of the
sweep's serial tail (and its import most of the client's work while the workers compute).
The browser lays out the text, so a figure stays sharp at any zoom.

- :func:`heat_pair_svg`: weekly minimum and mean over (phase, amplitude), one column per
  n; the cells are one small PNG per map (one pixel per cell, drawn without smoothing), the
  colours those of matplotlib's ``viridis`` (:data:`VIRIDIS_RGB`, the same 256 levels).
- :func:`curves_svg`: weekly totals on a log axis, with a legend.
- :func:`png_bytes`: those cells as PNG (Pillow, which matplotlib already depends on).
"""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Mapping, Sequence

import numpy as np

#: matplotlib's ``viridis`` as 8-bit RGB, 256 levels (what ``colormaps["viridis"](x,
#: bytes=True)`` gives), so that the report needs no plotting library.
VIRIDIS_RGB = np.frombuffer(
    bytes.fromhex(
        "44015444025544035745055845065a45085b46095c460b5e460c5f460e61470f62471163471265471466471567471669"
        "47186a48196b481a6c481c6e481d6f481e70482071482172482273482374472575472676472777472878472a79472b7a"
        "472c7b462d7c462f7c46307d46317e45327f45347f453580453681443781443982433a83433b83433c84423d84423e85"
        "4240854141864142864043874044873f45873f47883e48883e49893d4a893d4b893d4c893c4d8a3c4e8a3b508a3b518a"
        "3a528b3a538b39548b39558b38568b38578c37588c37598c365a8c365b8c355c8c355d8c345e8d345f8d33608d33618d"
        "32628d32638d31648d31658d31668d30678d30688d2f698d2f6a8d2e6b8e2e6c8e2e6d8e2d6e8e2d6f8e2c708e2c718e"
        "2c728e2b738e2b748e2a758e2a768e2a778e29788e29798e287a8e287a8e287b8e277c8e277d8e277e8e267f8e26808e"
        "26818e25828e25838d24848d24858d24868d23878d23888d23898d22898d228a8d228b8d218c8d218d8c218e8c208f8c"
        "20908c20918c1f928c1f938b1f948b1f958b1f968b1e978a1e988a1e998a1e998a1e9a891e9b891e9c891e9d881e9e88"
        "1e9f881ea0871fa1871fa2861fa38620a48520a58521a68521a78422a78423a88323a98224aa8225ab8126ac8127ad80"
        "28ae7f29af7f2ab07e2bb17d2cb17d2eb27c2fb37b30b47a32b57a33b67935b77836b87738b97639b9763bba753dbb74"
        "3ebc7340bd7242be7144be7045bf6f47c06e49c16d4bc26c4dc26b4fc36951c46853c56755c66657c66559c7645bc862"
        "5ec96160c96062ca5f64cb5d67cc5c69cc5b6bcd596dce5870ce5672cf5574d05477d05279d1517cd24f7ed24e81d34c"
        "83d34b86d44988d5478bd5468dd64490d64392d74195d73f97d83e9ad83c9dd93a9fd938a2da37a5da35a7db33aadb32"
        "addc30afdc2eb2dd2cb5dd2bb7dd29bade27bdde26bfdf24c2df22c5df21c7e01fcae01ecde01dcfe11cd2e11bd4e11a"
        "d7e219dae218dce218dfe318e1e318e4e318e7e419e9e419ece41aeee51bf1e51cf3e51ef6e61ff8e621fae622fde724"
    ),
    dtype=np.uint8,
).reshape(256, 3)

#: The nine ColorBrewer colours of matplotlib's ``Blues`` and ``Reds`` (light to dark).
BLUES = ("f7fbff", "deebf7", "c6dbef", "9ecae1", "6baed6", "4292c6", "2171b5", "08519c", "08306b")
REDS = ("fff5f0", "fee0d2", "fcbba1", "fc9272", "fb6a4a", "ef3b2c", "cb181d", "a50f15", "67000d")

FONT = "DejaVu Sans,Helvetica,Arial,sans-serif"
#: Font sizes in px (matplotlib's points at 96 dpi: 7 pt ~ 9 px, 9 pt = 12 px).
TICK_PX, LABEL_PX, TITLE_PX, SUPTITLE_PX = 9.3, 12.0, 12.0, 13.3


# --------------------------------------------------------------------------------------
# pieces
# --------------------------------------------------------------------------------------
def png_bytes(pixels: np.ndarray, level: int = 6) -> bytes:
    """PNG file (Pillow, zlib ``level``) of an ``(h, w, 3)`` RGB or ``(h, w, 4)`` RGBA uint8 array.

    Examples
    --------
    >>> png_bytes(np.zeros((1, 1, 3), np.uint8))[:8]
    b'\\x89PNG\\r\\n\\x1a\\n'
    """
    import io

    from PIL import Image

    px = np.ascontiguousarray(pixels, dtype=np.uint8)
    if px.ndim != 3 or px.shape[2] not in (3, 4):
        raise ValueError(f"png_bytes: expected (h, w, 3) or (h, w, 4) pixels, got {px.shape}")
    buf = io.BytesIO()
    Image.fromarray(px).save(buf, format="png", compress_level=level)
    return buf.getvalue()


def viridis_rgba(z: np.ndarray, vmin: float, vmax: float) -> np.ndarray:
    """RGBA uint8 colours of ``z`` on ``viridis`` from ``vmin`` to ``vmax``, as matplotlib's
    ``imshow`` maps them (256 levels, ends clipped; NaN transparent)."""
    z = np.asarray(z, float)
    span = vmax - vmin if vmax > vmin else 1.0
    x = (z - vmin) / span
    ok = np.isfinite(x)
    idx = np.zeros(z.shape, np.int64)
    # matplotlib: floor(x * N), x == 1 on the last level, outside [0, 1] clipped
    idx[ok] = np.clip(np.floor(x[ok] * 256.0), 0, 255).astype(np.int64)
    out = np.zeros(z.shape + (4,), np.uint8)
    out[..., :3] = VIRIDIS_RGB[idx]
    out[..., 3] = np.where(ok, 255, 0)
    return out


def sequential_colour(nodes: Sequence[str], x: float) -> str:
    """``#rrggbb`` at ``x`` in [0, 1] of a colour map through ``nodes`` (evenly spaced), as
    matplotlib's 256-level ``LinearSegmentedColormap`` from the same colours gives it."""
    rgb = np.array([[int(c[i : i + 2], 16) / 255 for i in (0, 2, 4)] for c in nodes])
    level = min(max(int(math.floor(x * 256)), 0), 255) / 255
    at = np.linspace(0.0, 1.0, len(nodes))
    v = [float(np.interp(level, at, rgb[:, k])) for k in range(3)]
    return "#" + "".join(f"{round(c * 255):02x}" for c in v)


def nice_ticks(lo: float, hi: float, target: int = 6) -> np.ndarray:
    """Round tick values (1, 2, 2.5 or 5 x 10^k apart) covering [lo, hi], about ``target``.

    Examples
    --------
    >>> nice_ticks(0, 10).tolist()
    [0.0, 2.0, 4.0, 6.0, 8.0, 10.0]
    """
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return np.array([lo])
    raw = (hi - lo) / max(target - 1, 1)
    mag = 10.0 ** math.floor(math.log10(raw))
    step = next(s * mag for s in (1, 2, 2.5, 5, 10) if s * mag >= raw * (1 - 1e-9))
    first = math.ceil(lo / step - 1e-9) * step
    n = int(math.floor((hi - first) / step + 1e-9)) + 1
    return np.round(first + step * np.arange(n), 12)


def _text_px(text: str, size: float) -> float:
    """Width of ``text`` in a sans-serif font of ``size`` px (generous: for margins)."""
    return 0.6 * size * len(text)


def cell_label(v: float) -> str:
    """A heat-map cell's value as printed in it: two decimals as in the report's tables
    (10.01 read "10" with three significant digits, like an exact count), fewer for the
    few values of 100 and more that a cell has room for."""
    # (the thresholds on the value as printed: 99.996 is "100.0", 999.96 is "1000")
    if abs(round(v, 2)) < 100:
        return f"{v:.2f}"
    if abs(round(v, 1)) < 1000:
        return f"{v:.1f}"
    return f"{v:.0f}"


def _num(x: float) -> str:
    return f"{x:.1f}".rstrip("0").rstrip(".")


class _Svg:
    """An SVG document as a list of strings."""

    def __init__(self) -> None:
        self.parts: list[str] = []

    def add(self, s: str) -> None:
        self.parts.append(s)

    def text(self, x, y, s, size, anchor="middle", rotate=None, fill=None, weight=None):
        attrs = f'x="{_num(x)}" y="{_num(y)}" font-size="{size:g}" text-anchor="{anchor}"'
        if rotate is not None:
            attrs += f' transform="rotate({rotate:g} {_num(x)} {_num(y)})"'
        if fill:
            attrs += f' fill="{fill}"'
        if weight:
            attrs += f' font-weight="{weight}"'
        self.add(f"<text {attrs}>{html.escape(s)}</text>")

    def line(self, x0, y0, x1, y1, stroke="#000", width=0.8, extra=""):
        self.add(
            f'<line x1="{_num(x0)}" y1="{_num(y0)}" x2="{_num(x1)}" y2="{_num(y1)}" '
            f'stroke="{stroke}" stroke-width="{width:g}"{extra}/>'
        )

    def image(self, x, y, w, h, png: bytes):
        uri = "data:image/png;base64," + base64.b64encode(png).decode("ascii")
        self.add(
            f'<image x="{_num(x)}" y="{_num(y)}" width="{_num(w)}" height="{_num(h)}" '
            f'preserveAspectRatio="none" image-rendering="pixelated" '
            f'style="image-rendering:pixelated;image-rendering:crisp-edges" href="{uri}"/>'
        )

    def document(self, width: float, height: float) -> bytes:
        w, h = math.ceil(width), math.ceil(height)
        head = (
            f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" '
            f'viewBox="0 0 {w} {h}" font-family="{FONT}">'
            f'<rect width="{w}" height="{h}" fill="#fff"/>'
        )
        return (head + "".join(self.parts) + "</svg>").encode("utf-8")


def with_mark(doc: bytes, text: str) -> bytes:
    """``doc`` (an SVG document of this module) with ``text`` in bold red at its top-left
    corner: the synthetic-sky mark a figure keeps when copied out of its page."""
    head, sep, rest = doc.partition(b"/>")  # the background rect closes the head
    mark = (
        f'<text x="4" y="13" font-size="11" font-weight="bold" fill="#b3261e">'
        f"{html.escape(text)}</text>"
    ).encode()
    return head + sep + mark + rest


# --------------------------------------------------------------------------------------
# heat maps
# --------------------------------------------------------------------------------------
#: Panel size of one heat map (px), and the largest grid whose cells print their value.
PANEL_W, PANEL_H, MAX_LABELLED_CELLS = 340.0, 200.0, 160


def heat_pair_svg(
    panels: Mapping[tuple[int, int], tuple[np.ndarray, np.ndarray, np.ndarray]],
    row_labels: Sequence[str],
    col_labels: Sequence[float],
    lims: Sequence[tuple[float, float]],
    title: str,
) -> bytes:
    """SVG of a grid of heat maps over (phase, amplitude): one row per quantity, one column
    per n, one colour bar per row.

    Parameters
    ----------
    panels : dict
        ``{(row, col): (amplitudes, phases, z)}``, ``z`` of shape (amplitudes, phases);
        amplitude 0 at the bottom.
    row_labels : sequence of str
        The quantity of each row (e.g. "weekly minimum").
    col_labels : sequence of float
        n of each column.
    lims : sequence of (vmin, vmax)
        Colour range of each row.
    title : str
        Figure title.
    """
    n_rows, n_cols = len(row_labels), len(col_labels)
    shape = {k: np.asarray(v[2]).shape for k, v in panels.items()}
    ytxt = {k: [f"{a:g}" for a in v[0]] for k, v in panels.items()}
    xtxt = {k: [f"{p:g}" for p in v[1]] for k, v in panels.items()}
    yw = max((_text_px(t, TICK_PX) for v in ytxt.values() for t in v), default=0.0) + 8
    rotated = any(len(v) > 8 for v in xtxt.values())
    xw = max((_text_px(t, TICK_PX) for v in xtxt.values() for t in v), default=0.0)
    x_tick_h = (xw + 10) if rotated else (TICK_PX + 10)
    cticks = [nice_ticks(lo, hi) for lo, hi in lims]
    cw = max((_text_px(f"{t:g}", TICK_PX) for ts in cticks for t in ts), default=0.0) + 8

    x_panel = []
    x = 8 + 2 * LABEL_PX + 8 + yw
    for _ in range(n_cols):
        x_panel.append(x)
        x += PANEL_W + 18 + yw
    cbar_x = x_panel[-1] + PANEL_W + 18 if n_cols else 8.0
    width = cbar_x + 14 + cw + LABEL_PX + 12
    y_panel, y = [], 8 + SUPTITLE_PX + 8
    for r in range(n_rows):
        y += TITLE_PX + 6
        y_panel.append(y)
        y += PANEL_H + x_tick_h + (LABEL_PX + 8 if r == n_rows - 1 else 16)
    height = y + 4

    svg = _Svg()
    svg.text(width / 2, 8 + SUPTITLE_PX, title, SUPTITLE_PX)
    for r in range(n_rows):
        vmin, vmax = lims[r]
        mid = 0.5 * (vmin + vmax)
        y0 = y_panel[r]
        for c in range(n_cols):
            if (r, c) not in panels:
                continue
            a, p, z = panels[r, c]
            z = np.asarray(z, float)
            n_a, n_p = shape[r, c]
            x0 = x_panel[c]
            cw_px, ch_px = PANEL_W / max(n_p, 1), PANEL_H / max(n_a, 1)
            if z.size:
                # row 0 (amplitude 0) at the bottom, as imshow(origin="lower"); each cell a
                # block of pixels about a third of its size on the page, so that a viewer
                # that smooths images anyway blurs only the cells' edges
                fy = max(1, math.ceil(ch_px / 3))
                fx = max(1, math.ceil(cw_px / 3))
                px = viridis_rgba(z[::-1], vmin, vmax)
                px = np.repeat(np.repeat(px, fy, axis=0), fx, axis=1)
                svg.image(x0, y0, PANEL_W, PANEL_H, png_bytes(px, level=1))
            if 0 < z.size <= MAX_LABELLED_CELLS:
                size = 8.0 if n_p > 8 else 9.3
                for i, j in np.ndindex(z.shape):
                    v = z[i, j]
                    if not np.isfinite(v):
                        continue
                    svg.text(
                        x0 + (j + 0.5) * cw_px,
                        y0 + PANEL_H - (i + 0.5) * ch_px + 0.35 * size,
                        cell_label(v),
                        size,
                        fill="white" if v < mid else "black",
                    )
            svg.add(
                f'<rect x="{_num(x0)}" y="{_num(y0)}" width="{_num(PANEL_W)}" '
                f'height="{_num(PANEL_H)}" fill="none" stroke="#000" stroke-width="0.8"/>'
            )
            yb = y0 + PANEL_H
            for j, t in enumerate(xtxt[r, c]):
                xt = x0 + (j + 0.5) * cw_px
                svg.line(xt, yb, xt, yb + 3.5)
                if rotated:
                    svg.text(xt + 0.35 * TICK_PX, yb + 6, t, TICK_PX, "end", rotate=-90)
                else:
                    svg.text(xt, yb + 6 + TICK_PX, t, TICK_PX)
            for i, t in enumerate(ytxt[r, c]):
                yt = yb - (i + 0.5) * ch_px
                svg.line(x0 - 3.5, yt, x0, yt)
                svg.text(x0 - 6, yt + 0.35 * TICK_PX, t, TICK_PX, "end")
            svg.text(
                x0 + PANEL_W / 2,
                y0 - 6,
                f"{row_labels[r]}, n = {col_labels[c]:g} per year",
                TITLE_PX,
            )
            if c == 0:
                xl = 8 + LABEL_PX
                svg.text(xl, y0 + PANEL_H / 2, row_labels[r], LABEL_PX, rotate=-90)
                svg.text(
                    xl + LABEL_PX + 2, y0 + PANEL_H / 2, "amplitude A (deg)", LABEL_PX, rotate=-90
                )
            if r == n_rows - 1:
                svg.text(x0 + PANEL_W / 2, yb + x_tick_h + LABEL_PX, "phase phi (deg)", LABEL_PX)
        # the colour bar: 256 levels, 90 % of the panel height
        bh = 0.9 * PANEL_H
        by = y0 + 0.05 * PANEL_H
        bar = VIRIDIS_RGB[::-1].reshape(256, 1, 3)
        svg.image(cbar_x, by, 14, bh, png_bytes(bar))
        svg.add(
            f'<rect x="{_num(cbar_x)}" y="{_num(by)}" width="14" height="{_num(bh)}" '
            'fill="none" stroke="#000" stroke-width="0.8"/>'
        )
        span = vmax - vmin if vmax > vmin else 1.0
        for t in cticks[r]:
            yt = by + bh - (t - vmin) / span * bh
            svg.line(cbar_x + 14, yt, cbar_x + 17.5, yt)
            svg.text(cbar_x + 20, yt + 0.35 * TICK_PX, f"{t:g}", TICK_PX, "start")
        svg.text(
            cbar_x + 14 + cw + LABEL_PX,
            by + bh / 2,
            "usable calibrators / week",
            LABEL_PX,
            rotate=-90,
        )
    return svg.document(width, height)


# --------------------------------------------------------------------------------------
# weekly curves
# --------------------------------------------------------------------------------------
#: Plot area of the curves figure (px).
CURVES_W, CURVES_H = 860.0, 330.0


def _log_ticks(lo: float, hi: float) -> tuple[list[float], list[float]]:
    """Decades, and 2..9 x decades, within [10**lo, 10**hi]."""
    major, minor = [], []
    for k in range(math.floor(lo) - 1, math.ceil(hi) + 1):
        for m in range(1, 10):
            v = m * 10.0**k
            if lo - 1e-12 <= math.log10(v) <= hi + 1e-12:
                (major if m == 1 else minor).append(v)
    return major, minor


def _decade_label(svg: _Svg, x: float, y: float, v: float) -> None:
    k = round(math.log10(v))
    svg.add(
        f'<text x="{_num(x)}" y="{_num(y)}" font-size="{LABEL_PX:g}" text-anchor="end">10'
        f'<tspan dy="-5" font-size="{0.75 * LABEL_PX:g}">{k}</tspan></text>'
    )


def curves_svg(
    curves: Mapping[str, np.ndarray],
    labels: Mapping[str, str],
    styles: Mapping[str, tuple[str, float, str]],
    *,
    xlabel: str,
    ylabel: str,
    hline: float | None = 1.0,
) -> bytes:
    """SVG of curves against their index on a log y axis, with a two-column legend below.

    Parameters
    ----------
    curves : dict
        ``{key: y}``; y <= 0 is drawn at the bottom of the axis (as matplotlib clips it).
    labels : dict
        Legend text of each key.
    styles : dict
        ``{key: (colour, line width px, "solid" or "dashed")}``.
    xlabel, ylabel : str
        Axis labels.
    hline : float, optional
        A dotted horizontal reference line.
    """
    ys = [np.asarray(v, float) for v in curves.values()]
    vals = np.concatenate([y[np.isfinite(y)] for y in ys] + [np.array([hline or np.nan])])
    pos = vals[np.isfinite(vals) & (vals > 0)]
    lo, hi = (math.log10(pos.min()), math.log10(pos.max())) if pos.size else (0.0, 1.0)
    span = hi - lo if hi > lo else 1.0
    lo, hi = lo - 0.05 * span, hi + 0.05 * span
    n = max((y.size for y in ys), default=1)
    xlo, xhi = -0.05 * max(n - 1, 1), (n - 1) + 0.05 * max(n - 1, 1)

    left, top = 16 + 2 * LABEL_PX + 30, 10.0
    right, bottom = left + CURVES_W, top + CURVES_H

    def px(x):
        return left + (np.asarray(x, float) - xlo) / (xhi - xlo) * CURVES_W

    def py(y):
        y = np.asarray(y, float)
        with np.errstate(divide="ignore", invalid="ignore"):
            ly = np.where(y > 0, np.log10(np.where(y > 0, y, 1.0)), -1e3)
        ly = np.clip(ly, lo - 0.02 * (hi - lo), hi + 0.02 * (hi - lo))
        return bottom - (ly - lo) / (hi - lo) * CURVES_H

    svg = _Svg()
    svg.add(
        f'<clipPath id="plot"><rect x="{_num(left)}" y="{_num(top)}" '
        f'width="{_num(CURVES_W)}" height="{_num(CURVES_H)}"/></clipPath>'
    )
    grid = ' stroke-opacity="0.3"'
    major, minor = _log_ticks(lo, hi)
    label_minor = len(major) < 2  # less than a decade: the 2..9 ticks are labelled too
    for v in major + minor:
        yt = float(py(v))
        svg.line(left, yt, right, yt, "#b0b0b0", 0.8, grid)
        svg.line(left - (3.5 if v in major else 2), yt, left, yt)
        if v in major:
            _decade_label(svg, left - 6, yt + 4, v)
        elif label_minor:
            svg.text(left - 6, yt + 3, f"{v:g}", TICK_PX, "end")
    for t in nice_ticks(max(xlo, 0), xhi, target=8):
        xt = float(px(t))
        svg.line(xt, top, xt, bottom, "#b0b0b0", 0.8, grid)
        svg.line(xt, bottom, xt, bottom + 3.5)
        svg.text(xt, bottom + 6 + LABEL_PX, f"{t:g}", LABEL_PX)
    svg.add('<g clip-path="url(#plot)" fill="none">')
    if hline is not None and hline > 0:
        yh = float(py(hline))
        svg.line(left, yh, right, yh, "#000", 0.8, ' stroke-dasharray="0.8,1.3"')
    dash = {"dashed": "5.9,2.6", "solid": ""}
    for key, y in curves.items():
        y = np.asarray(y, float)
        colour, lw, ls = styles[key]
        ok = np.isfinite(y)
        pts = " ".join(
            f"{a:.1f},{b:.1f}" for a, b in zip(px(np.arange(y.size)[ok]), py(y[ok]), strict=True)
        )
        da = f' stroke-dasharray="{dash[ls]}"' if dash.get(ls) else ""
        svg.add(
            f'<polyline points="{pts}" stroke="{colour}" stroke-width="{lw:g}" '
            f'stroke-linejoin="round"{da}/>'
        )
    svg.add("</g>")
    svg.add(
        f'<rect x="{_num(left)}" y="{_num(top)}" width="{_num(CURVES_W)}" '
        f'height="{_num(CURVES_H)}" fill="none" stroke="#000" stroke-width="0.8"/>'
    )
    svg.text(left + CURVES_W / 2, bottom + 2 * LABEL_PX + 14, xlabel, LABEL_PX)
    svg.text(16 + LABEL_PX, top + CURVES_H / 2, ylabel, LABEL_PX, rotate=-90)
    # legend: two columns, filled column by column, centred under the axis
    keys = list(curves)
    rows = math.ceil(len(keys) / 2)
    size = 10.7
    col_w = max((_text_px(labels.get(k, k), size) for k in keys), default=0.0) + 40
    lx0 = left + CURVES_W / 2 - col_w * (1 if len(keys) > 1 else 0.5)
    ly0 = bottom + 2 * LABEL_PX + 36
    for i, key in enumerate(keys):
        colour, lw, ls = styles[key]
        x0 = lx0 + (i // rows) * col_w
        yl = ly0 + (i % rows) * (size + 6)
        da = f' stroke-dasharray="{dash[ls]}"' if dash.get(ls) else ""
        svg.line(x0, yl - 0.35 * size, x0 + 28, yl - 0.35 * size, colour, lw, da)
        svg.text(x0 + 34, yl, labels.get(key, key), size, "start")
    height = ly0 + rows * (size + 6) + 4
    return svg.document(right + 16, height)
