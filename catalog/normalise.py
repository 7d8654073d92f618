"""The normalised PSC and PSCz tables, from raw columns of any origin.

A table read from a file (:mod:`catalog.readers`) or downloaded from VizieR
(:mod:`catalog.vizier`) is normalised here: its columns are found by their aliases
(VizieR II/125 labels, IRSA ``iraspsc`` names, pointcal's own), positions are converted
to J2000 degrees, fluxes to Jy, quality codes and correlation grades checked; every problem
is one :class:`catalog.errors.InputError` naming the file, row and column.
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd

from catalog.checks import is_number_text, refuse_repeated_names
from catalog.errors import InputError
from catalog.readers import _Raw

BANDS = ("12", "25", "60", "100")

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


def _jy_factor(raw: _Raw, col: str, expected: str = "Jy or a flux density unit") -> float:
    unit = raw.unit(col)
    if unit in ("", "Jy", "jy"):
        return 1.0
    import astropy.units as u

    try:
        return float(u.Unit(unit).to(u.Jy))
    except Exception:
        raise InputError(
            f"{raw.label}: column {col} has unit {unit!r} (expected {expected})"
        ) from None


def _missing_error(raw: _Raw, missing: list[str], kind: str) -> InputError:
    return InputError(
        f"{raw.label}: missing required column(s) {'; '.join(missing)} (expected an {kind} "
        "table with VizieR, IRSA or pointcal column names)"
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
    """Right ascension and declination in degrees, range-checked.

    Each column is decimal (in its unit: degrees when it has none, radians, hours ...
    converted) or sexagesimal text (``00 02 43.56`` / ``+18 59 24.4``, RA in hours, as
    VizieR's default output)."""
    ra = _angle_deg(raw, ra_c, f"{epoch} right ascension", hours=True)
    dec = _angle_deg(raw, dec_c, f"{epoch} declination", hours=False)
    _check_radec(raw, ra_c, ra, dec_c, dec)
    return ra, dec


#: Units of a right ascension in hours (astropy reads ``h`` as the hour of time).
_HOUR_UNITS = {"h", "hr", "hour", "hours", "hourangle"}
_SEXAGESIMAL = re.compile(r"^\s*[+-]?\d+(?:\.\d*)?(?:[\s:hdm°'′]+\d+(?:\.\d*)?){1,2}[\s'′\"″ms]*$")


def _angle_deg(raw: _Raw, col: str, what: str, *, hours: bool) -> np.ndarray:
    """A position column in degrees: decimal in the column's unit, or sexagesimal text."""
    s = raw.df[col]
    if not pd.api.types.is_numeric_dtype(s.dtype):
        text = _as_str(s)
        first = text[text != ""]
        if len(first) and _SEXAGESIMAL.match(first.iloc[0]) and not is_number_text(first.iloc[0]):
            return _sexagesimal_deg(raw, col, text, what, hours)
    unit = raw.unit(col)
    vals = _numeric(raw, col, f"{what} in degrees (or in the column's angle unit)")
    if unit.lower() in ("", "deg", "degree", "degrees"):
        return vals
    if hours and unit.lower() in _HOUR_UNITS:
        return vals * 15.0
    import astropy.units as u

    try:
        factor = float(u.Unit(unit).to(u.deg))
    except Exception:
        raise InputError(
            f"{raw.label}: column {col} has unit {unit!r} (expected an angle unit such as "
            f"deg or rad{', or h' if hours else ''})"
        ) from None
    return vals * factor


def _sexagesimal_deg(raw: _Raw, col: str, text: pd.Series, what: str, hours: bool):
    """``[+-]D M S`` text in degrees, vectorised: the fields separated by spaces, ':' or
    the marks h m s / d (or °) ' " (``12h34m56.7s``, ``+18°59'24.4"``)."""
    body = text.str.strip()
    neg = body.str.startswith("-").to_numpy()
    # one leading sign at most, and none inside ("12 -30 00" is no position)
    signs_ok = (
        ~body.str.match(r"^[+-][+-]").to_numpy()
        & ~body.str.slice(1).str.contains(r"[+-]").to_numpy()
    )
    parts = body.str.lstrip("+-").str.split(r"[\s:hdms°'′\"″]+", regex=True, expand=True)
    parts = parts.replace("", None)
    vals = np.zeros(len(text))
    scale = 1.0
    ok = (body != "").to_numpy() & signs_ok
    for j in range(min(parts.shape[1], 3)):
        num = pd.to_numeric(parts[j], errors="coerce").to_numpy(dtype=np.float64, na_value=np.nan)
        # the first field must be there; any field there must be a number, minutes and
        # seconds below 60
        ok &= np.isfinite(num) | (j > 0 and parts[j].isna().to_numpy(dtype=bool))
        if j > 0:
            ok &= ~(num >= 60.0)
        vals += np.nan_to_num(num) * scale
        scale /= 60.0
    if parts.shape[1] > 3:
        ok &= parts[3].isna().to_numpy(dtype=bool)
    if not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        raise InputError(
            f"{raw.label}: row {i + 1}, column {col}: {text.iloc[i]!r} is not a position "
            f"(expected {what} in decimal degrees or sexagesimal "
            f"{'hours (HH MM SS.s)' if hours else 'degrees (+DD MM SS)'})"
        )
    vals = np.where(neg, -vals, vals)
    return vals * 15.0 if hours else vals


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
    from catalog.checks import MAX_FLUX_JY, _row_error

    for b in BANDS:
        for v, col, what in (
            (out[f"fnu_{b}"], cols[b]["fnu"], f"a flux density in [0, {MAX_FLUX_JY:g}] Jy"),
            (es[b], cols[b]["e"], "an uncertainty >= 0"),
        ):
            with np.errstate(invalid="ignore"):
                bad = (v < 0) | (v > MAX_FLUX_JY) if what.startswith("a flux") else v < 0
            if np.any(bad):
                raise _row_error(raw.label, raw.df, bad, col, what)
    refuse_repeated_names(pd.Series(out["name"]), raw.label, name_c)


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
            out[x] = _numeric(raw, c, f"a number ({x}), or empty", allow_missing=np.ones(n, bool))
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


def _is_percent(unit: str) -> bool:
    """True for a percent unit: ``%``, ``percent``, ``pct``, or a dimensionless unit of
    scale 0.01 (astropy writes ``%`` to FITS as ``TUNIT = '10**-2'``, read back as
    ``0.01``)."""
    if unit == "%" or unit.lower() in ("percent", "pct"):
        return True
    if not unit or unit in ("Jy", "jy"):
        return False
    import astropy.units as u

    try:
        return abs(u.Unit(unit).to(u.dimensionless_unscaled) - 0.01) < 1e-12
    except Exception:  # not a unit astropy parses, or not dimensionless
        return False


def _error_jy(raw: _Raw, col: str, fnu_jy: np.ndarray, q: np.ndarray) -> np.ndarray:
    """1-sigma error in Jy. IRAS quotes percent (VizieR e_Fnu_*, IRSA relunc_*).

    The unit decides when the file carries one ('%' -> percent, a flux unit -> that
    unit). Without a unit, ``relunc_*`` and VizieR's ``e_Fnu_*`` (beside ``q_Fnu_*``) are
    percent, and ``e_fnu_*`` in a table using pointcal's ``q_*`` names is in Jy (our own
    normalised files), whatever the letters' case. Upper limits (q = 1) may have no error:
    NaN then.
    """
    vals = _numeric(raw, col, "a flux uncertainty", allow_missing=(q == 1))
    unit = raw.unit(col)
    if _is_percent(unit):
        return vals / 100.0 * fnu_jy
    if unit:
        return vals * _jy_factor(raw, col, "%, Jy or a flux density unit")
    lower = str(col).lower()
    own_schema = raw.find(("q_12",)) is not None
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
        # two rows of one galaxy would tag two PSC sources with its id
        refuse_repeated_names(ids[ids != ""], raw.label, id_c)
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
        # an empty cell is an unknown velocity; text that is not a number is an error
        df["cz"] = _numeric(
            raw, cz_c, "a velocity cz in km/s, or empty", allow_missing=np.ones(n, bool)
        )
    _label_sky(df, raw, sky, source or raw.label)
    return df
