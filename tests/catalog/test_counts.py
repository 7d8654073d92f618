"""counts_table: N(>= S) per channel at SNR thresholds, against a brute-force count."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from catalog.counts import counts_table
from catalog.errors import InputError
from catalog.sensitivity import HFI_RING_NOISE_JY


def frame(n=500, seed=0):
    rng = np.random.default_rng(seed)
    df = pd.DataFrame(
        {
            "class": rng.choice(["galactic", "extragalactic"], n),
            "s353_jy": 10 ** rng.uniform(-1, 2.5, n),
            "s545_jy": 10 ** rng.uniform(-1, 2.8, n),
            "s857_jy": 10 ** rng.uniform(-1, 3.0, n),
        }
    )
    df.loc[::17, "s857_jy"] = np.nan  # no prediction: never counted
    df.attrs["sky"] = "synthetic"
    return df


def test_matches_brute_force():
    df = frame()
    res = counts_table(df)
    assert res["sky"] == "synthetic"
    assert res["noise_jy"] == {"353": 0.154, "545": 0.251, "857": 0.284}
    assert len(res["rows"]) == 15
    for r in res["rows"]:
        f, snr = r["freq_ghz"], r["snr"]
        thr = snr * HFI_RING_NOISE_JY[f]
        assert r["flux_jy"] == pytest.approx(thr, rel=1e-12)
        for cls, key in (("galactic", "n_galactic"), ("extragalactic", "n_extragalactic")):
            brute = sum(
                1
                for c, s in zip(df["class"], df[f"s{f}_jy"], strict=True)
                if c == cls and s >= r["flux_jy"]
            )
            assert r[key] == brute
    # some thresholds must actually separate the sample, or the test proves nothing
    assert any(0 < r["n_galactic"] < 250 for r in res["rows"])


def test_documented_example_value_and_shape():
    res = counts_table(frame())
    r857 = [r for r in res["rows"] if r["freq_ghz"] == 857 and r["snr"] == 50][0]
    assert r857["flux_jy"] == 14.2  # SPEC 1.6: SNR 50 at 857 GHz = 14.2 Jy
    assert isinstance(r857["snr"], int)
    assert [r["freq_ghz"] for r in res["rows"]] == [353] * 5 + [545] * 5 + [857] * 5
    # N(>= S) cannot grow with the threshold
    for f in (353, 545, 857):
        n = [r["n_galactic"] + r["n_extragalactic"] for r in res["rows"] if r["freq_ghz"] == f]
        assert n == sorted(n, reverse=True)


def test_threshold_is_inclusive():
    df = pd.DataFrame(
        {"class": ["galactic", "galactic", "extragalactic"], "s353_jy": [1.54, 1.5399, 1.54],
         "s545_jy": [0.0, 0.0, 0.0], "s857_jy": [0.0, 0.0, 0.0]}
    )  # fmt: skip
    r = counts_table(df, snrs=(10,))["rows"][0]
    assert (r["freq_ghz"], r["flux_jy"], r["n_galactic"], r["n_extragalactic"]) == (
        353, 1.54, 1, 1,
    )  # fmt: skip


def test_flagged_table_counts_only_selected():
    df = frame(50)
    df["selected"] = False
    df.loc[df.index[:10], "selected"] = True
    res = counts_table(df, snrs=(0.001,))
    total = sum(r["n_galactic"] + r["n_extragalactic"] for r in res["rows"] if r["freq_ghz"] == 353)
    assert total == 10


def test_custom_noise_and_snrs():
    res = counts_table(frame(), snrs=(1, 2.5), noise_jy={857: 1.0})
    assert [(r["freq_ghz"], r["snr"], r["flux_jy"]) for r in res["rows"]] == [
        (857, 1, 1.0), (857, 2.5, 2.5),
    ]  # fmt: skip


def test_bad_input():
    with pytest.raises(InputError, match="class"):
        counts_table(frame().drop(columns=["class"]))
    with pytest.raises(InputError, match="s545_jy"):
        counts_table(frame().drop(columns=["s545_jy"]))
    with pytest.raises(InputError, match="snrs"):
        counts_table(frame(), snrs=(10, -1))


def test_an_astropy_table_and_class_spellings_count_alike():
    from astropy.table import Table

    rng = np.random.default_rng(4)
    df = pd.DataFrame({"class": rng.choice(["galactic", "extragalactic"], 300),
                       "s353_jy": rng.uniform(0, 40, 300), "s545_jy": rng.uniform(0, 60, 300),
                       "s857_jy": rng.uniform(0, 90, 300)})  # fmt: skip
    ref = counts_table(df)["rows"]
    assert counts_table(Table.from_pandas(df))["rows"] == ref
    spelt = df.assign(**{"class": " " + df["class"].str.upper()})
    assert counts_table(spelt)["rows"] == ref
    with pytest.raises(InputError, match="row 2, column class: 'star'"):
        counts_table(df.assign(**{"class": ["galactic", "star"] * 150}))
