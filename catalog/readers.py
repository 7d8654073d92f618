"""Reading a local table of any supported format into its raw columns and units.

CDS ReadMe + data (a fast fixed-width reader, with astropy's ``ascii.cds`` as the
fallback), FITS, VOTable, CSV/TSV, Parquet, IPAC and ECSV: each becomes a
:class:`_Raw` (a DataFrame with the file's own column names, their units and the file's
metadata), which :mod:`catalog.normalise` turns into the normalised tables.
"""

from __future__ import annotations

import contextlib
import re
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from catalog.errors import InputError, PointcalError


class _Raw:
    """A table as read from disk: a DataFrame with the original column names + units."""

    def __init__(self, df: pd.DataFrame, units: dict[str, str], meta: dict, label: str):
        self.df = df.reset_index(drop=True)
        self.units = units
        self.meta = meta
        self.label = label  # the file, as named in error messages
        self._lower = {}
        self._twins: dict[str, list] = {}  # names that differ only in case or spaces
        for c in self.df.columns:
            key = str(c).strip().lower()
            if key in self._lower:
                self._twins.setdefault(key, [self._lower[key]]).append(c)
            else:
                self._lower[key] = c

    def find(self, aliases) -> str | None:
        for a in aliases:
            if a in self._lower:
                if a in self._twins:
                    # Fnu_60 and fnu_60 both there: which one is meant cannot be told
                    names = " and ".join(repr(c) for c in self._twins[a])
                    raise InputError(
                        f"{self.label}: columns {names} differ only in letter case or spaces; "
                        "expected one column of that name (names are matched in any case)"
                    )
                return self._lower[a]
        return None

    def unit(self, col) -> str:
        return (self.units.get(col) or "").strip()


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    msg = text[0] if text else type(exc).__name__
    return msg[:200]


def _from_astropy(t, label: str) -> _Raw:
    units = {c: (str(t[c].unit) if t[c].unit is not None else "") for c in t.colnames}
    multi = [c for c in t.colnames if t[c].ndim > 1]
    if multi:
        t.remove_columns(multi)  # vector cells have no place in a one-row-per-source table
    df = t.to_pandas()
    meta = {str(k).lower(): v for k, v in dict(t.meta).items() if not isinstance(v, dict | list)}
    return _Raw(df, units, meta, label)


def _cds_files(path: Path) -> tuple[Path, Path]:
    """(data file, ReadMe) for a CDS table given either of the two paths."""
    if path.name.lower().startswith("readme"):
        readme = path
        text = _read_text(readme)
        described = re.findall(r"Byte-by-byte Description of file:\s*(\S+)", text)
        for name in described:
            for cand in (readme.parent / name, readme.parent / (name + ".gz")):
                if cand.exists():
                    return cand, readme
        raise InputError(
            f"{readme}: CDS ReadMe whose described data file(s) "
            f"({', '.join(described) or 'none found'}) are not beside it"
        )
    for name in ("ReadMe", "README", "Readme", "ReadMe.txt", "README.txt"):
        cand = path.parent / name
        if cand.exists():
            return path, cand
    raise InputError(
        f"{path}: a CDS fixed-width file needs its ReadMe beside it (expected {path.parent}/ReadMe)"
    )


def _read_text(p: Path) -> str:
    try:
        return p.read_text(encoding="latin-1")
    except OSError as exc:
        raise InputError(f"{p}: cannot read ({exc.strerror})") from None


def _readme_records(readme_text: str, data_name: str) -> int | None:
    """Record count the ReadMe's File Summary gives for ``data_name`` (None if absent)."""
    base = data_name.removesuffix(".gz")
    m = re.search(rf"^\s*{re.escape(base)}(?:\.gz)?\s+(\d+)\s+(\d+)\s", readme_text, re.M)
    return int(m.group(2)) if m else None


def _cds_bad_cell(data: Path, readme_text: str) -> str | None:
    """Locate the first non-numeric cell of a numeric CDS column (error path only)."""
    specs = [
        (lo, hi, lab) for lo, hi, kind, _, lab in _cds_specs(readme_text, data.name) if kind != "A"
    ]
    try:
        lines = _data_bytes(data).decode("latin-1").splitlines()
    except InputError:
        return None
    for i, line in enumerate(lines, start=1):  # error path only: a loop is fine here
        for lo, hi, label in specs:
            cell = line[lo:hi].strip()
            if cell:
                try:
                    float(cell)
                except ValueError:
                    return (
                        f"row {i}, column {label} (bytes {lo + 1}-{hi}): {cell!r} is not a number"
                    )
    return None


def _data_bytes(data: Path) -> bytes:
    import gzip

    try:
        blob = data.read_bytes()
        return gzip.decompress(blob) if data.suffix.lower() == ".gz" else blob
    except (OSError, EOFError, gzip.BadGzipFile) as exc:
        raise InputError(f"{data}: cannot read ({_first_line(exc)})") from None


_FMT_RE = re.compile(r"^\s*(\d+)(?:\s*-\s*(\d+))?\s+([AIEF])(\d+)(?:\.\d+)?\s+(\S+)\s+(\S+)", re.M)


def _cds_specs(readme_text: str, data_name: str):
    """(start byte 0-based, end byte, kind, unit, label) of each column of ``data_name``."""
    name = data_name.removesuffix(".gz")
    m = re.search(rf"Byte-by-byte Description of file:[^\n]*\b{re.escape(name)}\b", readme_text)
    if m is None:
        return []
    section = readme_text[m.end() :]
    nxt = section.find("Byte-by-byte Description of file:")
    section = section if nxt < 0 else section[:nxt]
    return [
        (int(g[0]) - 1, int(g[1] or g[0]), g[2], "" if g[4] == "---" else g[4], g[5])
        for g in _FMT_RE.findall(section)
    ]


def _read_cds_fast(data: Path, readme_text: str, label: str) -> _Raw | None:
    """Vectorised fixed-width reader for plain CDS layouts (None: use astropy's)."""
    specs = _cds_specs(readme_text, data.name)
    if not specs:
        return None
    width = max(hi for _, hi, *_ in specs)
    lines = _data_bytes(data).splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    # one row per record, short lines padded with NULs (numpy strips them per field)
    rec = np.array(lines, dtype=f"S{width}")
    u8 = rec.view(np.uint8).reshape(len(rec), width)
    cols, units = {}, {}
    for lo, hi, kind, unit, lab in specs:
        field = np.ascontiguousarray(u8[:, lo:hi]).view(f"S{hi - lo}").ravel()
        field = np.char.strip(field)
        if kind == "A":
            cols[lab] = np.char.decode(field, "latin-1").astype(object)
        else:
            empty = field == b""
            vals = np.where(empty, b"nan", field).astype(np.float64)  # ValueError if bad
            if kind == "I" and not empty.any():
                vals = vals.astype(np.int64)
            cols[lab] = vals
        units[lab] = unit
    return _Raw(pd.DataFrame(cols), units, {}, label)


def _read_cds(path: Path) -> _Raw:
    from astropy.table import Table

    data, readme = _cds_files(path)
    text = _read_text(readme)
    label = f"{data} (with {readme.name})"
    try:
        raw = _read_cds_fast(data, text, label)
        if raw is None:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                t = Table.read(str(data), format="ascii.cds", readme=str(readme))
            raw = _from_astropy(t, label)
    except PointcalError:
        raise
    except Exception as exc:
        where = _cds_bad_cell(data, text)
        detail = where or _first_line(exc)
        raise InputError(
            f"{label}: malformed CDS table: {detail} (expected the byte layout of the ReadMe)"
        ) from None
    expected = _readme_records(text, data.name)
    if expected is not None and len(raw.df) != expected:
        raise InputError(
            f"{label}: {len(raw.df)} records read but the ReadMe lists {expected} "
            "(truncated or wrong file?)"
        )
    return raw


def _leading_comments(p: Path, max_lines: int = 50) -> str:
    """The '#' lines heading a CSV (pointcal writes its synthetic label there)."""
    import gzip

    lines = []
    opener = gzip.open if p.suffix.lower() == ".gz" else open
    with contextlib.suppress(OSError, UnicodeDecodeError), opener(p, "rt", errors="replace") as f:
        for _, line in zip(range(max_lines), f, strict=False):
            if not line.startswith("#"):
                break
            lines.append(line[1:].strip())
    return " ".join(lines)


_DASHES = re.compile(r"^-+$")  # (every cell dashes: a row of empty cells is data)


def _vizier_text_header(p: Path, sep: str) -> tuple[list[int], dict[str, str]]:
    """The lines a VizieR text download puts under its header: ``(skip, units)``.

    VizieR's tab-separated (and CSV) downloads follow the column names with a line of
    units and a line of dashes (``deg``, ``Jy`` ...; ``-------``); neither is data.
    ``skip`` holds their line numbers (0-based, for ``pandas.read_csv(skiprows=...)``),
    ``units`` the unit of each column named on the units line.  A plain table gives
    ``([], {})``.
    """
    import gzip

    opener = gzip.open if p.suffix.lower() == ".gz" else open
    lines: list[tuple[int, str]] = []
    with contextlib.suppress(OSError, UnicodeDecodeError), opener(p, "rt", errors="replace") as f:
        for i, line in enumerate(f):
            if line.startswith("#") or not line.strip():
                continue
            lines.append((i, line.rstrip("\r\n")))
            if len(lines) == 3:
                break
    if len(lines) < 2:
        return [], {}
    names = [c.strip() for c in lines[0][1].split(sep)]

    def dashes(line: str) -> bool:
        cells = [c.strip() for c in line.split(sep)]
        return len(cells) == len(names) and all(_DASHES.match(c) for c in cells)

    if dashes(lines[1][1]):
        return [lines[1][0]], {}
    if len(lines) == 3 and dashes(lines[2][1]):
        cells = [c.strip() for c in lines[1][1].split(sep)]
        if len(cells) == len(names):
            return [lines[1][0], lines[2][0]], {
                n: u for n, u in zip(names, cells, strict=True) if u
            }
    return [], {}


def _read_any(path) -> _Raw:
    """Read a local table of any supported format into a :class:`_Raw`."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such file")
    if p.is_dir():
        readme = p / "ReadMe"
        if readme.exists():
            return _read_cds(readme)
        raise InputError(f"{p}: is a folder (expected a table file or a CDS ReadMe)")
    name = p.name.lower()
    suffixes = [s.lower() for s in p.suffixes]
    ext = (
        suffixes[-2]
        if suffixes and suffixes[-1] == ".gz" and len(suffixes) > 1
        else (suffixes[-1] if suffixes else "")
    )
    if name.startswith("readme") or ext in (".dat", ".txt"):
        return _read_cds(p)
    from astropy.table import Table

    fmt = {
        ".fits": "fits",
        ".fit": "fits",
        ".fts": "fits",
        ".vot": "votable",
        ".votable": "votable",
        ".xml": "votable",
        ".tbl": "ascii.ipac",
        ".ipac": "ascii.ipac",
        ".ecsv": "ascii.ecsv",
    }.get(ext)
    try:
        if ext in (".csv", ".tsv"):
            from catalog.checks import sniff_text_table

            sep = "," if ext == ".csv" else "\t"
            sniff_text_table(p, sep=sep)
            skip, units = _vizier_text_header(p, sep)
            df = pd.read_csv(p, comment="#", sep=sep, low_memory=False, skiprows=skip)
            return _Raw(df, units, {"comments": _leading_comments(p)}, str(p))
        if ext in (".parquet", ".pq"):
            df = pd.read_parquet(p)
            meta = {str(k).lower(): v for k, v in dict(df.attrs).items()}
            return _Raw(df, {}, meta, str(p))
        if fmt is None:
            raise InputError(
                f"{p}: unknown file type {ext or '(no suffix)'!r}; expected a CDS ReadMe or "
                ".dat, .fits, .vot/.xml, .csv, .parquet, .tbl/.ipac or .ecsv"
            )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            kw = {"use_names_over_ids": True} if fmt == "votable" else {}
            t = Table.read(str(p), format=fmt, **kw)
    except PointcalError:
        raise
    except Exception as exc:
        raise InputError(
            f"{p}: unreadable or truncated {fmt or ext.lstrip('.')} file ({_first_line(exc)})"
        ) from None
    return _from_astropy(t, str(p))
