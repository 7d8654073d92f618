"""Bad input to the public planning functions, given from Python: one clear InputError
naming the Python parameter (never a raw TypeError, AttributeError or numpy error), and
the inputs plan_weekly accepts accepted everywhere (paths, astropy Tables, names)."""

from __future__ import annotations

import astropy.units as u
import numpy as np
import pandas as pd
import pytest
from astropy.table import Table

from catalog.errors import InputError
from planner import availability as av
from planner import crossings as cx
from planner import params, sweep, usability
from planner.instrument import Instrument
from planner.scanning import Ecliptic, Sinusoidal
from tests.fakes import count_calls, quick_load_model, sky_columns

DAYS = 30.0


def half(snr, psi_deg, rho_deg, **kw):
    """A usability stand-in: P_use = 0.5 everywhere."""
    return np.full(np.shape(snr), 0.5)


@pytest.fixture(scope="module")
def inst():
    return Instrument.load("planck-hfi-857")


def _catalog(n=200, seed=4):
    rng = np.random.default_rng(seed)
    lon = rng.uniform(0, 360, n)
    lat = np.degrees(np.arcsin(rng.uniform(-1, 1, n)))
    df = pd.DataFrame(
        {
            "name": [f"src{i:04d}" for i in range(n)],
            "class": np.where(rng.random(n) < 0.5, "galactic", "extragalactic"),
            **sky_columns(lon, lat),
            "s857_jy": rng.uniform(2, 80, n),
        }
    )
    df.attrs["sky"] = "synthetic"
    return df


@pytest.fixture(scope="module")
def cat():
    return _catalog()


@pytest.fixture(scope="module")
def cat_path(cat, tmp_path_factory):
    path = tmp_path_factory.mktemp("cat") / "calibrators.parquet"
    cat.to_parquet(path)
    return path


# --------------------------------------------------------------------------------------
# 1. plan_weekly: scalar parameters, seed, instrument
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"rho_deg": [0.0, 1.0]}, "rho_deg"),
        ({"rho_deg": np.array([0.5])}, "rho_deg"),
        ({"rho_deg": [0.5]}, "rho_deg"),
        ({"rho_deg": "1"}, "rho_deg"),
        ({"rho_deg": None}, "rho_deg"),
        ({"requirement_arcmin": [4.4]}, "requirement_arcmin"),
        ({"requirement_arcmin": np.nan}, "requirement_arcmin"),
        ({"mission_days": [30.0]}, "mission_days"),
        ({"snr_min": [10]}, "snr_min"),
        ({"snr_min": np.nan}, "snr_min"),
        ({"snr_min": -5}, "snr_min"),
        ({"seed": 1.5, "galactic_spread": "paper"}, "seed"),
        ({"seed": -1, "galactic_spread": "paper"}, "seed"),
        ({"seed": "a", "galactic_spread": "paper"}, "seed"),
        ({"seed": True, "galactic_spread": "paper"}, "seed"),
        ({"seed": 2**63}, "seed"),
        ({"galactic_spread": ["paper"]}, "galactic_spread"),
    ],
)
def test_plan_weekly_refuses_bad_scalars_naming_the_parameter(cat, inst, kwargs, name):
    kwargs.setdefault("mission_days", DAYS)
    with pytest.raises(InputError, match=rf"^{name}: got "):
        av.plan_weekly(cat, "ecliptic", inst, half, **kwargs)


@pytest.mark.parametrize("bad", [None, 857, [1, 2], object()])
def test_plan_weekly_refuses_what_is_not_an_instrument(cat, bad):
    with pytest.raises(InputError, match=r"^instrument: got .*expected an Instrument, a preset"):
        av.plan_weekly(cat, "ecliptic", bad, half, mission_days=DAYS)


def test_plan_weekly_takes_numpy_scalars_0d_arrays_and_quantities(cat, inst):
    # (a guard: the stricter checks still take every scalar form the old code took)
    ref = av.plan_weekly(
        cat,
        "ecliptic",
        inst,
        half,
        rho_deg=0.5,
        mission_days=DAYS,
        snr_min=10,
        galactic_spread="paper",
        seed=3,
    )
    for rho, snr_min, seed in (
        (np.float64(0.5), np.int64(10), np.int64(3)),
        (np.array(0.5), np.array(10.0), 3),
        (30 * u.arcmin, 10, np.uint8(3)),
    ):
        got = av.plan_weekly(
            cat,
            "ecliptic",
            inst,
            half,
            rho_deg=rho,
            mission_days=DAYS * u.day,
            snr_min=snr_min,
            galactic_spread="paper",
            seed=seed,
        )
        pd.testing.assert_frame_equal(got.weekly, ref.weekly)
        assert got.provenance["settings"]["seed"] == 3
    # snr_min really drops sources (0 keeps all of them, a bright cut fewer)
    n_all = av.plan_weekly(cat, "ecliptic", inst, half, mission_days=DAYS, snr_min=0)
    assert n_all.provenance["settings"]["n_sources_used"] == len(cat)
    assert ref.provenance["settings"]["n_sources_used"] < len(cat)


def test_params_refuse_lists_for_scalars_and_strings_for_lists():
    with pytest.raises(InputError, match=r"^x: got \[1.0\] \(a list\); expected a single number"):
        params.number([1.0], "x")
    with pytest.raises(InputError, match=r"^xs: got '0,1'; expected a list of numbers"):
        params.number_list("0,1", "xs")
    with pytest.raises(InputError, match=r"^xs: got 'a'; expected a number.*\(item 1 of 2\)"):
        params.number_list([1.0, "a"], "xs")
    assert params.number_list(np.array([1, 2]), "xs") == [1.0, 2.0]
    assert params.number_list(90 * u.arcmin, "xs", unit="deg") == [1.5]


# --------------------------------------------------------------------------------------
# 2. compute_crossings checks the catalogue as plan_weekly does
# --------------------------------------------------------------------------------------
def test_compute_crossings_refuses_stale_ecliptic_columns(cat, inst):
    moved = cat.assign(ra_deg=(cat.ra_deg + 90) % 360)
    with pytest.raises(InputError, match=r"row 1, columns elon_deg/elat_deg: .* ra_deg/dec_deg"):
        cx.compute_crossings(moved, "ecliptic", inst, mission_days=DAYS)
    # without the stale columns the moved sources are transformed: other passages
    fresh = moved.drop(columns=["elon_deg", "elat_deg", "glon_deg", "glat_deg"])
    a = cx.compute_crossings(cat, "ecliptic", inst, mission_days=DAYS)
    b = cx.compute_crossings(fresh, "ecliptic", inst, mission_days=DAYS)
    assert not np.array_equal(a["name"].to_numpy(), b["name"].to_numpy())


def test_compute_crossings_refuses_a_missing_position(cat, inst):
    bad = cat.copy()
    bad.loc[3, "ra_deg"] = np.nan
    with pytest.raises(InputError, match=r"row 4, column ra_deg: nan"):
        cx.compute_crossings(bad, "ecliptic", inst, mission_days=DAYS)


def test_compute_crossings_takes_a_path_and_a_table(cat, cat_path, inst):
    ref = cx.compute_crossings(cat, "ecliptic", inst, mission_days=DAYS)
    assert len(ref) > 0
    for given in (cat_path, str(cat_path), Table.from_pandas(cat)):
        got = cx.compute_crossings(given, "ecliptic", inst, mission_days=DAYS)
        pd.testing.assert_frame_equal(got.reset_index(drop=True), ref, check_dtype=False)
    with pytest.raises(InputError, match=r"^catalog_df: got int; .* or a file path$"):
        cx.compute_crossings(5, "ecliptic", inst, mission_days=DAYS)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"mission_days": [30.0]}, "mission_days"),
        ({"reach_arcmin": [6.0]}, "reach_arcmin"),
        ({"coarse_rings": 0}, "coarse_rings"),
        ({"coarse_rings": 2.5}, "coarse_rings"),
        ({"instrument": None}, "instrument"),
    ],
)
def test_compute_crossings_refuses_bad_parameters(cat, inst, kwargs, name):
    kwargs.setdefault("mission_days", DAYS)
    instrument = kwargs.pop("instrument", inst)
    with pytest.raises(InputError, match=rf"^{name}: got "):
        cx.compute_crossings(cat, "ecliptic", instrument, **kwargs)


def test_a_catalogue_is_checked_once_per_content(cat, inst, monkeypatch):
    import catalog.checks

    checks = count_calls(monkeypatch, catalog.checks, "check_calibrator_values")
    mine = _catalog(150, seed=77)  # content not seen before in this process
    before = mine.copy()
    a = cx.compute_crossings(mine, Ecliptic(), inst, mission_days=DAYS)
    b = cx.compute_crossings(mine, Sinusoidal(5, 1, 0), inst, mission_days=DAYS)
    assert len(checks) == 1 and len(a) and len(b)
    pd.testing.assert_frame_equal(mine, before)  # the caller's frame is not changed
    # an edit in place is new content: checked again (and refused here)
    mine.loc[0, "ra_deg"] = (mine.loc[0, "ra_deg"] + 90.0) % 360.0
    with pytest.raises(InputError, match="row 1, columns elon_deg/elat_deg"):
        cx.compute_crossings(mine, Ecliptic(), inst, mission_days=DAYS)
    assert len(checks) == 2


def test_a_frame_needing_repairs_is_repaired_every_time(cat, inst):
    shouting = cat.assign(**{"class": cat["class"].str.upper()})
    for _ in range(2):
        x = cx.compute_crossings(shouting, Ecliptic(), inst, mission_days=DAYS)
        assert set(x["class"]) <= {"galactic", "extragalactic"}
    assert set(shouting["class"]) == {"GALACTIC", "EXTRAGALACTIC"}


# --------------------------------------------------------------------------------------
# 3. evaluate_strategy and run_sweep accept what plan_weekly accepts
# --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def quick_model(inst, tmp_path_factory):
    return usability.get_or_build(
        inst, usability.quick_settings(), cache_dir=tmp_path_factory.mktemp("usab")
    )


@pytest.fixture
def quick_default_model(monkeypatch, tmp_path):
    """usability.load_model with the quick simulation grid (a model=None default)."""
    return quick_load_model(
        monkeypatch, tmp_path / "cache", lambda instrument, path, cover: (instrument.name, cover)
    )


def _evaluate(catalog, strategy, instrument, model, rhos=(0.0,), reqs=(4.4,)):
    return sweep.evaluate_strategy(
        catalog, strategy, instrument, model, rhos, reqs, mission_days=DAYS
    )


def test_evaluate_strategy_takes_paths_tables_names_and_quantities(
    cat, cat_path, inst, quick_model
):
    ref = _evaluate(cat, Sinusoidal(5, 1, 0), inst, quick_model, (0.5,))
    assert ref["total"].sum() > 0
    for catalog, instrument, rhos in (
        (cat_path, inst, [0.5]),
        (Table.from_pandas(cat), "planck-hfi-857", 0.5),
        (cat, inst, [30] * u.arcmin),
        (cat, inst, 30 * u.arcmin),
    ):
        got = _evaluate(catalog, Sinusoidal(5, 1, 0), instrument, quick_model, rhos)
        pd.testing.assert_frame_equal(got, ref)
    by_name = _evaluate(cat, "ecliptic", inst, quick_model)
    by_object = _evaluate(cat, Ecliptic(), inst, quick_model)
    pd.testing.assert_frame_equal(by_name, by_object)


def test_evaluate_strategy_without_a_model_loads_the_instruments(
    cat, inst, quick_default_model, tmp_path
):
    got = _evaluate(cat, Ecliptic(), inst, None, (0.5,), (4.0,))
    assert quick_default_model == [
        ("planck-hfi-857", {"rho_deg": [0.5], "requirement_arcmin": [4.0]})
    ]
    model = usability.load_model(inst, rho_deg=[0.5], requirement_arcmin=[4.0])
    pd.testing.assert_frame_equal(got, _evaluate(cat, Ecliptic(), inst, model, (0.5,), (4.0,)))


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"instrument": None}, r"^instrument: got None"),
        ({"instrument": 857}, r"^instrument: got 857"),
        ({"model": 5}, r"^model: got 5 \(int\); expected a UsabilityModel"),
        ({"catalog": 5}, r"^catalog: got int"),
        ({"catalog": "/nonexistent/cat.parquet"}, r"catalogue not found"),
        ({"rhos": []}, r"^rho_deg_list: no roll angle given"),
        ({"rhos": [95.0]}, r"^rho_deg_list: got 95.0"),
        ({"rhos": "0,1"}, r"^rho_deg_list: got '0,1'"),
        ({"rhos": [1] * u.s}, r"^rho_deg_list: got .*convertible to deg"),
        ({"reqs": [-1.0]}, r"^requirement_list: got -1.0"),
        ({"strategy": "nope"}, r"strategy 'nope' unknown"),
    ],
)
def test_evaluate_strategy_refuses_bad_input_naming_it(cat, inst, change, message):
    kw = {"catalog": cat, "strategy": Ecliptic(), "instrument": inst, "model": half}
    kw.update(change)
    with pytest.raises(InputError, match=message):
        _evaluate(
            kw["catalog"],
            kw["strategy"],
            kw["instrument"],
            kw["model"],
            kw.get("rhos", (0.0,)),
            kw.get("reqs", (4.4,)),
        )


def _sweep(tmp_path, catalog, strategies, instrument, model, **kw):
    kw.setdefault("rho_deg_list", [0.0])
    kw.setdefault("requirement_list", [4.4])
    kw.setdefault("mission_days", DAYS)
    return sweep.run_sweep(
        catalog,
        strategies,
        instrument,
        model,
        out_dir=tmp_path / "out",
        scheduler="synchronous",
        report=False,
        **kw,
    )


def test_run_sweep_takes_one_strategy_a_name_and_a_preset(cat, inst, quick_model, tmp_path):
    one = Sinusoidal(5, 1, 0)
    ref = _sweep(tmp_path / "a", cat, [one], inst, quick_model)
    got = _sweep(tmp_path / "b", cat, one, "planck-hfi-857", quick_model)
    pd.testing.assert_frame_equal(got.table, ref.table)
    named = _sweep(tmp_path / "c", Table.from_pandas(cat), "ecliptic", inst, quick_model)
    assert list(named.table["strategy"]) == ["ecliptic"]
    listed = _sweep(tmp_path / "d", cat, ["ecliptic", one], inst, quick_model)
    assert len(listed.table) == 2


def test_run_sweep_without_a_model_loads_the_instruments(cat, inst, quick_default_model, tmp_path):
    res = _sweep(tmp_path, cat, "ecliptic", inst, None, rho_deg_list=[0.0, 0.5])
    assert quick_default_model == [
        ("planck-hfi-857", {"rho_deg": [0.0, 0.5], "requirement_arcmin": [4.4]})
    ]
    assert len(res.table) == 2 and res.summary["usability_settings_hash"]


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"rho_deg_list": []}, r"^rho_deg_list: no roll angle given"),
        ({"rho_deg_list": [np.nan]}, r"^rho_deg_list: got nan"),
        ({"requirement_list": []}, r"^requirement_list: no requirement given"),
        ({"requirement_list": [-1]}, r"^requirement_list: got -1; expected a number in \(0"),
        ({"strategies": 5}, r"^strategies: got 5 \(int\); expected a list of strategies"),
        ({"instrument": None}, r"^instrument: got None"),
        ({"model": "/nonexistent/model.npz"}, r"model file not found"),
        ({"n_workers": 0}, r"^n_workers: got 0"),
        ({"mission_days": [30]}, r"^mission_days: got \[30\]"),
    ],
)
def test_run_sweep_refuses_bad_input_naming_the_python_parameter(cat, inst, tmp_path, kw, message):
    args = {"catalog": cat, "strategies": [Ecliptic()], "instrument": inst, "model": half}
    for k in list(args):
        if k in kw:
            args[k] = kw.pop(k)
    with pytest.raises(InputError, match=message) as err:
        _sweep(tmp_path, *args.values(), **kw)
    assert "--" not in str(err.value)  # no CLI flag named from Python


def test_run_sweep_tells_scripts_to_guard_the_cluster():
    doc = sweep.run_sweep.__doc__
    assert 'if __name__ == "__main__":' in doc and "LocalCluster" in doc


def test_catalogues_with_nullable_columns_are_planned(cat, inst, tmp_path):
    # pandas' nullable arrays (convert_dtypes, a masked integer column of a FITS table)
    # have __arrow_array__ but are not Arrow-backed: the content digest crashed on them
    from astropy.table import MaskedColumn

    base = cx.compute_crossings(cat, Ecliptic(), inst, mission_days=30.0)
    nullable = cat.convert_dtypes().assign(flag=pd.array([1, None] * (len(cat) // 2), "Int64"))
    assert len(cx.compute_crossings(nullable, Ecliptic(), inst, mission_days=30.0)) == len(base)
    table = Table.from_pandas(cat)
    table["flag"] = MaskedColumn(np.arange(len(cat)), mask=np.arange(len(cat)) % 2 == 0)
    assert len(cx.compute_crossings(table, Ecliptic(), inst, mission_days=30.0)) == len(base)
    path = tmp_path / "nullable.parquet"
    nullable.to_parquet(path)
    assert len(av.load_catalog(path)) == len(cat)


def test_an_integer_beyond_the_float_range_is_an_input_error():
    with pytest.raises(InputError, match="rho_deg: got a 401-digit number"):
        params.number(10**400, "rho_deg")
