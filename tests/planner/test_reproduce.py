"""``pointcal reproduce``: the verdict logic on constructed inputs, the tables' arithmetic
against hand evaluations, and the whole command at a reduced setting."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pandas as pd
import pytest

from catalog.errors import EXIT_INPUT, EXIT_USAGE
from catalog.published import load_published
from planner import reproduce as rp
from planner import reproduce_tables as rt
from planner.cli import main
from planner.reproduce_compare import (
    area_percent_sigma,
    compare_check,
    compare_value,
    poisson_sigma,
)
from planner.reproduce_sim import (
    REPRO_RHO_DEG,
    SimulationSummary,
    reproduction_settings,
    simulate_summary,
)
from tests.fakes import count_calls

PUB = load_published()


# ------------------------------------------------------------------------- verdict logic
@pytest.mark.parametrize(
    ("published", "ours", "decimals", "status"),
    [
        (4.4, 4.38, 1, "reproduced"),  # rounds to 4.4
        (4.4, 4.449, 1, "reproduced"),
        (4.4, 4.351, 1, "reproduced"),
        (4.4, 4.46, 1, "differs"),  # rounds to 4.5
        (4.4, 4.645, 1, "differs"),
        (0.16, 0.1698, 2, "differs"),  # rounds to 0.17
        (0.23, 0.2337, 2, "reproduced"),
        (59, 59, 0, "reproduced"),
        (59, 60, 0, "differs"),  # counts: exact, and no noise given
        (-3.0, -2.6, 0, "reproduced"),
        (-3.0, -1.5, 0, "differs"),
    ],
)
def test_compare_value_rounding(published, ours, decimals, status):
    assert compare_value(published, ours, decimals=decimals).status == status


def test_compare_value_noise_band():
    # 2 sigma plus the rounding half-unit (0.005) is the band of "within noise"
    assert compare_value(32.11, 33.0, decimals=2, noise=0.5).status == "within noise"
    assert compare_value(32.11, 33.11, decimals=2, noise=0.5).status == "within noise"
    v = compare_value(32.11, 33.2, decimals=2, noise=0.5)
    assert v.status == "differs"
    assert "2.2 sigma" in v.reason  # (33.2 - 32.11) / 0.5 = 2.18
    # no noise, or zero noise: never "within noise"
    assert compare_value(32.11, 32.2, decimals=2).status == "differs"
    assert compare_value(32.11, 32.2, decimals=2, noise=0.0).status == "differs"
    # noise does not demote a value that rounds correctly
    assert compare_value(32.11, 32.113, decimals=2, noise=10.0).status == "reproduced"


def test_compare_value_reasons():
    v = compare_value(0.16, 0.1698, decimals=2, note="known cause")
    assert v.reason.startswith("ours 0.1698 rounds to 0.17, published 0.16")
    assert "+6.1 %" in v.reason and v.reason.endswith("; known cause")
    # the note explains a difference only
    assert "known cause" not in compare_value(0.16, 0.161, decimals=2, note="known cause").reason
    # negative published values: the relative difference is against |published|
    assert "+50.0 %" in compare_value(-3.0, -1.5, decimals=0).reason
    for bad in (None, float("nan")):
        v = compare_value(1.0, bad, decimals=1, note="SNR not simulated")
        assert v.status == "differs" and v.reason == "not computed: SNR not simulated"


def test_compare_check():
    assert compare_check(True, ours_text="x").status == "reproduced"
    assert compare_check(False, ours_text="x").reason == "does not hold: x"
    assert compare_check(True, ours_text="x", undecided=True).status == "within noise"
    assert compare_check(None, ours_text="x").status == "differs"


def test_poisson_sigma():
    assert poisson_sigma(9, 16) == 5.0
    assert poisson_sigma(0, 0) == 1.0  # floor: empty samples still scatter by one
    assert poisson_sigma(59, 54) == pytest.approx(math.sqrt(113))


def test_area_percent_sigma_analytic_and_empirical():
    # one bin at a = 0.5 of 100 samples: sqrt(0.25 / 100) = 5 %
    assert area_percent_sigma(np.array([0.5]), np.array([1.0]), 100) == pytest.approx(5.0)
    # four equal bins: sqrt(4 x 0.25^2 x 0.25 / 100) = 2.5 %
    got = area_percent_sigma(np.full(4, 0.5), np.full(4, 0.25), 100)
    assert got == pytest.approx(2.5)
    # against the scatter of simulated phase-averaged areas (unequal bins and weights)
    rng = np.random.default_rng(7)
    a = np.array([0.1, 0.4, 0.8, 0.95])
    w = np.array([0.4, 0.3, 0.2, 0.1])
    n = 400
    draws = rng.binomial(n, a, size=(20000, 4)) / n
    empirical = 100.0 * np.std(draws @ w)
    assert area_percent_sigma(a, w, n) == pytest.approx(empirical, rel=0.03)
    assert area_percent_sigma(np.array([0.0, 1.0]), np.array([0.5, 0.5]), 10) == 0.0


def test_usable_roll_range():
    rho = [-3, -2, -1, 0, 1, 2, 3]
    assert rt.usable_roll_range(rho, [0.5, 2, 40, 90, 50, 1.0, 0.2]) == (-2.0, 2.0)
    # a separate island beyond an unusable angle does not extend the range
    assert rt.usable_roll_range(rho, [5, 0, 40, 90, 50, 0, 5]) == (-1.0, 1.0)
    assert rt.usable_roll_range(rho, [0] * 7) == (None, None)


# --------------------------------------------------------------- tables on constructed input
def make_summary(area, *, snr=(50.0, 100.0, 200.0, 400.0), rho=None, roll=None, cross=None):
    rho = np.asarray(rho if rho is not None else REPRO_RHO_DEG, float)
    area = np.asarray(area, float)
    shape = (len(snr), rho.size)
    area = np.broadcast_to(area, shape).copy()
    roll = np.full(shape, 1.0) if roll is None else np.broadcast_to(roll, shape).copy()
    cross = np.full(shape, 2.0) if cross is None else np.broadcast_to(cross, shape).copy()
    return SimulationSummary(
        snr=np.asarray(snr, float),
        rho_deg=rho,
        area_percent=area,
        area_sigma=np.full(shape, 0.1),
        roll_rms_arcmin=roll,
        cross_rms_arcsec=cross,
        settings={"criterion": "paper", "realisations": 10, "seed": 1},
        instrument_name="test",
    )


def rows_by_key(table):
    return {r.key: r for r in table.rows}


def test_qualitative_checks_on_a_study_like_grid():
    rho = np.asarray(REPRO_RHO_DEG)
    # usable from -3 to +4 deg, more area at +2 than at -1, errors growing with |rho|
    area = np.where((rho >= -3) & (rho <= 4), 60.0 - 5.0 * np.abs(rho - 1.0), 0.0)
    roll = 2.0 + np.abs(rho)  # 2' at 0, 2.5' at |rho| = 0.5, rising outward
    roll = np.where(area > 0, roll, np.nan)
    cross = np.where(area > 0, 2.0 + 0.25 * np.abs(rho), np.nan)  # 3.0" at rho = +4
    t = rt.qualitative_table(PUB, make_summary(area, roll=roll, cross=cross))
    by = rows_by_key(t)
    assert all(r.verdict == "reproduced" for r in t.rows), [
        (r.key, r.reason) for r in t.rows if r.verdict != "reproduced"
    ]
    assert by["roll error below 4.4' from SNR 50 at small |rho|"].ours == pytest.approx(2.5)
    assert by["usable roll range, lower end (SNR 400)"].ours == -3.0
    assert by["usable roll range, upper end (SNR 400)"].ours == 4.0
    assert by["worst-case cross-scan error at SNR 50"].ours == pytest.approx(3.0)


def test_qualitative_checks_fail_when_the_grid_says_otherwise():
    rho = np.asarray(REPRO_RHO_DEG)
    # mirror image: more area at -1 than at +2; range -1.5..+1 deg; large errors at 0
    area = np.where((rho >= -1.5) & (rho <= 1), 50.0 - 10.0 * np.abs(rho + 0.5), 0.0)
    roll = np.where(area > 0, 5.0 - 0.5 * np.abs(rho), np.nan)  # falls outward, 5' at 0
    t = rt.qualitative_table(PUB, make_summary(area, roll=roll))
    by = rows_by_key(t)
    assert by["roll error below 4.4' from SNR 50 at small |rho|"].verdict == "differs"
    assert by["roll error rises at large |rho|"].verdict == "differs"
    assert by["area at rho = +2 exceeds area at rho = -1 (SNR 50)"].verdict == "differs"
    assert by["usable roll range, lower end (SNR 400)"].verdict == "differs"
    assert by["usable roll range, upper end (SNR 400)"].ours == 1.0


def test_area_difference_within_noise_is_undecided():
    rho = np.asarray(REPRO_RHO_DEG)
    area = np.where(np.abs(rho) <= 3, 40.0, 0.0)
    area[rho == 2.0] = 40.1  # +0.1 against sigma 0.1 x sqrt(2): within 2 sigma
    t = rt.qualitative_table(PUB, make_summary(area))
    assert rows_by_key(t)["area at rho = +2 exceeds area at rho = -1 (SNR 50)"].verdict == (
        "within noise"
    )


def test_area_tables_arithmetic():
    # our area at rho = 0 exactly the published one: the area rows reproduce, and the
    # availability is N x area computed by hand
    pub = PUB["area"]
    rho = np.asarray(REPRO_RHO_DEG)
    area = np.zeros((4, rho.size))
    area[:, rho == 0.0] = np.array(pub["percent"])[:, None]
    n_x = [3, 2, 1, 0]  # extragalactic sources with fluxes just above each threshold
    flux = [14.3, 28.5, 56.9, 113.7]
    cat = pd.DataFrame(
        {
            "class": ["extragalactic"] * sum(n_x) + ["galactic"] * 5,
            "s857_jy": sum(([f] for f, n in zip(flux, n_x, strict=True) for _ in range(n)), [])
            + [1000.0] * 5,
            "s545_jy": 0.0,
            "s353_jy": 0.0,
        }
    )
    t_area, t_pub, t_ours = rt.area_tables(PUB, make_summary(area), cat, synthetic=True)
    assert [r.verdict for r in t_area.rows] == ["reproduced"] * 4
    avail = PUB["availability_extragalactic"]
    for row, n_pub, a in zip(t_pub.rows, avail["n_sources"], pub["percent"], strict=True):
        assert row.ours == pytest.approx(n_pub * a / 100.0)
        assert row.noise == pytest.approx(n_pub * 0.1 / 100.0)
    # 59 x 32.11 % = 18.94, printed 18.7: the published table is not its own product
    assert t_pub.rows[0].verdict == "differs"
    assert "59 x 32.11 % = 18.94" in t_pub.notes[0]
    # N(>= S) is cumulative: 6, 3, 1, 0 sources above SNR 50, 100, 200, 400
    for row, n, a in zip(t_ours.rows, [6, 3, 1, 0], pub["percent"], strict=True):
        assert row.ours == pytest.approx(n * a / 100.0)
        assert f": our {n} x" in row.key


def test_count_tables_on_a_constructed_catalogue():
    # 857 GHz, extragalactic: 59 sources between the SNR 50 and SNR 100 thresholds
    n = 59
    cat = pd.DataFrame(
        {
            "class": ["extragalactic"] * n,
            "s857_jy": np.full(n, 20.0),
            "s545_jy": np.full(n, 1.0),
            "s353_jy": np.full(n, 0.1),
        }
    )
    tables = {t.id: t for t in rt.count_tables(PUB, cat, synthetic=True, sed_model="test")}
    x = rows_by_key(tables["counts_extragalactic"])
    assert x["857 GHz, SNR 50"].ours == 59 and x["857 GHz, SNR 50"].verdict == "reproduced"
    assert x["857 GHz, SNR 10"].ours == 59  # 452 published: far outside Poisson
    assert x["857 GHz, SNR 10"].verdict == "differs"
    assert x["857 GHz, SNR 100"].ours == 0  # 22 published, sigma = sqrt(22): > 2 sigma
    assert x["857 GHz, SNR 100"].verdict == "differs"
    assert x["545 GHz, SNR 200"].ours == 0  # 4 published, sigma = 2: within 2 sigma + 0.5
    assert x["545 GHz, SNR 200"].verdict == "within noise"
    assert x["545 GHz, SNR 400"].verdict == "reproduced"  # 0 and 0
    # a real catalogue has the study's own sources: no Poisson allowance
    real = rt.count_tables(PUB, cat, synthetic=False, sed_model="test")
    r = rows_by_key(next(t for t in real if t.id == "counts_extragalactic"))
    assert r["545 GHz, SNR 200"].verdict == "differs" and r["545 GHz, SNR 200"].noise is None
    g = rows_by_key(tables["counts_galactic"])
    assert all(r.ours == 0 for r in g.values())
    assert all(r.verdict == "reproduced" for r in tables["count_thresholds"].rows)


def test_requirement_tables_relations():
    from planner.requirements import get_channel

    t_p, t_r, t_rp = rt.requirement_tables(PUB)
    req = PUB["requirements"]
    for i, ch in enumerate(req["channels"]):
        r_rad = math.radians(get_channel(int(ch)).radius_deg)
        for fsky, col in ((0.7, "fsky07"), (1.0, "fsky10")):
            key = f"{ch} GHz, f_sky {fsky:.1f}"
            p_ours = rows_by_key(t_p)[key].ours
            assert rows_by_key(t_r)[key].ours == pytest.approx(p_ours / r_rad)
            row = next(r for r in t_rp.rows if r.key.startswith(key))
            p_pub = req[f"pointing_arcmin_{col}"][i]
            assert row.ours == pytest.approx(p_pub / r_rad)
            assert row.published == req[f"roll_arcmin_{col}"][i]
    # 143 GHz, f_sky 1.0: 0.16' / 2.0944 deg = 4.377' -> 4.4', reproduced
    row = next(r for r in t_rp.rows if r.key.startswith("143 GHz, f_sky 1.0"))
    assert row.ours == pytest.approx(0.16 / math.radians(2.0944), rel=1e-4)
    assert row.verdict == "reproduced"


def test_budget_from_published_pointing_by_hand():
    _, t_pub = rt.budget_tables(PUB)
    r = math.radians(2.0944)
    for fsky, p in ((0.7, 0.18), (1.0, 0.16)):
        for s in (4, 5, 6, 7):
            key = f"sigma_rho, f_sky {fsky:.1f}, sigma_alpha {s}\" (P = {p:.2f}')"
            want = math.sqrt((60 * p) ** 2 - s**2) / r / 60.0  # arcsec -> arcmin
            assert rows_by_key(t_pub)[key].ours == pytest.approx(want, rel=1e-4)


# ------------------------------------------------------------------------ the simulation
def test_simulation_on_two_threads_matches_one():
    st = reproduction_settings(realisations=2, rho_deg=(-1.0, 0.0, 1.0, 2.0)).replace(
        snr=(100.0,), n_positions=4, phase_bin_deg=10.0
    )
    one = simulate_summary("planck-hfi-857", st, workers=1, cache=False)
    two = simulate_summary("planck-hfi-857", st, workers=2, cache=False)
    assert not one.from_cache and not two.from_cache
    np.testing.assert_array_equal(two.rho_deg, one.rho_deg)
    for name in ("area_percent", "area_sigma", "roll_rms_arcmin", "cross_rms_arcsec"):
        np.testing.assert_allclose(getattr(two, name), getattr(one, name), rtol=1e-5, atol=1e-6)


def test_simulation_summary_is_cached_and_simulated_again_for_other_code(tmp_path, monkeypatch):
    import planner.simulation as sim
    from planner.instrument import Instrument
    from planner.reproduce_sim import summary_path

    st = reproduction_settings(realisations=2, rho_deg=(0.0, 2.0)).replace(
        snr=(50.0, 400.0), n_positions=4, phase_bin_deg=10.0
    )
    runs = count_calls(monkeypatch, sim, "run_simulation")
    first = simulate_summary("planck-hfi-857", st, workers=1, cache_dir=tmp_path)
    path = summary_path(Instrument.load("planck-hfi-857"), st, tmp_path)
    assert runs == [1] and path.is_file() and not first.from_cache
    again = simulate_summary("planck-hfi-857", st, workers=1, cache_dir=tmp_path)
    assert runs == [1] and again.from_cache
    for name in ("snr", "rho_deg", "area_percent", "area_sigma", "roll_rms_arcmin",
                 "cross_rms_arcsec"):  # fmt: skip
        np.testing.assert_array_equal(getattr(again, name), getattr(first, name))
    for name in ("instrument_name", "instrument_hash", "step_arcmin", "settings_hash",
                 "code_version"):  # fmt: skip
        assert getattr(again, name) == getattr(first, name)
    assert again.settings["seed"] == st.seed
    # other settings: another file, simulated
    simulate_summary("planck-hfi-857", st.replace(seed=st.seed + 1), cache_dir=tmp_path)
    assert runs == [1, 1]
    # --no-cache: simulated, and the cached file left as it was
    stamp = path.stat().st_mtime_ns
    fresh = simulate_summary("planck-hfi-857", st, cache=False, cache_dir=tmp_path)
    assert runs == [1, 1, 1] and not fresh.from_cache and path.stat().st_mtime_ns == stamp
    # the same settings, simulated by another version of the simulation: stale
    monkeypatch.setattr(sim, "SIMULATION_VERSION", sim.SIMULATION_VERSION + 1)
    newer = simulate_summary("planck-hfi-857", st, cache_dir=tmp_path)
    assert runs == [1, 1, 1, 1] and not newer.from_cache
    assert newer.code_version == sim.code_version() != first.code_version
    # an unreadable cache file is simulated again (and replaced)
    path.write_bytes(b"not an npz")
    simulate_summary("planck-hfi-857", st, cache_dir=tmp_path)
    assert runs == [1, 1, 1, 1, 1]
    assert simulate_summary("planck-hfi-857", st, cache_dir=tmp_path).from_cache

    # a cache folder that cannot be written: the result is still returned
    def refuse(self, path):
        raise PermissionError(13, "Permission denied", str(path))

    monkeypatch.setattr(SimulationSummary, "save", refuse)
    other = st.replace(seed=st.seed + 2)
    assert not simulate_summary("planck-hfi-857", other, cache_dir=tmp_path).from_cache
    assert runs == [1, 1, 1, 1, 1, 1]


# --------------------------------------------------------------------------- end to end
def _published_numbers() -> list[float]:
    p = PUB
    vals: list[float] = []
    req = p["requirements"]
    for k in ("pointing_arcmin_fsky07", "pointing_arcmin_fsky10"):
        vals += req[k]
    for k in ("roll_arcmin_fsky07", "roll_arcmin_fsky10"):
        vals += req[k]
    eb = p["error_budget"]
    vals += eb["sigma_rho_arcmin_fsky07"] + eb["sigma_rho_arcmin_fsky10"] + eb["sigma_pt_arcsec"]
    for cls in ("extragalactic", "galactic"):
        for ch in ("857", "545", "353"):
            vals += p["counts"][cls][ch]
    for ch in ("857", "545", "353"):
        vals += p["count_thresholds_jy"][ch]
    vals += p["area"]["percent"] + p["availability_extragalactic"]["n_available"]
    vals += p["qualitative"]["usable_roll_range_deg"]
    vals.append(p["qualitative"]["worst_cross_scan_error_arcsec_snr50"])
    cat = p["catalogue"]
    vals += [cat["psc_rows"], cat["selected_total"], cat["selected_pscz"]]
    sc = cat["stellar_control"]
    vals += [sc["n_stars"], sc["grade60_a_fraction"], *sc["grade100"].values()]
    vals += list(p["noise_jy"].values())
    return vals


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    seen = []
    rep = rp.run_reproduction(
        realisations=2, n_rows=20000, workers=1, progress=lambda d, t: seen.append((d, t))
    )
    paths = rp.write_reproduction(rep, out)
    return rep, paths, seen


def test_end_to_end_files_and_published_values(small_run):
    rep, paths, seen = small_run
    assert sorted(p.name for p in paths.values()) == sorted(rp.FILES)
    doc = json.loads(paths["json"].read_text())
    md = paths["md"].read_text()
    page = paths["html"].read_text()
    assert doc["synthetic"] is True
    assert "SYNTHETIC SKY" in md and "SYNTHETIC SKY" in page
    assert "synthetic" in doc["provenance"]["sky"] and doc["provenance"]["sed_model"]
    assert re.fullmatch(r"\d+\.\d+.*", doc["provenance"]["pointcal_version"])
    published_in_json = [r["published"] for t in doc["tables"] for r in t["rows"]]
    cells = [re.split(r"(?<!\\)\|", line) for line in md.splitlines() if line.startswith("| ")]
    md_published = [c[3].strip() for c in cells if len(c) == 10]
    html_published = re.findall(
        r'<tr><td class="l">[^<]*</td><td class="l">[^<]*</td><td>([^<]*)</td>', page
    )
    for v in _published_numbers():
        assert any(isinstance(x, (int, float)) and x == v for x in published_in_json), v
        assert any(float(s) == v for s in md_published if _is_number(s)), v
        assert any(float(s) == v for s in html_published if _is_number(s)), v
    # each row: a verdict of the three, with a one-line reason, also in the html
    for t in doc["tables"]:
        for r in t["rows"]:
            assert r["verdict"] in rp.VERDICTS and r["reason"] and "\n" not in r["reason"]
    assert page.count('class="l v-') == sum(len(t["rows"]) for t in doc["tables"])
    # the roll requirement at 143 GHz both ways: our unrounded 4.645' and 0.16'/r = 4.377'
    assert "| 143 GHz, f_sky 1.0 | arcmin | 4.4 | 4.645 |" in md
    assert "4.377" in md
    # a value whose three-decimal text would round the other way keeps its digits
    assert "3.7498" in md and "3.750 " not in md
    assert seen[-1][0] == seen[-1][1]  # the progress reached its total


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def test_failed_render_writes_nothing(small_run, tmp_path, monkeypatch):
    rep, _, _ = small_run
    from planner import reproduce_report

    (tmp_path / "reproduction.json").write_text("old")

    def boom(_rep):
        raise RuntimeError("render failed")

    monkeypatch.setattr(reproduce_report, "render_html", boom)
    with pytest.raises(RuntimeError):
        rp.write_reproduction(rep, tmp_path)
    assert (tmp_path / "reproduction.json").read_text() == "old"
    assert not (tmp_path / "reproduction.md").exists()


def test_cli_reproduce(tmp_path, capsys):
    out = tmp_path / "rep"
    rc = main(
        ["reproduce", "--out", str(out), "--realisations", "2", "--n-rows", "20000"]
        + ["--workers", "1", "--json"]
    )
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["synthetic"] is True
    # the verdicts count the computed rows; the inputs and step checks are shown besides
    kinds = [r["kind"] for t in doc["tables"] for r in t["rows"]]
    assert sum(doc["verdict_counts"].values()) == kinds.count("computed")
    assert doc["row_kinds"] == {k: kinds.count(k) for k in ("computed", "input", "step check")}
    assert doc["row_kinds"]["input"] >= 18 and doc["row_kinds"]["step check"] >= 10
    assert {p.name for p in out.iterdir()} == set(rp.FILES)
    assert doc["provenance"]["simulation_from_cache"] is False
    # the second run takes the simulation from the cache, and says so; --no-cache does not
    args = ["reproduce", "--out", str(tmp_path / "rep2"), "--realisations", "2"]
    args += ["--n-rows", "20000", "--workers", "1", "--json"]
    assert main(args) == 0
    second = json.loads(capsys.readouterr().out)
    assert second["provenance"]["simulation_from_cache"] is True
    first_tables = [(t["id"], t["rows"]) for t in doc["tables"]]
    assert [(t["id"], t["rows"]) for t in second["tables"]] == first_tables
    assert main([*args, "--no-cache"]) == 0
    assert json.loads(capsys.readouterr().out)["provenance"]["simulation_from_cache"] is False


@pytest.mark.parametrize(
    ("args", "needle", "code"),
    [
        (["--catalog", "nowhere.parquet"], "nowhere.parquet: catalogue not found", EXIT_INPUT),
        (["--realisations", "0"], "realisations: got 0", EXIT_USAGE),
        (["--workers", "0"], "workers: got 0", EXIT_USAGE),
    ],
)
def test_cli_bad_input(args, needle, code, tmp_path, capsys):
    rc = main(["reproduce", "--out", str(tmp_path / "o"), "--n-rows", "2000", *args])
    err = capsys.readouterr().err
    assert rc == code
    assert needle in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()  # a failed run leaves no new folder


def test_catalog_file_is_used_and_not_labelled_synthetic(tmp_path):
    cat = pd.DataFrame(
        {
            "class": ["extragalactic"] * 3 + ["galactic"] * 2,
            "s857_jy": [20.0, 30.0, 60.0, 200.0, 3.0],
            "s545_jy": 1.0,
            "s353_jy": 1.0,
        }
    )
    path = tmp_path / "mine.csv"
    cat.to_csv(path, index=False)
    st = reproduction_settings(realisations=2, rho_deg=(-1.0, 0.0, 2.0)).replace(
        n_positions=4, phase_bin_deg=10.0
    )
    rep = rp.run_reproduction(catalog=path, settings=st, workers=1)
    assert rep.synthetic is False
    x = rows_by_key(next(t for t in rep.tables if t.id == "counts_extragalactic"))
    assert [x[f"857 GHz, SNR {s}"].ours for s in (10, 50, 100, 200, 400)] == [3, 3, 2, 1, 0]
    from planner.reproduce_report import render_markdown

    assert "SYNTHETIC SKY" not in render_markdown(rep)
    sel = next(t for t in rep.tables if t.id == "catalogue")
    assert not any(r.key.startswith("stellar control") for r in sel.rows)
    assert any("stellar control sample is not shown" in n for n in sel.notes)


def test_a_flagged_catalogue_file_gives_the_stellar_control_sample(tmp_path):
    from catalog.build import build_catalog
    from catalog.selection import stellar_controls

    res = build_catalog(sky="synthetic", n_rows=20000, out_dir=tmp_path / "c", n_mc=1)
    st = reproduction_settings(realisations=2, rho_deg=(-1.0, 0.0, 2.0)).replace(
        n_positions=4, phase_bin_deg=10.0
    )
    rep = rp.run_reproduction(catalog=tmp_path / "c" / "psc_flagged.parquet", settings=st,
                              workers=1)  # fmt: skip
    rows = rows_by_key(next(t for t in rep.tables if t.id == "catalogue"))
    ref = stellar_controls(res.flagged)
    assert rows["stellar control sample (about 450)"].ours == ref["count"]
    assert rows["stellar control, 100 um grade B"].ours == ref["grade_100"].get("B", 0)


@pytest.mark.browser
def test_report_in_chromium(small_run, tmp_path):
    from tests.planner.test_report_browser import CHROMIUM, load_in_browser, n_img_tags

    if CHROMIUM is None:
        pytest.skip("no chromium binary found (Debian package 'chromium'; .ci/run installs it)")
    _, paths, _ = small_run
    page = paths["html"]
    got = load_in_browser(page, tmp_path)
    assert got["total"] == n_img_tags(page) == 1
    assert got["decoded"] == got["total"]
    assert got["errors"] == []
    assert [r for r in got["resources"] if not r.startswith("data:")] == []


def test_default_workers_is_bounded_by_the_cores(monkeypatch):
    import os

    if hasattr(os, "sched_getaffinity"):
        monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0})
        assert rp.default_workers() == 1
        monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(16)))
        assert rp.default_workers() == 2
    assert 1 <= rp.default_workers() <= 2
