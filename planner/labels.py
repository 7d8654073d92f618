"""Labels carried by every output table: which sky and which channel a result is about.

A plan made on the synthetic sky must say so wherever its numbers travel.  CSV tables carry
``sky`` and ``channel`` columns (plain ``pandas.read_csv`` shows them); Parquet files carry
them in the schema metadata, under keys that each reader shows:

- ``pointcal.sky``, ``pointcal.channel``, ``pointcal.label``: plain strings
  (``pyarrow.parquet.read_schema(path).metadata``, ``polars.read_parquet_metadata(path)``);
- ``PANDAS_ATTRS``: the same as JSON, which ``pandas.read_parquet`` puts in ``df.attrs``.
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # only tables passed in: a sweep's workers use dictionary_columns alone
    import pandas as pd

#: The label every output of a synthetic-sky plan carries.
SYNTHETIC_LABEL = "SYNTHETIC SKY: not a prediction for the real sky"


def sky_label(sky) -> str:
    """One line saying which sky a result is about.

    Examples
    --------
    >>> sky_label("synthetic")
    'SYNTHETIC SKY: not a prediction for the real sky'
    >>> sky_label("iras")
    'iras sky'
    """
    sky = str(sky)
    return SYNTHETIC_LABEL if sky == "synthetic" else f"{sky} sky"


def labels(sky, channel) -> dict[str, str]:
    """``{"sky", "channel", "label"}`` for an output table."""
    return {"sky": str(sky), "channel": str(channel), "label": sky_label(sky)}


def with_label_columns(df: pd.DataFrame, sky, channel) -> pd.DataFrame:
    """A copy of ``df`` with ``sky`` and ``channel`` columns appended (for CSV files)."""
    out = df.copy()
    out["sky"] = str(sky)
    out["channel"] = str(channel)
    return out


def dictionary_columns(table) -> list[str]:
    """Columns of an Arrow ``table`` worth dictionary-encoding in Parquet: the strings.

    The sweep's weekly tables repeat each strategy's key and name on every row, but their counts
    are nearly all distinct floats: dictionary-encoding those (pyarrow's default for every
    column) only to fall back to plain encoding took ~40 % of a write, for a file ~10 %
    smaller. The values read back are the same either way.
    """
    import pyarrow as pa

    return [
        f.name
        for f in table.schema
        if pa.types.is_string(f.type)
        or pa.types.is_large_string(f.type)
        or pa.types.is_dictionary(f.type)
    ]


def write_labelled_parquet(
    df: pd.DataFrame, path, lab: dict, extra: dict | None = None, *, use_dictionary=True
) -> None:
    """Write ``df`` to Parquet at ``path`` with the labels ``lab`` in the schema metadata.

    ``extra`` maps further metadata keys (str) to JSON-serialisable values.
    ``use_dictionary``: as for ``pyarrow.parquet.write_table``, or ``"strings"`` for the
    string columns only (faster for large tables of distinct floats; same values read
    back).
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    plain = df.copy(deep=False)  # only the attrs differ (they go into the metadata below)
    plain.attrs = {}
    table = pa.Table.from_pandas(plain, preserve_index=False)
    if isinstance(use_dictionary, str) and use_dictionary == "strings":
        use_dictionary = dictionary_columns(table)
    meta = dict(table.schema.metadata or {})
    for k, v in lab.items():
        meta[f"pointcal.{k}".encode()] = str(v).encode()
    meta[b"PANDAS_ATTRS"] = json.dumps(dict(lab)).encode()
    for k, v in (extra or {}).items():
        meta[str(k).encode()] = json.dumps(v, default=str).encode()
    pq.write_table(table.replace_schema_metadata(meta), path, use_dictionary=use_dictionary)


__all__ = [
    "SYNTHETIC_LABEL",
    "dictionary_columns",
    "labels",
    "sky_label",
    "with_label_columns",
    "write_labelled_parquet",
]
