"""Configuration of the catalogue ingest: VizieR server, timeouts, cache, expected sizes.

An astropy-style configuration namespace. Values can be changed for a session
(``conf.timeout_s = 5``), temporarily (``with conf.set_temp("timeout_s", 5): ...``) or in
astropy's configuration file for the ``pointcal`` package.

Examples
--------
>>> from catalog.conf import conf
>>> conf.psc_expected_rows
245889
>>> with conf.set_temp("timeout_s", 2.0):
...     conf.timeout_s
2.0
"""

from __future__ import annotations

from pathlib import Path

from astropy import config as _config


class Conf(_config.ConfigNamespace):
    """Configuration parameters for :mod:`catalog.ingest`."""

    rootname = "pointcal.catalog"

    vizier_server = _config.ConfigItem(
        "vizier.cds.unistra.fr",
        "VizieR mirror to query (host name, e.g. vizier.cfa.harvard.edu).",
    )
    timeout_s = _config.ConfigItem(
        10.0,
        "Seconds to wait when connecting to VizieR (also the reachability probe); an "
        "unreachable service is reported after at most this long.",
    )
    auto_timeout_s = _config.ConfigItem(
        3.0,
        "Seconds ``--sky auto`` waits to connect to VizieR before it falls back to the "
        "synthetic sky (at most timeout_s); an offline machine should not wait long for a "
        "fallback it will take anyway. ``--sky iras`` uses timeout_s.",
    )
    download_read_timeout_s = _config.ConfigItem(
        600.0,
        "Seconds to wait for data once connected: VizieR needs a while to start "
        "streaming the 245,889-row PSC, so the read timeout is longer than the connect one.",
    )
    cache_dir = _config.ConfigItem(
        "",
        "Folder for downloaded catalogues; empty means catalog.paths.cache_dir()/vizier "
        "(POINTCAL_CACHE_DIR honoured).",
    )
    psc_table = _config.ConfigItem("II/125/main", "VizieR table of the IRAS PSC v2.0.")
    psc_expected_rows = _config.ConfigItem(
        245889, "Number of sources in the IRAS PSC v2.0 (VizieR II/125/main)."
    )
    pscz_table = _config.ConfigItem(
        "VII/221/pscz", "VizieR table of the PSCz main catalogue (file pscz.dat)."
    )
    pscz_expected_rows = _config.ConfigItem(
        18351,
        "Number of entries of the PSCz main catalogue (VII/221 pscz.dat, Saunders et al. "
        "2000: 18,351 IRAS sources, of which 15,411 galaxies or possible galaxies).",
    )
    match_radius_arcmin = _config.ConfigItem(
        1.0, "Radius of the positional PSCz-to-PSC fallback match (arcmin)."
    )


conf = Conf()


def vizier_cache_dir() -> Path:
    """Folder holding the cached VizieR downloads (created if needed).

    Examples
    --------
    >>> vizier_cache_dir().name  # doctest: +SKIP
    'vizier'
    """
    from catalog.paths import cache_dir

    p = Path(conf.cache_dir) if conf.cache_dir else cache_dir() / "vizier"
    p.mkdir(parents=True, exist_ok=True)
    return p
