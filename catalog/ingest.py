"""The ways IRAS data gets in: VizieR download (cached), local files, or the synthetic sky.

Every path ends in the same normalised tables (``docs/ingest.md``):

* PSC: ``name``, ``ra_deg``, ``dec_deg`` (J2000), ``fnu_12 ... fnu_100`` (Jy),
  ``e_fnu_12 ... e_fnu_100`` (1-sigma, Jy), ``q_12 ... q_100`` (int8: 3 high,
  2 moderate, 1 upper limit), ``cc_12 ... cc_100`` ('A'..'E'), plus the extras
  ``nhcon, confuse, hsdflag, cirr1, cirr2, cirr3, nid, idtype`` when present.
* PSCz: ``pscz_id``, ``iras_name`` (PSC name format, may be empty), ``ra_deg``,
  ``dec_deg`` (J2000), plus ``cz`` when present.

``df.attrs`` carries ``sky`` ("iras" | "synthetic" | "local") and ``source`` (a human
string). Every problem a user can cause is raised as one line: :class:`InputError` for a
bad file/row/column, :class:`ServiceError` for an unreachable or misbehaving VizieR.

The work is done below this module: :mod:`catalog.readers` reads a file of any format,
:mod:`catalog.normalise` makes the normalised tables, :mod:`catalog.vizier` downloads and
caches; the loaders here and :func:`resolve_inputs` choose between them.
"""

from __future__ import annotations

import pandas as pd

from catalog.conf import conf
from catalog.errors import InputError, ServiceError
from catalog.normalise import (
    BANDS,
    normalise_iras_name,
    normalise_psc,
    normalise_pscz,
)
from catalog.readers import _read_any
from catalog.vizier import (
    PSC_VIZIER_COLUMNS,
    download_psc,
    download_pscz,
    has_cached,
)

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
        raise InputError(f"sky: got {sky!r}; expected 'auto', 'iras' or 'synthetic'")
    warning = None
    generated = False  # the synthetic sky made here (not a file labelled synthetic)
    psc_df = load_psc(psc) if psc is not None else None
    pscz_df = load_pscz(pscz) if pscz is not None else None
    if psc_df is not None and pscz_df is None and sky == "synthetic":
        raise InputError(
            f"psc={str(psc)!r} with sky='synthetic': also give pscz=FILE (a synthetic PSCz "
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
            psc_df, generated = syn_psc, True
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
                psc_df, generated = syn_psc, True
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
    if generated:
        # the seed that made the sky; a file labelled synthetic carries its own provenance
        provenance["seed"] = seed
    provenance["sky_generated"] = generated
    return psc_df, pscz_df, provenance
