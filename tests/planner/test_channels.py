"""Plans per channel: the flux column and noise of the instrument's channel, labels."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from catalog.errors import InputError
from planner import availability as av
from planner import channels, sweep
from planner.instrument import Instrument
from planner.scanning import Ecliptic

#: Binned-ring noise of the presets (Jy), as their TOML files state.
NOISE_857 = 0.284
NOISE_545 = 0.251


class IdentityModel:
    """P_use = SNR / 1000 (so every SNR the planner uses is visible in the output)."""

    requirement_arcmin = 4.4
    settings_hash = "identity00000001"

    def __init__(self, instrument):
        self.instrument_hash = instrument.hash()
        self.instrument_name = instrument.name
        self.seen = []

    def __call__(self, snr, psi_deg, rho_deg, *, requirement_arcmin=None, step_arcmin=None):
        self.seen.append(np.asarray(snr, float).copy())
        return np.broadcast_to(np.asarray(snr, float) / 1000.0, np.shape(snr))


def sky(n=600, seed=4):
    """Fluxes drawn independently per channel, so a plan on the wrong column shows."""
    from tests.fakes import sky_columns

    rng = np.random.default_rng(seed)
    lon = rng.uniform(0, 360, n)
    lat = np.degrees(np.arcsin(rng.uniform(-1, 1, n)))
    df = pd.DataFrame(
        {
            "name": [f"src{i:04d}" for i in range(n)],
            "class": np.where(rng.random(n) < 0.5, "galactic", "extragalactic"),
            **sky_columns(lon, lat),
            "s857_jy": rng.uniform(1, 80, n),
            "s545_jy": rng.uniform(0.5, 30, n),
        }
    )
    df.attrs["sky"] = "synthetic"
    return df


def test_same_sky_planned_on_857_and_545_uses_each_channel_column():
    cat = sky()
    i857, i545 = Instrument.load("planck-hfi-857"), Instrument.load("planck-hfi-545")
    r857 = av.plan_weekly(cat, Ecliptic(), i857, IdentityModel(i857))
    r545 = av.plan_weekly(cat, Ecliptic(), i545, IdentityModel(i545))
    for res, col, noise, label in (
        (r857, "s857_jy", NOISE_857, "857 GHz"),
        (r545, "s545_jy", NOISE_545, "545 GHz"),
    ):
        x = res.crossings
        ref = cat[col].to_numpy()[x["source_index"].to_numpy()] / noise
        np.testing.assert_allclose(x["snr"], ref, rtol=1e-12)
        np.testing.assert_allclose(x["p_use"], ref / 1000.0, rtol=1e-12)
        assert res.summary["channel"] == label and res.provenance["channel"] == label
        assert res.provenance["flux_columns"] == [col]
    # the fluxes differ, so the two plans do
    assert r857.summary["total"] != pytest.approx(r545.summary["total"], rel=0.05)


def test_mixed_row_combines_the_channels_as_documented():
    cat = sky(300, seed=5)
    inst = Instrument.load("planck-hfi-857-545")
    res = av.plan_weekly(cat, Ecliptic(), inst, IdentityModel(inst))
    x = res.crossings
    k = x["source_index"].to_numpy()
    snr_a = cat["s857_jy"].to_numpy()[k] / NOISE_857
    snr_b = cat["s545_jy"].to_numpy()[k] / NOISE_545
    # four detectors in each channel: 1/SNR^2 = mean over the 8 detectors of 1/SNR_j^2
    ref = np.sqrt(8.0 / (4.0 / snr_a**2 + 4.0 / snr_b**2))
    np.testing.assert_allclose(x["snr"], ref, rtol=1e-12)
    assert (x["snr"] >= np.minimum(snr_a, snr_b) - 1e-9).all()
    assert (x["snr"] <= np.maximum(snr_a, snr_b) + 1e-9).all()
    assert res.summary["channel"] == "857+545 GHz"
    assert res.provenance["flux_columns"] == ["s857_jy", "s545_jy"]


def test_equal_channel_snrs_give_that_snr():
    inst = Instrument.load("planck-hfi-857-545")
    df = pd.DataFrame({"s857_jy": [NOISE_857 * 40], "s545_jy": [NOISE_545 * 40]})
    assert channels.source_snr(df, inst)[0] == pytest.approx(40.0)


def test_catalogue_without_the_channel_column_is_refused(tmp_path):
    f = tmp_path / "only857.parquet"
    sky(20).drop(columns=["s545_jy"]).to_parquet(f)
    inst = Instrument.load("planck-hfi-545")
    with pytest.raises(InputError) as e:
        av.plan_weekly(f, Ecliptic(), inst, IdentityModel(inst))
    msg = str(e.value)
    assert str(f) in msg and "s545_jy" in msg and "planck-hfi-545" in msg and "545 GHz" in msg
    # the 857 GHz plan of the same file is fine
    i857 = Instrument.load("planck-hfi-857")
    assert av.plan_weekly(f, Ecliptic(), i857, IdentityModel(i857)).summary["total"] > 0


def test_snr_min_is_in_the_planned_channel():
    cat = sky(500, seed=6)
    inst = Instrument.load("planck-hfi-545")
    res = av.plan_weekly(cat, Ecliptic(), inst, IdentityModel(inst), snr_min=60.0)
    n_ref = int((cat["s545_jy"] / NOISE_545 >= 60.0).sum())
    assert res.provenance["settings"]["n_sources_used"] == n_ref
    assert (res.crossings["snr"] >= 60.0).all()


def test_no_flux_in_one_channel_drops_the_source_from_a_mixed_plan():
    cat = sky(50, seed=7)
    cat.loc[3, "s545_jy"] = np.nan
    cat.loc[4, "s857_jy"] = -1.0
    inst = Instrument.load("planck-hfi-857-545")
    res = av.plan_weekly(cat, Ecliptic(), inst, IdentityModel(inst))
    assert res.provenance["settings"]["n_dropped_no_flux"] == 2
    assert not set(res.crossings["name"]) & {"src0003", "src0004"}


def test_instrument_channels():
    assert channels.channels_ghz(Instrument.load("planck-hfi-857")) == (857,)
    assert channels.flux_columns(Instrument.load("planck-hfi-545")) == ("s545_jy",)
    assert channels.channel_label(Instrument.load("planck-hfi-857-545")) == "857+545 GHz"


# -- labels on every output ---------------------------------------------------------------
def test_weekly_csv_and_crossings_parquet_carry_sky_and_channel(tmp_path):
    inst = Instrument.load("planck-hfi-545")
    res = av.plan_weekly(sky(200), Ecliptic(), inst, IdentityModel(inst))
    paths = av.write_weekly_outputs(res, tmp_path, report=False)
    w = pd.read_csv(paths["weekly"])  # plain read_csv, no options
    assert (w["sky"] == "synthetic").all() and (w["channel"] == "545 GHz").all()
    np.testing.assert_allclose(w["total"], res.weekly["total"])
    meta = pq.read_schema(paths["crossings"]).metadata
    assert meta[b"pointcal.sky"] == b"synthetic"
    assert meta[b"pointcal.channel"] == b"545 GHz"
    assert b"SYNTHETIC SKY" in meta[b"pointcal.label"]
    assert json.loads(meta[b"pointcal"])["channel"] == "545 GHz"
    x = pd.read_parquet(paths["crossings"])
    assert x.attrs["sky"] == "synthetic" and x.attrs["channel"] == "545 GHz"
    np.testing.assert_allclose(x["snr"], res.crossings["snr"])


def _sweep_outputs(tmp_path):
    inst = Instrument.load("planck-hfi-545")
    return sweep.run_sweep(
        sky(120, seed=8),
        sweep.sinusoidal_grid([0.0, 5.0], [1.0], [0.0]),
        inst,
        IdentityModel(inst),
        rho_deg_list=[0.0],
        requirement_list=[4.4],
        out_dir=tmp_path,
        scheduler="synchronous",
        report=False,
    )


def test_sweep_parquet_files_carry_sky_and_channel(tmp_path):
    res = _sweep_outputs(tmp_path)
    assert res.summary["channel"] == "545 GHz" and res.summary["sky"] == "synthetic"
    for key in ("sweep", "weekly"):
        meta = pq.read_schema(res.paths[key]).metadata
        assert meta[b"pointcal.sky"] == b"synthetic", key
        assert meta[b"pointcal.channel"] == b"545 GHz", key
        df = pd.read_parquet(res.paths[key])
        assert df.attrs == {
            "sky": "synthetic",
            "channel": "545 GHz",
            "label": "SYNTHETIC SKY: not a prediction for the real sky",
        }


def test_polars_sees_the_labels(tmp_path):
    pl = pytest.importorskip("polars", reason="polars is optional (not a dependency)")
    res = _sweep_outputs(tmp_path)
    meta = pl.read_parquet_metadata(res.paths["sweep"])
    assert meta["pointcal.sky"] == "synthetic" and meta["pointcal.channel"] == "545 GHz"


def test_instrument_show_names_the_channel_and_its_columns(capsys):
    from planner.cli import main

    assert main(["instrument", "show", "planck-hfi-857-545", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["channel"] == "857+545 GHz" and doc["flux_columns"] == ["s857_jy", "s545_jy"]
    assert main(["instrument", "list", "--json"]) == 0
    rows = {r["name"]: r["channel"] for r in json.loads(capsys.readouterr().out)}
    assert rows["planck-hfi-545"] == "545 GHz" and rows["planck-hfi-857"] == "857 GHz"


def test_instrument_show_heads_a_two_channel_row_with_both_channels(capsys):
    # the header gave the first channel's frequency and noise alone (857 GHz, 0.284 Jy)
    from planner.cli import main

    inst = Instrument.load("planck-hfi-857-545")
    freqs, noise = inst.freq_ghz_per_detector, inst.noise_jy_per_detector
    n545 = float(noise[np.flatnonzero(freqs == 545.0)[0]])
    assert main(["instrument", "show", "planck-hfi-857-545"]) == 0
    head = capsys.readouterr().out.splitlines()[2]
    assert "freq 857 + 545 GHz" in head
    assert f"noise {inst.noise_jy:g} / {n545:g} Jy/ring (per channel)" in head


def test_sweep_plans_on_the_instruments_channel(tmp_path):
    # the A = 0 row of a sweep is the ecliptic plan of the same instrument: same channel
    res = _sweep_outputs(tmp_path)
    zero = res.table[res.table["amplitude_deg"] == 0.0]
    cat = sky(120, seed=8)
    i545, i857 = Instrument.load("planck-hfi-545"), Instrument.load("planck-hfi-857")
    p545 = av.plan_weekly(cat, Ecliptic(), i545, IdentityModel(i545))
    p857 = av.plan_weekly(cat, Ecliptic(), i857, IdentityModel(i857))
    assert float(zero["total"].iloc[0]) == pytest.approx(p545.summary["total"], rel=1e-12)
    assert p545.summary["total"] != pytest.approx(p857.summary["total"], rel=0.05)
