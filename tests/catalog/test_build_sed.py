"""build_catalog(sed=...): the galaxy SED model is chosen by keyword and recorded."""

from __future__ import annotations

import json

import numpy as np
import pytest

from catalog import build
from catalog.errors import InputError
from catalog.sed_calibrated import load_params


@pytest.fixture(scope="module")
def both():
    kw = {"sky": "synthetic", "out_dir": None, "n_mc": 5, "n_rows": 3000, "seed": 7}
    # the default build (no sed=) and the calibrated one on request
    return build.build_catalog(**kw), build.build_catalog(**kw, sed="calibrated")


def test_default_build_is_the_paper_model_and_provenance_says_so(both):
    paper, _ = both
    g = paper.provenance["sed"]["galaxies"]
    assert g["model"] == "paper" and "20.9 K" in g["description"]
    assert paper.summary["sed_model"] == build.DEFAULT_SED == "paper"
    models = set(paper.catalog["sed_model"])
    assert "calibrated" not in models and "two_component" in models
    json.dumps(paper.provenance)


def test_calibrated_build_uses_the_calibrated_model_for_galaxies_only(both):
    paper, cal = both
    assert cal.summary["sed_model"] == "calibrated"
    g = cal.provenance["sed"]["galaxies"]
    assert g["model"] == "calibrated" and g["params"] == load_params().as_dict()
    assert len(g["source_sha256"]) == 64
    c, p = cal.catalog, paper.catalog
    assert (c["name"].to_numpy() == p["name"].to_numpy()).all()  # same sky, same cuts
    gal = c["class"].to_numpy() == "extragalactic"
    ok = c["sed_model"].to_numpy() != "none"
    assert set(c["sed_model"][gal & ok]) == {"calibrated"}
    # galactic sources are untouched: identical greybody predictions
    for f in (353, 545, 857):
        np.testing.assert_array_equal(c[f"s{f}_jy"][~gal], p[f"s{f}_jy"][~gal])
    lim = gal & ok & (c["sed_flag"].to_numpy() == "s25_upper_limit")
    assert lim.sum() > 0
    assert np.isfinite(c["s857_err_jy"][lim]).all() and (c["s857_err_jy"][lim] > 0).all()
    assert np.isfinite(c["t_cold_k"][gal & ok]).all()
    json.dumps(cal.provenance)


def test_unknown_sed_model_is_refused():
    with pytest.raises(InputError, match="^sed: got 'magic'"):
        build.build_catalog(sky="synthetic", out_dir=None, n_rows=100, sed="magic")


def test_calibrated_build_passes_the_pscz_velocity(tmp_path, monkeypatch):
    from pathlib import Path

    from catalog.ingest import load_pscz

    fix = Path(__file__).resolve().parent.parent / "data" / "vizier"
    seen = []
    real = build._predict_fluxes

    def spy(df, *a, **k):
        seen.append(df.copy())
        return real(df, *a, **k)

    monkeypatch.setattr(build, "_predict_fluxes", spy)
    build.build_catalog(sky="iras", psc=fix / "psc_cds" / "ReadMe",
                        pscz=fix / "vii_221_pscz.vot", out_dir=tmp_path, n_mc=10,
                        sed="calibrated")  # fmt: skip
    df = seen[0]
    cz = load_pscz(fix / "vii_221_pscz.vot").set_index("pscz_id")["cz"]
    gal = df["class"] == "extragalactic"
    assert gal.sum() >= 1 and (~gal).sum() >= 1
    np.testing.assert_array_equal(df.loc[gal, "cz"], cz.reindex(df.loc[gal, "pscz_id"]))
    assert df.loc[~gal, "cz"].isna().all()
