"""VizieR downloads of the IRAS PSC (II/125) and PSCz (VII/221), with an on-disk cache.

The tables are asked of VizieR through astroquery, checked (row count, columns), normalised
(:mod:`catalog.normalise`) and cached with a checksum, so a second build needs no network.
An unreachable or misbehaving service is one :class:`catalog.errors.ServiceError` line
that says what to do instead (a local file, or the synthetic sky).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import re
import warnings
from pathlib import Path

import pandas as pd

from catalog.atomic import atomic_path, atomic_write_text, sha256_file
from catalog.conf import conf, vizier_cache_dir
from catalog.errors import InputError, ServiceError
from catalog.normalise import BANDS, normalise_psc, normalise_pscz
from catalog.readers import _first_line, _from_astropy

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
    got = sha256_file(data)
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
    digest = sha256_file(data)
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
