"""The catalogue's Python functions at their edge: astropy Tables and paths accepted where
a DataFrame is, bad arguments refused naming the Python parameter, nothing half-written."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from astropy.table import Table

from catalog import build, counts, export, selection
from catalog.errors import InputError, OutputError
from catalog.export import read_catalog, write_catalog


@pytest.fixture(scope="module")
def small():
    """A small synthetic build in memory (its catalogue and flagged table)."""
    return build.build_catalog(sky="synthetic", out_dir=None, n_rows=3000, n_mc=20, seed=7)


# ---------------------------------------------------------------- astropy Tables, paths
def test_apply_cuts_takes_an_astropy_table(small):
    psc = small.flagged.drop(columns=[*selection.CUT_COLUMNS, "selected"])
    ref = selection.apply_cuts(psc)
    got = selection.apply_cuts(Table.from_pandas(psc))
    assert isinstance(got, pd.DataFrame) and got["selected"].sum() == len(small.catalog) > 0
    for c in (*selection.CUT_COLUMNS, "selected"):
        np.testing.assert_array_equal(got[c].to_numpy(), ref[c].to_numpy())


def test_write_catalog_takes_an_astropy_table(small, tmp_path):
    table = Table.from_pandas(small.catalog)
    paths = write_catalog(
        table,
        tmp_path / "out",
        provenance=small.provenance,
        flagged=Table.from_pandas(small.flagged),
    )
    assert set(paths) == {*export.FORMATS, "flagged"}
    for fmt in export.FORMATS:
        back = read_catalog(paths[fmt])
        assert back.attrs["sky"] == "synthetic" and len(back) == len(small.catalog)
        np.testing.assert_array_equal(back["name"], small.catalog["name"])
        np.testing.assert_allclose(back["s857_jy"], small.catalog["s857_jy"], equal_nan=True)
    assert len(read_catalog(paths["flagged"])) == len(small.flagged)


def test_write_catalog_provenance_none_takes_the_frames_own(small, tmp_path):
    # a catalogue read back carries its provenance: writing it again keeps it
    first = write_catalog(small.catalog, tmp_path / "a", provenance=small.provenance)
    again = read_catalog(first["parquet"])
    paths = write_catalog(again, tmp_path / "b", provenance=None, formats="parquet")
    prov = read_catalog(paths["parquet"]).attrs["provenance"]
    assert prov["psc_source"] == small.provenance["psc_source"]
    bare = small.catalog.copy()
    bare.attrs = {}
    with pytest.raises(InputError, match=r"provenance: got None and df carries none"):
        write_catalog(bare, tmp_path / "c", provenance=None)
    assert not (tmp_path / "c").exists()


def test_write_catalog_takes_one_format_name_as_a_string(small, tmp_path):
    paths = write_catalog(small.catalog, tmp_path / "o", formats="csv", provenance={})
    assert list(paths) == ["csv"]
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == ["calibrators.csv"]
    with pytest.raises(InputError, match=r"formats: unknown \['csvx'\]"):
        write_catalog(small.catalog, tmp_path / "p", formats="csvx", provenance={})
    assert not (tmp_path / "p").exists()


@pytest.mark.parametrize(
    "kw, needle",
    [
        ({"df": "calibrators.csv"}, "write_catalog(df): got str"),
        ({"flagged": [1, 2]}, "write_catalog(flagged): got list"),
        ({"provenance": "synthetic"}, "provenance: got str; expected a mapping"),
        ({"formats": 5}, "formats: got 5"),
        ({"formats": []}, "formats: got none"),
        ({"out_dir": None}, "out_dir: got None"),
    ],
)
def test_write_catalog_refuses_bad_arguments_before_making_the_folder(small, tmp_path, kw, needle):
    args = {"df": small.catalog, "out_dir": tmp_path / "new" / "out", "provenance": {}} | kw
    with pytest.raises(InputError) as e:
        write_catalog(args.pop("df"), args.pop("out_dir"), **args)
    assert needle in str(e.value)
    assert list(tmp_path.iterdir()) == []


def test_a_failed_write_leaves_no_empty_folder(small, tmp_path, monkeypatch):
    def broken(df, path, provenance):
        raise RuntimeError("writer broke (test)")

    monkeypatch.setitem(export._WRITERS, "vot", broken)
    with pytest.raises(RuntimeError, match="writer broke"):
        write_catalog(small.catalog, tmp_path / "new" / "out", provenance={})
    assert list(tmp_path.iterdir()) == []
    # a folder that was there before stays (and holds nothing new)
    (tmp_path / "kept").mkdir()
    with pytest.raises(RuntimeError):
        write_catalog(small.catalog, tmp_path / "kept", provenance={})
    assert (tmp_path / "kept").is_dir() and list((tmp_path / "kept").iterdir()) == []


def test_counts_table_takes_a_path_as_the_cli_does(small, tmp_path):
    paths = write_catalog(small.catalog, tmp_path, provenance=small.provenance)
    ref = counts.counts_table(small.catalog)
    for fmt in ("parquet", "csv"):
        got = counts.counts_table(paths[fmt])
        assert got["rows"] == ref["rows"] and got["sky"] == "synthetic"
        assert counts.counts_table(str(paths[fmt]))["rows"] == ref["rows"]
    # the path's values are checked as `pointcal catalog counts FILE` checks them
    bad = small.catalog.copy()
    bad.loc[1, "class"] = "star"
    p = write_catalog(bad, tmp_path / "bad", provenance=small.provenance, formats="parquet")
    with pytest.raises(InputError, match=r"calibrators.parquet: row 2, column class: 'star'"):
        counts.counts_table(p["parquet"])
    with pytest.raises(InputError, match="no such file"):
        counts.counts_table(tmp_path / "missing.parquet")


@pytest.mark.parametrize(
    "kw, needle",
    [
        ({"cat_df": None}, "counts_table(cat_df): got NoneType"),
        ({"snrs": "abc"}, "snrs: got 'abc'"),
        ({"snrs": [10, "x"]}, "snrs: got [10, 'x']"),
        ({"noise_jy": [0.1, 0.2]}, "noise_jy: got [0.1, 0.2]"),
        ({"noise_jy": {353: "x"}}, "noise_jy: got {353: 'x'}"),
        ({"noise_jy": {353: -1.0}}, "noise_jy: got {353: -1.0}"),
    ],
)
def test_counts_table_names_its_bad_parameter(small, kw, needle):
    args = {"cat_df": small.catalog} | kw
    with pytest.raises(InputError) as e:
        counts.counts_table(args.pop("cat_df"), **args)
    assert needle in str(e.value)


def test_add_coordinates_takes_a_table_and_names_missing_columns(small):
    pos = small.catalog[["name", "ra_deg", "dec_deg"]]
    got = build.add_coordinates(Table.from_pandas(pos))
    np.testing.assert_allclose(got["glon_deg"], small.catalog["glon_deg"], rtol=0, atol=1e-9)
    with pytest.raises(InputError, match="add_coordinates: missing column.*dec_deg"):
        build.add_coordinates(pos.drop(columns=["dec_deg"]))
    with pytest.raises(InputError, match=r"add_coordinates\(df\): got str"):
        build.add_coordinates("psc.csv")


@pytest.mark.parametrize(
    "call, needle",
    [
        (lambda: selection.apply_cuts("psc.csv"), "apply_cuts(df): got str"),
        (lambda: selection.stellar_mask(None), "stellar_mask(df): got NoneType"),
        (lambda: read_catalog(None), "path: got None"),
        (lambda: export.read_provenance(5), "path: got 5"),
        (lambda: export.provenance_line(None), "provenance: got NoneType"),
        (lambda: build.sed_provenance("magic"), "sed: got 'magic'"),
    ],
)
def test_other_public_functions_refuse_clearly(call, needle):
    with pytest.raises(InputError) as e:
        call()
    assert needle in str(e.value)


# ---------------------------------------------------------------- parameters, not flags
@pytest.mark.parametrize(
    "kw, start",
    [
        ({"n_mc": 0}, "n_mc: got 0;"),
        ({"n_mc": "5"}, "n_mc: got '5';"),
        ({"sky": "Synthetic"}, "sky: got 'Synthetic';"),
        ({"sed": "magic"}, "sed: got 'magic';"),
        ({"psc": 123}, "psc: got 123;"),
        ({"pscz": b"pscz.csv"}, "pscz: got b'pscz.csv';"),
        ({"out_dir": 5}, "out_dir: got 5;"),
    ],
)
def test_build_catalog_names_its_parameters_not_the_cli_flags(kw, start):
    args = {"sky": "synthetic", "out_dir": None, "n_rows": 100} | kw
    with pytest.raises(InputError) as e:
        build.build_catalog(**args)
    assert str(e.value).startswith(start) and "--" not in str(e.value)


def test_psc_without_pscz_on_the_synthetic_sky_names_the_parameters(small, tmp_path):
    p = tmp_path / "psc.csv"
    bands = (12, 25, 60, 100)
    cols = [f"{k}_{b}" for k in ("fnu", "e_fnu", "q", "cc") for b in bands]
    small.flagged[["name", "ra_deg", "dec_deg", *cols]].head(50).to_csv(p, index=False)
    with pytest.raises(InputError) as e:
        build.build_catalog(sky="synthetic", psc=p, out_dir=None)
    assert "with sky='synthetic': also give pscz=FILE" in str(e.value)
    assert "--" not in str(e.value)


def test_the_memory_refusal_inside_a_build_names_n_mc(monkeypatch):
    from catalog.errors import ResourceError

    monkeypatch.setenv("POINTCAL_MAX_MEMORY_GB", "0.5")
    with pytest.raises(ResourceError, match=r"n_mc \(--mc\) <= [\d,]+"):
        build.build_catalog(sky="synthetic", out_dir=None, n_rows=3000, n_mc=10**7)


def test_flux_and_validation_name_sed_model_and_n_mc(small):
    from catalog import flux, validate

    rows = small.catalog.head(3)
    for bad, start in (
        ({"sed_model": "magic"}, "sed_model: got 'magic';"),
        ({"n_mc": "many"}, "n_mc: got 'many';"),
        ({"n_mc": 2.5}, "n_mc: got 2.5;"),
        ({"n_mc": -1}, "n_mc: got -1;"),
    ):
        with pytest.raises(InputError) as e:
            flux.predict_fluxes(rows, **bad)
        assert str(e.value).startswith(start)
    with pytest.raises(InputError, match="^sed_model: got 'magic';"):
        validate.run_validation(sed_model="magic", download=False)


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--mc", "0"], "--mc: got 0; expected an integer in [1, inf)"),
        (["--sky", "Synthetic"], "--sky: got 'Synthetic'; expected one of auto, iras, synthetic"),
        (["--sed", "magic"], "--sed: got 'magic'; expected one of paper, calibrated"),
    ],
)
def test_the_cli_still_names_its_flags(capsys, tmp_path, args, needle):
    from planner.cli import main

    rc = main(["catalog", "build", "--sky", "synthetic", *args, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and needle in " ".join(err.split())
    assert not (tmp_path / "o").exists()


def test_the_cli_names_psc_and_pscz_flags(capsys, tmp_path):
    from planner.cli import main

    p = tmp_path / "psc.csv"
    p.write_text("name,ra_deg,dec_deg\n")
    rc = main(
        ["catalog", "build", "--sky", "synthetic", "--psc", str(p), "--out", str(tmp_path / "o")]
    )
    err = " ".join(capsys.readouterr().err.split())
    assert rc == 4 and f"--psc {p} with --sky synthetic: also give --pscz FILE" in err


# ---------------------------------------------------------------- too few Monte Carlo draws
def _mc_sources(cat):
    return cat["sed_model"].isin(build.MC_SED_MODELS).to_numpy()


@pytest.mark.parametrize("n_mc", [1, 5, 9])
def test_too_few_draws_are_recorded_not_silent(n_mc, tmp_path):
    from catalog.flux import MIN_MC_OK

    res = build.build_catalog(sky="synthetic", out_dir=tmp_path, n_rows=3000, n_mc=n_mc, seed=7)
    mc = _mc_sources(res.catalog)
    assert mc.sum() > 0
    # the outcome itself: every Monte Carlo uncertainty is NaN ...
    for f in (353, 545, 857):
        assert res.catalog[f"s{f}_err_jy"][mc].isna().all()
    # ... while mc_ok_frac keeps its meaning (the fraction of draws with a solution)
    frac = res.catalog["mc_ok_frac"][mc].to_numpy()
    assert np.isfinite(frac).all() and ((frac >= 0) & (frac <= 1)).all()
    np.testing.assert_allclose(frac * n_mc, np.round(frac * n_mc), atol=1e-9)
    rec = res.provenance["flux_uncertainties"]
    assert rec["monte_carlo_estimated"] is False and rec["min_valid_draws"] == MIN_MC_OK == 10
    assert rec["monte_carlo_draws"] == n_mc
    assert rec["monte_carlo_sources"] == rec["sources_without_uncertainty"] == int(mc.sum())
    assert rec["note"].startswith("flux uncertainties not estimated")
    assert res.summary["flux_uncertainties"] == rec and res.summary["notes"] == [rec["note"]]
    # recorded in the files too
    for fmt in ("parquet", "csv", "fits", "vot"):
        prov = read_catalog(res.paths[fmt]).attrs["provenance"]
        assert prov["flux_uncertainties"]["monte_carlo_estimated"] is False


def test_enough_draws_say_nothing_or_which_sources_lack_one():
    res = build.build_catalog(sky="synthetic", out_dir=None, n_rows=3000, n_mc=200, seed=7)
    rec = res.provenance["flux_uncertainties"]
    assert rec["monte_carlo_estimated"] is True and rec["sources_without_uncertainty"] == 0
    assert rec["note"] is None and res.summary["notes"] == []
    assert np.isfinite(res.catalog["s857_err_jy"][_mc_sources(res.catalog)]).all()
    # at the minimum, a source most of whose draws had no solution has no uncertainty
    res = build.build_catalog(sky="synthetic", out_dir=None, n_rows=30000, n_mc=10, seed=7)
    mc = _mc_sources(res.catalog)
    lacking = (np.round(res.catalog["mc_ok_frac"].to_numpy() * 10) < 10) & mc
    assert lacking.sum() > 0
    np.testing.assert_array_equal(res.catalog["s857_err_jy"].isna().to_numpy()[mc], lacking[mc])
    rec = res.provenance["flux_uncertainties"]
    assert rec["monte_carlo_estimated"] is True
    assert rec["sources_without_uncertainty"] == int(lacking.sum())
    assert f"{int(lacking.sum()):,} of {int(mc.sum()):,} Monte Carlo sources" in rec["note"]


def test_the_calibrated_model_keeps_its_analytic_uncertainties_and_says_so():
    res = build.build_catalog(
        sky="synthetic", out_dir=None, n_rows=3000, n_mc=3, seed=7, sed="calibrated"
    )
    cal = res.catalog["sed_model"].to_numpy() == "calibrated"
    assert cal.sum() > 0 and np.isfinite(res.catalog["s857_err_jy"][cal]).all()
    rec = res.provenance["flux_uncertainties"]
    assert rec["analytic_sources"] == int(cal.sum())
    assert "calibrated model keep their analytic uncertainties" in rec["note"]


@pytest.mark.parametrize("json_out", [False, True])
def test_the_cli_prints_a_note_for_too_few_draws(capsys, tmp_path, monkeypatch, json_out):
    import functools

    import catalog.synthetic as synthetic
    from planner.cli import main

    monkeypatch.setattr(
        synthetic, "make_synthetic_sky", functools.partial(synthetic.make_synthetic_sky, 3000)
    )
    args = ["catalog", "build", "--sky", "synthetic", "--mc", "5", "--out", str(tmp_path / "o")]
    rc = main(args + (["--json"] if json_out else []))
    out, err = capsys.readouterr()
    err = " ".join(err.split())
    assert rc == 0
    assert (
        "note: flux uncertainties not estimated: 5 Monte Carlo draw(s) are fewer than the 10" in err
    )
    assert "use at least 10 draws (n_mc, --mc; default 200)" in err
    if json_out:
        import json

        assert json.loads(out)["flux_uncertainties"]["monte_carlo_estimated"] is False
    rc = main(
        ["catalog", "build", "--sky", "synthetic", "--mc", "50", "--out", str(tmp_path / "p")]
    )
    assert rc == 0 and "note:" not in capsys.readouterr().err


def test_a_write_refused_before_anything_is_renamed_leaves_the_old_set(small, tmp_path):
    # a target that is a folder failed its rename after the others were in place (a mixed
    # set, said to be "no file written"); refused first now, the old set untouched
    out = tmp_path / "old"
    write_catalog(small.catalog, out, provenance=small.provenance, formats=("parquet", "vot"))
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    (out / "calibrators.csv").mkdir()
    with pytest.raises(OutputError, match="calibrators.csv is a folder"):
        write_catalog(small.catalog, out, provenance=small.provenance)
    after = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    assert after == before


def test_a_folder_that_cannot_be_made_leaves_no_parents(small, tmp_path):
    with pytest.raises(OutputError):
        write_catalog(small.catalog, tmp_path / "newparent" / ("x" * 300), provenance={})
    assert list(tmp_path.iterdir()) == []
