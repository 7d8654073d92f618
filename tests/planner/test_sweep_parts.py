"""Part files of a sweep: the weekly table's rows, written without pandas on a worker."""

from __future__ import annotations

import pickle
import subprocess
import sys

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from planner import sweep
from planner.instrument import Instrument
from planner.scanning import Ecliptic, Sinusoidal
from planner.sweep_parts import PartSpec, label_table, write_part
from planner.sweep_tables import weekly_frame
from tests.planner.test_sweep import small_real_catalog
from tests.planner.test_usability_pairs import random_model

RHOS, REQS = [0.0, 1.0], [4.4, 3.0, 2.0]

LABEL_CASES = {
    "sinusoidal": [
        sweep.strategy_labels(Sinusoidal(2.5, 1.0, 0.0)),
        sweep.strategy_labels(Sinusoidal(5.0, 2.0, 30.0)),
    ],
    # an ecliptic strategy has none of the sinusoidal parameters: missing values
    "mixed kinds": [
        sweep.strategy_labels(Ecliptic()),
        sweep.strategy_labels(Sinusoidal(5.0, 2, 30.0)),
    ],
    "one user strategy": [{"strategy_key": "x", "strategy": "user", "note": "hi", "k": 3}],
}


@pytest.mark.parametrize("case", sorted(LABEL_CASES))
@pytest.mark.parametrize("pass_table", [False, True])
def test_a_part_holds_the_weekly_table_rows_of_its_strategies(tmp_path, case, pass_table):
    labels = LABEL_CASES[case]
    rng = np.random.default_rng(len(labels))
    n = len(labels)
    counts = rng.random((n, 3, len(RHOS), len(REQS), 5))
    complete = rng.random((n, len(RHOS), len(REQS), 5)) > 0.3
    path = tmp_path / "part.parquet"
    write_part(
        path,
        label_table(labels) if pass_table else labels,
        list(counts),
        list(complete),
        RHOS,
        REQS,
    )
    # the weekly table of the same strategies, built through pandas (sweep_weekly.parquet)
    want = pa.Table.from_pandas(
        weekly_frame(pd.DataFrame(labels), counts, complete, RHOS, REQS), preserve_index=False
    )
    got = pq.read_table(path)
    assert got.schema.remove_metadata() == want.schema.remove_metadata()
    assert got.replace_schema_metadata(None).equals(want.replace_schema_metadata(None))
    # and --resume reads the arrays back
    back = sweep.read_part(path, RHOS, REQS, 5)
    for lab, c, m in zip(labels, counts, complete, strict=True):
        np.testing.assert_array_equal(back[lab["strategy_key"]][0], c)
        np.testing.assert_array_equal(back[lab["strategy_key"]][1], m)


def test_a_part_with_the_wrong_number_of_label_rows_is_refused(tmp_path):
    with pytest.raises(ValueError, match="2 label rows for 1 strategies"):
        write_part(
            tmp_path / "p.parquet",
            LABEL_CASES["sinusoidal"],
            [np.zeros((3, 1, 1, 2))],
            [np.ones((1, 1, 2), bool)],
            [0.0],
            [4.4],
        )
    assert not list(tmp_path.iterdir())


def test_a_worker_evaluates_and_writes_its_part_without_pandas_or_scipy(tmp_path):
    # what a sweep's worker receives (the reduced sky, the model cut to the swept pairs,
    # a batch of strategies, its part's spec), in a fresh interpreter: importing pandas
    # and pyarrow.compute, or scipy.interpolate, would cost every worker ~1 s per sweep
    inst = Instrument.load("planck-hfi-857")
    model = random_model()
    sky = sweep.prepare_sky(small_real_catalog(), inst)
    strategies = [Sinusoidal(5.0, 1.0, 0.0), Sinusoidal(2.0, 2.0, 90.0)]
    sent = model.for_pairs(RHOS, REQS)
    args = (RHOS, REQS, 60.0)
    labels = [sweep.strategy_labels(s) for s in strategies]
    part = tmp_path / "part.parquet"
    spec = PartSpec(
        part,
        [[(lab["strategy_key"], lab)] for lab in labels],
        RHOS,
        REQS,
        np.ones((len(RHOS), len(REQS), sweep.n_weeks_for(60.0)), bool),
        label_table(labels),
    )
    code = (
        "import pickle, sys\n"
        "from planner.sweep_dask import evaluate_and_write\n"
        "sky, strategies, model, args, spec = pickle.loads(sys.stdin.buffer.read())\n"
        "res = evaluate_and_write(sky, strategies, model, *args, part=spec)\n"
        "mods = [m for m in ('pandas', 'scipy') if m in sys.modules]\n"
        "sys.stdout.buffer.write(pickle.dumps((res, mods)))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        input=pickle.dumps((sky, strategies, sent, args, spec)),
        capture_output=True,
        check=True,
    ).stdout
    results, imported = pickle.loads(out)
    assert imported == []
    # the same counts as in this process, and the part those counts give
    want = sweep.evaluate_batch(sky, strategies, model, *args)
    for (c, m), (wc, wm) in zip(results, want, strict=True):
        np.testing.assert_array_equal(c, wc)
        assert m is None and wm is None
    assert any(c.sum() > 0 for c, _ in results)
    back = sweep.read_part(part, RHOS, REQS, sweep.n_weeks_for(60.0))
    for lab, (c, _) in zip(labels, want, strict=True):
        np.testing.assert_array_equal(back[lab["strategy_key"]][0], c)
