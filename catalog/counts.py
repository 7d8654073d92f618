"""Source counts above SNR thresholds per Planck channel (docs/science.md §1.6)."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from catalog.errors import InputError
from catalog.sensitivity import HFI_RING_NOISE_JY

DEFAULT_SNRS: tuple[float, ...] = (10, 50, 100, 200, 400)


def _num(x):
    """An int when the value is integral (SNR 50, not 50.0), else the float."""
    xf = float(x)
    return int(xf) if xf.is_integer() else xf


def _snrs(snrs) -> list[float]:
    """The SNR thresholds as floats (one SNR is a list of one); InputError naming ``snrs``."""
    bad = InputError(f"snrs: got {snrs!r}; expected positive numbers (SNR thresholds)")
    if isinstance(snrs, str | bytes | Mapping):
        raise bad
    try:
        out = [float(s) for s in np.atleast_1d(np.asarray(snrs, dtype=object))]
    except (TypeError, ValueError):
        raise bad from None
    if not out or any(not np.isfinite(s) or s <= 0 for s in out):
        raise bad
    return out


def _noise(noise_jy) -> dict[int, float]:
    """``{channel GHz: noise Jy}``; InputError naming ``noise_jy``."""
    bad = InputError(
        f"noise_jy: got {noise_jy!r}; expected a mapping of channel (GHz) to a positive "
        "binned-ring noise (Jy), e.g. {353: 0.154, 545: 0.251, 857: 0.284}"
    )
    if not isinstance(noise_jy, Mapping) or not noise_jy:
        raise bad
    try:
        noise = {int(k): float(v) for k, v in noise_jy.items()}
    except (TypeError, ValueError):
        raise bad from None
    if any(not np.isfinite(v) or v <= 0 for v in noise.values()):
        raise bad
    return noise


def counts_table(
    cat_df: pd.DataFrame | str | os.PathLike,
    *,
    snrs: Sequence[float] = DEFAULT_SNRS,
    noise_jy: Mapping[int, float] = HFI_RING_NOISE_JY,
) -> dict:
    """Galactic and extragalactic ``N(>= S)`` at SNR thresholds, per channel.

    The flux threshold is ``S = SNR x noise`` (binned-ring noise of the channel, rounded to
    1e-9 Jy so that 50 x 0.284 reads 14.2); a source counts when its predicted
    monochromatic flux ``s{freq}_jy >= S``. Sources with no prediction (NaN) never count.
    When the frame has a ``selected`` column (``psc_flagged``), only selected rows count.

    Parameters
    ----------
    cat_df : pandas.DataFrame, astropy.table.Table or path
        Catalogue with ``class`` and ``s353_jy``/``s545_jy``/``s857_jy``; a path is read
        with :func:`catalog.export.read_catalog` and its values checked
        (:func:`catalog.checks.check_calibrator_values`), as ``pointcal catalog counts
        FILE`` does.
    snrs : number or sequence of numbers
        SNR thresholds (positive).
    noise_jy : mapping
        Binned-ring noise per channel (GHz -> Jy, positive).

    Returns
    -------
    dict
        ``{"noise_jy": {"353": ..}, "rows": [{"snr", "freq_ghz", "flux_jy", "n_galactic",
        "n_extragalactic"}, ...], "sky": ...}`` with rows ordered by channel then SNR.

    Examples
    --------
    >>> import pandas as pd
    >>> df = pd.DataFrame({"class": ["galactic"], "s353_jy": [2.0], "s545_jy": [3.0],
    ...                    "s857_jy": [20.0]})
    >>> r = counts_table(df, snrs=(50,))["rows"]
    >>> [(x["freq_ghz"], x["n_galactic"]) for x in r]
    [(353, 0), (545, 0), (857, 1)]
    """
    from catalog.checks import as_frame, check_calibrator_values, normalised_classes

    if isinstance(cat_df, str | os.PathLike):
        from catalog.export import read_catalog

        path = str(cat_df)
        cat_df = read_catalog(cat_df)
        check_calibrator_values(cat_df, path)  # an unknown class would be counted nowhere
        where = path
    else:
        cat_df = as_frame(cat_df, "counts_table(cat_df)", path_ok=True)
        where = str(cat_df.attrs.get("path") or "counts")
    if "class" not in cat_df.columns:
        raise InputError(f"{where}: catalogue has no 'class' column; expected a pointcal catalogue")
    noise = _noise(noise_jy)
    freqs = sorted(noise)
    missing = [f"s{f}_jy" for f in freqs if f"s{f}_jy" not in cat_df.columns]
    if missing:
        raise InputError(
            f"{where}: catalogue lacks predicted-flux column(s) {', '.join(missing)}; "
            "expected a catalogue written by 'pointcal catalog build'"
        )
    snr_list = _snrs(snrs)
    df = cat_df
    if "selected" in df.columns:
        df = df[df["selected"].astype(bool).to_numpy()]
    cls = normalised_classes(df["class"], where)
    is_gal = cls == "galactic"
    is_xgal = cls == "extragalactic"
    rows = []
    for f in freqs:
        s = pd.to_numeric(df[f"s{f}_jy"], errors="coerce").to_numpy(dtype=float)
        # Sorting once per channel turns each threshold into a binary search.
        s_gal = np.sort(s[is_gal & np.isfinite(s)])
        s_xgal = np.sort(s[is_xgal & np.isfinite(s)])
        for snr in snr_list:
            flux = round(snr * noise[f], 9)
            rows.append(
                {
                    "snr": _num(snr),
                    "freq_ghz": f,
                    "flux_jy": flux,
                    "n_galactic": int(s_gal.size - np.searchsorted(s_gal, flux, side="left")),
                    "n_extragalactic": int(
                        s_xgal.size - np.searchsorted(s_xgal, flux, side="left")
                    ),
                }
            )
    return {
        "noise_jy": {str(f): noise[f] for f in freqs},
        "rows": rows,
        "sky": str(cat_df.attrs.get("sky", "unknown")),
    }
