"""Instrument presets, conventions (SPEC 2.1), validation and the ``instrument`` CLI."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from catalog.errors import InputError
from catalog.sensitivity import HFI_RING_NOISE_JY
from planner.cli import app, main
from planner.instrument import ARCMIN, Instrument, list_instruments

# The RIMO 857 GHz numbers as printed in SPEC 2.1 (independent of the preset file).
SPEC_857 = {
    "857-1": (-59.7394, 1.031869),
    "857-2": (-25.8532, 0.608849),
    "857-3": (30.9713, 0.613312),
    "857-4": (59.5911, 1.080954),
}


def _uv_from_spec():
    u = np.array([t * math.cos(math.radians(p)) * 60 for p, t in SPEC_857.values()])
    v = np.array([t * math.sin(math.radians(p)) * 60 for p, t in SPEC_857.values()])
    return u, v


@pytest.fixture(scope="module")
def rimo():
    return Instrument.load("planck-hfi-857")


@pytest.fixture(scope="module")
def nominal():
    return Instrument.load("planck-hfi-2003-nominal")


def test_presets_listed_and_loadable():
    names = list_instruments()
    for n in ("planck-hfi-857", "planck-hfi-2003-nominal", "planck-hfi-545", "planck-hfi-857-545"):
        assert n in names
        inst = Instrument.load(n)
        assert inst.name == n
        assert len(inst.pairs) >= 2


def test_rimo_offsets_match_spec(rimo):
    u, v = _uv_from_spec()
    assert rimo.detector_names == tuple(SPEC_857)
    np.testing.assert_allclose(rimo.u_rad / ARCMIN, u, atol=2e-3)
    np.testing.assert_allclose(rimo.v_rad / ARCMIN, v, atol=2e-3)


def test_rimo_preset_matches_rimo_csv(rimo, shared_data):
    path = shared_data / "planck_rimo_insdb/focal_plane/HFI_focal_plane_RIMO_R4.00_planck2021.csv"
    if not path.exists():
        pytest.skip(f"{path} absent")
    with path.open() as fh:
        rows = {r["detector"]: r for r in csv.DictReader(fh)}
    for d in rimo.detectors:
        r = rows[d.name]
        phi, theta = math.radians(float(r["phi_uv_deg"])), float(r["theta_uv_deg"]) * 60
        assert d.u_arcmin == pytest.approx(theta * math.cos(phi), abs=1e-9)
        assert d.v_arcmin == pytest.approx(theta * math.sin(phi), abs=1e-9)
        assert d.fwhm_arcmin == pytest.approx(float(r["fwhm"]), rel=1e-9)
        assert 4.0 < d.fwhm_arcmin < 4.5  # "~4.3'"


def test_rimo_geometry_facts(rimo):
    # SPEC 2.1: extent 3.5' at rho = -1 deg vs 1.9' at +1 deg.
    assert float(rimo.row_extent_arcmin(-1.0)) == pytest.approx(3.5, abs=0.1)
    assert float(rimo.row_extent_arcmin(1.0)) == pytest.approx(1.9, abs=0.1)
    # Independent: extent from the SPEC numbers with Y = u cos rho - v sin rho.
    u, v = _uv_from_spec()
    r = math.radians(-1.0)
    y = u * math.cos(r) - v * math.sin(r)
    assert float(rimo.row_extent_arcmin(-1.0)) == pytest.approx(y.max() - y.min(), abs=1e-3)
    assert rimo.ns_sep_arcmin == pytest.approx(72, abs=0.5)
    y0 = rimo.cross_scan_rad(0.0) / ARCMIN
    # pairs 1&3 and 2&4 ~1.5' apart in cross-scan; 1 & 3 differ by ~0.35'.
    assert abs((y0[1] + y0[3]) / 2 - (y0[0] + y0[2]) / 2) == pytest.approx(1.5, abs=0.1)
    assert y0[2] - y0[0] == pytest.approx(0.35, abs=0.01)
    assert rimo.outer_radius_deg == pytest.approx(1.080954, abs=1e-5)
    assert rimo.noise_jy == HFI_RING_NOISE_JY[857]
    assert rimo.boresight_deg == 85.0 and rimo.step_arcmin == 2.5


def test_noise_agrees_with_catalog():
    assert Instrument.load("planck-hfi-545").noise_jy == HFI_RING_NOISE_JY[545]
    both = Instrument.load("planck-hfi-857-545")
    assert both.n_detectors == 8 and len(both.pairs) == 4
    np.testing.assert_array_equal(
        both.noise_jy_per_detector, [HFI_RING_NOISE_JY[857]] * 4 + [HFI_RING_NOISE_JY[545]] * 4
    )


def test_nominal_preset(nominal):
    y0 = nominal.cross_scan_rad(0.0) / ARCMIN
    du, dv = nominal.pair_offsets_rad()
    assert du == 0.0
    assert dv / ARCMIN == pytest.approx(72.0)
    assert y0[2] == y0[0] and y0[3] == y0[1]
    assert y0[1] - y0[0] == pytest.approx(1.5)
    assert np.all(nominal.fwhm_arcmin == 5.0)


def test_cross_scan_convention_and_broadcasting(rimo):
    rho = np.radians(np.linspace(-4, 4, 7)).reshape(7, 1) * np.ones((1, 3))
    y = rimo.cross_scan_rad(rho)
    assert y.shape == (7, 3, 4)
    # Rotation preserves the distance of each detector from the FRP.
    r2 = y**2 + rimo.in_scan_rad(rho) ** 2
    np.testing.assert_allclose(r2, np.broadcast_to(rimo.u_rad**2 + rimo.v_rad**2, r2.shape))
    # A small positive roll moves detectors with v > 0 towards smaller Y.
    dy = rimo.cross_scan_rad(1e-3) - rimo.cross_scan_rad(0.0)
    np.testing.assert_array_equal(np.sign(dy), -np.sign(rimo.v_rad))
    assert rimo.row_extent_arcmin(np.zeros((2, 5))).shape == (2, 5)


def test_pair_offsets_orientation(rimo):
    du, dv = rimo.pair_offsets_rad()
    u, v = rimo.u_rad, rimo.v_rad
    assert du == pytest.approx(((u[2] - u[0]) + (u[3] - u[1])) / 2)
    assert dv == pytest.approx(((v[2] - v[0]) + (v[3] - v[1])) / 2)
    # C_sep = Y_b - Y_a = du cos rho - dv sin rho, averaged over pairs.
    rho = 0.03
    y = rimo.cross_scan_rad(rho)
    c_sep = ((y[2] - y[0]) + (y[3] - y[1])) / 2
    assert c_sep == pytest.approx(du * math.cos(rho) - dv * math.sin(rho), abs=1e-15)


def test_sigma_from_fwhm(nominal):
    np.testing.assert_allclose(
        nominal.sigma_rad * 2 * math.sqrt(2 * math.log(2)), 5.0 * math.pi / 180 / 60
    )


def test_hash_stable_and_content_sensitive(tmp_path, nominal):
    d = nominal.to_dict()
    assert d["hash"] == nominal.hash() and len(nominal.hash()) == 16
    text = "# copy of the nominal instrument under another name\n" + _toml_from_dict(
        d, name="renamed", description="x"
    )
    p = tmp_path / "copy.toml"
    p.write_text(text)
    copy = Instrument.load(p)
    assert copy.hash() == nominal.hash()  # name/description excluded
    p2 = tmp_path / "changed.toml"
    p2.write_text(text.replace("fwhm_arcmin = 5.0", "fwhm_arcmin = 5.1", 1))
    assert Instrument.load(p2).hash() != nominal.hash()
    assert Instrument.load("planck-hfi-857").hash() != nominal.hash()


def _toml_from_dict(d, **over):
    d = {**d, **over}
    lines = [
        f'name = "{d["name"]}"',
        f'description = "{d["description"]}"',
        f"freq_ghz = {d['freq_ghz']}",
        f"boresight_deg = {d['boresight_deg']}",
        f"step_arcmin = {d['step_arcmin']}",
        f"noise_jy = {d['noise_jy']}",
        "pairs = " + json.dumps(d["pairs"]),
    ]
    for det in d["detectors"]:
        lines += [
            "",
            "[[detectors]]",
            f'name = "{det["name"]}"',
            f"u_arcmin = {det['u_arcmin']!r}",
            f"v_arcmin = {det['v_arcmin']!r}",
            f"fwhm_arcmin = {det['fwhm_arcmin']!r}",
        ]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------- bad input
GOOD = _toml_from_dict(
    {
        "name": "toy",
        "description": "toy",
        "freq_ghz": 857,
        "boresight_deg": 85.0,
        "step_arcmin": 2.5,
        "noise_jy": 0.284,
        "pairs": [["a", "c"], ["b", "d"]],
        "detectors": [
            {"name": "a", "u_arcmin": 0.0, "v_arcmin": -36.0, "fwhm_arcmin": 5.0},
            {"name": "b", "u_arcmin": 1.5, "v_arcmin": -30.0, "fwhm_arcmin": 5.0},
            {"name": "c", "u_arcmin": 0.0, "v_arcmin": 36.0, "fwhm_arcmin": 5.0},
            {"name": "d", "u_arcmin": 1.5, "v_arcmin": 42.0, "fwhm_arcmin": 5.0},
        ],
    }
)


def _write(tmp_path, text, name="inst.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_good_user_file(tmp_path):
    inst = Instrument.load(_write(tmp_path, GOOD))
    assert inst.ns_sep_arcmin == pytest.approx(72.0)
    assert inst.pairs == ((0, 2), (1, 3))


def test_unknown_preset_lists_known():
    with pytest.raises(InputError) as e:
        Instrument.load("planck-hfi-999")
    assert "planck-hfi-999" in str(e.value) and "planck-hfi-857" in str(e.value)


@pytest.mark.parametrize(
    ("edit", "needles"),
    [
        (lambda t: t.replace("noise_jy = 0.284\n", ""), ["missing field 'noise_jy'"]),
        (
            lambda t: t.replace("fwhm_arcmin = 5.0\n", "", 1),
            ["detector 'a'", "missing field 'fwhm_arcmin'"],
        ),
        (lambda t: t.replace("fwhm_arcmin = 5.0", "fwhm_arcmin = -5.0", 1), ["fwhm_arcmin", "> 0"]),
        (
            lambda t: t.replace("fwhm_arcmin = 5.0", "fwhm_arcmin = 0.083", 1),
            ["looks like degrees"],
        ),
        (
            lambda t: t.replace(
                "u_arcmin = 0.0\nv_arcmin = -36.0", "phi_uv_deg = -90.0\ntheta_uv_deg = 36.0", 1
            ),
            ["theta_uv_deg", "degrees", "arcmin"],
        ),
        (
            lambda t: t.replace('pairs = [["a", "c"], ["b", "d"]]', 'pairs = [["a", "c"]]'),
            ["fewer than two aligned detector pairs"],
        ),
        (lambda t: t.replace('["b", "d"]', '["b", "x"]'), ["unknown detector 'x'"]),
        (lambda t: t.replace("boresight_deg = 85.0", "boresight_deg = 1.4835"), ["radians"]),
        # a 5' beam written in arcsec, a 2.46' step written in degrees: accepted before
        (
            lambda t: t.replace("fwhm_arcmin = 5.0", "fwhm_arcmin = 300.0", 1),
            ["fwhm_arcmin", "over 2 degrees", "arcsec", "5'"],
        ),
        (
            lambda t: t.replace("fwhm_arcmin = 5.0", "fwhm_arcmn = 5.0", 1),
            ["unknown field", "fwhm_arcmn", "noise_jy, freq_ghz"],
        ),
        (lambda t: t.replace("noise_jy = 0.284", 'noise_jy = "low"'), ["noise_jy", "number"]),
        (lambda t: t.replace("step_arcmin", "step_arcmn"), ["unknown field", "step_arcmn"]),
        (lambda t: t.replace('"b"\nu_arcmin', '"a"\nu_arcmin'), ["duplicate detector"]),
        (lambda t: t + "[[[", ["invalid TOML"]),
        (
            lambda t: t.replace("u_arcmin = 0.0\n", "", 1),
            ["detector 'a'", "missing field 'u_arcmin'"],
        ),
    ],
)
def test_bad_files(tmp_path, edit, needles):
    text = edit(GOOD)
    assert text != GOOD
    p = _write(tmp_path, text)
    with pytest.raises(InputError) as e:
        Instrument.load(p)
    msg = str(e.value)
    assert str(p) in msg
    for n in needles:
        assert n in msg
    assert "\n" not in msg


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="not found"):
        Instrument.load(tmp_path / "nope.toml")


# --------------------------------------------------------------------------- CLI
def test_cli_show_json(capsys):
    assert main(["instrument", "show", "planck-hfi-857", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [d["name"] for d in doc["detectors"]] == list(SPEC_857)
    u, v = _uv_from_spec()
    np.testing.assert_allclose([d["cross_scan_arcmin"] for d in doc["detectors"]], u, atol=2e-3)
    np.testing.assert_allclose([d["in_scan_arcmin"] for d in doc["detectors"]], v, atol=2e-3)
    assert doc["ns_sep_arcmin"] == pytest.approx(72, abs=0.5)
    rhos = [r["rho_deg"] for r in doc["row_extent"]]
    assert rhos[0] == -4 and rhos[-1] == 4 and len(rhos) == 17
    ext = {r["rho_deg"]: r["extent_arcmin"] for r in doc["row_extent"]}
    assert ext[-1.0] == pytest.approx(3.5, abs=0.1) and ext[1.0] == pytest.approx(1.9, abs=0.1)
    assert doc["noise_jy"] == 0.284


def test_cli_show_text_and_list(capsys):
    assert main(["instrument", "show", "planck-hfi-2003-nominal", "--rho", "-1,0,1"]) == 0
    out = capsys.readouterr().out
    assert "857-4" in out and "72.00" in out
    assert main(["instrument", "list", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert {r["name"] for r in rows} >= {"planck-hfi-857", "planck-hfi-2003-nominal"}


def test_cli_errors(tmp_path, capsys):
    assert main(["instrument", "show", "nope"]) != 0
    err = capsys.readouterr().err
    assert "unknown instrument 'nope'" in err and "planck-hfi-857" in err
    p = _write(tmp_path, GOOD.replace('pairs = [["a", "c"], ["b", "d"]]', 'pairs = [["a", "c"]]'))
    assert main(["instrument", "show", str(p), "--json"]) != 0
    cap = capsys.readouterr()
    assert cap.out == "" and "fewer than two aligned detector pairs" in cap.err
    assert main(["instrument", "show", "planck-hfi-857", "--rho", "95"]) != 0
    err = capsys.readouterr().err
    assert "--rho" in err and "|rho| < 90" in err


def test_cli_runner_registered():
    from typer.testing import CliRunner

    res = CliRunner().invoke(app, ["instrument", "--help"])
    assert res.exit_code == 0 and "show" in res.output and "list" in res.output


def test_a_pair_written_the_other_way_round_is_refused_with_the_fix(tmp_path):
    # [later, earlier] put the separation's angle near 180 deg: every roll estimate came
    # out ~180 deg off and the model's P_use was 0 everywhere, without a word
    import re

    from planner.instrument import _PRESET_DIR

    text = (_PRESET_DIR / "planck-hfi-857.toml").read_text()
    m = re.search(r'pairs\s*=\s*\[\s*\[\s*"([^"]+)"\s*,\s*"([^"]+)"\s*\]', text)
    a, b = m.group(1), m.group(2)
    swapped = text[: m.start(1)] + b + text[m.end(1) : m.start(2)] + a + text[m.end(2) :]
    path = tmp_path / "reversed.toml"
    path.write_text(swapped)
    with pytest.raises(InputError, match=rf"pair \['{b}', '{a}'\] runs the other way") as e:
        Instrument.load(path)
    assert f"write it as ['{a}', '{b}']" in str(e.value) and str(path) in str(e.value)
