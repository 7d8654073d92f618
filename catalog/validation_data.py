"""The measured-flux files of ``pointcal catalog validate``: local file, cache or download.

Two public files, each pinned to a commit of its repository and checked by sha256:

- DustPedia combined photometry 2.2 (IRAS + Planck + Herschel fluxes of 875 nearby
  galaxies; Clark et al. 2018, A&A 609, A37), from C. J. R. Clark's ChrisFit repository
  (MIT licence);
- the RIFSCz x H-ATLAS sample (511 IRAS galaxies with Herschel 100-500 um photometry;
  Drew & Casey 2022), from P. Drew's mcirsed repository.

Order of resolution: a file given by the caller; else the cached copy
(``<cache>/validation/<name>``, verified against its checksum); else a local mirror of the
files when one is configured (``POINTCAL_SHARED_DATA``), verified the same way; else a
download over HTTPS, verified before it is cached. A corrupt cache is discarded.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

from catalog.atomic import sha256_file
from catalog.errors import ServiceError


@dataclass(frozen=True)
class ValidationFile:
    """A pinned public file: where it comes from and what it must hash to."""

    key: str
    name: str
    url: str
    sha256: str
    n_bytes: int
    option: str
    what: str
    mirror: tuple[str, ...]


FILES: dict[str, ValidationFile] = {
    "dustpedia": ValidationFile(
        key="dustpedia",
        name="DustPedia_Combined_Photometry_2.2.csv",
        url="https://raw.githubusercontent.com/Stargrazer82301/ChrisFit/"
        "f9e61d73b9f33a3740e87311d6c03d60fb6c4c50/Test/DustPedia_Combined_Photometry_2.2.csv",
        sha256="445f76b1752ebaa5ad754644d5dd5415b5cbfbec431fb89feb2f4ee63806da75",
        n_bytes=819_588,
        option="--dustpedia",
        what="DustPedia combined photometry",
        mirror=("dustpedia_chrisfit", "DustPedia_Combined_Photometry_2.2.csv"),
    ),
    "hatlas": ValidationFile(
        key="hatlas",
        name="iras_sample_data.csv",
        url="https://raw.githubusercontent.com/pdrew32/mcirsed/"
        "a3cfb56436ca12dc5d6a63a6f07a6ad8a460ba58/data/iras_sample_data.csv",
        sha256="eade68c0805f3687fa7c18b4e605276db5dc888a4b1371c78505748ccd221543",
        n_bytes=167_287,
        option="--hatlas",
        what="RIFSCz x H-ATLAS sample",
        mirror=("mcirsed_iras_hatlas", "iras_sample_data.csv"),
    ),
}
TIMEOUT_S = 20.0


def _sha256_bytes(b: bytes) -> str:
    return hashlib.sha256(b).hexdigest()


def cache_path(key: str) -> Path:
    """Where the cached copy of ``key`` ("dustpedia" | "hatlas") lives."""
    from catalog.paths import cache_dir

    return cache_dir() / "validation" / FILES[key].name


def _write_cache(spec: ValidationFile, data: bytes) -> Path:
    from catalog.atomic import atomic_path

    target = cache_path(spec.key)
    target.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(target) as tmp:
        Path(tmp).write_bytes(data)
    return target


def _download(spec: ValidationFile, timeout_s: float) -> bytes:
    import requests

    with requests.Session() as s:
        try:
            r = s.request("GET", spec.url, timeout=(timeout_s, timeout_s))
        except requests.exceptions.RequestException as exc:
            kind = (
                "timed out"
                if isinstance(exc, requests.exceptions.Timeout)
                else "connection failed"
                if isinstance(exc, requests.exceptions.ConnectionError)
                else type(exc).__name__
            )
            raise ServiceError(f"download of {spec.url} failed ({kind})") from None
    if r.status_code != 200:
        raise ServiceError(f"download of {spec.url} failed (HTTP {r.status_code})")
    data = r.content
    got = _sha256_bytes(data)
    if got != spec.sha256:
        raise ServiceError(
            f"download of {spec.url}: {len(data)} bytes with sha256 {got[:12]}..., expected "
            f"{spec.n_bytes} bytes with sha256 {spec.sha256[:12]}... (nothing cached)"
        )
    return data


def resolve(key: str, path=None, *, download: bool = True, timeout_s: float = TIMEOUT_S):
    """Path of the measured-flux file ``key``, and a one-line note of where it came from.

    Parameters
    ----------
    key : {"dustpedia", "hatlas"}
    path : path, optional
        A local copy (used as given; its columns are checked by the reader).
    download : bool
        Allow the download when there is neither a file nor a cached copy.
    timeout_s : float
        Connect and read timeout of the download (s).

    Returns
    -------
    (Path, str)

    Raises
    ------
    ServiceError
        No file, no cache, and the download failed: one line saying what to pass.

    Examples
    --------
    >>> p, note = resolve("hatlas")  # doctest: +SKIP
    """
    spec = FILES[key]
    if path is not None:
        return Path(path), f"{spec.what}: {path}"
    cached = cache_path(key)
    stale = ""
    if cached.exists():
        if sha256_file(cached) == spec.sha256:
            return cached, f"{spec.what}: cached copy {cached}"
        cached.unlink()
        stale = "; the cached copy was corrupt and was removed"
    from catalog.paths import shared_data_dir

    root = shared_data_dir()
    if root is not None:
        local = root.joinpath(*spec.mirror)
        if local.exists() and sha256_file(local) == spec.sha256:
            return _write_cache(spec, local.read_bytes()), f"{spec.what}: local mirror {local}"
    why = "download not allowed"
    if download:
        try:
            data = _download(spec, timeout_s)
        except ServiceError as exc:
            why = str(exc)
        else:
            return _write_cache(spec, data), f"{spec.what}: downloaded from {spec.url}"
    raise ServiceError(
        f"{spec.what}: no file given, none cached, and {why}{stale}; pass "
        f"{spec.option} PATH (a copy of {spec.name}, {spec.url})"
    )
