"""PSC <-> PSCz cross-identification: by IRAS name, then by position.

A PSC source is a galaxy (extragalactic) when it has a PSCz counterpart. The PSCz lists
the PSC name of most of its sources; the rest (no name, a name in another format, or a
name absent from the PSC table at hand) are matched by position within a radius
(default ``conf.match_radius_arcmin`` = 1 arcmin), each PSC row taken at most once.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from catalog.conf import conf
from catalog.errors import InputError
from catalog.normalise import _IRAS_NAME_RE, normalise_iras_name

__all__ = ["match_pscz"]


def match_pscz(
    psc_df: pd.DataFrame, pscz_df: pd.DataFrame, *, radius_arcmin: float | None = None
) -> np.ndarray:
    """PSCz identifier of each PSC row ("" when the source is not in the PSCz).

    Parameters
    ----------
    psc_df : DataFrame
        Normalised PSC (``name``, ``ra_deg``, ``dec_deg``).
    pscz_df : DataFrame
        Normalised PSCz (``pscz_id``, ``iras_name``, ``ra_deg``, ``dec_deg``);
        ``attrs["source"]`` names it in errors.
    radius_arcmin : float, optional
        Positional fallback radius (default ``conf.match_radius_arcmin``).

    Returns
    -------
    numpy.ndarray of str (object dtype), length ``len(psc_df)``.

    Raises
    ------
    InputError
        When a non-empty PSCz table matches no PSC source at all (wrong file or wrong sky).

    Examples
    --------
    >>> psc = pd.DataFrame({"name": ["05327+3404", "12265+0219"],
    ...                     "ra_deg": [84.01, 187.28], "dec_deg": [34.10, 2.05]})
    >>> z = pd.DataFrame({"pscz_id": ["A/1/1"], "iras_name": ["IRAS 05327+3404"],
    ...                   "ra_deg": [84.01], "dec_deg": [34.10]})
    >>> match_pscz(psc, z).tolist()
    ['A/1/1', '']
    """
    radius = float(conf.match_radius_arcmin if radius_arcmin is None else radius_arcmin)
    if radius <= 0:
        raise InputError(f"radius_arcmin: {radius:g} (expected a positive radius in arcmin)")
    n = len(psc_df)
    out = np.full(n, "", dtype=object)
    if len(pscz_df) == 0 or n == 0:
        return out
    source = pscz_df.attrs.get("source", "the PSCz table")
    psc_names = normalise_iras_name(psc_df["name"]).to_numpy(dtype=object)
    z_ids = pscz_df["pscz_id"].astype(str).to_numpy(dtype=object)
    z_names = normalise_iras_name(pscz_df["iras_name"])
    usable = z_names.str.match(_IRAS_NAME_RE).to_numpy()

    # 1. by name (first PSCz row wins when a name is listed twice)
    by_name = pd.Series(z_ids[usable], index=z_names[usable].to_numpy()).groupby(level=0).first()
    hit = pd.Series(psc_names).map(by_name)
    named = hit.notna().to_numpy()
    out[named] = hit[named].to_numpy(dtype=object)
    z_used = np.zeros(len(pscz_df), bool)
    z_used[usable] = z_names[usable].isin(pd.Index(psc_names[named])).to_numpy()  # hashed

    # 2. by position, for PSCz rows not matched by name, against PSC rows still free
    z_left = np.flatnonzero(~z_used)
    p_left = np.flatnonzero(~named)
    if len(z_left) and len(p_left):
        import astropy.units as u
        from astropy.coordinates import SkyCoord

        zc = SkyCoord(
            pscz_df["ra_deg"].to_numpy(float)[z_left] * u.deg,
            pscz_df["dec_deg"].to_numpy(float)[z_left] * u.deg,
        )
        pc = SkyCoord(
            psc_df["ra_deg"].to_numpy(float)[p_left] * u.deg,
            psc_df["dec_deg"].to_numpy(float)[p_left] * u.deg,
        )
        idx, sep, _ = zc.match_to_catalog_sky(pc)
        sep_arcmin = sep.to_value(u.arcmin)
        ok = sep_arcmin <= radius
        # Several PSCz rows may pick one PSC source: the closest keeps it.
        cand = pd.DataFrame({"p": p_left[idx[ok]], "z": z_left[ok], "sep": sep_arcmin[ok]})
        cand = cand.sort_values("sep", kind="stable").drop_duplicates("p", keep="first")
        out[cand["p"].to_numpy()] = z_ids[cand["z"].to_numpy()]

    if not (out != "").any():
        psc_source = psc_df.attrs.get("source", "the PSC table")
        raise InputError(
            f"PSCz file {source}: none of its {len(pscz_df)} rows matches a PSC source by "
            f"IRAS name or within {radius:g} arcmin (expected a PSCz table of the same sky "
            f"as the PSC, {psc_source})"
        )
    return out
