"""Write (and read back) the calibrator catalogue: FITS, Parquet, CSV, VOTable.

Every file records where its sources came from (the provenance of
:func:`catalog.build.build_catalog`) and whether the sky is synthetic:

- FITS: header keywords ``SKY`` (``SYNTHETIC`` | ``IRAS`` | ``LOCAL``), ``SYNTHETIC``
  (T/F), ``PSCSRC``, ``PSCZSRC``, ``ORIGIN``, and the whole provenance as JSON in
  ``PROVJSON`` (long-string CONTINUE cards); units in ``TUNITn``.
- Parquet: schema metadata ``pointcal`` (provenance JSON) and ``pointcal_units``.
- CSV: ``# `` comment lines first: source (and ``SYNTHETIC SKY`` when synthetic),
  provenance JSON, units JSON; then a plain CSV header.
- VOTable: ``INFO`` elements (sky, synthetic, psc_source, ...), a table description and
  ``unit`` on every FIELD.

All files of one call are written to temporary names and renamed only when every one of
them has been written, so a failure leaves no partial output.
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from catalog.atomic import atomic_path, ensure_writable_dir
from catalog.errors import InputError, OutputError

CATALOG_STEM = "calibrators"
FLAGGED_NAME = "psc_flagged.parquet"
FORMATS: dict[str, str] = {"fits": ".fits", "parquet": ".parquet", "csv": ".csv", "vot": ".vot"}

#: Columns holding text (kept as strings on every round trip).
STRING_COLUMNS = frozenset(
    {
        "name",
        "cc_12",
        "cc_25",
        "cc_60",
        "cc_100",
        "class",
        "pscz_id",
        "sed_model",
        "sed_flag",
        "synth_pop",
        "idtype",
    }
)

_COLUMN_DOC: dict[str, str] = {
    "name": "IRAS PSC name (B1950 HHMMm+DDMM)",
    "ra_deg": "right ascension J2000",
    "dec_deg": "declination J2000",
    "elon_deg": "ecliptic longitude (BarycentricTrueEcliptic, equinox J2000)",
    "elat_deg": "ecliptic latitude (BarycentricTrueEcliptic, equinox J2000)",
    "glon_deg": "galactic longitude",
    "glat_deg": "galactic latitude",
    "cut_cc60": "passes: 60 um correlation grade A",
    "cut_cc100": "passes: 100 um correlation grade A or B",
    "cut_limits": "passes: neither S60 nor S100 an upper limit",
    "cut_colour": "passes: log10(S100/S60) > -0.3",
    "selected": "passes every cut",
    "class": "galactic | extragalactic (extragalactic = in PSCz)",
    "pscz_id": "PSCz identifier (empty when not in PSCz)",
    "sed_model": "two_component | calibrated | greybody | none",
    "sed_flag": "how/why of the SED solve",
    "t_warm_k": "warm-component temperature (two-component model)",
    "t_k": "greybody temperature",
    "t_cold_k": "cold-component temperature (calibrated galaxy model)",
    "n_warm": "warm-component normalisation N_w (S = N x^(beta+3)/(exp(h nu/kT)-1), x = nu/1 THz)",
    "n_cold": "cold-component normalisation N_c (same convention as n_warm)",
    "n_grey": "greybody normalisation N (same convention as n_warm)",
    "mc_ok_frac": "fraction of the Monte Carlo draws with a physical SED solution "
    "(s*_err_jy is NaN when fewer than 10 draws had one)",
}

#: SED normalisations: Jy, in the convention of catalog.sed (frequencies in units of 1 THz).
SED_NORM_COLUMNS = frozenset({"n_warm", "n_cold", "n_grey"})
for _b in (12, 25, 60, 100):
    _COLUMN_DOC[f"fnu_{_b}"] = f"IRAS {_b} um flux density (nu^-1 convention)"
    _COLUMN_DOC[f"e_fnu_{_b}"] = f"1-sigma uncertainty of fnu_{_b}"
    _COLUMN_DOC[f"q_{_b}"] = f"{_b} um flux quality (3 high, 2 moderate, 1 upper limit)"
    _COLUMN_DOC[f"cc_{_b}"] = f"{_b} um correlation-coefficient grade (A best .. E)"
for _f in (353, 545, 857):
    _COLUMN_DOC[f"s{_f}_jy"] = f"predicted monochromatic flux at {_f} GHz"
    _COLUMN_DOC[f"s{_f}_err_jy"] = f"1-sigma uncertainty of s{_f}_jy (Monte Carlo)"
    _COLUMN_DOC[f"s{_f}_band_jy"] = f"predicted colour-corrected band flux at {_f} GHz"
    _COLUMN_DOC[f"snr_{_f}"] = f"s{_f}_jy / binned-ring noise at {_f} GHz"


def column_unit(col: str) -> str | None:
    """Physical unit of a catalogue column (None when dimensionless or a label)."""
    col = str(col)
    if col.endswith("_deg"):
        return "deg"
    if col.startswith(("fnu_", "e_fnu_")) or col.endswith("_jy"):
        return "Jy"
    if col.endswith("_k"):
        return "K"
    if col in SED_NORM_COLUMNS:  # greybody normalisations N: Jy (convention of catalog.sed)
        return "Jy"
    return None


def column_units(columns: Iterable[str]) -> dict[str, str]:
    """``{column: unit}`` for the columns that have one."""
    return {c: u for c in columns if (u := column_unit(c)) is not None}


def provenance_line(provenance: Mapping) -> str:
    """One human line: where the sources came from, ``SYNTHETIC SKY`` when synthetic."""
    _check_provenance(provenance)
    sky = str(provenance.get("sky", "unknown"))
    src = provenance.get("psc_source", "")
    if sky == "synthetic":
        return f"SYNTHETIC SKY ({src}): not the real IRAS PSC"
    return f"sky={sky.upper()} PSC: {src}; PSCz: {provenance.get('pscz_source', '')}"


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, Path):
        return str(obj)
    if obj is None or isinstance(obj, (str, int, float, bool)):
        return obj
    return str(obj)


def _prov_json(provenance: Mapping) -> str:
    return json.dumps(_jsonable(dict(provenance)), sort_keys=True)


def _to_astropy(df: pd.DataFrame):
    from astropy.table import Column, Table

    t = Table()
    for c in df.columns:
        s = df[c]
        if c in STRING_COLUMNS or s.dtype == object or pd.api.types.is_string_dtype(s.dtype):
            data = np.asarray(s.fillna("").astype(str).to_numpy(dtype=str))
            if data.size == 0:
                data = data.astype("U1")
        else:
            data = s.to_numpy()
            if data.dtype == np.int8:
                # Neither FITS (astropy would write it as logical) nor VOTable has a
                # signed byte.
                data = data.astype(np.int16)
        t[c] = Column(data, unit=column_unit(c), description=_COLUMN_DOC.get(c))
    return t


def _fits_header_meta(provenance: Mapping) -> dict:
    sky = str(provenance.get("sky", "unknown"))
    return {
        "SKY": sky.upper(),
        # 9 letters: astropy writes (and reads back) it as a HIERARCH card.
        "HIERARCH SYNTHETIC": sky == "synthetic",
        "PSCSRC": str(provenance.get("psc_source", "")),
        "PSCZSRC": str(provenance.get("pscz_source", "")),
        "ORIGIN": "pointcal",
        "PROVJSON": _prov_json(provenance),
    }


def _write_fits(df, path, provenance):
    from astropy.io import fits

    t = _to_astropy(df)
    hdu = fits.table_to_hdu(t)
    hdu.name = "CALIBRATORS"
    for k, v in _fits_header_meta(provenance).items():
        hdu.header[k] = v
    hdu.header["COMMENT"] = provenance_line(provenance)
    primary = fits.PrimaryHDU()
    for k in ("SKY", "HIERARCH SYNTHETIC", "ORIGIN"):
        primary.header[k] = hdu.header[k.replace("HIERARCH ", "")]
    fits.HDUList([primary, hdu]).writeto(path)


def _write_vot(df, path, provenance):
    """VOTable 1.4 with a BINARY (base64) stream built with numpy.

    astropy's own writer formats row by row (seconds for ~10^4 rows x 50 columns); the
    BINARY serialisation of fixed-width fields is one big-endian structured array, so it is
    written in one go. astropy still writes the header (FIELDs with units, INFOs), and reads
    the file back (tested).
    """
    import base64
    import io

    from astropy.io.votable import from_table
    from astropy.io.votable.tree import Info

    t = _to_astropy(df)
    rec_fields = []
    for c in t.colnames:
        col = t[c]
        if col.dtype.kind == "U":
            data = np.char.encode(np.asarray(col), "utf-8")
            width = max(int(data.dtype.itemsize), 1)
            t[c] = type(col)(data.astype(f"S{width}"), unit=col.unit, description=col.description)
            rec_fields.append((c, f"S{width}"))
        elif col.dtype.kind == "b":
            rec_fields.append((c, "S1"))
        else:
            rec_fields.append((c, col.dtype.newbyteorder(">").str))
    vot = from_table(t[:0])
    table = vot.get_first_table()
    table.format = "binary"
    for fld in table.fields:
        if fld.datatype == "bit":
            fld.datatype = "boolean"  # one byte 'T'/'F' per value, not packed bits
    sky = str(provenance.get("sky", "unknown"))
    infos = {
        "sky": sky,
        "synthetic": str(sky == "synthetic").lower(),
        "provenance": _prov_json(provenance),
    }
    for k, v in infos.items():
        vot.infos.append(Info(name=k, value=v))
    table.description = f"pointcal calibrator catalogue; {provenance_line(provenance)}"

    rec = np.empty(len(t), dtype=rec_fields)
    for c, _ in rec_fields:
        v = np.asarray(t[c])
        rec[c] = np.where(v, b"T", b"F") if v.dtype.kind == "b" else v
    stream = base64.encodebytes(rec.tobytes()).decode("ascii")
    buf = io.BytesIO()
    vot.to_xml(buf)
    xml = buf.getvalue().decode("utf-8")
    cut = xml.rindex("</TABLE>")
    data = f'<DATA><BINARY><STREAM encoding="base64">\n{stream}</STREAM></BINARY></DATA>\n'
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(xml[:cut] + data + xml[cut:])


def _write_parquet(df, path, provenance):
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(df, preserve_index=False)
    meta = dict(table.schema.metadata or {})
    meta[b"pointcal"] = _prov_json(provenance).encode()
    meta[b"pointcal_units"] = json.dumps(column_units(df.columns)).encode()
    pq.write_table(table.replace_schema_metadata(meta), path)


def _write_csv(df, path, provenance):
    # pyarrow's CSV writer is ~10x faster than pandas' and writes shortest round-trip
    # floats (exact read-back); booleans come out as true/false.
    import pyarrow as pa
    import pyarrow.csv as pacsv

    lines = [
        f"# pointcal calibrator catalogue; {provenance_line(provenance)}",
        f"# provenance: {_prov_json(provenance)}",
        f"# units: {json.dumps(column_units(df.columns))}",
    ]
    table = pa.Table.from_pandas(df, preserve_index=False)
    with open(path, "wb") as fh:
        fh.write(("\n".join(lines) + "\n").encode("utf-8"))
        pacsv.write_csv(table, fh, pacsv.WriteOptions(quoting_style="needed"))


_WRITERS = {"fits": _write_fits, "parquet": _write_parquet, "csv": _write_csv, "vot": _write_vot}


def _check_provenance(provenance, name: str = "provenance") -> None:
    if not isinstance(provenance, Mapping):
        raise InputError(
            f"{name}: got {type(provenance).__name__}; expected a mapping (dict) such as "
            "{'sky': 'synthetic', 'psc_source': ...}"
        )


def _formats_list(formats) -> list[str]:
    """``formats`` as a list of names: one name (a str) is a list of one."""
    if isinstance(formats, str):
        formats = [formats]
    try:
        formats = list(formats)
    except TypeError:
        raise InputError(
            f"formats: got {formats!r}; expected a format name or names from {list(FORMATS)}"
        ) from None
    unknown = [f for f in formats if not isinstance(f, str) or f not in FORMATS]
    if unknown:
        raise InputError(f"formats: unknown {unknown}; expected some of {list(FORMATS)}")
    return list(dict.fromkeys(formats))  # each once


def write_catalog(
    df: pd.DataFrame,
    out_dir: str | os.PathLike,
    *,
    provenance: Mapping | None = None,
    flagged: pd.DataFrame | None = None,
    formats: str | Iterable[str] = tuple(FORMATS),
) -> dict[str, Path]:
    """Write ``calibrators.{fits,parquet,csv,vot}`` (and ``psc_flagged.parquet``) atomically.

    Parameters
    ----------
    df : pandas.DataFrame or astropy.table.Table
        The catalogue (selected sources); a Table is converted
        (:func:`catalog.checks.as_frame`, which keeps pointcal's marks).
    out_dir : path
        Output folder (created if needed; removed again when the write fails).
    provenance : mapping, optional
        At least ``sky`` ("iras" | "synthetic" | "local") and ``psc_source``; recorded in
        every file. Default: the provenance ``df`` carries (``df.attrs["provenance"]``, as
        :func:`read_catalog` and :func:`catalog.build.build_catalog` set it); an error when
        it carries none.
    flagged : pandas.DataFrame or astropy.table.Table, optional
        The whole input with every flag; written as ``psc_flagged.parquet`` when given.
    formats : str or iterable of str
        One of ``fits, parquet, csv, vot``, or several.

    Returns
    -------
    dict
        ``{"fits": Path, ..., "flagged": Path}``.

    Raises
    ------
    InputError
        A bad argument (named), before anything is created.
    OutputError
        When the folder cannot be created/written or a file cannot be written; then no new
        file is left behind (every file is renamed into place only after all succeed).

    Examples
    --------
    >>> paths = write_catalog(cat, "catalogs", provenance={"sky": "synthetic"})  # doctest: +SKIP
    """
    from catalog.atomic import _missing_ancestors
    from catalog.checks import as_frame, check_path

    df = as_frame(df, "write_catalog(df)", path_ok=False)
    if flagged is not None:
        flagged = as_frame(flagged, "write_catalog(flagged)", path_ok=False)
    if provenance is None:
        provenance = df.attrs.get("provenance")
        if provenance is None:
            raise InputError(
                "provenance: got None and df carries none (df.attrs['provenance']); expected "
                "a mapping such as {'sky': 'synthetic', 'psc_source': ...}: every file "
                "records where its sources came from"
            )
    _check_provenance(provenance)
    formats = _formats_list(formats)
    if not formats and flagged is None:
        raise InputError(
            f"formats: got none and no flagged table; expected at least one of {list(FORMATS)}"
        )
    out_path = check_path(out_dir, "out_dir")
    created = _missing_ancestors(out_path)
    try:
        out = ensure_writable_dir(out_path)
    except BaseException:
        # (mkdir made the parents, then failed on the last one: they go too)
        _remove_empty(created)
        raise
    targets: dict[str, Path] = {f: out / f"{CATALOG_STEM}{FORMATS[f]}" for f in formats}
    if flagged is not None:
        targets["flagged"] = out / FLAGGED_NAME
    # a target that is a folder would fail its rename after others were renamed: refused
    # before anything is written, so the set is whole or untouched
    taken = [p for p in targets.values() if p.is_dir()]
    if taken:
        _remove_empty(created)
        raise OutputError(
            f"output folder {out}: {taken[0]} is a folder; expected a file name free for the "
            "catalogue (remove or rename that folder); no file was written"
        )
    try:
        with contextlib.ExitStack() as stack:
            tmps = {k: stack.enter_context(atomic_path(p)) for k, p in targets.items()}
            for k, tmp in tmps.items():
                if k == "flagged":
                    _write_parquet(flagged, tmp, provenance)
                else:
                    _WRITERS[k](df, tmp, provenance)
    except BaseException as exc:
        _remove_empty(created)
        if isinstance(exc, OSError):
            raise OutputError(
                f"output folder {out}: cannot write the catalogue ({exc.strerror or exc}); "
                "no file was written"
            ) from None
        raise
    return targets


def _remove_empty(created) -> None:
    """The folders a failed write made, left empty, go too (deepest first)."""
    for d in created:
        with contextlib.suppress(OSError):
            d.rmdir()


# ----------------------------------------------------------------------------------------
# Reading back


def _restore_strings(df: pd.DataFrame) -> pd.DataFrame:
    for c in df.columns:
        if c in STRING_COLUMNS:
            df[c] = df[c].fillna("").astype(str)
    return df


def _attrs_from_prov(df: pd.DataFrame, prov: dict) -> pd.DataFrame:
    df.attrs["provenance"] = prov
    df.attrs["sky"] = prov.get("sky", "unknown")
    df.attrs["source"] = prov.get("psc_source", "")
    df.attrs["synthetic"] = prov.get("sky") == "synthetic"
    return df


def read_provenance(path: str | os.PathLike) -> dict | None:
    """Provenance recorded in a pointcal output file, or None when it has none."""
    from catalog.checks import check_path

    p = check_path(path, "path")
    suf = p.suffix.lower()
    try:
        if suf == ".parquet":
            import pyarrow.parquet as pq

            meta = pq.read_schema(p).metadata or {}
            raw = meta.get(b"pointcal")
            return json.loads(raw) if raw else None
        if suf in (".fits", ".fit", ".fts"):
            import warnings

            from astropy.io import fits

            # astropy warns (on stderr) about a truncated file, or drops an extension cut
            # short, and goes on: a file whose size is not where its last HDU ends is refused
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                with fits.open(p) as hdul:
                    end = max(h._data_offset + h._data_size for h in hdul)
                    if end != p.stat().st_size:
                        raise InputError(
                            f"{p}: unreadable or truncated fits file ({p.stat().st_size:,} "
                            f"bytes where its headers and data end at {end:,}); expected a "
                            "whole catalogue file"
                        )
                    for h in hdul:
                        if "PROVJSON" in h.header:
                            return json.loads(h.header["PROVJSON"])
            return None
        if suf == ".csv":
            from catalog.checks import sniff_text_table

            sniff_text_table(p)  # gzip, other delimiter, not UTF-8, truncated: say so
            with open(p, encoding="utf-8") as fh:
                for line in fh:
                    if not line.startswith("#"):
                        break
                    if line.startswith("# provenance: "):
                        return json.loads(line[len("# provenance: ") :])
            return None
        if suf in (".vot", ".xml", ".votable"):
            from astropy.io.votable import parse

            vot = parse(str(p))
            for info in vot.infos:
                if info.name == "provenance":
                    return json.loads(info.value)
            return None
    except InputError:
        raise
    except (OSError, ValueError) as exc:
        if suf in (".fits", ".fit", ".fts"):
            raise InputError(f"{p}: unreadable or truncated fits file ({exc})") from None
        raise InputError(f"{p}: cannot be read as a pointcal catalogue ({exc})") from None
    return None


def read_catalog(path: str | os.PathLike) -> pd.DataFrame:
    """Read a file written by :func:`write_catalog` back into a DataFrame.

    ``attrs`` get ``sky``, ``synthetic``, ``source`` and the full ``provenance``.

    Raises
    ------
    InputError
        When the file is missing, unreadable, or not a pointcal catalogue.

    Examples
    --------
    >>> cat = read_catalog("catalogs/calibrators.parquet")  # doctest: +SKIP
    """
    from catalog.checks import check_path

    p = check_path(path, "path")
    if p.is_dir():
        raise InputError(
            f"{p}: is a folder; expected a catalogue file written by 'pointcal catalog build' "
            f"(e.g. {p / 'calibrators.parquet'})"
        )
    if not p.is_file():
        raise InputError(
            f"{p}: no such file; expected a catalogue written by 'pointcal catalog build'"
        )
    prov = read_provenance(p)
    if prov is None:
        raise InputError(
            f"{p}: not a pointcal catalogue (no pointcal provenance); expected a file written "
            "by 'pointcal catalog build'"
        )
    suf = p.suffix.lower()
    try:
        if suf == ".parquet":
            df = pd.read_parquet(p)
        elif suf in (".fits", ".fit", ".fts"):
            from astropy.table import Table

            df = Table.read(p, hdu="CALIBRATORS").to_pandas()
        elif suf == ".csv":
            dtype = dict.fromkeys(STRING_COLUMNS, str)
            df = pd.read_csv(p, comment=None, skiprows=_csv_comment_lines(p), dtype=dtype)
        else:
            from astropy.table import Table

            df = Table.read(p, format="votable").to_pandas()
    except (OSError, ValueError, KeyError) as exc:
        raise InputError(f"{p}: cannot be read as a pointcal catalogue ({exc})") from None
    df = _restore_strings(df)
    return _attrs_from_prov(df, prov)


def _csv_comment_lines(path: Path) -> int:
    n = 0
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            if not line.startswith("#"):
                break
            n += 1
    return n
