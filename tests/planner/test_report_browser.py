"""The reports in a real browser: headless Chromium loads them, every image decodes.

A copy of each report gets a small script (in <head>, so that it sees every error event)
that, on window load, writes into the DOM the number of images, how many decoded
(``naturalWidth > 0``), the error events and the network resources fetched; Chromium's
``--dump-dom`` prints the DOM after load. DNS is mapped to nowhere so that any external
reference would fail (and be reported) instead of reaching the network.
"""

from __future__ import annotations

import html
import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from planner import report
from tests.planner.test_report import fake_sweep, fake_weekly_result

CHECK = """<script>
window.__pc_errors = [];
window.addEventListener("error", function (e) {
  var t = e.target || {};
  window.__pc_errors.push(t.src || t.href || e.message || String(e.type));
}, true);
window.addEventListener("load", function () {
  var imgs = Array.prototype.slice.call(document.images);
  var ok = imgs.filter(function (i) { return i.complete && i.naturalWidth > 0; }).length;
  var res = performance.getEntriesByType("resource").map(function (r) { return r.name; });
  // collapsible blocks: a closed one hides its table until it is opened
  var det = Array.prototype.slice.call(document.querySelectorAll("details"));
  var shown = det.filter(function (x) { return x.open; }).length;
  var shut = det.filter(function (x) { return !x.open && x.querySelector("table"); });
  var inner = shut.length ? shut[0].querySelector("table") : null;
  function seen(el) {
    if (!el) { return -1; }
    if (el.checkVisibility && !el.checkVisibility()) { return 0; }
    return el.getBoundingClientRect().height;
  }
  var before = seen(inner);
  if (shut.length) { shut[0].open = true; }
  var after = seen(inner);
  var links = Array.prototype.slice.call(document.links).map(function (x) {
    return x.getAttribute("href"); });
  var kv = document.querySelectorAll("table.kv th").length;
  var d = document.createElement("pre");
  d.id = "pc-check";
  d.textContent = JSON.stringify({total: imgs.length, decoded: ok,
                                  errors: window.__pc_errors, resources: res,
                                  details: det.length, details_open: shown,
                                  closed_height: before, opened_height: after,
                                  links: links, kv_rows: kv});
  document.body.appendChild(d);
});
</script>"""


def find_chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        p = shutil.which(name)
        if p:
            return p
    return "/usr/bin/chromium" if Path("/usr/bin/chromium").exists() else None


CHROMIUM = find_chromium()
pytestmark = pytest.mark.skipif(
    CHROMIUM is None,
    reason="no chromium binary found (Debian package 'chromium'; .ci/run installs it)",
)


def chromium_flags(profile: Path) -> list[str]:
    return [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={profile}",
        "--host-resolver-rules=MAP * ~NOTFOUND",
    ]


def load_in_browser(page: Path, tmp_path: Path) -> dict:
    text = page.read_text(encoding="utf-8")
    probe = page.with_name(page.stem + ".probe.html")
    probe.write_text(text.replace("<head>", "<head>" + CHECK, 1), encoding="utf-8")
    cmd = chromium_flags(tmp_path / "profile") + [
        "--virtual-time-budget=10000",
        "--dump-dom",
        probe.resolve().as_uri(),
    ]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    m = re.search(r'<pre id="pc-check">(.*?)</pre>', out.stdout, re.S)
    assert m, f"no probe output from chromium (rc={out.returncode}): {out.stderr[-2000:]}"
    return json.loads(html.unescape(m.group(1)))


def n_img_tags(page: Path) -> int:
    return len(re.findall(r"<img\b", page.read_text(encoding="utf-8")))


def test_weekly_report_in_chromium(tmp_path):
    page = report.write_weekly_report(fake_weekly_result(), tmp_path / "report.html")
    got = load_in_browser(page, tmp_path)
    assert got["total"] == n_img_tags(page) == 3
    assert got["decoded"] == got["total"]
    assert got["errors"] == []
    assert [r for r in got["resources"] if not r.startswith("data:")] == []


def test_sweep_report_in_chromium(tmp_path):
    table, weekly = fake_sweep()
    page = report.write_sweep_report(table, {"sky": "iras"}, weekly, tmp_path / "sweep.html")
    got = load_in_browser(page, tmp_path)
    n_pairs = len(table[["rho_deg", "requirement_arcmin"]].drop_duplicates())
    # a heat-map block per (rho, requirement) pair (the first open) and the sweep.json one
    assert got["details"] == n_pairs + 1 and got["details_open"] == 1
    assert got["total"] == n_img_tags(page) == n_pairs + 1  # heat maps + curves
    assert got["decoded"] == got["total"]
    assert got["errors"] == []


def test_probe_detects_a_broken_image(tmp_path):
    # the check itself must be able to fail: a page with a corrupt PNG and a missing file
    page = tmp_path / "broken.html"
    page.write_text(
        '<!DOCTYPE html><html><head><meta charset="utf-8"></head><body>'
        '<img src="data:image/png;base64,iVBORw0KGgoAAAAAbm90IGEgcG5n">'
        '<img src="missing.png"></body></html>'
    )
    got = load_in_browser(page, tmp_path)
    assert got["total"] == 2 and got["decoded"] == 0
    assert len(got["errors"]) == 2


def test_real_weekly_plan_report_in_chromium(tmp_path):
    # the page written by the real pipeline (plan_weekly -> write_weekly_outputs)
    from planner.availability import plan_weekly, write_weekly_outputs
    from planner.instrument import Instrument
    from tests.planner.test_sweep import AnalyticModel, small_real_catalog

    res = plan_weekly(
        small_real_catalog(),
        "ecliptic",
        Instrument.load("planck-hfi-857"),
        AnalyticModel(),
        mission_days=60.0,
    )
    page = write_weekly_outputs(res, tmp_path / "ecliptic")["report"]
    got = load_in_browser(page, tmp_path)
    # weekly bars, phase, SNR distribution of the usable passages, map
    assert got["total"] == n_img_tags(page) == 4
    assert got["decoded"] == 4 and got["errors"] == []
    # one collapsible block per week, closed until opened; opening shows its calibrators
    assert got["details"] == len(res.weekly) == 9 and got["details_open"] == 0
    assert got["closed_height"] == 0 and got["opened_height"] > 20
    # the links point at the data files written beside the page
    assert got["links"] == ["weekly.csv", "crossings.parquet", "summary.json", "provenance.json"]
    assert all((page.parent / name).is_file() for name in got["links"])
    # provenance as a table: one row per input, settings nested
    assert got["kv_rows"] >= len(res.provenance) + len(res.provenance["settings"])
    assert [r for r in got["resources"] if not r.startswith("data:")] == []
