"""The sweep report's SVG figures show the sweep's numbers (decoded back from the figure)."""

from __future__ import annotations

import base64
import io
import math
import re
from xml.etree import ElementTree

import numpy as np
import pandas as pd
import pytest

from planner import report_svg
from planner.report_sweep import _fig_curves, _fig_heat_pair

SVG = "{http://www.w3.org/2000/svg}"


def decode_png(data: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(data)))


def embedded_images(doc: bytes) -> list[tuple[dict, np.ndarray]]:
    root = ElementTree.fromstring(doc)
    out = []
    for im in root.iter(f"{SVG}image"):
        head, b64 = im.get("href").split(",", 1)
        assert head == "data:image/png;base64"
        out.append((dict(im.attrib), decode_png(base64.b64decode(b64))))
    return out


def texts(doc: bytes) -> list[str]:
    root = ElementTree.fromstring(doc)
    return ["".join(t.itertext()) for t in root.iter(f"{SVG}text")]


def test_colour_tables_are_matplotlibs():
    from matplotlib import colormaps
    from matplotlib.colors import Normalize, to_hex

    x = np.linspace(0, 1, 256)
    np.testing.assert_array_equal(
        report_svg.VIRIDIS_RGB, colormaps["viridis"](x, bytes=True)[:, :3]
    )
    # values as imshow maps them: inside, on the ends, outside the range, NaN
    rng = np.random.default_rng(3)
    z = np.concatenate([rng.uniform(-2, 12, 500), [0.0, 10.0, np.nan, 5.0]])
    want = colormaps["viridis"](Normalize(0.0, 10.0)(z), bytes=True)
    got = report_svg.viridis_rgba(z, 0.0, 10.0)
    ok = np.isfinite(z)
    np.testing.assert_array_equal(got[ok], want[ok])
    assert (got[~ok, 3] == 0).all()
    for nodes, name in ((report_svg.BLUES, "Blues"), (report_svg.REDS, "Reds")):
        for shade in (0.5, 0.725, 0.95, 0.0, 1.0, 0.333):
            assert report_svg.sequential_colour(nodes, shade) == to_hex(colormaps[name](shade))


@pytest.mark.parametrize("channels", [3, 4])
def test_png_round_trip(channels):
    px = np.random.default_rng(1).integers(0, 256, (7, 5, channels), dtype=np.uint8)
    np.testing.assert_array_equal(decode_png(report_svg.png_bytes(px)), px)


def test_nice_ticks_cover_the_range_with_round_steps():
    for lo, hi in ((0, 23.6), (0, 45.4), (0, 1), (0, 0.037), (-3, 7), (0, 5.3)):
        t = report_svg.nice_ticks(lo, hi)
        assert lo <= t[0] < lo + (t[1] - t[0]) + 1e-9 and t[-1] <= hi + 1e-9
        step = np.diff(t)
        assert np.allclose(step, step[0]) and 3 <= len(t) <= 11
        mant = step[0] / 10 ** math.floor(math.log10(step[0]))
        assert any(np.isclose(mant, m) for m in (1, 2, 2.5, 5))


def slice_of_sweep(n_a=4, n_p=5, seed=0):
    rng = np.random.default_rng(seed)
    rows = []
    for a in np.linspace(0, 9, n_a):
        for n in (1.0, 2.0):
            for p in np.arange(n_p) * 360 / n_p:
                rows.append(
                    {
                        "amplitude_deg": a,
                        "periods": n,
                        "phase_deg": p,
                        "weekly_min": rng.uniform(0, 20),
                        "weekly_mean": rng.uniform(20, 40),
                    }
                )
    return pd.DataFrame(rows)


def test_heat_maps_colour_every_strategy_by_its_value():
    sl = slice_of_sweep()
    lims = {"weekly_min": (0.0, 20.0), "weekly_mean": (0.0, 40.0)}
    doc = _fig_heat_pair(sl, lims, 0.0, 4.4)
    panels = [(a, px) for a, px in embedded_images(doc) if float(a["width"]) > 20]
    assert len(panels) == 4  # 2 quantities x 2 n; the colour bars are narrower
    lut = report_svg.VIRIDIS_RGB.astype(int)
    # panels in order: for each row (quantity), each column (n)
    k = 0
    for value in ("weekly_min", "weekly_mean"):
        vmin, vmax = lims[value]
        for n in (1.0, 2.0):
            _, px = panels[k]
            k += 1
            sub = sl[sl.periods == n]
            amps, phases = np.unique(sub.amplitude_deg), np.unique(sub.phase_deg)
            h, w = px.shape[:2]
            for _, r in sub.iterrows():
                i = int(np.searchsorted(amps, r.amplitude_deg))
                j = int(np.searchsorted(phases, r.phase_deg))
                # the cell's centre pixel; amplitude 0 at the bottom
                y = int((len(amps) - 1 - i + 0.5) * h / len(amps))
                x = int((j + 0.5) * w / len(phases))
                level = int(np.argmin(np.abs(lut - px[y, x, :3].astype(int)).sum(axis=1)))
                want = min(int(np.floor((r[value] - vmin) / (vmax - vmin) * 256)), 255)
                assert level == want
    words = texts(doc)
    # every grid value named on its axis, and each cell's value printed (a small grid)
    for a in np.unique(sl.amplitude_deg):
        assert f"{a:g}" in words
    for p in np.unique(sl.phase_deg):
        assert f"{p:g}" in words
    for v in sl.weekly_min:
        assert report_svg.cell_label(v) in words
    assert "rho = 0 deg, requirement 4.4 arcmin" in words
    assert "weekly minimum, n = 2 per year" in words


@pytest.mark.parametrize(
    ("value", "label"),
    [
        (10.01, "10.01"),
        (10.0, "10.00"),
        (9.996, "10.00"),
        (123.44, "123.4"),
        (0.534, "0.53"),
        (0.0, "0.00"),
        (1234.6, "1235"),
        (-2.254, "-2.25"),
    ],
)
def test_cell_labels_keep_their_decimals(value, label):
    # three significant digits printed 10.01 as "10", read as an exact count
    assert report_svg.cell_label(value) == label


def test_curves_are_the_weekly_totals_on_a_log_axis():
    rng = np.random.default_rng(5)
    curves = {f"s{i}": rng.uniform(0.5, 80, 52) for i in range(4)}
    curves["s0"][10] = 0.0  # an empty week stays drawn (at the bottom)
    kinds = {"s0": "best", "s1": "best", "s2": "worst", "s3": "baseline"}
    labels = {k: f"{v}: strategy {k}" for k, v in kinds.items()}
    doc = _fig_curves(curves, labels, kinds)
    root = ElementTree.fromstring(doc)
    lines = list(root.iter(f"{SVG}polyline"))
    assert len(lines) == 4
    pts = [
        np.array([[float(v) for v in p.split(",")] for p in el.get("points").split()])
        for el in lines
    ]
    # x is affine in the week, y affine in log10(value), with one scale for all curves
    x0, y0 = pts[1][:, 0], pts[1][:, 1]
    ax = np.polyfit(np.arange(52), x0, 1)
    ay = np.polyfit(np.log10(curves["s1"]), y0, 1)
    assert ay[0] < 0  # larger values higher up
    for key, p in zip(curves, pts, strict=True):
        y = curves[key]
        ok = y > 0
        np.testing.assert_allclose(p[:, 0], np.polyval(ax, np.arange(52)), atol=0.06)
        np.testing.assert_allclose(p[ok, 1], np.polyval(ay, np.log10(y[ok])), atol=0.06)
        if not ok.all():
            assert (p[~ok, 1] > np.polyval(ay, np.log10(y[ok].min()))).all()
    # styles: worst dashed, baseline black and thicker, the legend names each curve
    dashed = [el.get("stroke-dasharray") is not None for el in lines]
    assert dashed == [False, False, True, False]
    assert lines[3].get("stroke") == "#000000"
    assert float(lines[3].get("stroke-width")) > float(lines[0].get("stroke-width"))
    words = texts(doc)
    for lab in labels.values():
        assert lab in words
    assert any(re.fullmatch(r"10-?\d+", w) for w in words)  # decade labels 10^k


def test_a_cell_label_that_rounds_up_to_100_takes_the_shorter_form():
    assert report_svg.cell_label(99.996) == "100.0"
    assert report_svg.cell_label(99.994) == "99.99"
    assert report_svg.cell_label(999.96) == "1000" and report_svg.cell_label(-999.96) == "-1000"
