"""build_catalog(n_rows=...): a smaller synthetic sky for tests, recorded in provenance."""

from __future__ import annotations

import pytest

from catalog import build
from catalog.errors import InputError, ServiceError


def test_synthetic_sky_of_n_rows():
    res = build.build_catalog(sky="synthetic", out_dir=None, n_mc=5, n_rows=3000)
    assert len(res.flagged) == 3000
    assert 0 < len(res.catalog) < 3000
    prov = res.provenance
    assert prov["synthetic_n_rows"] == 3000 and prov["n_rows"] == 3000
    assert prov["sky"] == "synthetic" and res.catalog.attrs["sky"] == "synthetic"
    assert "n_rows=3000" in prov["psc_source"] and prov["warning"] is None
    # the same seed and size give the same sky (deterministic)
    again = build.build_catalog(sky="synthetic", out_dir=None, n_mc=5, n_rows=3000)
    assert list(again.catalog["name"]) == list(res.catalog["name"])


def test_auto_fallback_uses_n_rows_and_keeps_the_warning(monkeypatch):
    import catalog.ingest as ingest

    def offline(*a, **k):
        raise ServiceError("VizieR unreachable (test)")

    monkeypatch.setattr(ingest, "download_psc", offline)
    res = build.build_catalog(sky="auto", out_dir=None, n_mc=5, n_rows=2000)
    assert len(res.flagged) == 2000
    assert res.provenance["sky"] == "synthetic" and res.provenance["synthetic_n_rows"] == 2000
    assert "SYNTHETIC" in res.provenance["warning"]


@pytest.mark.parametrize("bad", [0, -5, 2.5])
def test_bad_n_rows(bad):
    with pytest.raises(InputError, match="n_rows"):
        build.build_catalog(sky="synthetic", out_dir=None, n_rows=bad)


@pytest.mark.parametrize("n_rows", [10, 11, 12, 13, 14, 15, 16])
def test_the_smallest_skies_build(n_rows):
    # seed 3 gives no PSCz galaxy at 10-13 rows, other sizes no compact HII region
    for seed in (1, 3):
        res = build.build_catalog(sky="synthetic", out_dir=None, n_mc=2, n_rows=n_rows, seed=seed)
        assert len(res.flagged) == n_rows


@pytest.mark.parametrize(
    "kw, needle",
    [
        ({"seed": -1}, "seed: got -1"),
        ({"seed": "abc"}, "seed: got 'abc'"),
        ({"seed": 2**70}, "seed: got"),
        ({"n_mc": 1.5}, "n_mc: got 1.5"),
        ({"band": "no"}, "band: got 'no'"),
        ({"progress": 5}, "progress: got 5"),
        ({"n_rows": True}, "n_rows: got True"),
    ],
)
def test_bad_arguments_are_named(kw, needle):
    with pytest.raises(InputError, match=needle.replace("(", r"\(")):
        build.build_catalog(**({"sky": "synthetic", "out_dir": None, "n_rows": 100} | kw))
