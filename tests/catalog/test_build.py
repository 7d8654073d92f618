"""build_catalog: stage wiring (with fakes), coordinates, and a real small end-to-end build."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from catalog import build
from catalog.build import SCHEMA_HEAD, SNR_COLUMNS, add_coordinates, build_catalog
from catalog.errors import InputError, OutputError
from catalog.export import read_catalog
from catalog.sensitivity import HFI_RING_NOISE_JY
from catalog.synthetic import make_synthetic_sky


@pytest.fixture(scope="module")
def small_sky():
    return make_synthetic_sky(4000, seed=11)


@pytest.fixture
def fakes(monkeypatch, small_sky):
    """Fake inputs/match/SED so that the wiring of build_catalog is tested on its own."""
    psc, pscz = small_sky
    seen = {}

    def fake_resolve(sky, psc_path, pscz_path, seed):
        prov = {"sky": "synthetic", "psc_source": "synthetic seed=11",
                "pscz_source": "synthetic seed=11", "warning": None}  # fmt: skip
        return psc.copy(), pscz.copy(), prov

    def fake_match(psc_df, pscz_df):
        ids = dict(zip(pscz_df["iras_name"], pscz_df["pscz_id"], strict=True))
        return np.array([ids.get(n, "") for n in psc_df["name"]], dtype=object)

    def fake_predict(df, n_mc, seed, band, sed):
        seen["rows"] = df.copy()
        seen["args"] = (n_mc, seed, band)
        seen["sed"] = sed
        out = pd.DataFrame(index=df.index)
        out["sed_model"] = np.where(df["class"] == "galactic", "greybody", "two_component")
        out["sed_flag"] = "ok"
        out["t_k"] = 25.0
        for f, k in ((353, 0.01), (545, 0.05), (857, 0.2)):
            out[f"s{f}_jy"] = df["fnu_100"].to_numpy() * k
            out[f"s{f}_err_jy"] = df["fnu_100"].to_numpy() * k * 0.1
        return out

    monkeypatch.setattr(build, "_resolve_inputs", fake_resolve)
    monkeypatch.setattr(build, "_match_pscz", fake_match)
    monkeypatch.setattr(build, "_predict_fluxes", fake_predict)
    monkeypatch.setattr(build, "_summarise_flags", lambda pred: {"s25_upper_limit": 3})
    return seen


def test_wiring_with_fakes(fakes, small_sky, tmp_path):
    psc, pscz = small_sky
    calls = []
    res = build_catalog(sky="synthetic", out_dir=tmp_path, n_mc=7, seed=4,
                        progress=lambda *a: calls.append(a))  # fmt: skip
    fl, cat, s = res.flagged, res.catalog, res.summary
    # the flagged table keeps every row, in input order
    assert len(fl) == len(psc) and fl["name"].tolist() == psc["name"].tolist()
    # SEDs ran on the selected rows only, with the build's settings
    assert fakes["rows"]["selected"].all() and len(fakes["rows"]) == fl["selected"].sum()
    assert fakes["args"] == (7, 4, False)
    # independent recomputation of the cuts
    ref = (
        (psc["cc_60"] == "A") & psc["cc_100"].isin(["A", "B"]) & (psc["q_60"] > 1)
        & (psc["q_100"] > 1) & (np.log10(psc["fnu_100"] / psc["fnu_60"]) > -0.3)
    )  # fmt: skip
    assert fl["selected"].tolist() == ref.tolist()
    assert s["selected"] == int(ref.sum()) == len(cat) > 0
    # class follows PSCz membership
    in_pscz = psc["name"].isin(set(pscz["iras_name"]))
    assert (fl["class"] == np.where(in_pscz, "extragalactic", "galactic")).all()
    assert s["galactic"] + s["extragalactic"] == s["selected"]
    assert s["extragalactic"] == int((ref & in_pscz).sum())
    # unselected rows: no SED
    un = fl[~fl["selected"]]
    assert (un["sed_model"] == "none").all() and (un["sed_flag"] == "not_selected").all()
    assert un["s857_jy"].isna().all() and un["snr_857"].isna().all()
    # selected rows: the SED values, and SNR = S / noise
    assert np.allclose(cat["s857_jy"], cat["fnu_100"] * 0.2)
    for f in (353, 545, 857):
        assert np.allclose(cat[f"snr_{f}"], cat[f"s{f}_jy"] / HFI_RING_NOISE_JY[f])
    # cumulative cut counts
    cum = np.ones(len(psc), bool)
    for row, col in zip(s["cuts"], ("cut_cc60", "cut_cc100", "cut_limits", "cut_colour"),
                        strict=True):  # fmt: skip
        cum &= fl[col].to_numpy()
        assert row["cut"] == col
        assert row["passed"] == int(fl[col].sum()) and row["kept_cumulative"] == int(cum.sum())
    assert s["cuts"][-1]["kept_cumulative"] == s["selected"]
    assert s["rows_read"] == len(psc) and s["sky"] == "synthetic" and s["synthetic"]
    assert s["sed"]["s25_upper_limit_treated"] == 3
    # the default galaxy model is the 2003 one, and the provenance says so
    assert fakes["sed"] == "paper"
    assert res.provenance["sed"]["galaxies"]["model"] == "paper"
    assert res.provenance["sed"]["galactic"]["beta"] == 2.3
    # schema order: the stable head, then SNRs, then extras
    head = [c for c in SCHEMA_HEAD if c in fl.columns]
    assert list(fl.columns[: len(head)]) == head
    assert list(fl.columns[len(head) : len(head) + 3]) == list(SNR_COLUMNS)
    # files, and progress through every stage
    assert set(res.paths) == {"fits", "parquet", "csv", "vot", "flagged"}
    assert read_catalog(res.paths["parquet"])["name"].tolist() == cat["name"].tolist()
    assert [c[0] for c in calls] == list(build.STAGES) + ["done"]
    assert calls[-1][1] == calls[-1][2] == len(build.STAGES)


def test_no_out_dir_writes_nothing(fakes, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = build_catalog(sky="synthetic", out_dir=None, n_mc=5)
    assert res.paths == {} and list(tmp_path.iterdir()) == []


def test_bad_parameters(fakes, tmp_path):
    with pytest.raises(InputError, match="^sky: got .planck."):
        build_catalog(sky="planck", out_dir=tmp_path)
    with pytest.raises(InputError, match="^n_mc: got 0"):
        build_catalog(sky="synthetic", n_mc=0, out_dir=tmp_path)
    blocker = tmp_path / "f"
    blocker.write_text("")
    with pytest.raises(OutputError):
        build_catalog(sky="synthetic", out_dir=blocker / "x")


def test_coordinates_against_known_points_and_rotation():
    # Galactic centre (Sgr A*) and the J2000 north galactic pole
    df = pd.DataFrame({"ra_deg": [266.41683, 192.85948], "dec_deg": [-29.00781, 27.12825]})
    out = add_coordinates(df)
    assert out["glon_deg"].iloc[0] == pytest.approx(359.944, abs=2e-3)
    assert out["glat_deg"].iloc[0] == pytest.approx(-0.046, abs=2e-3)
    assert out["glat_deg"].iloc[1] == pytest.approx(90.0, abs=1e-3)
    # ecliptic: rotation about x by the J2000 obliquity (true vs mean equinox differs by
    # nutation, < 20 arcsec)
    rng = np.random.default_rng(0)
    ra, dec = rng.uniform(0, 360, 200), np.degrees(np.arcsin(rng.uniform(-1, 1, 200)))
    out = add_coordinates(pd.DataFrame({"ra_deg": ra, "dec_deg": dec}))
    eps = np.radians(23.4392911)
    a, d = np.radians(ra), np.radians(dec)
    beta = np.degrees(np.arcsin(np.sin(d) * np.cos(eps) - np.cos(d) * np.sin(eps) * np.sin(a)))
    lam = np.degrees(np.arctan2(np.sin(a) * np.cos(eps) + np.tan(d) * np.sin(eps), np.cos(a)))
    assert np.allclose(out["elat_deg"], beta, atol=0.01)
    dl = (out["elon_deg"] - lam + 180) % 360 - 180
    assert np.all(np.abs(dl[np.abs(beta) < 80]) < 0.01)


def test_coordinates_reject_bad_positions():
    with pytest.raises(InputError, match=r"row 2 \(b\)"):
        add_coordinates(
            pd.DataFrame({"name": ["a", "b"], "ra_deg": [1.0, np.nan], "dec_deg": [0.0, 0.0]})
        )


def test_real_small_build_from_local_files(small_sky, tmp_path):
    """End to end with the real ingest, crossmatch and flux modules (local files)."""
    psc, pscz = small_sky
    psc_path, pscz_path = tmp_path / "psc.parquet", tmp_path / "pscz.parquet"
    # plain local files: no pointcal/pandas attrs saying where the rows came from
    psc.copy().pipe(lambda d: setattr(d, "attrs", {}) or d).to_parquet(psc_path)
    pscz.copy().pipe(lambda d: setattr(d, "attrs", {}) or d).to_parquet(pscz_path)
    res = build_catalog(psc=psc_path, pscz=pscz_path, out_dir=tmp_path / "out", n_mc=30)
    s, cat = res.summary, res.catalog
    assert s["rows_read"] == len(psc)
    ref = (
        (psc["cc_60"] == "A") & psc["cc_100"].isin(["A", "B"]) & (psc["q_60"] > 1)
        & (psc["q_100"] > 1) & (np.log10(psc["fnu_100"] / psc["fnu_60"]) > -0.3)
    )  # fmt: skip
    assert s["selected"] == int(ref.sum()) == len(cat)
    assert set(cat["name"]) == set(psc.loc[ref, "name"])
    # every extragalactic source is a PSCz galaxy (by name or by position)
    x = cat[cat["class"] == "extragalactic"]
    assert len(x) > 0 and (x["pscz_id"] != "").all()
    pop = psc.set_index("name")["synth_pop"]
    assert (pop.loc[x["name"].to_numpy()] == "galaxy").all()
    # a fitted model gives finite predictions; SNR = S / noise
    fitted = cat["sed_model"] != "none"
    assert fitted.sum() > 0.8 * len(cat)
    assert np.isfinite(cat.loc[fitted, "s857_jy"]).all()
    assert np.allclose(cat["snr_545"], cat["s545_jy"] / 0.251, equal_nan=True)
    assert (cat.loc[cat["class"] == "galactic", "sed_model"].isin(["greybody", "none"])).all()
    assert s["sky"] == "local" and not s["synthetic"]
    back = read_catalog(res.paths["fits"])
    assert back.attrs["sky"] == "local" and len(back) == len(cat)


def test_local_copy_of_synthetic_sky_stays_synthetic(small_sky, tmp_path):
    psc, pscz = small_sky
    psc.to_parquet(tmp_path / "psc.parquet")  # pandas keeps attrs: sky=synthetic
    pscz.to_parquet(tmp_path / "pscz.parquet")
    res = build_catalog(psc=tmp_path / "psc.parquet", pscz=tmp_path / "pscz.parquet",
                        out_dir=None, n_mc=10)  # fmt: skip
    assert res.summary["sky"] == "synthetic" and res.summary["synthetic"]


def test_build_is_deterministic(small_sky, tmp_path):
    psc, pscz = small_sky
    psc.to_parquet(tmp_path / "psc.parquet")
    pscz.to_parquet(tmp_path / "pscz.parquet")
    kw = dict(psc=tmp_path / "psc.parquet", pscz=tmp_path / "pscz.parquet", out_dir=None,
              n_mc=20, seed=9)  # fmt: skip
    a, b = build_catalog(**kw), build_catalog(**kw)
    pd.testing.assert_frame_equal(a.flagged, b.flagged)
    c = build_catalog(**{**kw, "seed": 10})  # another Monte Carlo seed: other errors
    sel = a.catalog["s857_err_jy"].notna()
    assert not np.allclose(a.catalog.loc[sel, "s857_err_jy"], c.catalog.loc[sel, "s857_err_jy"])
    assert np.allclose(a.catalog["s857_jy"], c.catalog["s857_jy"], equal_nan=True)


def test_band_fluxes_written_with_units(small_sky, tmp_path):
    # the bandpasses ship with the package: no validation data needed
    from astropy.table import Table

    psc, pscz = small_sky
    psc.to_parquet(tmp_path / "psc.parquet")
    pscz.to_parquet(tmp_path / "pscz.parquet")
    res = build_catalog(psc=tmp_path / "psc.parquet", pscz=tmp_path / "pscz.parquet",
                        out_dir=tmp_path / "out", n_mc=10, band=True)  # fmt: skip
    cat = res.catalog
    fitted = cat["sed_model"] != "none"
    for f in (353, 545, 857):
        col = f"s{f}_band_jy"
        assert np.isfinite(cat.loc[fitted, col]).all()
        # colour correction is a modest change, not a different flux scale
        ratio = cat.loc[fitted, col] / cat.loc[fitted, f"s{f}_jy"]
        assert ratio.between(0.7, 1.3).all()
    t = Table.read(res.paths["fits"], hdu="CALIBRATORS")
    assert str(t["s857_band_jy"].unit) == "Jy"
    cols = list(res.flagged.columns)
    assert cols.index("s353_band_jy") < cols.index("snr_353")


#: The "Catalogue schema" of issue 2, typed out from the issue text (not from SCHEMA_HEAD).
ISSUE_SCHEMA = (
    "name ra_deg dec_deg elon_deg elat_deg glon_deg glat_deg fnu_12 fnu_25 fnu_60 fnu_100 "
    "e_fnu_12 e_fnu_25 e_fnu_60 e_fnu_100 q_12 q_25 q_60 q_100 cc_12 cc_25 cc_60 cc_100 "
    "cut_cc60 cut_cc100 cut_limits cut_colour selected class pscz_id sed_model t_warm_k "
    "n_warm n_cold t_k n_grey s353_jy s545_jy s857_jy s353_err_jy s545_err_jy s857_err_jy "
    "snr_353 snr_545 snr_857"
).split()


def test_issue_schema_in_every_format_with_units(small_sky, tmp_path):
    """Every issue-2 column is in each output file; units in the FITS and VOTable metadata."""
    from astropy.io.votable import parse_single_table
    from astropy.table import Table

    psc, pscz = small_sky
    psc.to_parquet(tmp_path / "psc.parquet")
    pscz.to_parquet(tmp_path / "pscz.parquet")
    res = build_catalog(psc=tmp_path / "psc.parquet", pscz=tmp_path / "pscz.parquet",
                        out_dir=tmp_path / "out", n_mc=10)  # fmt: skip
    for fmt in ("fits", "parquet", "csv", "vot"):
        cols = list(read_catalog(res.paths[fmt]).columns)
        assert [c for c in ISSUE_SCHEMA if c not in cols] == [], fmt
    flagged = pd.read_parquet(tmp_path / "out" / "psc_flagged.parquet")
    assert [c for c in ISSUE_SCHEMA if c not in flagged.columns] == []
    expected_units = {"ra_deg": "deg", "elat_deg": "deg", "glon_deg": "deg", "fnu_100": "Jy",
                      "e_fnu_25": "Jy", "t_warm_k": "K", "t_k": "K", "s353_jy": "Jy",
                      "s857_err_jy": "Jy", "n_warm": "Jy", "n_grey": "Jy"}  # fmt: skip
    t = Table.read(res.paths["fits"], hdu="CALIBRATORS")
    vot = parse_single_table(str(res.paths["vot"]))
    vunits = {f.name: str(f.unit) for f in vot.fields if f.unit is not None}
    for c, u in expected_units.items():
        assert str(t[c].unit) == u, c
        assert vunits.get(c) == u, c
