"""The ways IRAS data gets in: VizieR download (cached), local files, or the synthetic sky.

Every path ends in the same normalised tables (see ``notes/IFACES.md``):

* PSC: ``name``, ``ra_deg``, ``dec_deg`` (J2000), ``fnu_12 ... fnu_100`` (Jy),
  ``e_fnu_12 ... e_fnu_100`` (1-sigma, Jy), ``q_12 ... q_100`` (int8: 3 high,
  2 moderate, 1 upper limit), ``cc_12 ... cc_100`` ('A'..'E'), plus the extras
  ``nhcon, confuse, hsdflag, cirr1, cirr2, cirr3, nid, idtype`` when present.
* PSCz: ``pscz_id``, ``iras_name`` (PSC name format, may be empty), ``ra_deg``,
  ``dec_deg`` (J2000), plus ``cz`` when present.

``df.attrs`` carries ``sky`` ("iras" | "synthetic" | "local") and ``source`` (a human
string). Every problem a user can cause is raised as one line: :class:`InputError` for a
bad file/row/column, :class:`ServiceError` for an unreachable or misbehaving VizieR.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import json
import re
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from catalog.atomic import atomic_path, atomic_write_text
from catalog.conf import conf, vizier_cache_dir
from catalog.errors import InputError, PointcalError, ServiceError

__all__ = [
    "BANDS",
    "PSC_VIZIER_COLUMNS",
    "download_psc",
    "download_pscz",
    "has_cached",
    "load_psc",
    "load_pscz",
    "normalise_iras_name",
    "normalise_psc",
    "normalise_pscz",
    "resolve_inputs",
]

#: IRAS bands (micron) in the order used by every column name.
BANDS = ("12", "25", "60", "100")

#: Columns asked of VizieR II/125/main (names as in the II/125 ReadMe); ``_RAJ2000`` and
#: ``_DEJ2000`` are positions VizieR computes in J2000 from the native B1950 ones.
PSC_VIZIER_COLUMNS = [
    "_RAJ2000",
    "_DEJ2000",
    "IRAS",
    *[f"Fnu_{b}" for b in BANDS],
    *[f"q_Fnu_{b}" for b in BANDS],
    *[f"e_Fnu_{b}" for b in BANDS],
    *[f"CC_{b}" for b in BANDS],
    "NHcon",
    "Confuse",
    "HSDFlag",
    "Cirr1",
    "Cirr2",
    "Cirr3",
    "NID",
    "IDType",
]

#: The PSCz table is small (18,351 rows): ask for all its columns (VizieR ``**``) and let
#: the normaliser find the identifier, the PSC name and the position by their aliases.
PSCZ_VIZIER_COLUMNS = ["**", "_RAJ2000", "_DEJ2000"]

# Accepted input column names (compared lower-case), first match wins. VizieR II/125
# labels, IRSA ``iraspsc`` names, and pointcal's own normalised names.
_NAME = ("name", "iras", "pscname", "iras_name", "psc_name", "iras_psc", "objname")
_RA = ("ra_deg", "_raj2000", "raj2000", "ra_j2000", "ra", "_ra.icrs", "ra_icrs", "radeg")
_DEC = ("dec_deg", "_dej2000", "dej2000", "dec_j2000", "dec", "de", "_de.icrs", "de_icrs")
_RA1950 = ("ra1950", "rab1950", "_rab1950", "ra_1950", "ra_b1950", "ra1950_deg")
_DEC1950 = ("dec1950", "de1950", "deb1950", "_deb1950", "dec_1950", "dec_b1950", "de_b1950")
# B1950 sexagesimal parts: CDS ReadMe (RAh RAm RAds DE- DEd DEm DEs), IRSA (rah ... decs)
_RAH, _RAM = ("rah",), ("ram",)
_RADS, _RAS = ("rads",), ("ras",)
_DESIGN = ("de-", "decsign", "de_sign", "dec_sign")
_DED, _DEM, _DES = ("ded", "decd"), ("dem", "decm"), ("des", "decs")


def _band_aliases(b: str) -> dict[str, tuple[str, ...]]:
    return {
        "fnu": (f"fnu_{b}", f"flux_{b}", f"f{b}"),
        "q": (f"q_{b}", f"q_fnu_{b}", f"fqual_{b}"),
        "e": (f"e_fnu_{b}", f"relunc_{b}"),
        "cc": (f"cc_{b}",),
    }


_EXTRAS = ("nhcon", "confuse", "hsdflag", "cirr1", "cirr2", "cirr3", "nid", "idtype")
_FLAG_EXTRAS = ("confuse", "hsdflag")

_PSCZ_ID = ("pscz_id", "pscz", "psczname", "pscz_name", "ident", "id", "seq", "recno")
_PSCZ_IRAS = ("iras_name", "iras", "pscname", "psc", "psc_name", "iras_psc", "irasname")

_VALID_CC = np.array(list("ABCDE"))
_IRAS_NAME_RE = r"^\d{5}[+-]\d{4}[A-Z]?$"


# ---------------------------------------------------------------------------------------
# reading files of every format


class _Raw:
    """A table as read from disk: a DataFrame with the original column names + units."""

    def __init__(self, df: pd.DataFrame, units: dict[str, str], meta: dict, label: str):
        self.df = df.reset_index(drop=True)
        self.units = units
        self.meta = meta
        self.label = label  # the file, as named in error messages
        self._lower = {}
        for c in self.df.columns:
            self._lower.setdefault(str(c).strip().lower(), c)

    def find(self, aliases) -> str | None:
        for a in aliases:
            if a in self._lower:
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

            sniff_text_table(p, sep="," if ext == ".csv" else "\t")
            df = pd.read_csv(p, comment="#", sep="," if ext == ".csv" else "\t", low_memory=False)
            return _Raw(df, {}, {"comments": _leading_comments(p)}, str(p))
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


# ---------------------------------------------------------------------------------------
# normalisation


def normalise_iras_name(names) -> pd.Series:
    """Normalise IRAS names to the PSC form ``HHMMm+DDMM`` (vectorised over a Series).

    Strips an ``IRAS`` prefix, whitespace and underscores/dashes after the prefix, and
    the ``F`` of Faint Source Catalog names.

    Examples
    --------
    >>> normalise_iras_name(pd.Series(["IRAS 05327+3404", "F12265+0219", " 23599+7345"])).tolist()
    ['05327+3404', '12265+0219', '23599+7345']
    """
    s = _as_str(names).str.upper()
    # plain (non-regex) replacements and RE2-compatible patterns stay in Arrow: fast
    for ws in (" ", "\t"):
        s = s.str.replace(ws, "", regex=False)
    prefixed = s.str.startswith("IRAS")
    s = s.where(~prefixed, s.str.slice(4).str.lstrip("_-"))
    fsc = s.str.match(r"^F[0-9]")
    return s.where(~fsc, s.str.slice(1))


def _as_str(values) -> pd.Series:
    """Text column (bytes decoded, missing -> ""), stripped; vectorised."""
    s = pd.Series(values).reset_index(drop=True)
    if s.dtype.kind == "S":
        s = s.str.decode("latin-1")
    elif s.dtype == object:
        first = s.dropna()
        if len(first) and isinstance(first.iloc[0], bytes):
            s = s.map(lambda v: v.decode("latin-1") if isinstance(v, bytes) else v)
    elif not pd.api.types.is_string_dtype(s.dtype):
        s = s.astype(object)  # nullable Int64/Float64 cannot hold the "" of a missing cell
    return s.where(s.notna(), "").astype(str).str.strip()


def _numeric(raw: _Raw, col: str, what: str, *, allow_missing=None) -> np.ndarray:
    """Column as float64, raising on the first non-numeric or (disallowed) empty cell."""
    s = raw.df[col]
    if pd.api.types.is_numeric_dtype(s.dtype) and not pd.api.types.is_bool_dtype(s.dtype):
        vals = s.to_numpy(dtype=np.float64, na_value=np.nan)
        bad_text = np.zeros(len(s), bool)
    else:
        text = _as_str(s)
        vals = pd.to_numeric(text.where(text != "", None), errors="coerce").to_numpy(
            dtype=np.float64, na_value=np.nan
        )
        bad_text = (
            np.isnan(vals)
            & (text != "").to_numpy()
            & ~text.str.lower().isin(["nan", "null", "none", "--"]).to_numpy()
        )
    if bad_text.any():
        i = int(np.flatnonzero(bad_text)[0])
        raise InputError(
            f"{raw.label}: row {i + 1}, column {col}: {str(s.iloc[i])!r} is not a number "
            f"(expected {what})"
        )
    missing = ~np.isfinite(vals)
    if allow_missing is not None:
        missing &= ~allow_missing
    if missing.any():
        i = int(np.flatnonzero(missing)[0])
        raise InputError(
            f"{raw.label}: row {i + 1}, column {col}: empty or not finite (expected {what})"
        )
    return vals


def _jy_factor(raw: _Raw, col: str) -> float:
    unit = raw.unit(col)
    if unit in ("", "Jy", "jy"):
        return 1.0
    import astropy.units as u

    try:
        return float(u.Unit(unit).to(u.Jy))
    except Exception:
        raise InputError(
            f"{raw.label}: column {col} has unit {unit!r} (expected Jy or a flux density unit)"
        ) from None


def _missing_error(raw: _Raw, missing: list[str], kind: str) -> InputError:
    return InputError(
        f"{raw.label}: missing required column(s) {'; '.join(missing)} (expected an {kind} "
        "table with VizieR, IRSA or pointcal column names; see docs/ingest.md)"
    )


def _positions(raw: _Raw, missing: list[str]) -> tuple[np.ndarray, np.ndarray] | None:
    """J2000 positions in degrees: given directly, or converted from B1950 (FK4 -> FK5)."""
    ra_c, dec_c = raw.find(_RA), raw.find(_DEC)
    if ra_c is not None and dec_c is not None:
        return _radec_columns(raw, ra_c, dec_c, "J2000")
    b1950 = _b1950(raw)
    if b1950 is None:
        missing.append(
            "position (J2000 ra/dec as _RAJ2000/_DEJ2000, ra/dec or ra_deg/dec_deg; or B1950 "
            "as RA1950/DE1950, ra1950/dec1950 or RAh RAm RAds DE- DEd DEm DEs)"
        )
        return None
    return _fk4_to_fk5(*b1950)


def _b1950(raw: _Raw):
    ra_c, dec_c = raw.find(_RA1950), raw.find(_DEC1950)
    if ra_c is not None and dec_c is not None:
        return _radec_columns(raw, ra_c, dec_c, "B1950")
    rah, ram = raw.find(_RAH), raw.find(_RAM)
    rads, ras = raw.find(_RADS), raw.find(_RAS)
    sign, ded, dem, des = raw.find(_DESIGN), raw.find(_DED), raw.find(_DEM), raw.find(_DES)
    if None in (rah, ram, sign, ded, dem, des) or (rads is None and ras is None):
        return None
    h = _numeric(raw, rah, "RA hours")
    m = _numeric(raw, ram, "RA minutes")
    # The CDS ReadMe of II/125 gives RA seconds in deciseconds (RAds, unit ds).
    s = _numeric(raw, rads, "RA deciseconds") / 10.0 if rads else _numeric(raw, ras, "RA seconds")
    d = _numeric(raw, ded, "Dec degrees")
    dm = _numeric(raw, dem, "Dec arcminutes")
    ds = _numeric(raw, des, "Dec arcseconds")
    sg = _as_str(raw.df[sign])
    bad = ~sg.isin(["+", "-", ""])
    if bad.any():
        i = int(np.flatnonzero(bad.to_numpy())[0])
        raise InputError(
            f"{raw.label}: row {i + 1}, column {sign}: {sg.iloc[i]!r} (expected '+' or '-')"
        )
    # The sign is its own column so that -00 28 30 keeps its sign.
    neg = (sg == "-").to_numpy() | (d < 0)
    ra = 15.0 * (h + m / 60.0 + s / 3600.0)
    dec = np.where(neg, -1.0, 1.0) * (np.abs(d) + dm / 60.0 + ds / 3600.0)
    _check_radec(raw, rah, ra, ded, dec)
    return ra, dec


def _radec_columns(raw: _Raw, ra_c: str, dec_c: str, epoch: str):
    """Right ascension and declination in degrees from two numeric columns, range-checked."""
    ra = _numeric(raw, ra_c, f"{epoch} right ascension in degrees")
    dec = _numeric(raw, dec_c, f"{epoch} declination in degrees")
    _check_radec(raw, ra_c, ra, dec_c, dec)
    return ra, dec


def _check_radec(raw: _Raw, ra_c: str, ra: np.ndarray, dec_c: str, dec: np.ndarray) -> None:
    _check_range(raw, ra_c, ra, 0.0, 360.0)
    _check_range(raw, dec_c, dec, -90.0, 90.0)


def _check_range(raw: _Raw, col: str, v: np.ndarray, lo: float, hi: float) -> None:
    bad = (v < lo) | (v > hi)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(
            f"{raw.label}: row {i + 1}, column {col}: {v[i]:g} out of range (expected {lo:g}..{hi:g})"
        )


def _fk4_to_fk5(ra_deg: np.ndarray, dec_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """B1950 (FK4, epoch 1983.5 as in the PSC) -> J2000 (FK5), vectorised."""
    import astropy.units as u
    from astropy.coordinates import FK4, FK5, SkyCoord

    c = SkyCoord(
        ra_deg * u.deg, dec_deg * u.deg, frame=FK4(equinox="B1950", obstime="B1983.5")
    ).transform_to(FK5(equinox="J2000"))
    return c.ra.deg.astype(np.float64), c.dec.deg.astype(np.float64)


def _quality(raw: _Raw, col: str) -> np.ndarray:
    s = raw.df[col]
    if pd.api.types.is_bool_dtype(s.dtype):
        # astropy writes numpy int8 to FITS as logical ('L'): the codes are lost.
        raise InputError(
            f"{raw.label}: column {col} is boolean (expected flux quality codes 1/2/3; an "
            "int8 column written to FITS by astropy becomes logical: write it as int16)"
        )
    text = _as_str(s)
    ok = text.isin(["1", "2", "3", "1.0", "2.0", "3.0"])
    if not ok.all():
        i = int(np.flatnonzero(~ok.to_numpy())[0])
        raise InputError(
            f"{raw.label}: row {i + 1}, column {col}: unknown flux quality code "
            f"{text.iloc[i] or '(empty)'!r} (expected 1 = upper limit, 2 = moderate, 3 = high)"
        )
    return text.str.slice(0, 1).astype(np.int8).to_numpy()


def _grade(raw: _Raw, col: str, q: np.ndarray) -> np.ndarray:
    g = _as_str(raw.df[col]).str.upper()
    gv = g.to_numpy(dtype=object)
    ok = np.isin(gv, _VALID_CC) | ((gv == "") & (q == 1))
    if not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        raise InputError(
            f"{raw.label}: row {i + 1}, column {col}: unknown correlation grade "
            f"{gv[i] or '(empty)'!r} (expected one of A, B, C, D, E)"
        )
    return gv.astype(str)


def _label_sky(df: pd.DataFrame, raw: _Raw, default_sky: str, source: str) -> None:
    """Set attrs; a file that says it is synthetic stays labelled synthetic."""
    meta = raw.meta
    synthetic = False
    for key in ("synthetic", "pointcal_synthetic"):
        v = meta.get(key)
        if isinstance(v, str):
            synthetic |= v.strip().lower() in ("true", "t", "1", "yes")
        elif v is not None:
            synthetic |= bool(v)
    synthetic |= str(meta.get("sky", "")).strip().lower() == "synthetic"
    # pointcal's CSV comment line / VOTable description: "... SYNTHETIC SKY ..."
    for key in ("comments", "description", "comment"):
        synthetic |= "synthetic sky" in str(meta.get(key, "")).lower()
    df.attrs["sky"] = "synthetic" if synthetic else default_sky
    df.attrs["source"] = f"{source} (synthetic)" if synthetic else source
    if synthetic:
        df.attrs["synthetic"] = True


def _check_psc_values(raw: _Raw, out: dict, es: dict, name_c: str, cols: dict) -> None:
    """Fluxes physical, errors not negative, names unique (1-based rows, file columns)."""
    from catalog.checks import MAX_FLUX_JY

    for b in BANDS:
        for v, col, what in (
            (out[f"fnu_{b}"], cols[b]["fnu"], f"a flux density <= {MAX_FLUX_JY:g} Jy"),
            (es[b], cols[b]["e"], "an uncertainty >= 0"),
        ):
            with np.errstate(invalid="ignore"):
                bad = (v < 0) | (v > MAX_FLUX_JY) if what.startswith("a flux") else v < 0
            if np.any(bad):
                i = int(np.flatnonzero(bad)[0])
                raise InputError(
                    f"{raw.label}: row {i + 1}, column {col}: {raw.df[col].iloc[i]!r}; "
                    f"expected {what}"
                )
    names = pd.Series(out["name"])
    dup = names.duplicated(keep=False).to_numpy()
    if dup.any():
        first = names[dup].iloc[0]
        rows = np.flatnonzero((names == first).to_numpy())[:5] + 1
        raise InputError(
            f"{raw.label}: column {name_c}: {first!r} appears in rows "
            f"{', '.join(map(str, rows))}; expected each source once"
        )


def normalise_psc(raw: _Raw, *, sky: str = "local", source: str | None = None) -> pd.DataFrame:
    """Normalise a PSC table read from anywhere to the IFACES schema (see module doc)."""
    n = len(raw.df)
    if n == 0:
        raise InputError(f"{raw.label}: no rows (expected IRAS PSC sources)")
    missing: list[str] = []
    name_c = raw.find(_NAME)
    if name_c is None:
        missing.append("name (IRAS, name or pscname)")
    cols: dict[str, dict[str, str]] = {}
    for b in BANDS:
        cols[b] = {}
        for kind, aliases in _band_aliases(b).items():
            c = raw.find(aliases)
            if c is None:
                missing.append(f"{aliases[0]} ({'/'.join(_vizier_label(a) for a in aliases)})")
            else:
                cols[b][kind] = c
    pos = _positions(raw, missing)
    if missing:
        raise _missing_error(raw, missing, "IRAS PSC")
    out = {}
    names = normalise_iras_name(raw.df[name_c])
    if (names == "").any():
        i = int(np.flatnonzero((names == "").to_numpy())[0])
        raise InputError(f"{raw.label}: row {i + 1}, column {name_c}: empty IRAS name")
    out["name"] = names.to_numpy(dtype=object)
    out["ra_deg"], out["dec_deg"] = pos
    qs, es = {}, {}
    for b in BANDS:
        c = cols[b]
        out[f"fnu_{b}"] = _numeric(raw, c["fnu"], "a flux density in Jy") * _jy_factor(
            raw, c["fnu"]
        )
        qs[b] = _quality(raw, c["q"])
        es[b] = _error_jy(raw, c["e"], out[f"fnu_{b}"], qs[b])
    _check_psc_values(raw, out, es, name_c, cols)
    for b in BANDS:
        out[f"e_fnu_{b}"] = es[b]
    for b in BANDS:
        out[f"q_{b}"] = qs[b]
    for b in BANDS:
        out[f"cc_{b}"] = _grade(raw, cols[b]["cc"], qs[b])
    for x in _EXTRAS:
        c = raw.find((x,))
        if c is None:
            continue
        s = raw.df[c]
        if x in _FLAG_EXTRAS:  # hex-encoded flags: text, even when they look numeric
            out[x] = _as_str(s).to_numpy(dtype=object)
        elif pd.api.types.is_numeric_dtype(s.dtype):
            out[x] = s.to_numpy()
        else:
            out[x] = pd.to_numeric(_as_str(s), errors="coerce").to_numpy()
    df = pd.DataFrame(out)
    for b in BANDS:
        df[f"q_{b}"] = df[f"q_{b}"].astype(np.int8)
    _label_sky(df, raw, sky, source or raw.label)
    return df


def _vizier_label(alias: str) -> str:
    """Pretty-print an alias in its usual spelling for messages (Fnu_60, q_Fnu_60, CC_60)."""
    m = re.match(r"^(q_fnu|e_fnu|fnu|cc)_(\d+)$", alias)
    if not m:
        return alias
    return (
        {"q_fnu": "q_Fnu", "e_fnu": "e_Fnu", "fnu": "Fnu", "cc": "CC"}[m.group(1)]
        + "_"
        + m.group(2)
    )


def _error_jy(raw: _Raw, col: str, fnu_jy: np.ndarray, q: np.ndarray) -> np.ndarray:
    """1-sigma error in Jy. IRAS quotes percent (VizieR e_Fnu_*, IRSA relunc_*).

    The unit decides when the file carries one ('%' -> percent, a flux unit -> that
    unit). Without a unit, ``relunc_*`` and VizieR's ``e_Fnu_*`` are percent, and
    ``e_fnu_*`` in a table already using pointcal's ``q_*`` names is in Jy (our own
    normalised files). Upper limits (q = 1) may have no error: NaN then.
    """
    vals = _numeric(raw, col, "a flux uncertainty", allow_missing=(q == 1))
    unit = raw.unit(col)
    if unit == "%" or unit.lower() in ("percent", "pct"):
        return vals / 100.0 * fnu_jy
    if unit:
        return vals * _jy_factor(raw, col)
    lower = str(col).lower()
    own_schema = raw.find(("q_12",)) is not None and col == lower
    if lower.startswith("relunc") or not own_schema:
        return vals / 100.0 * fnu_jy
    return vals


def normalise_pscz(raw: _Raw, *, sky: str = "local", source: str | None = None) -> pd.DataFrame:
    """Normalise a PSCz table to ``pscz_id, iras_name, ra_deg, dec_deg`` (+ ``cz``)."""
    n = len(raw.df)
    if n == 0:
        raise InputError(f"{raw.label}: no rows (expected PSCz galaxies)")
    missing: list[str] = []
    pos = _positions(raw, missing)
    if missing:
        raise _missing_error(raw, missing, "IRAS PSCz")
    id_c, iras_c = raw.find(_PSCZ_ID), raw.find(_PSCZ_IRAS)
    if id_c is None and iras_c is None:
        iras_c = raw.find(("name",))
    if id_c is not None:
        ids = _as_str(raw.df[id_c])
        ids = ids.where(ids != "", "row" + pd.Series(np.arange(1, n + 1)).astype(str))
    else:
        # No identifier column: number the rows so every galaxy still has an id.
        ids = "PSCz-row" + pd.Series(np.arange(1, n + 1)).astype(str)
    if iras_c is not None:
        iras = normalise_iras_name(raw.df[iras_c])
        iras = iras.where(iras.str.match(_IRAS_NAME_RE), "")
    else:
        iras = pd.Series([""] * n, dtype=object)
    df = pd.DataFrame(
        {
            "pscz_id": ids.to_numpy(dtype=object),
            "iras_name": iras.to_numpy(dtype=object),
            "ra_deg": pos[0],
            "dec_deg": pos[1],
        }
    )
    cz_c = raw.find(("cz", "v", "vhel", "hvel"))
    if cz_c is not None:
        df["cz"] = pd.to_numeric(raw.df[cz_c], errors="coerce").to_numpy(dtype=np.float64)
    _label_sky(df, raw, sky, source or raw.label)
    return df


# ---------------------------------------------------------------------------------------
# public loaders


def load_psc(path=None, *, sky: str | None = None) -> pd.DataFrame:
    """Load the IRAS PSC as a normalised table.

    Parameters
    ----------
    path : str or Path, optional
        A local file: CDS ``ReadMe`` (or the ``.dat`` beside it), FITS, VOTable, CSV,
        Parquet, IPAC ``.tbl`` or ECSV. Column names of VizieR II/125, IRSA ``iraspsc``
        or pointcal's own schema are recognised in any case.
    sky : {"iras", "synthetic", "auto"}, optional
        Used only when ``path`` is None: "iras" (default) reads the cache or downloads,
        "synthetic" builds the synthetic sky, "auto" follows :func:`resolve_inputs`.

    Returns
    -------
    pandas.DataFrame
        The normalised PSC (``attrs["sky"]`` "local" for a file).

    Raises
    ------
    InputError
        Unreadable/truncated/malformed file, missing columns, non-numeric fluxes,
        unknown correlation grade or quality code (one line naming file, row, column).

    Examples
    --------
    >>> df = load_psc("tests/data/vizier/psc_cds/ReadMe")  # doctest: +SKIP
    >>> df.attrs["sky"]  # doctest: +SKIP
    'local'
    """
    if path is not None:
        raw = _read_any(path)
        return normalise_psc(raw, sky="local", source=raw.label)
    if sky in (None, "iras"):
        return download_psc()
    psc, _, _ = resolve_inputs(sky)
    return psc


def load_pscz(path=None) -> pd.DataFrame:
    """Load the IRAS PSCz (VII/221) as a normalised table; a local file or cache/download.

    Examples
    --------
    >>> z = load_pscz("tests/data/vizier/vii_221_pscz.vot")  # doctest: +SKIP
    >>> list(z.columns)[:4]  # doctest: +SKIP
    ['pscz_id', 'iras_name', 'ra_deg', 'dec_deg']
    """
    if path is None:
        return download_pscz()
    raw = _read_any(path)
    return normalise_pscz(raw, sky="local", source=raw.label)


# ---------------------------------------------------------------------------------------
# VizieR download with an on-disk cache


_TABLES = {
    "psc": {
        "table": lambda: conf.psc_table,
        "expected": lambda: int(conf.psc_expected_rows),
        "columns": PSC_VIZIER_COLUMNS,
        "normalise": normalise_psc,
        "hint": "use --psc FILE for a local copy or --sky synthetic",
    },
    "pscz": {
        "table": lambda: conf.pscz_table,
        "expected": lambda: int(conf.pscz_expected_rows),
        "columns": PSCZ_VIZIER_COLUMNS,
        "normalise": normalise_pscz,
        "hint": "use --pscz FILE for a local copy or --sky synthetic",
    },
}


def _cache_paths(kind: str) -> tuple[Path, Path, Path]:
    stem = _TABLES[kind]["table"]().replace("/", "_")
    d = vizier_cache_dir()
    return d / f"{stem}.parquet", d / f"{stem}.parquet.sha256", d / f"{stem}.json"


def _sha256(p: Path) -> str:
    h = hashlib.sha256()
    with open(p, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def has_cached(kind: str = "psc") -> bool:
    """True when a cached download of ``kind`` ("psc" | "pscz") exists (not yet verified)."""
    data, sums, _ = _cache_paths(kind)
    return data.exists() and sums.exists()


def _read_cache(kind: str) -> tuple[pd.DataFrame | None, str | None]:
    """(table, None) from a valid cache; (None, why) when absent or corrupt."""
    data, sums, meta_p = _cache_paths(kind)
    if not data.exists():
        return None, None
    if not sums.exists():
        return None, f"cache {data} has no checksum file {sums.name}"
    want = sums.read_text().split()[0] if sums.read_text().split() else ""
    got = _sha256(data)
    if got != want:
        return None, f"cache {data} is corrupt (sha256 {got[:12]}... != {want[:12]}...)"
    try:
        df = pd.read_parquet(data)
    except Exception as exc:
        return None, f"cache {data} is unreadable ({_first_line(exc)})"
    meta = {}
    with contextlib.suppress(Exception):
        meta = json.loads(meta_p.read_text())
    table = _TABLES[kind]["table"]()
    df.attrs["sky"] = "iras"
    df.attrs["source"] = f"VizieR {table} (cached {meta.get('downloaded_utc', '?')[:10]})"
    df.attrs["cache_file"] = str(data)
    return df, None


def _write_cache(kind: str, df: pd.DataFrame, server: str) -> None:
    data, sums, meta_p = _cache_paths(kind)
    # Data first, checksum last: a crash in between leaves a cache without a checksum,
    # which the next run treats as corrupt and downloads again.
    with atomic_path(data) as tmp:
        plain = df.copy()
        plain.attrs = {}
        plain.to_parquet(tmp, index=False)
    digest = _sha256(data)
    now = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    atomic_write_text(
        meta_p,
        json.dumps(
            {
                "table": _TABLES[kind]["table"](),
                "server": server,
                "rows": len(df),
                "downloaded_utc": now,
                "sha256": digest,
            },
            indent=1,
        ),
    )
    atomic_write_text(sums, f"{digest}  {data.name}\n")


def _reason(exc: BaseException) -> str:
    """A short one-line reason from a requests/urllib3 exception chain."""
    import requests

    if isinstance(exc, requests.exceptions.Timeout):
        kind = "no answer (timed out)"
    elif isinstance(exc, requests.exceptions.ConnectionError):
        kind = "connection failed"
    else:
        kind = type(exc).__name__
    text = " ".join(str(exc).split())
    m = re.search(r"\(Caused by (\w+)\(", text)
    inner = m.group(1) if m else ""
    detail = re.sub(r"<[^>]*>", "", text)
    detail = re.sub(r"HTTPS?ConnectionPool\(host='[^']*', port=\d+\): ", "", detail)
    detail = detail[:120]
    parts = [kind] + ([inner] if inner else []) + ([detail] if detail and not inner else [])
    return ": ".join(parts)


def _unreachable(server: str, timeout_s: float, exc: BaseException, hint: str) -> ServiceError:
    return ServiceError(
        f"VizieR ({server}) unreachable (timeout {timeout_s:g} s): {_reason(exc)}; {hint}"
    )


def _probe(server: str, timeout_s: float, hint: str) -> None:
    """Cheap reachability check so an offline machine fails in seconds, not minutes."""
    import requests

    with requests.Session() as s:
        try:
            r = s.request(
                "GET",
                f"https://{server}/",
                timeout=(timeout_s, timeout_s),
                stream=True,
                allow_redirects=True,
            )
            status = r.status_code
            r.close()
        except requests.exceptions.RequestException as exc:
            raise _unreachable(server, timeout_s, exc, hint) from None
    if status >= 500:
        raise ServiceError(f"VizieR ({server}) answered HTTP {status} (service down?); {hint}")


def _download(kind: str, *, cache: bool, timeout_s: float | None, server: str | None):
    spec = _TABLES[kind]
    table, expected, hint = spec["table"](), spec["expected"](), spec["hint"]
    timeout_s = float(conf.timeout_s if timeout_s is None else timeout_s)
    server = server or conf.vizier_server
    note = ""
    if cache:
        df, why = _read_cache(kind)
        if df is not None:
            return df
        if why:
            note = f" ({why}; it was discarded)"
            for p in _cache_paths(kind):
                with contextlib.suppress(FileNotFoundError):
                    p.unlink()
    try:
        _probe(server, timeout_s, hint)
        tables = _query(server, table, spec["columns"], timeout_s, hint)
    except ServiceError as exc:
        raise ServiceError(f"{exc}{note}") from None
    if table not in tables.keys():
        got = ", ".join(tables.keys()) or "no table"
        raise ServiceError(f"VizieR ({server}) returned {got} instead of {table}; {hint}")
    t = tables[table]
    if len(t) != expected:
        raise ServiceError(
            f"VizieR ({server}) returned {len(t)} rows of {table}, expected {expected} "
            f"(truncated download; nothing cached); {hint}"
        )
    raw = _from_astropy(t, f"VizieR {table} answer")
    try:
        df = spec["normalise"](raw, sky="iras")
    except InputError as exc:
        raise ServiceError(f"{exc}; {hint}") from None
    if cache:
        _write_cache(kind, df, server)
    day = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d")
    df.attrs["sky"] = "iras"
    df.attrs["source"] = f"VizieR {table} (downloaded {day} from {server})"
    return df


def _query(server: str, table: str, columns: list[str], timeout_s: float, hint: str):
    import requests
    from astroquery.query import cache_conf
    from astroquery.vizier import Vizier

    # row_limit=-1: astroquery's default (50 rows) would truncate silently. Connect
    # timeout = timeout_s; the read timeout is longer because VizieR takes a while to
    # start streaming 245,889 rows. astroquery's own response cache is off: ours is
    # the checksummed parquet.
    v = Vizier(
        columns=list(columns),
        row_limit=-1,
        timeout=(timeout_s, float(conf.download_read_timeout_s)),
        vizier_server=server,
    )
    try:
        with cache_conf.set_temp("cache_active", False), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return v.get_catalogs(table)
    except requests.exceptions.RequestException as exc:
        raise _unreachable(server, timeout_s, exc, hint) from None
    except Exception as exc:  # parse errors, HTTP errors raised by astroquery
        raise ServiceError(
            f"VizieR ({server}) answered badly for {table}: {_first_line(exc)}; {hint}"
        ) from None


def download_psc(*, cache: bool = True, timeout_s: float | None = None, server: str | None = None):
    """IRAS PSC v2.0 from VizieR II/125/main, through the on-disk cache.

    The first call downloads all 245,889 rows with astroquery (J2000 positions computed
    by VizieR), asserts the row count, normalises, and writes
    ``<cache>/vizier/II_125_main.parquet`` plus a sha256 sidecar atomically. Later calls
    verify the checksum and read the cache with no network; a corrupt cache is discarded
    and downloaded again.

    Parameters
    ----------
    cache : bool
        Read/write the cache (False forces a download and writes nothing).
    timeout_s : float, optional
        Connect timeout; an unreachable service is reported after at most this long
        (default ``conf.timeout_s`` = 10).
    server : str, optional
        VizieR mirror (default ``conf.vizier_server``).

    Raises
    ------
    ServiceError
        VizieR unreachable, truncated or malformed answer.

    Examples
    --------
    >>> psc = download_psc()  # doctest: +SKIP
    >>> len(psc)  # doctest: +SKIP
    245889
    """
    return _download("psc", cache=cache, timeout_s=timeout_s, server=server)


def download_pscz(*, cache: bool = True, timeout_s: float | None = None, server: str | None = None):
    """IRAS PSCz from VizieR VII/221/pscz (18,351 rows), cached like :func:`download_psc`.

    Examples
    --------
    >>> pscz = download_pscz()  # doctest: +SKIP
    """
    return _download("pscz", cache=cache, timeout_s=timeout_s, server=server)


# ---------------------------------------------------------------------------------------
# choosing the inputs of a build


def _synthetic(seed: int):
    from catalog.synthetic import make_synthetic_sky

    psc, pscz = make_synthetic_sky(seed=seed)
    for df in (psc, pscz):
        df.attrs["sky"] = "synthetic"
        df.attrs["synthetic"] = True
        df.attrs.setdefault("source", f"synthetic seed={seed}")
        if "synthetic" not in str(df.attrs["source"]):
            df.attrs["source"] = f"{df.attrs['source']} (synthetic seed={seed})"
    return psc, pscz


def resolve_inputs(
    sky: str = "auto",
    psc=None,
    pscz=None,
    *,
    seed: int = 2003,
    timeout_s: float | None = 10,
):
    """Choose the PSC and PSCz tables of a build and record where they came from.

    Rules: ``psc``/``pscz`` files always win. For what is left:
    ``sky="iras"``: the cache, else a download (errors propagate);
    ``sky="synthetic"``: :func:`catalog.synthetic.make_synthetic_sky` with ``seed``;
    ``sky="auto"``: the cached IRAS tables when present, else a download, else the
    synthetic sky with a loud ``provenance["warning"]``. A local PSC file is never paired
    with a synthetic PSCz: give ``--pscz FILE`` (or let the PSCz come from VizieR).

    Parameters
    ----------
    sky : {"auto", "iras", "synthetic"}
    psc, pscz : str or Path, optional
        Local files (any format :func:`load_psc` reads).
    seed : int
        Seed of the synthetic sky.
    timeout_s : float
        VizieR connect timeout; with ``sky="auto"`` at most ``conf.auto_timeout_s``
        (3 s by default), so an offline machine falls back quickly.

    Returns
    -------
    (psc_df, pscz_df, provenance)
        ``provenance`` has ``sky`` ("iras" | "synthetic" | "local"), ``psc_source``,
        ``pscz_source``, ``warning`` (str or None) and ``seed`` (synthetic only).

    Examples
    --------
    >>> psc, pscz, prov = resolve_inputs("synthetic", seed=1)  # doctest: +SKIP
    >>> prov["sky"]  # doctest: +SKIP
    'synthetic'
    """
    if sky not in ("auto", "iras", "synthetic"):
        raise InputError(f"--sky: {sky!r} is not a sky (expected auto, iras or synthetic)")
    warning = None
    psc_df = load_psc(psc) if psc is not None else None
    pscz_df = load_pscz(pscz) if pscz is not None else None
    if psc_df is not None and pscz_df is None and sky == "synthetic":
        raise InputError(
            f"--psc {psc} with --sky synthetic: also give --pscz FILE (a synthetic PSCz "
            "cannot classify the sources of a real PSC file)"
        )
    if sky == "iras":
        if psc_df is None:
            psc_df = download_psc(timeout_s=timeout_s)
        if pscz_df is None:
            pscz_df = download_pscz(timeout_s=timeout_s)
    elif sky == "synthetic":
        if psc_df is None:
            syn_psc, syn_pscz = _synthetic(seed)
            psc_df = syn_psc
            if pscz_df is None:
                pscz_df = syn_pscz
    else:  # auto
        if psc_df is None:
            # a short connect timeout: offline, auto falls back instead of waiting
            auto_s = float(conf.auto_timeout_s)
            if timeout_s is not None:
                auto_s = min(auto_s, float(timeout_s))
            try:
                # the cache first: no network at all when both tables are cached
                psc_df = download_psc(timeout_s=auto_s)
                if pscz_df is None:
                    pscz_df = download_pscz(timeout_s=auto_s)
            except ServiceError as exc:
                syn_psc, syn_pscz = _synthetic(seed)
                psc_df = syn_psc
                if pscz_df is None:
                    pscz_df = syn_pscz
                warning = (
                    "WARNING: the IRAS catalogue is not cached and could not be downloaded "
                    f"({exc}). Using the SYNTHETIC sky (seed={seed}) instead: these are NOT "
                    "real IRAS sources. Run with --sky iras when VizieR is reachable, or give "
                    "--psc FILE --pscz FILE."
                )
        elif pscz_df is None:
            pscz_df = download_pscz(timeout_s=timeout_s)
    sky_used = psc_df.attrs.get("sky", "local")
    provenance = {
        "sky": sky_used,
        "psc_source": psc_df.attrs.get("source", ""),
        "pscz_source": pscz_df.attrs.get("source", ""),
        "warning": warning,
        "psc_rows": len(psc_df),
        "pscz_rows": len(pscz_df),
    }
    if sky_used == "synthetic":
        provenance["seed"] = seed
    return psc_df, pscz_df, provenance
