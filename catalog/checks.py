"""Checks of tables at the boundary: what a file *is*, and whether its values make sense.

Two kinds of check shared by every command that reads a table:

* :func:`sniff_text_table` looks at the first and last bytes of a CSV/TSV before a parser
  sees it, so that a gzip file, a ``;``-delimited export, a non-UTF-8 file or a file cut
  short is reported as such (not as "every column missing" or an odd value further on).
* :func:`check_calibrator_values` checks a calibrator table's values (positions in range,
  fluxes physical, errors non-negative, names unique, class known), naming the 1-based row
  and the column of the first bad value.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd

from catalog.errors import InputError

#: No IRAS source is brighter than this at any band (the brightest are ~1e5 Jy): larger
#: values are a unit or a parsing error, not a calibrator.
MAX_FLUX_JY = 1e7
#: Classes of a calibrator catalogue.
CLASSES = ("galactic", "extragalactic")
_GZIP_MAGIC = b"\x1f\x8b"


def _gunzipped_ends(p: Path, kind: str) -> tuple[bytes, int, bytes]:
    """First and last 64 kB and the size of a gzip file's content (read in chunks)."""
    import gzip

    head, tail, size = b"", b"", 0
    try:
        with gzip.open(p, "rb") as fh:
            while chunk := fh.read(1 << 20):
                if len(head) < 65536:
                    head += chunk[: 65536 - len(head)]
                tail = (tail + chunk)[-65536:]
                size += len(chunk)
    except (OSError, EOFError) as exc:
        raise InputError(
            f"{p}: truncated or corrupt gzip file ({exc}); expected a complete gzip-compressed "
            f"{kind} file"
        ) from None
    return head, size, tail


def sniff_text_table(path: str | os.PathLike, sep: str = ",") -> None:
    """Refuse a delimited text file that is not what its name says.

    Raises
    ------
    InputError
        The file is gzip-compressed without a ``.gz`` name (or named ``.gz`` without being
        compressed), not UTF-8 text, delimited by another character than
        ``sep``, or truncated (its last line is cut short).
    """
    p = Path(path)
    kind = "CSV" if sep == "," else "tab-separated"
    try:
        with open(p, "rb") as fh:
            head = fh.read(65536)
            size = fh.seek(0, os.SEEK_END)
            fh.seek(max(size - 65536, 0))
            tail = fh.read()
    except OSError as exc:
        raise InputError(f"{p}: cannot be read ({exc.strerror})") from None
    if p.suffix.lower() == ".gz":
        if not head.startswith(_GZIP_MAGIC):
            raise InputError(
                f"{p}: named .gz but not gzip-compressed; expected a gzip-compressed {kind} "
                f"file (or name it {p.name.removesuffix(p.suffix)})"
            )
        head, size, tail = _gunzipped_ends(p, kind)
    elif head.startswith(_GZIP_MAGIC):
        raise InputError(
            f"{p}: is gzip-compressed, not plain {kind} text; expected an uncompressed file "
            f"(gunzip it, or name it {p.name}.gz)"
        )
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError as exc:
        if exc.start < len(head) - 4:  # not just a character cut at the 64 kB boundary
            line = head[: exc.start].count(b"\n") + 1
            raise InputError(
                f"{p}: line {line}, byte {exc.start + 1}: not UTF-8 text; expected a UTF-8 "
                f"{kind} file"
            ) from None
        text = head[: exc.start].decode("utf-8")
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        return
    header = lines[0]
    if header.count(sep) == 0:
        for other, label in ((";", "';'"), ("\t", "tab"), ("|", "'|'"), (",", "','")):
            if other != sep and header.count(other) >= 2:
                raise InputError(
                    f"{p}: the header is {label}-delimited; expected {kind} (columns "
                    f"separated by {sep!r}); re-export the table with {sep!r} as delimiter"
                )
    n_fields = header.count(sep) + 1
    if size > 0 and not tail.endswith(b"\n") and n_fields > 1:
        last = tail.splitlines()[-1].decode("utf-8", "replace") if tail.strip() else ""
        if last and '"' not in last and last.count(sep) + 1 < n_fields:
            n_rows = None
            if size <= len(head):
                n_rows = len(lines) - 1
            row = f"row {n_rows}" if n_rows else "the last row"
            raise InputError(
                f"{p}: truncated: {row} has {last.count(sep) + 1} of {n_fields} columns and "
                "the file ends without a newline; expected a complete file"
            )


def _first_and_more(bad: np.ndarray) -> tuple[int, str]:
    """The first bad row (0-based) and `` (N more row(s) like it)`` when there are more."""
    n = int(bad.sum())
    return int(np.flatnonzero(bad)[0]), (f" ({n - 1} more row(s) like it)" if n > 1 else "")


def _row_error(where: str, df: pd.DataFrame, bad: np.ndarray, col: str, expected: str):
    i, more = _first_and_more(bad)
    val = df[col].iloc[i]
    val = f"{float(val):g}" if isinstance(val, float | np.floating | np.integer) else repr(val)
    return InputError(f"{where}: row {i + 1}, column {col}: {val}; expected {expected}{more}")


def is_number_text(text: str) -> bool:
    """Whether ``text`` reads as a number (``"7.5"``, ``"1e3"``, ``"nan"``).

    Examples
    --------
    >>> is_number_text("7.5"), is_number_text("precession")
    (True, False)
    """
    try:
        float(text)
    except ValueError:
        return False
    return True


def refuse_repeated_names(names: pd.Series, where: str, column: str) -> None:
    """Raise :class:`InputError` when a source name appears more than once (the first
    such name and up to five of its rows are named: the series' index, 0-based, is the
    row, so a subset of a table keeps its rows' numbers)."""
    dup = names.duplicated(keep=False).to_numpy()
    if dup.any():
        first = names[dup].iloc[0]
        rows = np.asarray(names.index[(names == first).to_numpy()])[:5] + 1
        raise InputError(
            f"{where}: column {column}: {first!r} appears in rows "
            f"{', '.join(map(str, rows))}; expected each source once"
        )


def normalised_classes(values, where: str) -> np.ndarray:
    """The ``class`` values stripped and lower-cased; anything but galactic or
    extragalactic refused naming the first such row (1-based)."""
    s = pd.Series(values).astype(str).str.strip().str.lower()
    bad = ~s.isin(CLASSES).to_numpy()
    if bad.any():
        i, more = _first_and_more(bad)
        raise InputError(
            f"{where}: row {i + 1}, column class: {pd.Series(values).iloc[i]!r}; expected "
            f"{' or '.join(CLASSES)}{more}"
        )
    return s.to_numpy(dtype=object)


def check_path(value, name: str, *, allow_none: bool = False) -> Path | None:
    """``value`` as a :class:`~pathlib.Path` (a str or an ``os.PathLike``).

    Parameters
    ----------
    value : str, os.PathLike or None
        The argument to check.
    name : str
        The parameter's name, for the message.
    allow_none : bool
        Return None for None instead of refusing it.

    Raises
    ------
    InputError
        For anything else (or an empty string), naming ``name`` and what was expected.

    Examples
    --------
    >>> check_path("catalogs", "out_dir")
    PosixPath('catalogs')
    """
    if value is None and allow_none:
        return None
    if isinstance(value, str | os.PathLike):
        try:
            p = Path(value)
        except TypeError:  # an os.PathLike whose path is bytes
            p = None
        if p is not None and str(value).strip():
            return p
    expected = "a file or folder path (str or os.PathLike)" + (" or None" if allow_none else "")
    raise InputError(f"{name}: got {value!r}; expected {expected}")


def as_frame(table, name: str = "catalog", *, path_ok: bool | None = None) -> pd.DataFrame:
    """A pandas DataFrame of ``table``: a DataFrame as it is, an astropy Table converted.

    Parameters
    ----------
    table : pandas.DataFrame or astropy.table.Table
        The table.
    name : str
        The argument's name, for the message.
    path_ok : bool, optional
        Whether the caller also takes a file path (said in the message); None: the message
        says "where one is accepted".

    Raises
    ------
    InputError
        For anything else, naming the argument and what was expected.
    """
    if isinstance(table, pd.DataFrame):
        return table
    if hasattr(table, "to_pandas") and hasattr(table, "colnames"):  # an astropy Table
        meta = {str(k): v for k, v in dict(getattr(table, "meta", {}) or {}).items()}
        df = table.to_pandas()
        df.attrs.update(meta)
        for k, v in _pointcal_marks(meta).items():
            df.attrs.setdefault(k, v)
        return df
    also = {None: " (or a file path where one is accepted)", True: " or a file path", False: ""}
    raise InputError(
        f"{name}: got {type(table).__name__}; expected a pandas DataFrame or an astropy Table"
        + also[path_ok]
    )


def _pointcal_marks(meta: dict) -> dict:
    """``sky`` and ``provenance`` from what pointcal's own files carry in the meta of an
    astropy Table read from them (FITS keywords ``SKY``, ``SYNTHETIC``, ``PROVJSON``; the
    VOTable description), so that a synthetic catalogue read with ``Table.read`` is still
    labelled synthetic."""
    import json  # noqa: PLC0415

    up = {k.upper(): v for k, v in meta.items()}
    out: dict = {}
    try:
        prov = json.loads(up["PROVJSON"]) if "PROVJSON" in up else None
    except (TypeError, ValueError):
        prov = None
    if prov is None:
        # a pointcal CSV read with Table.read(..., comment="#"): its "# provenance: {...}"
        # line is among the comments
        comments = up.get("COMMENTS")
        for line in comments if isinstance(comments, list | tuple) else ():
            text = str(line).strip()
            if text.startswith("provenance: "):
                try:
                    prov = json.loads(text[len("provenance: ") :])
                except ValueError:
                    prov = None
                break
    if isinstance(prov, dict):
        out["provenance"] = prov
    sky = str(up.get("SKY", "")).strip().lower()
    described = str(up.get("DESCRIPTION", ""))
    if sky not in ("synthetic", "iras", "local"):
        sky = ""
        if str(up.get("SYNTHETIC", "")).strip().lower() == "true" or (
            described.startswith("pointcal") and "SYNTHETIC SKY" in described
        ):
            sky = "synthetic"
        elif isinstance(prov, dict) and prov.get("sky"):
            sky = str(prov["sky"])
    if sky:
        out["sky"] = sky
    return out


_MISSING_TEXT = ("", "nan", "null", "none", "--", "<na>")


def _numbers(col: pd.Series, where: str, name: str, expected: str) -> np.ndarray:
    """A text column as floats; a cell that is neither a number nor empty is an error."""
    v = pd.to_numeric(col, errors="coerce").to_numpy(dtype=float, na_value=np.nan)
    text = col.astype(str).str.strip()
    bad = np.isnan(v) & ~col.isna().to_numpy() & ~text.str.lower().isin(_MISSING_TEXT).to_numpy()
    if bad.any():
        i, more = _first_and_more(bad)
        raise InputError(
            f"{where}: row {i + 1}, column {name}: {text.iloc[i]!r} is not a number; expected "
            f"{expected}, or empty for none{more}"
        )
    return v


#: Largest disagreement (deg) between a catalogue's ecliptic or galactic columns and the
#: ones its position gives: 1 arcsec (the builder's own agree to ~1e-10 deg).
COORDINATE_TOLERANCE_DEG = 1.0 / 3600.0


def _check_derived_coordinates(df: pd.DataFrame, where: str) -> None:
    """``elon/elat`` and ``glon/glat`` columns, when present, must be those of ``ra/dec``
    (the planner uses them as given: a column left stale by an edit would move sources)."""
    pairs = [(lo, la, f) for lo, la, f in (("elon_deg", "elat_deg", "ecl"), ("glon_deg", "glat_deg", "gal"))
             if lo in df.columns and la in df.columns]  # fmt: skip
    if not pairs or not {"ra_deg", "dec_deg"} <= set(df.columns) or len(df) == 0:
        return
    import astropy.units as u
    from astropy.coordinates import FK5, BarycentricTrueEcliptic, SkyCoord

    c = SkyCoord(
        ra=pd.to_numeric(df["ra_deg"], errors="coerce").to_numpy(float) * u.deg,
        dec=pd.to_numeric(df["dec_deg"], errors="coerce").to_numpy(float) * u.deg,
        frame=FK5(equinox="J2000"),
    )
    for lon_c, lat_c, frame in pairs:
        if frame == "ecl":
            t = c.transform_to(BarycentricTrueEcliptic(equinox="J2000"))
            lon, lat, name = t.lon.deg, t.lat.deg, "ecliptic (BarycentricTrueEcliptic, J2000)"
        else:
            lon, lat, name = c.galactic.l.deg, c.galactic.b.deg, "galactic"
        got_lon = pd.to_numeric(df[lon_c], errors="coerce").to_numpy(float)
        got_lat = pd.to_numeric(df[lat_c], errors="coerce").to_numpy(float)
        dlon = np.abs((got_lon - lon + 180.0) % 360.0 - 180.0) * np.cos(np.radians(lat))
        off = np.hypot(dlon, got_lat - lat)
        bad = ~(off <= COORDINATE_TOLERANCE_DEG)
        if bad.any():
            i, more = _first_and_more(bad)
            raise InputError(
                f"{where}: row {i + 1}, columns {lon_c}/{lat_c}: {got_lon[i]:.6g}/"
                f"{got_lat[i]:.6g} deg are {off[i] * 3600:.3g} arcsec from the {name} "
                f"coordinates of its ra_deg/dec_deg ({lon[i]:.6g}/{lat[i]:.6g}); expected the "
                f"same position (remove {lon_c}/{lat_c} to have them computed){more}"
            )


def check_calibrator_values(df: pd.DataFrame, where: str) -> None:
    """Check a calibrator table's values; raise naming the first bad row (1-based) and column.

    Checked: ``class`` is galactic or extragalactic; names are unique; ``ra_deg`` in
    [0, 360], ``dec_deg`` in [-90, 90] (likewise the ecliptic and galactic coordinates
    when present, and those must be the coordinates of ``ra/dec``, within
    :data:`COORDINATE_TOLERANCE_DEG`); fluxes ``s*_jy`` are numbers not beyond :data:`MAX_FLUX_JY` (a flux
    <= 0 marks a source without flux); errors ``e_*`` are numbers, not negative. Missing
    values (empty, NaN) are left to the callers' own rules.

    Two repairs are made in place, so that every later step reads one spelling: ``class``
    values are stripped and lower-cased (``" Galactic"`` -> ``"galactic"``), and a flux
    or error column read as text (a CSV edited by hand) is converted to numbers.

    Raises
    ------
    InputError
        ``<where>: row N, column C: <value>; expected ...``.
    """
    if "class" in df.columns:
        cls = normalised_classes(df["class"], where)
        if not (cls == df["class"].to_numpy()).all():
            df["class"] = cls
    if "name" in df.columns:
        refuse_repeated_names(df["name"].astype(str).reset_index(drop=True), where, "name")
    ranges = {
        "ra_deg": (0.0, 360.0),
        "dec_deg": (-90.0, 90.0),
        "elon_deg": (-360.0, 360.0),
        "elat_deg": (-90.0, 90.0),
        "glon_deg": (-360.0, 360.0),
        "glat_deg": (-90.0, 90.0),
    }
    for col, (lo, hi) in ranges.items():
        if col not in df.columns:
            continue
        v = pd.to_numeric(df[col], errors="coerce").to_numpy(float)
        bad = ~np.isfinite(v) | (v < lo) | (v > hi)
        if bad.any():
            raise _row_error(where, df, bad, col, f"a finite angle in [{lo:g}, {hi:g}] deg")
    _check_derived_coordinates(df, where)
    for col in df.columns:
        c = str(col)
        is_flux = c.startswith("s") and c.endswith("_jy") and c[1:-3].isdigit()
        is_err = c.startswith("e_")
        if not (is_flux or is_err):
            continue
        if not pd.api.types.is_numeric_dtype(df[col].dtype):
            what = "a flux density in Jy" if is_flux else "an uncertainty"
            df[col] = _numbers(df[col], where, c, what)
        v = df[col].to_numpy(float)
        with np.errstate(invalid="ignore"):
            # a flux <= 0 or missing is a source without flux (skipped by the planner)
            bad = (v > MAX_FLUX_JY) | np.isposinf(v) if is_flux else (v < 0) | np.isinf(v)
        if bad.any():
            expected = f"a flux density <= {MAX_FLUX_JY:g} Jy" if is_flux else "an uncertainty >= 0"
            raise _row_error(where, df, bad, col, expected)
