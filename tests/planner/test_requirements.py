"""Tests of planner.requirements (SPEC 3.1 and 5) and ``pointcal requirements``."""

from __future__ import annotations

import csv
import importlib.util
import json
import math
import time

import numpy as np
import pytest

from catalog.errors import InputError
from catalog.paths import REPO_ROOT
from planner import requirements as rq
from planner.cli import main

ARCMIN = math.pi / (180 * 60)


def _hand_knox(ell, cl, fwhm_arcmin, noise_uk, fsky):
    """Knox's formula written out with the math module, one multipole at a time."""
    theta = fwhm_arcmin / 60.0 * math.pi / 180.0
    w = (noise_uk * theta) ** 2
    sb2 = theta**2 / (8.0 * math.log(2.0))
    return math.sqrt(2.0 / ((2 * ell + 1) * fsky)) * (1.0 + w * math.exp(ell * ell * sb2) / cl)


# ---------------------------------------------------------------------------- Knox formula
@pytest.mark.parametrize("ell", [2, 100, 1000, 2500])
def test_knox_matches_hand_evaluation(ell):
    fid = rq.load_fiducial_cl()
    cl = float(fid.cl_uk2[fid.ell == ell][0])
    got = float(rq.knox_error(ell, cl, 7.1, 6.5, 0.7))
    assert got == pytest.approx(_hand_knox(ell, cl, 7.1, 6.5, 0.7), rel=1e-12)


def test_knox_analytic_cases():
    ell = np.array([2.0, 10.0, 500.0, 3000.0])
    # no noise: pure cosmic variance, independent of C_l and of the beam
    cv = np.sqrt(2.0 / ((2 * ell + 1) * 0.5))
    np.testing.assert_allclose(rq.knox_error(ell, 1e-3, 5.0, 0.0, 0.5), cv, rtol=1e-14)
    # C_l chosen equal to the beam-deconvolved noise: the bracket is exactly 2
    theta = 5.0 * ARCMIN
    noise_cl = (10.0 * theta) ** 2 * np.exp(ell**2 * theta**2 / (8 * np.log(2)))
    np.testing.assert_allclose(
        rq.knox_error(ell, noise_cl, 5.0, 10.0, 1.0), 2 * np.sqrt(2 / (2 * ell + 1)), rtol=1e-12
    )


def test_pointing_bias_small_angle_and_limits():
    ell = np.array([10.0, 100.0, 1000.0])
    s = 1e-6
    # 1 - exp(-x) ~ x - x^2/2 for small x
    x = ell**2 * s**2
    np.testing.assert_allclose(rq.pointing_bias(ell, s), x - x**2 / 2, rtol=1e-9)
    assert float(rq.pointing_bias(1000.0, 1.0)) == pytest.approx(1.0)
    assert float(rq.pointing_bias(1000.0, 0.0)) == 0.0


# ---------------------------------------------------------------------------- the solver
def test_sigma_p_per_multipole_inverts_the_bias():
    ell = np.array([3.0, 50.0, 700.0, 2000.0, 2000.0, 2000.0])
    e = np.array([0.3, 0.01, 1e-4, 0.5, 1.0, 3.0])
    sp = rq.sigma_p_per_multipole_rad((ell, e))
    np.testing.assert_allclose(rq.pointing_bias(ell[:4], sp[:4]), e[:4], rtol=1e-12)
    # a bias never reaches 1: where the allowed error is >= 1 any sigma_p passes
    assert np.isinf(sp[4:]).all()


@pytest.mark.parametrize("chan,fsky", [(143, 1.0), (143, 0.7), (100, 1.0), (545, 0.7)])
def test_requirement_invariant(chan, fsky):
    req = rq.pointing_requirement(chan, fsky=fsky)
    fid = rq.load_fiducial_cl()
    m = (fid.ell >= 2) & (fid.ell <= 3000)
    ell, cl = fid.ell[m].astype(float), fid.cl_uk2[m]
    ch = rq.get_channel(chan)
    e_bin = np.array(
        [
            _hand_knox(l_, c_, ch.fwhm_arcmin, ch.noise_uk, fsky)
            for l_, c_ in zip(ell, cl, strict=True)
        ]
    ) / math.sqrt(50)
    bias = rq.pointing_bias(ell, req.sigma_p_rad)
    # below the bin error everywhere, equal to it at the binding multipole
    assert np.all(bias <= e_bin * (1 + 1e-12))
    i = int(np.flatnonzero(ell == req.binding_ell)[0])
    assert bias[i] == pytest.approx(e_bin[i], rel=1e-10)
    # a slightly larger pointing error violates the requirement there
    assert rq.pointing_bias(ell[i], req.sigma_p_rad * (1 + 1e-6)) > e_bin[i]


def test_requirement_matches_bisection():
    # independent solver: bisection on the full condition "bias <= bin error for all l"
    fid = rq.load_fiducial_cl()
    m = (fid.ell >= 2) & (fid.ell <= 3000)
    ell, cl = fid.ell[m].astype(float), fid.cl_uk2[m]
    e_bin = rq.knox_error(ell, cl, 7.1, 6.5, 1.0) / math.sqrt(50)
    lo, hi = 0.0, 10 * ARCMIN
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if np.all(-np.expm1(-(ell**2) * mid**2) <= e_bin):
            lo = mid
        else:
            hi = mid
    got = rq.max_pointing_error_arcmin(143, fsky=1.0)
    assert got == pytest.approx(lo / ARCMIN, rel=1e-9)


def test_noise_free_requirement_binds_at_lmax():
    # pure cosmic variance: sigma_p(l) ~ sqrt(e_l)/l falls with l, so l = lmax binds
    e = math.sqrt(2.0 / (6001 * 1.0)) / math.sqrt(50)
    expected = math.sqrt(-math.log(1 - e)) / 3000
    req = rq.pointing_requirement(fwhm_arcmin=5.0, noise_uk=0.0, fsky=1.0)
    assert req.binding_ell == 3000
    assert req.sigma_p_rad == pytest.approx(expected, rel=1e-12)


def test_monotonicity():
    base = rq.max_pointing_error_arcmin(fwhm_arcmin=7.1, noise_uk=6.5, fsky=1.0)
    # more noise or less sky -> larger unsubtractable error -> larger allowed pointing error
    assert rq.max_pointing_error_arcmin(fwhm_arcmin=7.1, noise_uk=13.0, fsky=1.0) > base
    assert rq.max_pointing_error_arcmin(fwhm_arcmin=7.1, noise_uk=6.5, fsky=0.5) > base
    # a larger beam (more noise after deconvolution at high l) also loosens it
    assert rq.max_pointing_error_arcmin(fwhm_arcmin=9.0, noise_uk=6.5, fsky=1.0) > base


def test_fsky_scaling_small_error_limit():
    # the bin error scales as fsky^-1/2 at every l (binding l unchanged), and for a small
    # error sigma_p ~ sqrt(e)/l, so sigma_p scales as fsky^-1/4 (to O(e) ~ 1e-3)
    a = rq.pointing_requirement(143, fsky=1.0)
    b = rq.pointing_requirement(143, fsky=0.7)
    assert a.binding_ell == b.binding_ell
    assert b.sigma_p_rad / a.sigma_p_rad == pytest.approx((1 / 0.7) ** 0.25, rel=2e-3)


def test_roll_requirement_is_pointing_over_radius():
    # 1 arcmin at r = 1 rad is 1 arcmin of roll; at r = 2 deg it is 1/(2 pi/180)
    assert float(rq.roll_requirement_arcmin(1.0, 180 / math.pi)) == pytest.approx(1.0)
    assert float(rq.roll_requirement_arcmin(0.2, 2.0)) == pytest.approx(0.2 / (2 * math.pi / 180))
    with pytest.raises(InputError, match="radius_deg"):
        rq.roll_requirement_arcmin(1.0, 0.0)


def test_requirement_numbers_are_sane_for_143():
    # 143 GHz, f_sky 1: the bias binds in the damping tail, at a pointing error of order
    # 10 arcsec; with r = 2.09 deg the roll requirement is a few arcmin (SPEC 5: ~4.4')
    req = rq.pointing_requirement(143, fsky=1.0)
    assert 1000 < req.binding_ell < 2000
    assert 5 < req.sigma_p_arcsec < 20
    roll = float(rq.roll_requirement_arcmin(req.sigma_p_arcmin, rq.get_channel(143).radius_deg))
    assert 3.5 < roll < 5.5


# ---------------------------------------------------------------------------- error budget
def test_error_budget_round_trip():
    rows = rq.error_budget((4, 5, 6, 7), 3.0, 1.0, 143)
    ch = rq.get_channel(143)
    r_rad = ch.radius_deg * math.pi / 180
    for row in rows:
        sa = row["sigma_alpha_arcsec"]
        pt = row["sigma_pt_arcsec"]
        # SPEC 3.1: sigma_alpha^2 = (sigma_pt^2 + sigma_sa^2)/2 + sigma_c^2
        assert (pt**2 + 1.0**2) / 2 + 3.0**2 == pytest.approx(sa**2, rel=1e-12)
        for f in (0.7, 1.0):
            p_arcsec = rq.max_pointing_error_arcmin(143, fsky=f) * 60
            rho_arcsec = row[f"sigma_rho_arcmin_fsky{f:.1f}"] * 60
            # sigma_alpha^2 + (r sigma_rho)^2 = P^2 at the limit
            assert sa**2 + (r_rad * rho_arcsec) ** 2 == pytest.approx(p_arcsec**2, rel=1e-12)
            assert row[f"feasible_fsky{f:.1f}"] is True
    # hand values of the source-position error: sqrt(2(16-9)-1) = sqrt(13), sqrt(79)
    assert rows[0]["sigma_pt_arcsec"] == pytest.approx(math.sqrt(13))
    assert rows[3]["sigma_pt_arcsec"] == pytest.approx(math.sqrt(79))
    # a tighter boresight budget leaves more room for the roll error
    r07 = [row["sigma_rho_arcmin_fsky0.7"] for row in rows]
    assert all(a > b for a, b in zip(r07, r07[1:], strict=False))


def test_error_budget_impossible_entries_are_flagged():
    p_arcsec = rq.max_pointing_error_arcmin(143, fsky=1.0) * 60
    rows = rq.error_budget((2.0, p_arcsec + 1.0), 3.0, 1.0, 143, fsky_list=(1.0,))
    # sigma_alpha = 2" < sigma_c = 3": no source-position error can satisfy it
    assert math.isnan(rows[0]["sigma_pt_arcsec"])
    # sigma_alpha beyond the whole pointing requirement: no roll error left
    assert math.isnan(rows[1]["sigma_rho_arcmin_fsky1.0"])
    assert rows[1]["feasible_fsky1.0"] is False
    rep = rq.requirements_report((143,), (1.0,), sigma_alpha_arcsec_list=(2.0, p_arcsec + 1.0))
    assert rep["budget"][0]["sigma_pt_arcsec"] is None
    assert rep["budget"][1]["sigma_rho_arcmin_fsky1.0"] is None
    json.dumps(rep, allow_nan=False)  # strict JSON: no NaN tokens


# ---------------------------------------------------------------------------- presets
def test_fiducial_table_physics():
    fid = rq.load_fiducial_cl()
    assert fid.ell[0] == 2 and fid.ell[-1] >= 3000
    assert np.all(np.diff(fid.ell) == 1)
    # first acoustic peak of the Planck 2018 TT spectrum: l ~ 220, D_l ~ 5700 uK^2
    m = fid.ell < 400
    lpk = int(fid.ell[m][np.argmax(fid.dl_uk2[m])])
    assert 210 <= lpk <= 230
    assert 5500 < fid.dl_uk2[m].max() < 5900
    # Sachs-Wolfe plateau ~ 1000 uK^2 at l ~ 2-10; damping tail well below 100 uK^2 at 3000
    assert 700 < fid.dl_uk2[0] < 1300
    assert fid.dl_uk2[fid.ell == 3000][0] < 100
    # raw C_l consistent with D_l
    i = 100
    ell = fid.ell[i]
    assert fid.cl_uk2[i] == pytest.approx(fid.dl_uk2[i] * 2 * math.pi / (ell * (ell + 1)))
    assert "CAMB" in fid.header and "H0=67.32" in fid.header


def test_fiducial_table_is_package_data():
    from importlib import resources

    assert resources.files("planner").joinpath("presets", "fiducial_cl.csv").is_file()
    assert resources.files("planner").joinpath("presets", "hfi_channels.toml").is_file()


def test_channel_preset_matches_spec_inputs():
    spec = {100: (9.2, 6.0), 143: (7.1, 6.5), 217: (5.0, 10.3), 353: (5.0, 40.9), 545: (5.0, 46.3)}
    chans = rq.hfi_channels()
    assert sorted(chans) == sorted(spec)
    for f, (fwhm, noise) in spec.items():
        assert (chans[f].fwhm_arcmin, chans[f].noise_uk) == (fwhm, noise)


def test_channel_radius_matches_rimo(shared_data):
    path = (
        shared_data
        / "planck_rimo_insdb"
        / "focal_plane"
        / "HFI_focal_plane_RIMO_R4.00_planck2021.csv"
    )
    if not path.exists():
        pytest.skip(f"{path} not found")
    best: dict[int, tuple[float, str]] = {}
    with open(path, newline="") as fh:
        for row in csv.DictReader(fh):
            f = int(row["detector"].split("-")[0])
            th = float(row["theta_uv_deg"])
            if f not in best or th > best[f][0]:
                best[f] = (th, row["detector"])
    for f, ch in rq.hfi_channels().items():
        assert ch.radius_deg == pytest.approx(best[f][0], abs=1e-9)
        assert ch.outer_detector == best[f][1]


def test_parse_cl_table_bad_row():
    with pytest.raises(InputError, match="row 3"):
        rq.parse_cl_table("ell,dl_tt_uk2\n2,1000\nx,3\n", source="my.csv")


def test_camb_regenerates_table():
    if importlib.util.find_spec("camb") is None:
        pytest.skip("camb not installed (optional extra 'camb'); cannot regenerate the table")
    spec = importlib.util.spec_from_file_location(
        "make_fiducial_cl", REPO_ROOT / "scripts" / "make_fiducial_cl.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    t0 = time.perf_counter()
    ell, dl, ver = mod.compute_dl_tt(lmax=3000, accuracy=1.0)
    if time.perf_counter() - t0 > 30:  # pragma: no cover - not a timing assertion
        pytest.skip("CAMB took over 30 s on this machine")
    fid = rq.load_fiducial_cl()
    m = fid.ell <= 3000
    np.testing.assert_array_equal(fid.ell[m], ell)
    # lmax 3000 instead of 3500 changes the lensing of the last few hundred multipoles
    # slightly; a few percent is the brief's tolerance
    np.testing.assert_allclose(dl, fid.dl_uk2[m], rtol=0.03)


# ---------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("fsky", [0.0, -0.1, 1.01, float("nan"), "abc"])
def test_bad_fsky(fsky):
    with pytest.raises(InputError, match="fsky"):
        rq.max_pointing_error_arcmin(143, fsky=fsky)


@pytest.mark.parametrize("chan", [144, 857, "x", 143.5])
def test_unknown_channel(chan):
    with pytest.raises(InputError, match="unknown HFI channel"):
        rq.get_channel(chan)


def test_bad_spectrum_range():
    ell = np.arange(2, 1001)
    with pytest.raises(InputError, match="expected every multipole"):
        rq.pointing_requirement(143, cl=(ell, np.ones(ell.size)))
    ell = np.arange(2, 3001)
    with pytest.raises(InputError, match="C_l > 0"):
        rq.pointing_requirement(143, cl=(ell, np.zeros(ell.size)))


# ---------------------------------------------------------------------------- CLI
def test_cli_json_shape(capsys):
    assert main(["requirements", "--json"]) == 0
    out = capsys.readouterr().out
    doc = json.loads(out)
    assert len(doc["pointing"]) == 10  # 5 channels x 2 f_sky
    keys = {
        "freq_ghz",
        "fwhm_arcmin",
        "noise_uk",
        "fsky",
        "max_error_arcmin",
        "roll_requirement_arcmin",
        "radius_deg",
    }
    for row in doc["pointing"]:
        assert keys <= set(row)
        assert row["max_error_arcmin"] > 0
        assert row["roll_requirement_arcmin"] == pytest.approx(
            row["max_error_arcmin"] / (row["radius_deg"] * math.pi / 180)
        )
    assert {(r["freq_ghz"], r["fsky"]) for r in doc["pointing"]} == {
        (f, s) for f in (100, 143, 217, 353, 545) for s in (0.7, 1.0)
    }
    assert [r["sigma_alpha_arcsec"] for r in doc["budget"]] == [4, 5, 6, 7]
    for row in doc["budget"]:
        assert {
            "sigma_alpha_arcsec",
            "sigma_rho_arcmin_fsky0.7",
            "sigma_rho_arcmin_fsky1.0",
            "sigma_pt_arcsec",
        } <= set(row)
    assert doc["budget_channel"]["freq_ghz"] == 143


def test_cli_options_and_plot(tmp_path, capsys):
    png = tmp_path / "req.png"
    rc = main(["requirements", "--json", "--fsky", "0.5", "--channels", "217", "--plot", str(png)])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)  # stdout is pure JSON even with --plot
    assert [(r["freq_ghz"], r["fsky"]) for r in doc["pointing"]] == [(217, 0.5)]
    assert "sigma_rho_arcmin_fsky0.5" in doc["budget"][0]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == ["req.png"]  # no temp files left


def test_cli_table(capsys):
    assert main(["requirements", "--channels", "143", "--fsky", "1"]) == 0
    out = capsys.readouterr().out
    assert "143" in out and "Error budget" in out


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--fsky", "1.5"], "--fsky"),
        (["--fsky", "0"], "--fsky"),
        (["--fsky", "abc"], "--fsky"),
        (["--channels", "100,144"], "--channels 144"),
        (["--channel", "857"], "--channel 857"),
        (["--plot", "out.jpg"], "--plot out.jpg: expected a file name ending in .png"),
    ],
)
def test_cli_bad_input(args, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc = main(["requirements", *args])
    cap = capsys.readouterr()
    assert rc == 2  # an option value out of range: a usage error
    assert cap.out == ""
    err = cap.err.strip()
    assert err.startswith("error:") and needle in err
    assert len(err.splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_a_repeated_sky_fraction_is_listed_once(capsys):
    assert main(["requirements", "--json", "--fsky", "0.7,0.7,1", "--channels", "143,143"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert sorted(r["fsky"] for r in rep["pointing"]) == [0.7, 1.0]
    assert all(r["freq_ghz"] == 143 for r in rep["pointing"])


def test_one_value_where_a_list_is_expected_is_a_list_of_one():
    assert rq.error_budget(4) == rq.error_budget((4,))
    assert rq.error_budget(fsky_list=0.5) == rq.error_budget(fsky_list=(0.5,))
    one = rq.requirements_report(channels=143, fsky_list=1.0)
    assert one == rq.requirements_report(channels="143", fsky_list=(1.0,))
    assert [r["freq_ghz"] for r in one["pointing"]] == [143]
