"""The part files of a sweep: each batch's weekly rows, written as the batch finishes.

``parts/<key>.parquet`` holds the rows of the weekly long table
(:func:`planner.sweep_tables.weekly_frame`) of the strategies of one batch, written
atomically the moment the batch comes back (by the worker that computed it, when it shares
the client's filesystem) and read back on ``--resume``. Writing needs numpy and pyarrow
only: a worker that writes its parts never imports pandas.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from catalog.atomic import atomic_path
from planner.labels import dictionary_columns
from planner.sweep_eval import WEEKLY_COLUMNS


def _grid_columns(n_s: int, rhos: Sequence[float], reqs: Sequence[float], n_weeks: int):
    """``rho_deg, requirement_arcmin, week`` of ``n_s`` strategies' weekly rows (rho outer,
    then requirement, then week)."""
    n_r, n_q = len(rhos), len(reqs)
    return {
        "rho_deg": np.tile(np.repeat(np.asarray(rhos, float), n_q * n_weeks), n_s),
        "requirement_arcmin": np.tile(np.repeat(np.asarray(reqs, float), n_weeks), n_s * n_r),
        "week": np.tile(np.arange(n_weeks, dtype=np.int64), n_s * n_r * n_q),
    }


# --------------------------------------------------------------------------------------
# part files
# --------------------------------------------------------------------------------------
def part_name(keys: Sequence[str]) -> str:
    """File name of the part holding strategies ``keys`` (one: ``<key>.parquet``)."""
    if len(keys) == 1:
        return f"{keys[0]}.parquet"
    return f"{keys[0]}__and-{len(keys) - 1}-more.parquet"


def label_table(labels: Sequence[Mapping]):
    """The label columns of ``labels`` (one dict per strategy) as an Arrow table, one row
    per strategy: the columns and types ``pyarrow.Table.from_pandas`` gives
    ``pandas.DataFrame(labels)``, those of the sweep's weekly table. Made in the client
    (it imports pandas) and sent with a batch (:class:`PartSpec`), so that a worker
    writing the batch's part does not need pandas."""
    import pandas as pd
    import pyarrow as pa

    frame = pd.DataFrame(list(labels))
    return pa.Table.from_pandas(frame, preserve_index=False).replace_schema_metadata(None)


def _arrow(values: np.ndarray):
    """A 1-D float64, int64 or bool numpy array as an Arrow array over the same memory.

    Built from its buffers: ``pyarrow.array`` and ``pyarrow.table`` first ask whether their
    input is a pandas object, which imports pandas.
    """
    import pyarrow as pa

    values = np.ascontiguousarray(values)
    if values.dtype == np.bool_:
        bits = np.packbits(values, bitorder="little")
        return pa.Array.from_buffers(pa.bool_(), values.size, [None, pa.py_buffer(bits)])
    kind = {np.dtype(np.float64): pa.float64(), np.dtype(np.int64): pa.int64()}[values.dtype]
    return pa.Array.from_buffers(kind, values.size, [None, pa.py_buffer(values)])


def write_part(path, labels, counts, complete, rhos, reqs) -> None:
    """Write the weekly rows of strategies ``labels`` (one dict each, or their
    :func:`label_table`) to ``path``, atomically: ``counts[i]`` is strategy ``i``'s
    ``(3, R, Q, W)``, ``complete[i]`` its ``(R, Q, W)``.

    The rows and columns of :func:`planner.sweep_tables.weekly_frame` for these strategies
    (``pandas.read_parquet`` reads the same table back), built with pyarrow alone: the
    workers of a sweep write their batches' parts, and never importing pandas saves each
    of them ~0.5 s of CPU. One file per batch of strategies: ~2 ms for one strategy's rows
    and ~20 ms for 25 strategies', so written one by one the parts were the client's main
    cost per strategy.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    counts = np.stack([np.asarray(c, float) for c in counts])
    complete = np.stack([np.broadcast_to(c, counts.shape[2:]) for c in complete])
    n_s, _, n_r, n_q, n_weeks = counts.shape
    if not isinstance(labels, pa.Table):
        labels = label_table(labels)
    if labels.num_rows != n_s:
        raise ValueError(f"{path}: {labels.num_rows} label rows for {n_s} strategies")
    lab = labels.take(_arrow(np.repeat(np.arange(n_s, dtype=np.int64), n_r * n_q * n_weeks)))
    cols = {name: lab.column(name) for name in lab.column_names}
    cols.update({k: _arrow(v) for k, v in _grid_columns(n_s, rhos, reqs, n_weeks).items()})
    cols["complete"] = _arrow(np.asarray(complete, bool).reshape(-1))
    for i, c in enumerate(WEEKLY_COLUMNS):
        cols[c] = _arrow(np.ascontiguousarray(counts[:, i], dtype=np.float64).reshape(-1))
    table = pa.Table.from_arrays(list(cols.values()), names=list(cols))
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, use_dictionary=dictionary_columns(table))


@dataclass(frozen=True)
class PartSpec:
    """What writing a batch's part file needs besides its results (sent with the task
    when the workers write the parts themselves).

    Attributes
    ----------
    path : Path
        The part file.
    members : list of list of (key, labels)
        Per strategy of the batch, the strategies that share its results (sinusoidal
        A = 0 strategies are computed once) with their label dicts.
    rhos, reqs : list of float
    default_complete : ndarray (R, Q, W)
        Whole weeks of a strategy whose weekly counter does not say.
    labels : pyarrow.Table, optional
        :func:`label_table` of the members' label dicts, in order (made by the client, so
        the worker writing the part needs no pandas); made from the dicts when None.
    """

    path: Path
    members: list
    rhos: list
    reqs: list
    default_complete: np.ndarray
    labels: object = None


def expand_batch(spec: PartSpec, results) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """``[(key, counts, complete), ...]`` of every strategy a batch's results stand for."""
    done = []
    for members, (counts, complete) in zip(spec.members, results, strict=True):
        complete = spec.default_complete if complete is None else complete
        done += [(key, counts, complete) for key, _ in members]
    return done


def write_batch_part(spec: PartSpec, results) -> None:
    """Write the part file of one batch's ``results`` (``[(counts, complete), ...]``)."""
    labels = spec.labels
    if labels is None:
        labels = [lab for members in spec.members for _, lab in members]
    done = expand_batch(spec, results)
    write_part(
        spec.path,
        labels,
        [c for _, c, _ in done],
        [m for _, _, m in done],
        spec.rhos,
        spec.reqs,
    )


def read_part(path, rhos, reqs, n_weeks: int) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``{strategy_key: (counts (3, R, Q, W), complete (R, Q, W))}`` of a part file.

    Raises
    ------
    ValueError
        A strategy of the part does not hold exactly the rows of ``rhos x reqs x weeks``.
    """
    import pandas as pd  # the client's, on --resume: the workers never read parts

    cols = ["strategy_key", "rho_deg", "requirement_arcmin", "week", "complete"]
    df = pd.read_parquet(path, columns=[*cols, *WEEKLY_COLUMNS])
    n_r, n_q = len(rhos), len(reqs)
    n = n_r * n_q * n_weeks
    out = {}
    for key, sub in df.groupby("strategy_key", sort=False):
        i_r = pd.Index(np.asarray(rhos, float)).get_indexer(sub["rho_deg"].to_numpy(float))
        i_q = pd.Index(np.asarray(reqs, float)).get_indexer(
            sub["requirement_arcmin"].to_numpy(float)
        )
        wk = sub["week"].to_numpy(np.int64)
        if len(sub) != n or (i_r < 0).any() or (i_q < 0).any():
            raise ValueError(f"{path}: {key}: not the rows of this sweep")
        if wk.min() < 0 or wk.max() >= n_weeks:
            raise ValueError(f"{path}: {key}: weeks outside 0..{n_weeks - 1}")
        flat = (i_r * n_q + i_q) * n_weeks + wk
        if np.unique(flat).size != flat.size:
            raise ValueError(f"{path}: {key}: duplicated rows")
        counts = np.zeros((3, n))
        complete = np.zeros(n, bool)
        for i, c in enumerate(WEEKLY_COLUMNS):
            counts[i, flat] = sub[c].to_numpy(float)
        complete[flat] = sub["complete"].to_numpy(bool)
        out[str(key)] = (counts.reshape(3, n_r, n_q, n_weeks), complete.reshape(n_r, n_q, n_weeks))
    return out


def finished_strategies(parts_dir) -> int:
    """How many strategies the readable part files in ``parts_dir`` hold."""
    import pyarrow.parquet as pq

    keys = set()
    for p in sorted(Path(parts_dir).glob("*.parquet")) if Path(parts_dir).is_dir() else []:
        if p.name.startswith("."):
            continue
        try:
            col = pq.read_table(p, columns=["strategy_key"]).column("strategy_key")
        except Exception:  # noqa: BLE001 - an unreadable part holds nothing finished
            continue
        keys.update(col.unique().to_pylist())
    return len(keys)
