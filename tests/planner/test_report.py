"""HTML reports: self-contained, images decodable, provenance and synthetic banner shown."""

from __future__ import annotations

import base64
import io
import re
from types import SimpleNamespace
from xml.etree import ElementTree

import healpy as hp
import numpy as np
import pandas as pd
import pytest

from planner import report, report_sweep

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SVG = "{http://www.w3.org/2000/svg}"


def fake_weekly_result(sky="synthetic", n_weeks=53, n_cross=2000, seed=0):
    rng = np.random.default_rng(seed)
    weeks = np.arange(n_weeks)
    weekly = pd.DataFrame({"week": weeks, "start_day": 7.0 * weeks})
    weekly["galactic"] = rng.uniform(0, 5, n_weeks)
    weekly["extragalactic"] = rng.uniform(0, 3, n_weeks)
    weekly.loc[7, ["galactic", "extragalactic"]] = [0.1, 0.2]  # the worst week
    weekly["total"] = weekly["galactic"] + weekly["extragalactic"]
    for i in range(9):
        weekly[f"phase_{10 * i:02d}_{10 * i + 10:02d}"] = weekly["total"] / 9
    crossings = pd.DataFrame(
        {
            "glon_deg": rng.uniform(0, 360, n_cross),
            "glat_deg": np.degrees(np.arcsin(rng.uniform(-1, 1, n_cross))),
            "p_use": rng.uniform(0, 1, n_cross),
        }
    )
    t = weekly["total"]
    summary = {
        "strategy": {"name": "ecliptic", "params": {"start_lon_deg": 0.0}},
        "rho_deg": 0.0,
        "requirement_arcmin": 4.4,
        "total": float(t.sum()),
        "weekly_min": float(t.min()),
        "weekly_max": float(t.max()),
        "weekly_mean": float(t.mean()),
        "weeks_below_one": int((t < 1).sum()),
        "sky": sky,
    }
    prov = {
        "sky": sky,
        "catalog": "catalogs/calibrators.parquet",
        "instrument": {"name": "planck-hfi-857", "hash": "abcdef0123456789"},
        "strategy": summary["strategy"],
        "usability_settings_hash": "feedfacecafebeef",
    }
    return SimpleNamespace(weekly=weekly, crossings=crossings, summary=summary, provenance=prov)


def images(text):
    return re.findall(r'<img[^>]*src="data:image/png;base64,([A-Za-z0-9+/=]+)"', text)


def any_images(text):
    """``(kind, bytes)`` of every inline image: ``png`` or ``svg+xml``."""
    found = re.findall(r'<img[^>]*src="data:image/(png|svg\+xml);base64,([A-Za-z0-9+/=]+)"', text)
    return [(kind, base64.b64decode(b64)) for kind, b64 in found]


def test_weekly_report_self_contained_and_decodable(tmp_path):
    res = fake_weekly_result()
    path = report.write_weekly_report(res, tmp_path / "sub" / "report.html")
    text = path.read_text()
    imgs = images(text)
    assert len(imgs) == 3  # weekly bars, phase, HEALPix map
    assert len(re.findall(r"<img", text)) == len(imgs)
    for b64 in imgs:
        raw = base64.b64decode(b64, validate=True)
        assert raw[:8] == PNG_MAGIC
        w, h = int.from_bytes(raw[16:20], "big"), int.from_bytes(raw[20:24], "big")
        assert w > 200 and h > 100
    # nothing external: no http(s) links, no src other than data: URIs; the only hrefs
    # are the two data files written beside the report
    assert not re.search(r"src\s*=\s*\"(?!data:)", text)
    assert sorted(set(re.findall(r'href="([^"]*)"', text))) == [
        "crossings.parquet",
        "provenance.json",
        "summary.json",
        "weekly.csv",
    ]
    assert "http://" not in text and "https://" not in text
    assert "<script" not in text and "<link" not in text


def test_weekly_report_provenance_and_banner(tmp_path):
    res = fake_weekly_result(sky="synthetic")
    text = report.write_weekly_report(res, tmp_path / "r.html").read_text()
    assert "SYNTHETIC SKY" in text
    for s in (
        "abcdef0123456789",
        "feedfacecafebeef",
        "planck-hfi-857",
        "catalogs/calibrators.parquet",
        "ecliptic",
    ):
        assert s in text
    # headline numbers as shown on the cards
    assert f"{res.summary['weekly_min']:,.2f}" in text
    assert f"{res.summary['total']:,.1f}" in text
    # worst week (week 7, total 0.30) listed first
    worst = text.split("Worst weeks")[1]
    first_row = re.search(r"<tr><td class=\"l\">([^<]*)</td>", worst).group(1)
    assert first_row == "7"
    real = report.write_weekly_report(fake_weekly_result(sky="iras"), tmp_path / "i.html")
    assert "SYNTHETIC SKY" not in real.read_text()


def test_write_is_atomic_on_failure(tmp_path):
    path = tmp_path / "report.html"
    path.write_text("old")
    bad = fake_weekly_result()
    bad.crossings["p_use"] = "not a number"
    with pytest.raises(ValueError):
        report.write_weekly_report(bad, path)
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["report.html"]


def test_usable_map_sums_p_use_in_galactic_pixels():
    df = pd.DataFrame(
        {"glon_deg": [10.0, 10.0, 200.0], "glat_deg": [5.0, 5.0, -40.0], "p_use": [0.25, 0.5, 1.0]}
    )
    m = report.usable_map(df, nside=8)
    assert m.sum() == pytest.approx(1.75)
    assert m[hp.ang2pix(8, 10.0, 5.0, lonlat=True)] == pytest.approx(0.75)
    # from ra/dec: a pixel centre (l, b) converted to ICRS with the textbook J2000 pole
    # formulae (independent of astropy) must land back in that pixel
    lc, bc = hp.pix2ang(8, 200, lonlat=True)
    a_ngp, d_ngp, l_ncp = np.radians([192.85948, 27.12825, 122.93192])
    lr, br = np.radians(lc), np.radians(bc)
    dec = np.arcsin(np.sin(br) * np.sin(d_ngp) + np.cos(br) * np.cos(d_ngp) * np.cos(l_ncp - lr))
    ra = a_ngp + np.arctan2(
        np.cos(br) * np.sin(l_ncp - lr),
        np.sin(br) * np.cos(d_ngp) - np.cos(br) * np.sin(d_ngp) * np.cos(l_ncp - lr),
    )
    m2 = report.usable_map(
        pd.DataFrame(
            {"ra_deg": [np.degrees(ra) % 360], "dec_deg": [np.degrees(dec)], "p_use": [1.0]}
        ),
        nside=8,
    )
    assert m2[200] == pytest.approx(1.0)


def test_phase_columns_sorted():
    cols = report.phase_columns(pd.DataFrame(columns=["phase_10_20", "week", "phase_00_10"]))
    assert cols == [("phase_00_10", 0.0, 10.0), ("phase_10_20", 10.0, 20.0)]


def fake_sweep():
    rows, weekly = [], []
    for a in (0.0, 5.0, 10.0):
        for n in (1.0, 2.0):
            for phi in (0.0, 90.0, 180.0):
                key = f"sinusoidal__amplitude_deg-{a:g}__periods-{n:g}__phase_deg-{phi:g}"
                for rho in (0.0, 2.0):
                    curve = 1.0 + a / 5 + n + np.cos(np.arange(53) / 5 + phi) - rho / 4
                    rows.append(
                        {
                            "strategy_key": key,
                            "strategy": "sinusoidal",
                            "amplitude_deg": a,
                            "periods": n,
                            "phase_deg": phi,
                            "rho_deg": rho,
                            "requirement_arcmin": 4.4,
                            "total": curve.sum(),
                            "weekly_min": curve.min(),
                            "weekly_max": curve.max(),
                            "weekly_mean": curve.mean(),
                        }
                    )
                    weekly.append(
                        pd.DataFrame(
                            {
                                "strategy_key": key,
                                "rho_deg": rho,
                                "requirement_arcmin": 4.4,
                                "week": np.arange(53),
                                "total": curve,
                            }
                        )
                    )
    return pd.DataFrame(rows), pd.concat(weekly, ignore_index=True)


def test_sweep_report(tmp_path):
    table, weekly = fake_sweep()
    summary = {
        "sky": "synthetic",
        "by_rho_requirement": [
            {
                "rho_deg": 0.0,
                "requirement_arcmin": 4.4,
                "weekly_min": {"min": 1.0, "max": 2.0, "mean": 1.5},
                "weekly_mean": {"min": 3.0, "max": 4.0, "mean": 3.5},
            }
        ],
    }
    text = report.write_sweep_report(table, summary, weekly, tmp_path / "s.html").read_text()
    imgs = any_images(text)
    # one heat-map figure per (rho, requirement) pair of the sweep, plus the curves: SVG
    # documents whose raster parts are PNGs
    n_pairs = len(table[["rho_deg", "requirement_arcmin"]].drop_duplicates())
    assert len(imgs) == n_pairs + 1 == 3
    for kind, doc in imgs:
        assert kind == "svg+xml"
        root = ElementTree.fromstring(doc)
        assert root.tag == f"{SVG}svg" and float(root.get("width")) > 0
        for im in root.iter(f"{SVG}image"):
            uri = im.get("href")
            assert base64.b64decode(uri.split(",", 1)[1])[:8] == PNG_MAGIC
    assert "SYNTHETIC SKY" in text
    # each figure carries the mark itself (a copied figure leaves the banner behind)
    for _, doc in imgs:
        words = ["".join(t.itertext()) for t in ElementTree.fromstring(doc).iter(f"{SVG}text")]
        assert "SYNTHETIC SKY" in words
    # the statistics across strategies say over how many (A = 0 counted once)
    sl0 = table[(table.rho_deg == 0.0) & (table.requirement_arcmin == 4.4)]
    a0 = sl0.amplitude_deg == 0  # identical A = 0 rows once (here their numbers differ)
    n_distinct = int((~a0).sum()) + len(sl0[a0][["weekly_min", "weekly_mean"]].drop_duplicates())
    assert f"over the {n_distinct} distinct strategies" in text
    # the best strategy at rho=0 (largest weekly minimum) is named in the best table
    sl = table[table.rho_deg == 0.0]
    best = sl.sort_values(["weekly_min", "weekly_mean"], ascending=False).iloc[0]
    best_table = text.split("<b>best</b>")[1].split("<b>worst</b>")[0]
    assert f"A={best.amplitude_deg:g} n={best.periods:g} phi={best.phase_deg:g}" in best_table
    assert report.choose_slice(table) == (0.0, 4.4)
    assert report.choose_slice(table[table.rho_deg == 2.0]) == (2.0, 4.4)


def test_weekly_report_with_nothing_usable(tmp_path):
    res = fake_weekly_result(sky="iras")
    res.crossings = res.crossings.iloc[:0]
    for c in res.weekly.columns:
        if c in ("galactic", "extragalactic", "total") or c.startswith("phase_"):
            res.weekly[c] = 0.0
    res.summary.update(
        total=0.0, weekly_min=0.0, weekly_max=0.0, weekly_mean=0.0, weeks_below_one=53
    )
    text = report.write_weekly_report(res, tmp_path / "r.html").read_text()
    assert len(images(text)) == 3
    assert '<div class="v">53</div><div class="k">weeks below one</div>' in text


def test_a_partial_last_week_is_not_called_a_week_below_one(tmp_path):
    from planner.availability import plan_weekly
    from planner.instrument import Instrument
    from tests.planner.test_sweep import AnalyticModel, small_real_catalog

    # 7.1 days: one complete week and a 0.1-day stub with (nearly) nothing in it
    res = plan_weekly(
        small_real_catalog(n=400), "ecliptic", Instrument.load("planck-hfi-857"),
        AnalyticModel(), mission_days=7.1,
    )  # fmt: skip
    assert list(res.weekly["complete"]) == [True, False] and res.weekly["total"].iloc[1] < 1
    text = report.write_weekly_report(res, tmp_path / "r.html").read_text()
    blocks = re.findall(r"<summary><b>(week \d+)[^<]*</b>([^<]*)</summary>", text)
    stub = dict(blocks)["week 1"]
    assert "a partial week (0.10 days)" in stub and "below one" not in stub


def test_a_mission_shorter_than_a_week_says_its_figures_are_its_partial_week(tmp_path):
    from planner.availability import plan_weekly
    from planner.instrument import Instrument
    from tests.planner.test_sweep import AnalyticModel, small_real_catalog

    res = plan_weekly(
        small_real_catalog(n=400), "ecliptic", Instrument.load("planck-hfi-857"),
        AnalyticModel(), mission_days=3.0,
    )  # fmt: skip
    assert list(res.weekly["complete"]) == [False]
    text = " ".join(report.write_weekly_report(res, tmp_path / "r.html").read_text().split())
    assert "over the 0 complete weeks" not in text
    assert "the weekly minimum, mean and maximum describe its partial week" in text


def test_a_sweep_without_a0_does_not_claim_an_ecliptic_baseline(tmp_path):
    table, weekly = fake_sweep()
    text = report.write_sweep_report(table, {}, weekly, tmp_path / "a.html").read_text()
    assert "the A = 0 row is the ecliptic baseline" in text
    assert "black: the ecliptic baseline" in text
    keep = table["amplitude_deg"] > 0
    keys = set(table.loc[keep, "strategy_key"])
    text = report.write_sweep_report(
        table[keep], {}, weekly[weekly["strategy_key"].isin(keys)], tmp_path / "b.html"
    ).read_text()
    assert "ecliptic baseline (A = 0)" not in text and "black: the ecliptic" not in text
    assert "the grid has no A = 0" in text


def test_sweep_curves_best_worst_baseline_and_no_partial_week(tmp_path, monkeypatch):
    table, weekly = fake_sweep()
    weekly["complete"] = weekly["week"] < 52  # week 52 is a partial week
    seen = {}

    def capture(curves, labels, kinds=None):
        seen.update(curves=curves, labels=labels, kinds=kinds)
        return report_sweep._png(__import__("matplotlib.pyplot").pyplot.figure())

    monkeypatch.setattr(report_sweep, "_fig_curves", capture)
    report.write_sweep_report(table, {"sky": "iras"}, weekly, tmp_path / "s.html")
    # expected: the N_CURVES best and worst at rho = 0 (by weekly minimum, then mean), and
    # the first A = 0 strategy of the slice as the baseline (overriding best/worst)
    sl = table[table.rho_deg == 0.0]
    ranked = sl.sort_values(["weekly_min", "weekly_mean"], ascending=False)["strategy_key"]
    expected = {k: "best" for k in ranked.head(report_sweep.N_CURVES)}
    expected.update({k: "worst" for k in ranked.tail(report_sweep.N_CURVES)})
    base = sl[sl.amplitude_deg == 0.0]["strategy_key"].iloc[0]
    expected[base] = "baseline"
    assert seen["kinds"] == expected
    assert "ecliptic baseline" in seen["labels"][base]
    # complete weeks only: 52 points, not the partial 53rd
    assert {len(v) for v in seen["curves"].values()} == {52}


# -- the weekly report a planner acts on ---------------------------------------------------
def real_plan(tmp_path, instrument="planck-hfi-857"):
    from planner.availability import plan_weekly, write_weekly_outputs
    from planner.instrument import Instrument
    from tests.planner.test_sweep import AnalyticModel, small_real_catalog

    cat = small_real_catalog(n=400)
    cat["s545_jy"] = cat["s857_jy"] * 0.4
    res = plan_weekly(
        cat, "ecliptic", Instrument.load(instrument), AnalyticModel(), start="2009-08-13"
    )
    paths = write_weekly_outputs(res, tmp_path / "plan")
    return res, paths


def colour_pixels(png: bytes, hex_colour: str, tol: float = 0.06) -> int:
    import matplotlib.image as mpimg

    img = mpimg.imread(io.BytesIO(png), format="png")[..., :3]
    rgb = np.array([int(hex_colour[i : i + 2], 16) / 255 for i in (1, 3, 5)])
    return int((np.abs(img - rgb).max(axis=-1) < tol).sum())


def test_weekly_report_links_dates_and_channel(tmp_path):
    import datetime as dt

    res, paths = real_plan(tmp_path, "planck-hfi-545")
    text = paths["report"].read_text()
    # the data files the links point to sit beside the page
    for name in ("weekly.csv", "crossings.parquet"):
        assert f'href="{name}"' in text and (paths["report"].parent / name).is_file()
    # calendar dates from --start beside the week numbers: the first and the last day of
    # each week (a week starting 08-13 ends on 08-19; the next starts 08-20)
    d0 = dt.date(2009, 8, 13)
    for week in (0, 10, 51):
        a, b = d0 + dt.timedelta(days=7 * week), d0 + dt.timedelta(days=7 * week + 6)
        assert f"week {week} ({a.isoformat()} to {b.isoformat()})" in text
    assert "channel 545 GHz" in text and "SNR (545 GHz)" in text


def test_weekly_report_lists_each_weeks_calibrators(tmp_path):
    res, paths = real_plan(tmp_path)
    text = paths["report"].read_text()
    blocks = re.findall(r"<details><summary><b>week (\d+) .*?</details>", text, flags=re.S)
    assert [int(b) for b in blocks] == list(range(len(res.weekly)))
    x = res.crossings[res.crossings["p_use"] > 0]
    busiest = int(x["week"].value_counts().idxmax())
    block = re.search(
        rf"<details><summary><b>week {busiest} .*?</details>", text, flags=re.S
    ).group(0)
    ref = x[x["week"] == busiest].sort_values("p_use", ascending=False, kind="stable")
    names = re.findall(r'<tr><td class="l">([^<]+)</td><td class="l">', block)
    assert names == list(ref["name"].head(100))
    first = ref.iloc[0]
    assert f"<td>{first['snr']:,.1f}</td><td>{first['phase_deg']:,.1f}</td>" in block
    assert f"<td>{first['p_use']:,.3f}</td>" in block
    assert f"{res.weekly['total'].iloc[busiest]:.2f} expected usable from {len(ref)}" in block


def test_weekly_report_figures_show_requirement_plane_ecliptic_and_snr(tmp_path):
    from planner import report_weekly

    res, paths = real_plan(tmp_path)
    text = paths["report"].read_text()
    pngs = [base64.b64decode(b) for b in images(text)]
    assert len(pngs) == 4  # weekly bars, phase, SNR distribution, map
    weekly_png, _, snr_png, map_png = pngs
    assert colour_pixels(weekly_png, report_weekly.REQUIREMENT_COLOUR) > 300  # the requirement
    assert colour_pixels(map_png, "#2a9d8f") > 300  # the galactic plane
    assert colour_pixels(map_png, "#1d4ed8") > 200  # the ecliptic
    assert "galactic plane" in text and "ecliptic" in text
    assert colour_pixels(snr_png, "#4f81bd", tol=0.25) > 100
    # the histogram behind that figure counts what an independent selection counts
    x = res.crossings
    edges = np.geomspace(1, 1e4, 9)
    n, w = report_weekly.snr_histogram(x, edges)
    u = x[x["p_use"] > 0]
    ref_n = [
        ((u["snr"] >= a) & (u["snr"] < b)).sum() for a, b in zip(edges[:-1], edges[1:], strict=True)
    ]
    assert n.tolist() == ref_n and w.sum() == pytest.approx(u["p_use"].sum())


def test_weekly_report_provenance_is_a_table_not_json(tmp_path):
    res, paths = real_plan(tmp_path)
    text = paths["report"].read_text()
    prov = text.split("Inputs and provenance</h2>")[1].split("<footer>")[0]
    assert "<pre>" not in prov and "{" not in prov and '"' + "sky" + '"' not in prov
    assert '<table class="kv">' in prov
    for key, value in (("galactic spread", "positions"), ("channel", "857 GHz")):
        assert re.search(rf"<th>{key}</th><td class=\"l\">{value}</td>", prov), key
    assert (
        f'<th>n sources used</th><td class="l">{res.provenance["settings"]["n_sources_used"]}'
        in prov
    )


# -- the sweep report ------------------------------------------------------------------------
def test_sweep_heat_maps_every_pair_zero_based_scale_and_ranking(tmp_path, monkeypatch):
    table, weekly = fake_sweep()
    more = table.copy()
    more["requirement_arcmin"] = 3.0
    more["weekly_min"] *= 0.5
    table = pd.concat([table, more], ignore_index=True)
    seen = []
    real = report_sweep._fig_heat_pair

    def spy(sl, lims, rho, req):
        seen.append((rho, req, dict(lims)))
        return real(sl, lims, rho, req)

    monkeypatch.setattr(report_sweep, "_fig_heat_pair", spy)
    text = report.write_sweep_report(table, {"sky": "iras"}, weekly, tmp_path / "s.html")
    text = text.read_text()
    assert sorted((r, q) for r, q, _ in seen) == [(0.0, 3.0), (0.0, 4.4), (2.0, 3.0), (2.0, 4.4)]
    # the shown slice first, open; one scale from 0 to the sweep's maximum for every map
    assert seen[0][:2] == (0.0, 4.4) and '<details class="heat" open>' in text
    for *_, lims in seen:
        assert lims["weekly_min"] == (0.0, float(table["weekly_min"].max()))
    # best means highest weekly minimum, and the table says so
    assert "<b>Best</b> means the highest <b>weekly minimum</b>" in text
    assert "weekly min (ranked by)" in text


def test_identical_ecliptic_strategies_ranked_once(tmp_path):
    table, weekly = fake_sweep()
    zero = table["amplitude_deg"] == 0
    # as a real sweep writes them: every A = 0 grid point has the ecliptic's numbers
    for rho in (0.0, 2.0):
        m = zero & (table["rho_deg"] == rho)
        first = table[m].iloc[0]
        for c in ("total", "weekly_min", "weekly_max", "weekly_mean"):
            table.loc[m, c] = first[c]
        table.loc[m, "weekly_min"] = 99.0  # make the ecliptic the best
    text = report.write_sweep_report(table, {}, weekly, tmp_path / "s.html").read_text()
    best = text.split("<b>best</b>")[1].split("<b>worst</b>")[0]
    assert best.count("ecliptic (sinusoidal A = 0") == 1
    assert '<tr><td class="l">1</td><td class="l">ecliptic (sinusoidal A = 0' in best
    n_distinct = len(report_sweep.distinct_strategies(table[table["rho_deg"] == 0.0]))
    assert n_distinct == 18 - 6 + 1 and f"{n_distinct} distinct strategies" in text


def test_heat_grid_equals_pivot_table():
    # the report's own grid of a slice against pandas' pivot_table (mean of duplicates)
    rng = np.random.default_rng(2)
    df = pd.DataFrame(
        {
            "amplitude_deg": rng.choice([0.0, 2.5, 5.0], 40),
            "phase_deg": rng.choice([0.0, 90.0, 180.0, 270.0], 40),
            "weekly_min": rng.uniform(0, 9, 40),
        }
    )
    ref = df.pivot_table(
        index="amplitude_deg", columns="phase_deg", values="weekly_min", aggfunc="mean"
    )
    got = report_sweep._grid(df, "weekly_min")
    np.testing.assert_allclose(got.to_numpy(), ref.to_numpy(), rtol=1e-12, equal_nan=True)
    assert list(got.index) == list(ref.index) and list(got.columns) == list(ref.columns)


def test_week_axes_of_a_short_mission_have_whole_weeks(monkeypatch):
    # matplotlib's default ticks put 0.5, 1.5 ... on a three-week chart: a week is a count
    from planner import report_weekly

    figs = []

    def keep(fig, synthetic=False):
        figs.append(fig)
        return b""

    monkeypatch.setattr(report_weekly, "_png", keep)
    weekly = pd.DataFrame(
        {
            "week": [0, 1, 2],
            "galactic": [3.0, 5.0, 2.0],
            "extragalactic": [1.0, 0.5, 0.2],
            "phase_00_45": [2.0, 3.0, 1.0],
            "phase_45_90": [2.0, 2.5, 1.2],
        }
    )
    report_weekly._fig_weekly(weekly)
    report_weekly._fig_phase(weekly)
    week_axes = [figs[0].axes[0], figs[1].axes[1]]
    for ax in week_axes:
        ax.figure.canvas.draw()
        lo, hi = ax.get_xlim()
        ticks = [t for t in ax.get_xticks() if lo <= t <= hi]
        assert ticks and all(float(t).is_integer() for t in ticks)


@pytest.mark.parametrize("sky", ["synthetic", "iras"])
def test_figures_of_a_synthetic_sky_carry_the_mark_themselves(monkeypatch, sky):
    # the page's banner does not travel with a figure copied into another document
    from planner import report_html, report_weekly

    marks = []
    real = report_html._png

    def keep(fig, synthetic=False):
        png = real(fig, synthetic)  # (the figure as saved: its texts after _png)
        marks.append(report_html.SYNTHETIC_MARK in [t.get_text() for t in fig.texts])
        return png

    monkeypatch.setattr(report_html, "_png", lambda fig, synthetic=False: keep(fig, synthetic))
    monkeypatch.setattr(report_weekly, "_png", lambda fig, synthetic=False: keep(fig, synthetic))
    report_weekly.render_weekly_report(fake_weekly_result(sky=sky))
    # every figure of the page, and only on the synthetic sky
    assert len(marks) >= 3 and marks == [sky == "synthetic"] * len(marks)


def test_a_sinusoidal_report_names_its_parameters():
    from planner import report_weekly
    from planner.report_html import strategy_text

    res = fake_weekly_result()
    strat = {"name": "sinusoidal", "params": {"amplitude_deg": 7.5, "periods": 2.0,
             "phase_deg": 30.0, "force": False, "start_lon_deg": 0.0, "ring_hours": 1.0}}  # fmt: skip
    res.summary["strategy"] = res.provenance["strategy"] = strat
    text = report_weekly.render_weekly_report(res)
    assert "strategy sinusoidal (amplitude_deg 7.5, periods 2, phase_deg 30);" in text
    assert strategy_text({"name": "ecliptic", "params": {"ring_hours": 2.0}}) == (
        "ecliptic (ring_hours 2)"
    )


def test_write_weekly_report_names_what_it_expected(tmp_path):
    from catalog.errors import InputError

    res = fake_weekly_result()
    with pytest.raises(InputError, match="expected the WeeklyResult"):
        report.write_weekly_report(res.summary, tmp_path / "s.html")  # (a dict)
    with pytest.raises(InputError, match="a folder"):
        report.write_weekly_report(res, tmp_path)
    with pytest.raises(InputError, match="not an .html file"):
        report.write_weekly_report(res, tmp_path / "rep2")
    assert not (tmp_path / "rep2").exists() and not (tmp_path / "s.html").exists()
