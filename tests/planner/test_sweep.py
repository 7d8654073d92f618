"""Strategy sweeps: grid, Dask execution, resume, aggregates, errors, CLI."""

from __future__ import annotations

import json
import os
import socket
import time

import numpy as np
import pandas as pd
import pytest

from catalog.errors import InputError, ServiceError, UsageError
from planner import sweep, sweep_dask, sweep_eval
from planner.scanning import Sinusoidal, load_strategy

# ----------------------------------------------------------------------------------------
# Small, analytic stand-ins for the crossing finder and the weekly counter. They are
# top-level functions of an importable module so that Dask worker processes can run them.
# Each source is crossed twice, at times set by its right ascension and the strategy's
# phase; P_use = w(A) * snr/(snr + 10) * requirement/4.4 * (1 - |rho|/10).
# ----------------------------------------------------------------------------------------
CALLS_ENV = "POINTCAL_TEST_SWEEP_CALLS"


def fake_crossings(catalog, strategy, instrument, *, mission_days=365.25, start=None):
    calls = os.environ.get(CALLS_ENV)
    if calls:  # count real computations (one marker file per call; works across processes)
        name = f"{sweep.strategy_key(strategy)}-{time.time_ns()}-{os.getpid()}"
        open(os.path.join(calls, name), "w").close()
    p = strategy.params
    t0 = (catalog["ra_deg"].to_numpy() / 360.0 * mission_days + p["phase_deg"]) % mission_days
    t = np.concatenate([t0, (t0 + mission_days / 2) % mission_days])
    n = len(catalog)
    return pd.DataFrame(
        {
            "class": np.tile(catalog["class"].to_numpy(), 2),
            "time_days": t,
            "week": np.minimum((t // 7).astype(int), sweep.n_weeks_for(mission_days) - 1),
            "snr_857": np.tile(catalog["snr_857"].to_numpy(), 2),
            "weight": np.full(2 * n, 1.0 + p["amplitude_deg"] / 20.0 + p["periods"] / 100.0),
        }
    )


def fake_p_use(snr, weight, rho_deg, requirement_arcmin):
    return weight * snr / (snr + 10.0) * requirement_arcmin / 4.4 * (1 - abs(rho_deg) / 10.0)


def fake_weekly(
    crossings, model, *, rho_deg, requirement_arcmin=None, n_weeks, mission_days=365.25
):
    c = crossings.copy()
    c["p_use"] = fake_p_use(c["snr_857"], c["weight"], rho_deg, requirement_arcmin)
    weeks = np.arange(n_weeks)
    out = pd.DataFrame({"week": weeks, "start_day": 7.0 * weeks})
    out["complete"] = mission_days - 7.0 * weeks >= 7.0
    for cls in ("galactic", "extragalactic"):
        sub = c[c["class"] == cls]
        out[cls] = np.bincount(sub["week"], weights=sub["p_use"], minlength=n_weeks)
    out["total"] = out["galactic"] + out["extragalactic"]
    return out, c


class FakeInstrument:
    name = "fake-857"

    def hash(self):
        return "0123456789abcdef"


class FakeModel:
    settings_hash = "feedfacecafebeef"


def tiny_catalog(n=40, seed=1):
    rng = np.random.default_rng(seed)
    df = pd.DataFrame(
        {
            "name": [f"S{i:03d}" for i in range(n)],
            "ra_deg": rng.uniform(0, 360, n),
            "dec_deg": rng.uniform(-60, 60, n),
            "class": np.where(rng.uniform(size=n) < 0.5, "galactic", "extragalactic"),
            "snr_857": rng.uniform(1, 200, n),
        }
    )
    df.attrs["sky"] = "synthetic"
    return df


RHOS = [-1.0, 0.0, 2.0]
REQS = [4.4, 3.0]


def grid():
    return sweep.sinusoidal_grid([2.5, 5.0], [1.0, 2.0], [0.0, 90.0])


def run(tmp_path, **kw):
    kw.setdefault("scheduler", "synchronous")
    return sweep.run_sweep(
        tiny_catalog(),
        kw.pop("strategies", grid()),
        FakeInstrument(),
        kw.pop("model", FakeModel()),
        rho_deg_list=RHOS,
        requirement_list=REQS,
        out_dir=tmp_path / "out",
        crossings_fn=fake_crossings,
        weekly_fn=fake_weekly,
        **kw,
    )


# ----------------------------------------------------------------------------------------
def test_grid_dedupes_phase_and_refuses_large_amplitude():
    g = sweep.sinusoidal_grid([0, 2.5], [1, 2], [0, 180, 360])
    assert len(g) == 2 * 2 * 2  # 360 == 0
    assert {s.params["phase_deg"] for s in g} == {0.0, 180.0}
    with pytest.raises(InputError, match="solar-panel"):
        sweep.sinusoidal_grid([0, 12], [1], [0])
    assert len(sweep.sinusoidal_grid([12], [1], [0], force=True)) == 1


def test_keys_unique_and_file_safe():
    keys = [sweep.strategy_key(s) for s in sweep.sinusoidal_grid([0, 2.5], [1, 4], [0, 30])]
    assert len(set(keys)) == len(keys)
    assert all(k.replace("_", "").replace("-", "").replace(".", "").isalnum() for k in keys)


def test_keys_tell_close_values_apart_and_stay_short_where_exact():
    # six digits made phase 123.4561 and 123.4564 one key: --resume reused one for the other
    keys = [
        sweep.strategy_key(s)
        for s in sweep.sinusoidal_grid([5.0], [1.0], [123.4561, 123.4564, 10000000, 10000040])
    ]
    assert len(set(keys)) == 4
    for k, p in zip(keys, [123.4561, 123.4564, 10000000, 10000040], strict=True):
        assert float(k.rsplit("phase_deg-", 1)[1]) == p  # the key holds the value itself
    assert sweep.strategy_key(Sinusoidal(2.5, 1.0, 30.0)).endswith("periods-1__phase_deg-30")


def test_a_python_strategys_code_is_part_of_its_key(tmp_path):
    code = "import numpy as np\nclass W:\n    def __init__(self, a_deg=2.0):\n"
    code += "        self.a = a_deg\n    def spin_axis(self, t):\n"
    code += "        t = np.asarray(t, float)\n        lon = 0.0172 * t\n"
    code += "        return np.stack([np.cos(lon), np.sin(lon), 0 * t], -1)\n"
    f = tmp_path / "w.py"
    f.write_text(code)
    before = sweep.strategy_key(load_strategy(f"{f}:W"))
    f.write_text(code + "# edited: another trajectory\n")
    after = sweep.strategy_key(load_strategy(f"{f}:W"))
    assert before != after and before.startswith("W__") and "__code-" in before
    (tmp_path / "alt").mkdir()
    (tmp_path / "alt" / "w.py").write_text(code)  # the same code elsewhere: the same key
    assert sweep.strategy_key(load_strategy(f"{tmp_path / 'alt' / 'w.py'}:W")) == before


def test_rows_match_independent_computation(tmp_path):
    res = run(tmp_path)
    t = res.table
    assert len(t) == 8 * len(RHOS) * len(REQS)
    cat = tiny_catalog()
    # independent check of one row straight from the analytic stand-in
    s = Sinusoidal(5.0, 2.0, 90.0)
    cr = fake_crossings(cat, s, None)
    w, _ = fake_weekly(cr, None, rho_deg=2.0, requirement_arcmin=3.0, n_weeks=53)
    row = t[
        (t.amplitude_deg == 5.0)
        & (t.periods == 2.0)
        & (t.phase_deg == 90.0)
        & (t.rho_deg == 2.0)
        & (t.requirement_arcmin == 3.0)
    ]
    assert len(row) == 1
    r = row.iloc[0]
    assert r["total"] == pytest.approx(w["total"].sum())
    # weekly statistics over the 52 complete weeks (the 1.25-day week 52 is left out)
    full = w["total"].to_numpy()[:52]
    assert r["weekly_min"] == pytest.approx(full.min())
    assert r["weekly_max"] == pytest.approx(full.max())
    assert r["weekly_mean"] == pytest.approx(full.mean())
    assert r["galactic_total"] == pytest.approx(w["galactic"].sum())
    assert r["galactic_weekly_min"] == pytest.approx(w["galactic"].to_numpy()[:52].min())
    assert r["weeks_below_one"] == int((full < 1).sum())
    # total over the mission = sum over every crossing of P_use (nothing lost in weeks)
    pu = fake_p_use(cr["snr_857"], cr["weight"], 2.0, 3.0).sum()
    assert r["total"] == pytest.approx(pu)
    for p in ("sweep", "weekly", "json", "report"):
        assert res.paths[p].exists()


def test_json_aggregate_vs_pandas_groupby(tmp_path):
    res = run(tmp_path)
    table = pd.read_parquet(tmp_path / "out" / "sweep.parquet")
    doc = json.loads((tmp_path / "out" / "sweep.json").read_text())
    g = table.groupby(["rho_deg", "requirement_arcmin"])
    ref = g.agg(
        mn_min=("weekly_min", "min"),
        mn_max=("weekly_min", "max"),
        mn_mean=("weekly_min", "mean"),
        av_min=("weekly_mean", "min"),
        av_max=("weekly_mean", "max"),
        av_mean=("weekly_mean", "mean"),
    )
    ents = doc["by_rho_requirement"]
    assert len(ents) == len(RHOS) * len(REQS)
    for e in ents:
        r = ref.loc[(e["rho_deg"], e["requirement_arcmin"])]
        assert e["weekly_min"]["min"] == pytest.approx(r.mn_min)
        assert e["weekly_min"]["max"] == pytest.approx(r.mn_max)
        assert e["weekly_min"]["mean"] == pytest.approx(r.mn_mean)
        assert e["weekly_mean"]["min"] == pytest.approx(r.av_min)
        assert e["weekly_mean"]["max"] == pytest.approx(r.av_max)
        assert e["weekly_mean"]["mean"] == pytest.approx(r.av_mean)
        assert e["best"]["weekly_min"] == pytest.approx(r.mn_max)
        assert e["worst"]["weekly_min"] == pytest.approx(r.mn_min)
    # the weekly table re-aggregates to the rows (independent groupby)
    wk = pd.read_parquet(tmp_path / "out" / "sweep_weekly.parquet")
    tot = wk.groupby(["strategy_key", "rho_deg", "requirement_arcmin"])["total"].sum()
    merged = table.set_index(["strategy_key", "rho_deg", "requirement_arcmin"])["total"]
    np.testing.assert_allclose(merged.sort_index().to_numpy(), tot.sort_index().to_numpy())
    assert doc["sky"] == "synthetic" and doc["n_strategies"] == 8
    assert res.summary["by_rho_requirement"] == ents


def test_aggregate_counts_the_ecliptic_of_many_a0_grid_points_once(tmp_path):
    # A = 0 at 2 periods x 3 phases is one strategy (the ecliptic) under six labels
    strategies = sweep.sinusoidal_grid([0.0, 5.0], [1.0, 2.0], [0.0, 90.0, 180.0])
    run(tmp_path, strategies=strategies)
    table = pd.read_parquet(tmp_path / "out" / "sweep.parquet")
    doc = json.loads((tmp_path / "out" / "sweep.json").read_text())
    for e in doc["by_rho_requirement"]:
        sl = table[
            (table.rho_deg == e["rho_deg"]) & (table.requirement_arcmin == e["requirement_arcmin"])
        ]
        a0 = sl[sl.amplitude_deg == 0.0]
        assert len(a0) == 6 and a0["weekly_min"].nunique() == 1  # the same numbers
        distinct = pd.concat([a0.iloc[:1], sl[sl.amplitude_deg != 0.0]])
        assert e["n_strategies"] == len(distinct) == 7
        assert e["weekly_min"]["mean"] == pytest.approx(distinct["weekly_min"].mean())
        assert e["weekly_mean"]["mean"] == pytest.approx(distinct["weekly_mean"].mean())


def test_resume_skips_finished_parts(tmp_path, monkeypatch):
    calls = tmp_path / "calls"
    calls.mkdir()
    monkeypatch.setenv(CALLS_ENV, str(calls))
    strategies = grid()
    # "interrupted" run: only the first three strategies finished
    first = run(tmp_path, strategies=strategies[:3], report=False)
    assert first.n_computed == 3 and len(list(calls.iterdir())) == 3
    parts = tmp_path / "out" / "parts"
    mtimes = {p.name: p.stat().st_mtime_ns for p in parts.glob("*.parquet")}
    assert len(mtimes) == 3
    res = run(tmp_path, strategies=strategies, resume=True)
    assert res.n_reused == 3 and res.n_computed == 5
    assert len(list(calls.iterdir())) == 3 + 5  # the finished ones were not recomputed
    for name, m in mtimes.items():
        assert (parts / name).stat().st_mtime_ns == m
    assert len(list(parts.glob("*.parquet"))) == 8
    assert res.summary["strategies_per_s"] > 0
    # resuming a finished sweep computes nothing: no rate, rather than 0 strategies/s
    again = run(tmp_path, strategies=strategies, resume=True, report=False)
    assert again.n_computed == 0 and again.summary["strategies_per_s"] is None
    # same numbers as a sweep computed in one go
    fresh = run(tmp_path / "fresh", strategies=strategies)
    key = ["strategy_key", "rho_deg", "requirement_arcmin"]
    a = res.table.sort_values(key).reset_index(drop=True)
    b = fresh.table.sort_values(key).reset_index(drop=True)
    pd.testing.assert_frame_equal(a, b)


def test_resume_recomputes_a_truncated_part(tmp_path, monkeypatch):
    calls = tmp_path / "calls"
    calls.mkdir()
    monkeypatch.setenv(CALLS_ENV, str(calls))
    strategies = grid()[:3]
    first = run(tmp_path, strategies=strategies, report=False)
    parts = sorted((tmp_path / "out" / "parts").glob("*.parquet"))
    # a run killed while a part was being copied in: half a parquet file, no footer
    data = parts[1].read_bytes()
    parts[1].write_bytes(data[: len(data) // 2])
    res = run(tmp_path, strategies=strategies, resume=True, report=False)
    assert res.n_reused == 2 and res.n_computed == 1
    assert len(list(calls.iterdir())) == 3 + 1  # only the damaged one again
    pd.testing.assert_frame_equal(
        res.table.sort_values(list(res.table.columns)).reset_index(drop=True),
        first.table.sort_values(list(first.table.columns)).reset_index(drop=True),
    )


def test_resume_refuses_other_inputs(tmp_path):
    run(tmp_path, strategies=grid()[:2], report=False)
    with pytest.raises(InputError, match="--resume.*other inputs.*rho_deg"):
        sweep.run_sweep(
            tiny_catalog(),
            grid(),
            FakeInstrument(),
            FakeModel(),
            rho_deg_list=[0.0],
            requirement_list=REQS,
            out_dir=tmp_path / "out",
            resume=True,
            scheduler="synchronous",
            crossings_fn=fake_crossings,
            weekly_fn=fake_weekly,
        )


def test_resume_refuses_a_model_of_other_code(tmp_path):
    # the same settings hash, simulated by another version of the code: other inputs
    run(tmp_path, strategies=grid()[:2], report=False)

    class RebuiltModel(FakeModel):
        code_version = "pointcal 9.9, simulation 99"

    with pytest.raises(InputError, match="--resume.*other inputs.*usability_code_version"):
        run(tmp_path, model=RebuiltModel(), resume=True, report=False)
    # and sweep.json says which code simulated the model swept with
    run(tmp_path / "b", model=RebuiltModel(), report=False)
    doc = json.loads((tmp_path / "b" / "out" / "sweep.json").read_text())
    assert doc["usability_code_version"] == RebuiltModel.code_version


def test_resume_refuses_parts_of_other_crossing_code(tmp_path, monkeypatch):
    # parts made before a change to the passages found (CROSSINGS_VERSION) are not reused
    from planner import crossings

    run(tmp_path, strategies=grid()[:2], report=False)
    monkeypatch.setattr(crossings, "CROSSINGS_VERSION", crossings.CROSSINGS_VERSION + 1)
    with pytest.raises(InputError, match="--resume.*other inputs.*crossings_code_version"):
        run(tmp_path, resume=True, report=False)


def test_without_resume_old_parts_are_replaced(tmp_path, monkeypatch):
    calls = tmp_path / "calls"
    calls.mkdir()
    monkeypatch.setenv(CALLS_ENV, str(calls))
    run(tmp_path, strategies=grid()[:2], report=False)
    res = run(tmp_path, strategies=grid()[:2], report=False)
    assert res.n_computed == 2 and len(list(calls.iterdir())) == 4


def test_bad_lists(tmp_path):
    with pytest.raises(InputError, match="^requirement_list: got -1.0"):
        sweep.run_sweep(
            tiny_catalog(),
            grid(),
            FakeInstrument(),
            FakeModel(),
            rho_deg_list=[0.0],
            requirement_list=[-1.0],
            out_dir=tmp_path,
            scheduler="synchronous",
        )
    with pytest.raises(InputError, match="duplicated strategy"):
        sweep.run_sweep(
            tiny_catalog(),
            grid() + grid()[:1],
            FakeInstrument(),
            FakeModel(),
            rho_deg_list=[0.0],
            requirement_list=[4.4],
            out_dir=tmp_path,
            scheduler="synchronous",
        )


def _free_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_unreachable_scheduler_is_a_service_error(tmp_path):
    addr = f"tcp://127.0.0.1:{_free_port()}"
    t0 = time.perf_counter()
    with pytest.raises(ServiceError, match="unreachable"):
        run(tmp_path, scheduler=addr)
    assert time.perf_counter() - t0 < 30  # a few seconds, not the default minutes
    assert not (tmp_path / "out" / "sweep.parquet").exists()


def test_silent_scheduler_times_out_as_a_service_error(tmp_path, monkeypatch):
    # Something listens but never speaks the Dask protocol: the socket probe passes and
    # distributed's own connect timeout (shortened here) must become a ServiceError.
    monkeypatch.setattr(sweep_dask, "CONNECT_TIMEOUT_S", 0.5)
    with socket.socket() as srv:
        srv.bind(("127.0.0.1", 0))
        srv.listen(8)
        addr = f"tcp://127.0.0.1:{srv.getsockname()[1]}"
        t0 = time.perf_counter()
        with pytest.raises(ServiceError, match="unreachable"):
            run(tmp_path, scheduler=addr)
        assert time.perf_counter() - t0 < 20
    assert not (tmp_path / "out" / "sweep.parquet").exists()


@pytest.mark.parametrize(
    ("addr", "needle"),
    [
        ("tls://127.0.0.1:8786", "tls:// protocol needs security settings"),
        ("tcp://127.0.0.1:99999", "port 99999 out of range"),
    ],
)
def test_scheduler_addresses_the_option_cannot_use_are_usage_errors(addr, needle):
    # tls:// crashed inside distributed (TypeError, exit 1); a port above 65535 was exit 4
    with pytest.raises(UsageError, match=needle):
        sweep_dask.connect(addr)


def test_a_scheduler_without_workers_is_a_service_error(tmp_path):
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=0, processes=False, protocol="tcp", dashboard_address=None
    ) as cluster:
        with pytest.raises(ServiceError, match=r"failed during the sweep .*--resume"):
            run(tmp_path, scheduler=cluster.scheduler_address)


def test_cluster_failures_are_told_from_failures_of_the_code():
    from distributed.client import FutureCancelledError
    from distributed.scheduler import KilledWorker

    assert sweep_dask._is_cluster_failure(FutureCancelledError("k", "already forgotten"))
    assert sweep_dask._is_cluster_failure(KilledWorker("task", "worker", 3))
    assert not sweep_dask._is_cluster_failure(ValueError("a bug in the sweep"))
    assert not sweep_dask._is_cluster_failure(InputError("bad input"))


def test_a_terminated_sweep_exits_143_not_130(capsys):
    from planner.cli import root
    from planner.cli.sweep_cmd import SweepInterrupted

    root._TERMINATED["on"] = True
    try:
        assert root._fail(SweepInterrupted("sweep interrupted: 3 finished")) == 143
    finally:
        root._TERMINATED["on"] = False
    assert root._fail(SweepInterrupted("sweep interrupted: 3 finished")) == 130
    assert "3 finished" in capsys.readouterr().err


def test_local_cluster_two_workers(tmp_path, monkeypatch):
    calls = tmp_path / "calls"
    calls.mkdir()
    monkeypatch.setenv(CALLS_ENV, str(calls))
    progress = []
    res = run(
        tmp_path,
        scheduler=None,
        n_workers=2,
        progress=lambda done, total: progress.append((done, total)),
    )
    assert res.n_computed == 8
    assert 0 < res.summary["compute_s"] <= res.summary["elapsed_s"]
    # the rate is given to 2 decimals (0.35 for 0.345 on a loaded machine)
    assert res.summary["strategies_per_s"] == pytest.approx(
        8 / res.summary["compute_s"], rel=0.01, abs=0.005
    )
    assert progress[-1] == (8, 8) and [d for d, _ in progress] == list(range(1, 9))
    # one crossing computation per strategy (not per rho x requirement)
    assert len(list(calls.iterdir())) == 8
    ref = run(tmp_path / "sync", scheduler="synchronous")
    key = ["strategy_key", "rho_deg", "requirement_arcmin"]
    pd.testing.assert_frame_equal(
        res.table.sort_values(key).reset_index(drop=True),
        ref.table.sort_values(key).reset_index(drop=True),
    )


def test_batches_of_strategies_one_part_each_and_resume(tmp_path, monkeypatch):
    # one worker, 8 strategies: batches of 2 (4 tasks per worker), one part file per batch
    calls = tmp_path / "calls"
    calls.mkdir()
    monkeypatch.setenv(CALLS_ENV, str(calls))
    assert sweep.batch_size(8, 1) == 2
    progress = []
    res = run(
        tmp_path,
        scheduler=None,
        n_workers=1,
        report=False,
        progress=lambda d, t: progress.append(d),
    )
    parts = sorted((tmp_path / "out" / "parts").glob("*.parquet"))
    assert len(parts) == 4 and all("__and-1-more" in p.name for p in parts)
    assert sweep.finished_strategies(tmp_path / "out" / "parts") == 8
    assert progress == list(range(1, 9))
    ref = run(tmp_path / "sync", scheduler="synchronous", report=False)
    key = ["strategy_key", "rho_deg", "requirement_arcmin"]
    pd.testing.assert_frame_equal(
        res.table.sort_values(key).reset_index(drop=True),
        ref.table.sort_values(key).reset_index(drop=True),
    )
    # a resume reads every strategy back from the batch parts and computes nothing
    again = run(tmp_path, scheduler="synchronous", resume=True, report=False)
    assert again.n_reused == 8 and again.n_computed == 0
    assert len(list(calls.iterdir())) == 8 + 8  # the two fresh sweeps only
    pd.testing.assert_frame_equal(again.table, res.table)
    pd.testing.assert_frame_equal(again.weekly, res.weekly)


@pytest.mark.parametrize("n,workers", [(1000, 2), (1000, 1), (100, 2), (8, 1), (8, 2), (7, 3)])
def test_batch_sizes_cover_every_strategy_and_shrink_at_the_end(n, workers):
    from planner.sweep_dask import batch_size, batch_sizes

    sizes = batch_sizes(n, workers)
    full = batch_size(n, workers)
    assert sum(sizes) == n and min(sizes) >= 1 and max(sizes) <= full
    assert sizes == sorted(sizes, reverse=True)  # the big batches first
    # a batch is never more than the strategies left over the workers (except the floor
    # of a quarter batch), so no worker starts a full batch while the other runs dry
    left = n
    for k in sizes:
        assert k <= max(full // 4, 1, -(-left // workers))
        left -= k
    if workers == 1:  # one worker: plain batches
        assert sizes == [full] * (n // full) + ([n % full] if n % full else [])


# ----------------------------------------------------------------------------------------
# With the real crossing finder and weekly counter (helper G's modules).
# ----------------------------------------------------------------------------------------
class AnalyticModel:
    """A smooth stand-in usability model: P_use rises with SNR, falls with |rho| and step."""

    settings_hash = "analytic-model"
    requirement_arcmin = 4.4

    def __call__(self, snr, psi_deg, rho_deg, *, requirement_arcmin=None, step_arcmin=None):
        req = 4.4 if requirement_arcmin is None else requirement_arcmin
        step = 2.5 if step_arcmin is None else np.asarray(step_arcmin)
        snr = np.asarray(snr, float)
        return np.clip(
            snr
            / (snr + 30.0)
            * (req / 4.4)
            * np.exp(-np.abs(rho_deg) / 4.0)
            * np.minimum(1.0, 2.5 / np.maximum(step, 1e-9))
            * (0.5 + 0.5 * np.sin(np.radians(psi_deg))),
            0.0,
            1.0,
        )


def small_real_catalog(n=300, seed=3):
    rng = np.random.default_rng(seed)
    df = pd.DataFrame(
        {
            "name": [f"{i:05d}+0000" for i in range(n)],
            "ra_deg": rng.uniform(0, 360, n),
            "dec_deg": np.degrees(np.arcsin(rng.uniform(-1, 1, n))),
            "class": np.where(rng.uniform(size=n) < 0.6, "galactic", "extragalactic"),
            "s857_jy": rng.uniform(1.0, 60.0, n),
        }
    )
    df.loc[5, "s857_jy"] = np.nan  # no prediction: dropped, as plan_weekly does
    df.attrs["sky"] = "synthetic"
    return df


def test_amplitude_zero_matches_the_weekly_plan(tmp_path):
    from planner.availability import plan_weekly
    from planner.instrument import Instrument
    from planner.scanning import Ecliptic

    inst = Instrument.load("planck-hfi-857")
    model = AnalyticModel()
    cat = small_real_catalog()
    res = sweep.run_sweep(
        cat,
        [Sinusoidal(0.0, 1.0, 0.0), Sinusoidal(5.0, 2.0, 30.0)],
        inst,
        model,
        rho_deg_list=[0.0, 1.0],
        requirement_list=[4.4, 3.0],
        out_dir=tmp_path,
        scheduler="synchronous",
        mission_days=60.0,
    )
    for rho, req in ((0.0, 4.4), (1.0, 3.0)):
        plan = plan_weekly(
            cat, Ecliptic(), inst, model, rho_deg=rho, requirement_arcmin=req, mission_days=60.0
        ).summary
        t = res.table
        row = t[(t.amplitude_deg == 0.0) & (t.rho_deg == rho) & (t.requirement_arcmin == req)]
        r = row.iloc[0]
        for k in ("total", "weekly_min", "weekly_max", "weekly_mean"):
            assert r[k] == pytest.approx(plan[k], rel=1e-12, abs=1e-12), k
        assert r["weeks_below_one"] == plan["weeks_below_one"]
        assert r["galactic_total"] == pytest.approx(plan["galactic"]["total"])
        assert r["extragalactic_weekly_min"] == pytest.approx(plan["extragalactic"]["weekly_min"])
        assert plan["total"] > 0
    # the copy-free weekly sums equal planner.availability.weekly_from_crossings
    from planner.availability import weekly_from_crossings

    slow = sweep.run_sweep(
        cat,
        [Sinusoidal(5.0, 2.0, 30.0)],
        inst,
        model,
        rho_deg_list=[1.0],
        requirement_list=[3.0],
        out_dir=tmp_path / "slow",
        scheduler="synchronous",
        mission_days=60.0,
        weekly_fn=weekly_from_crossings,
        report=False,
    )
    fast = res.weekly[
        (res.weekly.amplitude_deg == 5.0)
        & (res.weekly.rho_deg == 1.0)
        & (res.weekly.requirement_arcmin == 3.0)
    ]
    for c in ("galactic", "extragalactic", "total", "complete"):
        np.testing.assert_allclose(
            fast[c].to_numpy(float), slow.weekly[c].to_numpy(float), rtol=1e-12, atol=1e-12
        )
    # the 5-degree strategy is a different plan (the sweep does not reuse crossings)
    t = res.table[(res.table.rho_deg == 0.0) & (res.table.requirement_arcmin == 4.4)]
    assert t.total.nunique() == 2


def test_amplitude_zero_aliases_computed_once(tmp_path, monkeypatch):
    calls = tmp_path / "calls"
    calls.mkdir()
    monkeypatch.setenv(CALLS_ENV, str(calls))
    strategies = sweep.sinusoidal_grid([0.0, 5.0], [1.0, 2.0], [0.0, 90.0])
    res = run(tmp_path, strategies=strategies, report=False)
    assert len(list(calls.iterdir())) == 1 + 4  # one A=0 computation, four A=5
    assert res.n_computed == 8 and res.summary["n_crossing_computations"] == 5
    # the rate counts the five computations, not the eight rows they fill
    assert res.summary["strategies_per_s"] == pytest.approx(
        5 / res.summary["compute_s"], rel=0.01, abs=0.005
    )
    t = res.table
    a0 = t[t.amplitude_deg == 0.0]
    assert len(a0) == 4 * len(RHOS) * len(REQS) and a0.strategy_key.nunique() == 4
    # every alias row carries its own (n, phi) label and the A=0 numbers
    ref = fake_weekly(
        fake_crossings(tiny_catalog(), Sinusoidal(0.0, 1.0, 0.0), None),
        None,
        rho_deg=0.0,
        requirement_arcmin=4.4,
        n_weeks=53,
    )[0]["total"].sum()
    sel = a0[(a0.rho_deg == 0.0) & (a0.requirement_arcmin == 4.4)]
    assert sorted(zip(sel.periods, sel.phase_deg, strict=True)) == [
        (1, 0),
        (1, 90),
        (2, 0),
        (2, 90),
    ]
    np.testing.assert_allclose(sel.total, ref)


# ----------------------------------------------------------------------------------------
# CLI errors (each must be one clear line, before any heavy work)
# ----------------------------------------------------------------------------------------
def cli(args, capsys):
    from planner.cli import main

    rc = main(args)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def test_cli_refuses_large_amplitude_before_anything(tmp_path, capsys):
    rc, out, err = cli(
        [
            "plan",
            "sweep",
            "--catalog",
            str(tmp_path / "missing.parquet"),
            "--amplitude-deg",
            "0:15:5",
            "--out",
            str(tmp_path / "o"),
        ],
        capsys,
    )
    assert rc != 0 and "solar-panel" in err and "--force" in err
    assert "Traceback" not in err and not (tmp_path / "o").exists()


def test_cli_bad_list_and_strategy(tmp_path, capsys):
    rc, _, err = cli(["plan", "sweep", "--rho", "0,abc", "--out", str(tmp_path)], capsys)
    assert rc != 0 and "--rho" in err and "'abc'" in err
    rc, _, err = cli(["plan", "sweep", "--strategy", "ecliptic", "--out", str(tmp_path)], capsys)
    assert rc != 0 and "--strategy" in err and "sinusoidal" in err


def test_cli_missing_catalogue(tmp_path, capsys):
    rc, _, err = cli(
        [
            "plan",
            "sweep",
            "--catalog",
            str(tmp_path / "nope.parquet"),
            "--amplitude-deg",
            "0",
            "--periods",
            "1",
            "--phase-deg",
            "0",
            "--out",
            str(tmp_path / "o"),
        ],
        capsys,
    )
    assert rc != 0 and "nope.parquet" in err and "not found" in err


def test_cli_unreachable_scheduler(tmp_path, capsys):
    addr = f"tcp://127.0.0.1:{_free_port()}"
    t0 = time.perf_counter()
    rc, out, err = cli(
        [
            "plan",
            "sweep",
            "--scheduler",
            addr,
            "--amplitude-deg",
            "0",
            "--periods",
            "1",
            "--phase-deg",
            "0",
            "--out",
            str(tmp_path),
        ],
        capsys,
    )
    assert rc == 3 and "unreachable" in err and addr in " ".join(err.split())
    assert time.perf_counter() - t0 < 30 and out == ""


@pytest.fixture(scope="module")
def cli_inputs(tmp_path_factory):
    """A small pointcal catalogue file and a saved quick usability model."""
    from catalog.export import write_catalog
    from planner import usability
    from planner.instrument import Instrument

    root = tmp_path_factory.mktemp("sweep_cli")
    cat = small_real_catalog(n=200)
    paths = write_catalog(
        cat,
        root / "catalogs",
        provenance={"sky": "synthetic", "psc_source": "test"},
        formats=("parquet",),
    )
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("POINTCAL_CACHE_DIR", str(root / "cache"))
        model = usability.get_or_build(
            Instrument.load("planck-hfi-857"), usability.quick_settings()
        )
    model_path = model.save(root / "model.npz")
    return paths["parquet"], model_path


def test_cli_sweep_end_to_end(cli_inputs, tmp_path, capsys):
    cat_path, model_path = cli_inputs
    out = tmp_path / "sweep"
    args = [
        "plan",
        "sweep",
        "--catalog",
        str(cat_path),
        "--usability",
        str(model_path),
        "--amplitude-deg",
        "0,5",
        "--periods",
        "1",
        "--phase-deg",
        "0:360:180",
        "--rho",
        "0,1",
        "--requirement-arcmin",
        "4.4,3.0",
        "--mission-days",
        "30",
        "--scheduler",
        "synchronous",
        "--out",
        str(out),
        "--json",
    ]
    rc, stdout, err = cli(args, capsys)
    assert rc == 0, err
    doc = json.loads(stdout)  # --json: only JSON on stdout
    assert doc["n_strategies"] == 4  # phases 0, 180 (360 == 0) x A in {0, 5}
    assert doc["sky"] == "synthetic" and len(doc["by_rho_requirement"]) == 4
    table = pd.read_parquet(out / "sweep.parquet")
    assert len(table) == 4 * 2 * 2
    assert sorted(table.phase_deg.unique()) == [0.0, 180.0]
    html = (out / "report.html").read_text()
    assert "SYNTHETIC SKY" in html and "data:image/svg+xml;base64," in html
    # a stricter requirement never gives more usable calibrators (P_use is monotonic)
    piv = table.pivot_table(
        index=["strategy_key", "rho_deg"], columns="requirement_arcmin", values="total"
    )
    assert (piv[3.0] <= piv[4.4] + 1e-12).all() and (piv[4.4] > 0).all()
    # resume through the CLI: nothing left to compute
    rc, stdout, _ = cli(args + ["--resume"], capsys)
    assert rc == 0 and json.loads(stdout)["n_reused"] == 4


def test_cli_sweep_model_for_another_instrument(cli_inputs, tmp_path, capsys):
    cat_path, model_path = cli_inputs
    rc, _, err = cli(
        [
            "plan",
            "sweep",
            "--catalog",
            str(cat_path),
            "--usability",
            str(model_path),
            "--instrument",
            "planck-hfi-2003-nominal",
            "--amplitude-deg",
            "0",
            "--periods",
            "1",
            "--phase-deg",
            "0",
            "--scheduler",
            "synchronous",
            "--out",
            str(tmp_path),
        ],
        capsys,
    )
    assert rc != 0 and "instrument" in err and "hash" in err.lower()


def test_faint_sources_dropped_without_changing_counts(tmp_path):
    # real quick usability model: P_use = 0 at SNR <= detect_sigma, so the sweep drops those
    # sources before scattering; its numbers must still equal plan_weekly's (all sources)
    from planner import usability
    from planner.availability import plan_weekly
    from planner.instrument import Instrument
    from planner.scanning import Ecliptic

    inst = Instrument.load("planck-hfi-857")
    model = usability.get_or_build(inst, usability.quick_settings())
    cat = small_real_catalog(n=300)
    cat["s857_jy"] = np.random.default_rng(9).uniform(0.3, 8.0, len(cat))
    kept = sweep.usable_sources(cat, inst, model)
    assert 0 < len(kept) < len(cat) - 30  # a good share is below the threshold
    assert (kept["s857_jy"] / inst.noise_jy > model.detect_sigma).all()
    res = sweep.run_sweep(
        cat,
        [Sinusoidal(0.0, 1.0, 0.0)],
        inst,
        model,
        rho_deg_list=[0.0],
        requirement_list=[4.4, 3.0],
        out_dir=tmp_path,
        scheduler="synchronous",
        mission_days=60.0,
        report=False,
    )
    for req in (4.4, 3.0):
        plan = plan_weekly(
            cat, Ecliptic(), inst, model, rho_deg=0.0, requirement_arcmin=req, mission_days=60.0
        ).summary
        r = res.table[res.table.requirement_arcmin == req].iloc[0]
        assert plan["total"] > 0
        for k in ("total", "weekly_min", "weekly_max", "weekly_mean"):
            assert r[k] == pytest.approx(plan[k], rel=1e-12, abs=1e-12), k


def test_cli_interrupt_is_one_line_exit_130(cli_inputs, tmp_path, capsys, monkeypatch):
    cat_path, model_path = cli_inputs
    out = tmp_path / "sweep"

    def interrupted(*args, **kwargs):
        # one strategy finished before Ctrl-C; a part cut short by it holds nothing
        (out / "parts").mkdir(parents=True)
        s = Sinusoidal(5.0, 1.0, 0.0)
        sweep.write_part(
            out / "parts" / sweep.part_name([sweep.strategy_key(s)]),
            [sweep.strategy_labels(s)],
            [np.zeros((3, 1, 1, 2))],
            [np.ones((1, 1, 2), bool)],
            [0.0],
            [4.4],
        )
        (out / "parts" / "cut-short.parquet").write_bytes(b"PAR1")
        raise KeyboardInterrupt

    monkeypatch.setattr(sweep, "run_sweep", interrupted)
    rc, stdout, err = cli(
        [
            "plan",
            "sweep",
            "--catalog",
            str(cat_path),
            "--usability",
            str(model_path),
            "--amplitude-deg",
            "5",
            "--periods",
            "1",
            "--phase-deg",
            "0",
            "--rho",
            "0",
            "--requirement-arcmin",
            "4.4",
            "--out",
            str(out),
        ],
        capsys,
    )
    assert rc == 130 and stdout == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "1 finished strategies" in lines[0] and "--resume" in lines[0]


def _sigint_is_ignored():
    import signal

    return signal.getsignal(signal.SIGINT) == signal.SIG_IGN


def _malloc_env():
    import os

    return os.environ.get("MALLOC_MMAP_THRESHOLD_"), os.environ.get("MALLOC_TRIM_THRESHOLD_")


def _dask_settings():
    import dask

    from planner.sweep_dask import CLUSTER_CONFIG

    return {k: dask.config.get(k) for k in CLUSTER_CONFIG}


def test_local_cluster_workers_ignore_sigint():
    # Ctrl-C reaches the whole process group; the workers must leave it to the client
    import signal

    # the normal handler first (a test runner may itself ignore SIGINT, which children
    # would inherit whatever connect() does)
    outer = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        client, cluster = sweep.connect(n_workers=1)
        try:
            assert set(client.run(_sigint_is_ignored).values()) == {True}
            # glibc's malloc thresholds as a plain process converges to, not Dask's trim
            env = client.run(_malloc_env)
            assert set(env.values()) == {("33554432", "67108864")}
            # the cluster's housekeeping settings reach the worker processes (no profiler)
            settings = client.run(_dask_settings)
            assert list(settings.values()) == [sweep_dask.CLUSTER_CONFIG]
            assert sweep_dask.CLUSTER_CONFIG["distributed.worker.profile.enabled"] is False
            # restored in this process
            assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        finally:
            client.close()
            cluster.close()
    finally:
        signal.signal(signal.SIGINT, outer)


def test_all_pairs_at_once_equals_one_pair_at_a_time():
    # the sweep's one-pass weekly counts (UsabilityModel.evaluate_many; per-pair calls for
    # a plain callable) against _weekly_counts, one (rho, requirement) at a time
    from planner import usability
    from planner.crossings import compute_crossings
    from planner.instrument import Instrument

    inst = Instrument.load("planck-hfi-857")
    cat = small_real_catalog(n=400)
    x = compute_crossings(cat.dropna(), Sinusoidal(7.0, 2.0, 40.0), inst, mission_days=60.0)
    # steps stretched so that the wide-gap branch of the model is exercised too
    x["step_arcmin"] *= np.random.default_rng(4).uniform(0.8, 1.8, len(x))
    assert len(x) > 50 and (x["step_arcmin"] > 3.0).any()
    n_weeks = sweep.n_weeks_for(60.0)
    rhos, reqs = [-1.0, 0.0, 2.0], [4.4, 4.0, 3.7, 3.4, 3.0]
    for model in (usability.get_or_build(inst, usability.quick_settings()), AnalyticModel()):
        many = sweep_eval._weekly_counts_many(x, model, rhos, reqs, n_weeks)
        for i, r in enumerate(rhos):
            for j, q in enumerate(reqs):
                one = sweep_eval._weekly_counts(x, model, r, q, n_weeks)
                for a, b in zip(many, one, strict=True):
                    np.testing.assert_allclose(a[i, j], b, rtol=1e-12, atol=1e-12)
        assert many[2].sum() > 0
        np.testing.assert_allclose(many[0] + many[1], many[2], atol=1e-9)
    empty = sweep_eval._weekly_counts_many(x.iloc[:0], AnalyticModel(), rhos, reqs, n_weeks)
    assert all(e.shape == (3, 5, n_weeks) and not e.any() for e in empty)


def test_all_pairs_non_finite_p_use_is_an_input_error():
    class NanModel(AnalyticModel):
        def evaluate_many(self, snr, psi_deg, rho_deg_list, requirement_list, *, step_arcmin):
            p = np.full((len(rho_deg_list), len(requirement_list), len(snr)), 0.5)
            p[1, 0, 3] = np.nan
            return p

    x = pd.DataFrame(
        {
            "class": ["galactic"] * 5,
            "week": [0, 0, 1, 1, 2],
            "phase_deg": 10.0,
            "step_arcmin": 2.5,
            "snr_857": [10.0, 20.0, 30.0, 40.0, 50.0],
        }
    )
    with pytest.raises(InputError, match=r"passage 3 \(snr=40\)"):
        sweep_eval._weekly_counts_many(x, NanModel(), [0.0, 1.0], [4.4], 3)
    gal, ext, tot = sweep_eval._weekly_counts_many(x, AnalyticModel(), [0.0], [4.4], 3)
    assert not ext.any() and np.allclose(gal, tot)


@pytest.mark.parametrize("quick_model", [True, False])
def test_sweep_weekly_tables_equal_plan_weekly(tmp_path, quick_model):
    # every swept strategy (ecliptic A = 0, sinusoidal n = 1 and 2, a start date) against
    # plan_weekly of the same strategy, week by week and class by class
    from planner import usability
    from planner.availability import plan_weekly
    from planner.instrument import Instrument

    inst = Instrument.load("planck-hfi-857")
    if quick_model:
        model = usability.get_or_build(inst, usability.quick_settings())
    else:
        model = AnalyticModel()  # no evaluate_many: one P_use call per (rho, requirement)
    cat = small_real_catalog(n=400)
    if quick_model:
        cat["s857_jy"] = np.random.default_rng(5).uniform(0.3, 30.0, len(cat))
    strategies = [
        Sinusoidal(0.0, 1.0, 0.0),
        Sinusoidal(5.0, 1.0, 30.0),
        Sinusoidal(9.0, 2.0, 200.0),
    ]
    rhos, reqs = [-1.0, 2.0], [4.4, 3.0]
    res = sweep.run_sweep(
        cat,
        strategies,
        inst,
        model,
        rho_deg_list=rhos,
        requirement_list=reqs,
        out_dir=tmp_path,
        scheduler="synchronous",
        mission_days=45.0,
        start="2009-08-13",
        report=False,
    )
    w = res.weekly
    for s in strategies:
        for rho in rhos:
            for req in reqs:
                plan = plan_weekly(
                    cat,
                    s,
                    inst,
                    model,
                    rho_deg=rho,
                    requirement_arcmin=req,
                    mission_days=45.0,
                    start="2009-08-13",
                )
                got = w[
                    (w.strategy_key == sweep.strategy_key(s))
                    & (w.rho_deg == rho)
                    & (w.requirement_arcmin == req)
                ].sort_values("week")
                assert len(got) == len(plan.weekly) == 7
                for c in ("galactic", "extragalactic", "total", "complete"):
                    np.testing.assert_allclose(
                        got[c].to_numpy(float),
                        plan.weekly[c].to_numpy(float),
                        rtol=1e-12,
                        atol=1e-12,
                        err_msg=f"{sweep.strategy_key(s)} rho={rho} req={req} {c}",
                    )
                assert plan.summary["total"] > 0
                row = res.table[
                    (res.table.strategy_key == sweep.strategy_key(s))
                    & (res.table.rho_deg == rho)
                    & (res.table.requirement_arcmin == req)
                ].iloc[0]
                for k in ("total", "weekly_min", "weekly_max", "weekly_mean"):
                    assert row[k] == pytest.approx(plan.summary[k], rel=1e-12, abs=1e-12), k


def test_lean_path_equals_the_crossings_table_path():
    # passages reduced to week, source, phase and step give the numbers of the full
    # crossings table (compute_crossings + the weekly sums) bit for bit
    from planner import usability
    from planner.instrument import Instrument

    inst = Instrument.load("planck-hfi-857")
    model = usability.get_or_build(inst, usability.quick_settings())
    cat = small_real_catalog(n=500)
    cat["s857_jy"] = np.random.default_rng(6).uniform(0.3, 30.0, len(cat))
    cat = sweep.usable_sources(cat, inst, model)
    sky = sweep.prepare_sky(cat, inst)
    assert len(sky) == len(cat) and 0 < sky.galactic.sum() < len(sky)
    rhos, reqs = [-1.0, 0.0, 2.0], [4.4, 3.4]
    for s in (Sinusoidal(0.0, 1.0, 0.0), Sinusoidal(7.0, 2.0, 40.0), Sinusoidal(2.5, 1.0, 300.0)):
        lean = sweep.strategy_counts(sky, s, model, rhos, reqs, 60.0, "2010-03-01")
        table, complete = sweep.table_counts(cat, s, inst, model, rhos, reqs, 60.0, "2010-03-01")
        assert complete is None and lean.shape == (3, 3, 2, 9) and lean[2].sum() > 0
        np.testing.assert_array_equal(lean, table)
        np.testing.assert_allclose(lean[0] + lean[1], lean[2], rtol=1e-12, atol=1e-12)


def test_summary_table_equals_summarise_weekly():
    # the statistics from the stacked arrays against the pandas groupby on the long table,
    # with a partial last week, a strategy whose weeks are all partial, and low weeks
    rng = np.random.default_rng(8)
    rhos, reqs, n_weeks = [0.0, 1.5], [4.4, 3.0, 2.0], 6
    strategies = sweep.sinusoidal_grid([2.5, 5.0], [1.0], [0.0, 90.0])
    labels = pd.DataFrame([sweep.strategy_labels(s) for s in strategies])
    counts = rng.uniform(0, 3, (len(strategies), 3, len(rhos), len(reqs), n_weeks))
    counts[:, 2] = counts[:, 0] + counts[:, 1]
    complete = np.ones((len(strategies), len(rhos), len(reqs), n_weeks), bool)
    complete[..., -1] = False
    complete[1] = False  # no complete week: statistics over every week
    fast = sweep.summary_table(labels, counts, complete, rhos, reqs)
    slow = sweep.summarise_weekly(sweep.weekly_frame(labels, counts, complete, rhos, reqs))
    assert list(fast.columns) == list(slow.columns)
    pd.testing.assert_frame_equal(fast, slow, check_exact=False, rtol=1e-12, atol=1e-12)
    # one value by hand: strategy 1 (all weeks used), rho 1.5, requirement 2
    tot = counts[1, 2, 1, 2]
    r = fast.iloc[1 * 6 + 1 * 3 + 2]
    assert r["weekly_min"] == pytest.approx(tot.min()) and r["weeks_below_one"] == (tot < 1).sum()


# ----------------------------------------------------------------------------------------
# Part files written by the workers; the tables written beside the report
# ----------------------------------------------------------------------------------------
def _parts(out_dir) -> dict:
    return {p.name: pd.read_parquet(p) for p in sorted((out_dir / "parts").glob("*.parquet"))}


def test_workers_write_the_parts_the_client_would(tmp_path, monkeypatch):
    # the client writes (as for a remote scheduler)...
    monkeypatch.setattr(sweep_dask, "workers_are_local", lambda client: False)
    by_client = run(tmp_path / "client", scheduler=None, n_workers=2, report=False)
    monkeypatch.undo()

    # ...then the workers of a local cluster: the client's writer is made to fail, so every
    # part file below was written by a worker process
    def refuse(spec, results):
        raise AssertionError(f"the client wrote {spec.path.name}")

    monkeypatch.setattr(sweep, "write_batch_part", refuse)
    by_workers = run(tmp_path / "workers", scheduler=None, n_workers=2, report=False)
    a, b = _parts(tmp_path / "client" / "out"), _parts(tmp_path / "workers" / "out")
    assert len(a) == 8 and sorted(a) == sorted(b)  # 8 strategies, one per task
    for name in a:
        pd.testing.assert_frame_equal(a[name], b[name])
    pd.testing.assert_frame_equal(by_client.table, by_workers.table)
    pd.testing.assert_frame_equal(by_client.weekly, by_workers.weekly)
    # a resume reads the workers' parts back: nothing recomputed, the same tables
    monkeypatch.undo()
    again = run(tmp_path / "workers", scheduler="synchronous", resume=True, report=False)
    assert again.n_reused == 8 and again.n_computed == 0
    pd.testing.assert_frame_equal(again.table, by_workers.table)
    pd.testing.assert_frame_equal(again.weekly, by_workers.weekly)


def test_resume_after_a_partial_worker_written_sweep(tmp_path):
    first = grid()[:3]
    run(tmp_path, scheduler=None, n_workers=2, strategies=first, report=False)
    res = run(tmp_path, scheduler=None, n_workers=2, resume=True, report=False)
    assert res.n_reused == 3 and res.n_computed == 5
    ref = run(tmp_path / "fresh", scheduler="synchronous", report=False)
    key = ["strategy_key", "rho_deg", "requirement_arcmin"]
    pd.testing.assert_frame_equal(
        res.table.sort_values(key).reset_index(drop=True),
        ref.table.sort_values(key).reset_index(drop=True),
    )


class _FakeClient:
    def __init__(self, workers=None, error=None, scheduler="tcp://127.0.0.1:40000"):
        self.workers, self.error, self.scheduler = workers, error, scheduler

    def scheduler_info(self):
        if self.error:
            raise self.error
        return {"address": self.scheduler, "workers": {w: {} for w in self.workers}}


def test_workers_are_local_only_when_every_worker_is_on_this_machine():
    local = ["tcp://127.0.0.1:40001", "tcp://127.0.0.1:40002"]
    assert sweep_dask.workers_are_local(_FakeClient(local))
    assert sweep_dask.workers_are_local(_FakeClient([f"tcp://{socket.gethostname()}:1"]))
    # 192.0.2.0/24 is reserved for documentation: never this machine
    assert not sweep_dask.workers_are_local(_FakeClient([*local, "tcp://192.0.2.7:40003"]))
    assert not sweep_dask.workers_are_local(_FakeClient([]))
    assert not sweep_dask.workers_are_local(_FakeClient(error=OSError("gone")))
    # a remote scheduler whose workers listen on that machine's loopback
    assert not sweep_dask.workers_are_local(_FakeClient(local, scheduler="tcp://192.0.2.8:8786"))


def test_string_dictionary_parquet_reads_back_the_same(tmp_path):
    import pyarrow.parquet as pq

    from planner.labels import write_labelled_parquet

    res = run(tmp_path, report=False)
    lab = {"sky": "synthetic"}
    write_labelled_parquet(res.weekly, tmp_path / "default.parquet", lab)
    write_labelled_parquet(res.weekly, tmp_path / "strings.parquet", lab, use_dictionary="strings")
    a = pd.read_parquet(tmp_path / "default.parquet")
    b = pd.read_parquet(tmp_path / "strings.parquet")
    pd.testing.assert_frame_equal(a, b)
    assert a.attrs == b.attrs == lab
    meta = pq.ParquetFile(tmp_path / "strings.parquet").metadata.row_group(0)
    encodings = {
        meta.column(i).path_in_schema: meta.column(i).encodings for i in range(meta.num_columns)
    }
    dictionary = {n for n, e in encodings.items() if any("DICTIONARY" in x for x in e)}
    assert dictionary == {"strategy_key", "strategy"}
    # the sweep's own files: the same rows as the result
    pd.testing.assert_frame_equal(
        pd.read_parquet(tmp_path / "out" / "sweep_weekly.parquet"), res.weekly
    )


def test_table_write_failure_beside_the_report_is_raised(tmp_path, monkeypatch):
    import planner.labels

    def fail(df, path, lab, extra=None, **kw):
        raise OSError(f"{path}: disk full")

    monkeypatch.setattr(planner.labels, "write_labelled_parquet", fail)
    with pytest.raises(OSError, match="disk full"):
        run(tmp_path, report=True)
    assert not (tmp_path / "out" / "sweep_weekly.parquet").exists()


def test_run_sweep_takes_a_path_or_an_astropy_table_as_plan_weekly_does(cli_inputs, tmp_path):
    # a path gave AttributeError ('str' has no attribute 'columns'), a Table another one
    from astropy.table import Table

    from planner import usability
    from planner.availability import load_catalog, plan_weekly

    cat_path, model_path = cli_inputs
    model = usability.UsabilityModel.load(model_path)
    strategies = sweep.sinusoidal_grid([5.0], [1.0], [0.0])
    kw = dict(rho_deg_list=[0.0], requirement_list=[4.4], scheduler="synchronous", report=False)
    by_path = sweep.run_sweep(
        str(cat_path), strategies, "planck-hfi-857", model, out_dir=tmp_path / "a", **kw
    )
    table = Table.from_pandas(load_catalog(cat_path))
    by_table = sweep.run_sweep(
        table, strategies, "planck-hfi-857", model, out_dir=tmp_path / "b", **kw
    )
    ref = plan_weekly(cat_path, strategies[0], "planck-hfi-857", model, rho_deg=0.0)
    for res in (by_path, by_table):
        assert float(res.table["total"].iloc[0]) == pytest.approx(ref.summary["total"], rel=1e-12)


def test_resume_over_an_unreadable_manifest_says_so(tmp_path):
    # it said "computed with other inputs (differs: <every key>)"
    run(tmp_path, strategies=grid()[:2], report=False)
    (tmp_path / "out" / "parts" / "manifest.json").write_text('{"catal')
    with pytest.raises(InputError, match=r"manifest.json is unreadable"):
        run(tmp_path, strategies=grid()[:3], resume=True, report=False)


def test_resume_over_parts_without_a_manifest_says_so(tmp_path):
    run(tmp_path, strategies=grid()[:2], report=False)
    (tmp_path / "out" / "parts" / "manifest.json").unlink()
    with pytest.raises(InputError, match=r"holds part files but no manifest.json"):
        run(tmp_path, strategies=grid()[:3], resume=True, report=False)


def test_a_scheduler_of_another_protocol_is_a_usage_error():
    # ucx:// reached Dask and failed there as an internal error (exit 1)
    with pytest.raises(UsageError, match=r"takes tcp:// addresses \(not ucx://\)"):
        sweep_dask.connect("ucx://127.0.0.1:8786")


# --------------------------------------------------------------------------------------
# ring steps wider than the usability model simulated
# --------------------------------------------------------------------------------------
class _GapModel:
    """Only what the gap check reads: the simulated step and the widest gap's ratio."""

    step_arcmin = 2.5
    widest_gap_ratio = 1.6  # widest simulated gap 4.0'


def test_widest_step_is_the_drift_times_the_ring_on_the_ecliptic():
    from planner.scanning import Ecliptic

    for hours, rate in ((1.0, 0.9856), (2.0, 0.9856), (0.5, 1.5)):
        got = Ecliptic(ring_hours=hours, rate_deg_per_day=rate).widest_step_arcmin(20)
        assert got == pytest.approx(rate * hours / 24 * 60, rel=1e-9)


@pytest.mark.parametrize("a_deg, n", [(10, 1), (10, 8), (5, 12), (3, 4)])
def test_widest_sinusoidal_step_is_its_largest_speed(a_deg, n):
    # beta = A sin(n lambda + phi): the speed along the trajectory, per unit of lambda, is
    # sqrt(cos^2 beta + (A n cos(n lambda + phi))^2), largest (sqrt(1 + (A n)^2)) where
    # beta = 0; a year passes there, and the sampled step is that speed over one ring
    got = Sinusoidal(a_deg, n, 30).widest_step_arcmin()
    expected = 0.9856 / 24 * 60 * np.sqrt(1 + (np.radians(a_deg) * n) ** 2)
    assert got == pytest.approx(expected, rel=1e-3)


def test_the_shortcut_bound_never_misses_a_wide_strategy():
    # _steps_within skips the sampled measurement: it must never call a strategy within
    # the limit when its measured steps exceed it
    rng = np.random.default_rng(5)
    for _ in range(40):
        a, n, phi = rng.uniform(0, 10), rng.uniform(1, 14), rng.uniform(0, 360)
        hours = rng.choice([0.5, 1.0, 2.0])
        s = Sinusoidal(a, n, phi, ring_hours=hours)
        step = s.widest_step_arcmin(365.25)
        for limit in (0.99 * step, step * 1.0005):
            if sweep._steps_within(s, limit):
                assert step <= limit


def test_sweep_names_the_strategies_that_step_wider_than_simulated():
    from planner.scanning import PythonStrategy

    class Fast:  # the ecliptic at twice the drift: 4.93' per hourly ring
        def spin_axis(self, t):
            lon = np.radians(2 * 0.9856 * np.asarray(t, float))
            return np.stack([np.cos(lon), np.sin(lon), 0 * lon], axis=-1)

    grid = [Sinusoidal(10, 1, 0), Sinusoidal(10, 8, 0), PythonStrategy(Fast, "fast")]
    got = sweep.steps_beyond_simulated_gap(grid, _GapModel(), 365.25)
    # A n = 1.40 rad: sqrt(1 + 1.95) x 2.46' = 4.23' > 4.0'; A n = 0.17: 2.50' < 4.0'
    assert got["n_strategies"] == 2 and got["widest_simulated_gap_arcmin"] == 4.0
    assert got["strategies"] == [sweep.strategy_key(grid[1]), sweep.strategy_key(grid[2])]
    assert got["widest_step_arcmin"] == pytest.approx(2 * 2.464, rel=1e-3)
    text = sweep.sweep_gap_warning({"n_strategies": 3, "beyond_simulated_gap": got})
    assert text.startswith("2 of 3 strategies step up to 4.93'") and "(4.00')" in text
    within = sweep.steps_beyond_simulated_gap(grid[:1], _GapModel(), 365.25)
    assert within["n_strategies"] == 0 and within["widest_step_arcmin"] is None
    assert sweep.sweep_gap_warning({"n_strategies": 1, "beyond_simulated_gap": within}) is None
    # a model without a gap axis: nothing to compare with
    assert sweep.steps_beyond_simulated_gap(grid, object(), 365.25)["n_strategies"] == 0


def test_cli_sweep_warns_of_steps_wider_than_simulated(cli_inputs, tmp_path, capsys):
    from planner.usability import UsabilityModel

    cat_path, model_path = cli_inputs
    model = UsabilityModel.load(model_path)
    widest = model.widest_gap_ratio * model.step_arcmin
    # periods chosen so that A n takes the hourly step past the widest simulated gap
    n_fast = int(np.ceil(np.sqrt((widest / 2.464) ** 2 - 1) / np.radians(10))) + 1
    args = ["plan", "sweep", "--catalog", str(cat_path), "--usability", str(model_path),
            "--amplitude-deg", "10", "--periods", f"1,{n_fast}", "--phase-deg", "0",
            "--mission-days", "30", "--scheduler", "synchronous", "--out",
            str(tmp_path / "s"), "--json"]  # fmt: skip
    rc, stdout, err = cli(args, capsys)
    assert rc == 0, err
    doc = json.loads(stdout)
    assert doc["beyond_simulated_gap"]["n_strategies"] == 1
    flat = " ".join(err.split())
    assert "warning: 1 of 2 strategies step up to" in flat and f"({widest:.2f}')" in flat
