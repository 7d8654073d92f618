"""Which channel a plan uses: catalogue flux columns and the SNR the usability model sees.

An instrument names its channel by ``freq_ghz`` (each detector may carry its own
``freq_ghz`` and ``noise_jy``, as in the 857 + 545 GHz preset).  The catalogue predicts a
flux per channel, column ``s<freq>_jy`` (``s857_jy``, ``s545_jy``, ``s353_jy``).

The usability model is simulated with one peak SNR for all detectors of the row.  For a
source of flux ``S_f`` in channel ``f``, detector ``j`` (channel ``f_j``, binned-ring noise
``n_j``) sees ``SNR_j = S_{f_j} / n_j``.  The two-ring estimators average the detectors
(and the aligned pairs) with equal weights, so the variance of an estimate is proportional
to ``(1/N) sum_j 1 / SNR_j^2``; the single SNR that gives the same variance is

    SNR = ( (1/N) sum_j SNR_j^-2 )^(-1/2)

(the inverse-quadrature mean over the detectors).  For a one-channel row with one noise
figure this is ``S_f / noise_jy``; for the 857 + 545 GHz row (four detectors each) it is
``sqrt(2) / sqrt(SNR_857^-2 + SNR_545^-2)``, which lies between the two channels' SNRs
and is pulled towards the weaker one, as the detection criterion (every detector above
threshold) is.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from catalog.errors import InputError


def _freqs_and_noise(instrument) -> tuple[np.ndarray, np.ndarray]:
    """Per-detector channel (GHz) and noise (Jy); stand-ins with only ``noise_jy`` work."""
    freq = getattr(instrument, "freq_ghz_per_detector", None)
    noise = getattr(instrument, "noise_jy_per_detector", None)
    if freq is None or noise is None:
        f0 = float(getattr(instrument, "freq_ghz", 857.0))
        return np.array([f0]), np.array([float(instrument.noise_jy)])
    return np.asarray(freq, float), np.asarray(noise, float)


def channels_ghz(instrument) -> tuple[int, ...]:
    """The channels (GHz) of an instrument's detectors, the instrument's own ``freq_ghz``
    first, then the others from high to low.

    Examples
    --------
    >>> from planner.instrument import Instrument
    >>> channels_ghz(Instrument.load("planck-hfi-857-545"))
    (857, 545)
    """
    freq, _ = _freqs_and_noise(instrument)
    main = int(round(float(getattr(instrument, "freq_ghz", freq[0]))))
    others = sorted({int(round(f)) for f in freq} - {main}, reverse=True)
    return (main, *others) if main in {int(round(f)) for f in freq} else tuple(others)


def flux_column(freq_ghz) -> str:
    """Catalogue column of the predicted flux in a channel: ``s<freq>_jy``.

    Examples
    --------
    >>> flux_column(545)
    's545_jy'
    """
    return f"s{int(round(float(freq_ghz)))}_jy"


def flux_columns(instrument) -> tuple[str, ...]:
    """The catalogue flux columns a plan with ``instrument`` needs."""
    return tuple(flux_column(f) for f in channels_ghz(instrument))


def require_predicted_channels(instrument) -> None:
    """Refuse an instrument whose channel the catalogue builder does not predict.

    ``pointcal catalog build`` predicts 353, 545 and 857 GHz
    (:data:`catalog.sensitivity.PLANCK_FREQS_GHZ`); a plan on another channel needs a
    catalogue of the user's own with that flux column.

    Raises
    ------
    InputError
        Naming the instrument, its channel and the channels that are predicted.
    """
    from catalog.sensitivity import PLANCK_FREQS_GHZ

    other = [f for f in channels_ghz(instrument) if int(round(f)) not in PLANCK_FREQS_GHZ]
    if other:
        raise InputError(
            f"instrument {getattr(instrument, 'name', instrument)} plans on "
            f"{', '.join(f'{f:g}' for f in other)} GHz, which the catalogue builder does not "
            f"predict (it predicts {', '.join(map(str, PLANCK_FREQS_GHZ))} GHz); expected an "
            "instrument of one of those channels, or a catalogue of your own with "
            f"{', '.join(flux_column(f) for f in other)} (pointcal plan weekly --catalog FILE)"
        )


def channel_label(instrument) -> str:
    """Human label of the planned channel(s), e.g. ``"545 GHz"`` or ``"857+545 GHz"``.

    Examples
    --------
    >>> from planner.instrument import Instrument
    >>> channel_label(Instrument.load("planck-hfi-545"))
    '545 GHz'
    """
    return "+".join(str(f) for f in channels_ghz(instrument)) + " GHz"


#: Columns every plan needs besides the channels' fluxes.
POSITION_COLUMNS = ("name", "class", "ra_deg", "dec_deg")


def require_flux_columns(
    catalog: pd.DataFrame, instrument, where: str | None = None, *, positions: bool = False
) -> None:
    """Refuse a catalogue without the predicted flux of every channel of ``instrument``.

    With ``positions=True`` the :data:`POSITION_COLUMNS` are checked too (one message
    names every missing column).

    Raises
    ------
    InputError
        Naming the file, the missing column(s) and the instrument that needs them.
    """
    need = flux_columns(instrument)
    missing = [c for c in need if c not in catalog.columns]
    if positions:
        lost = [c for c in POSITION_COLUMNS if c not in catalog.columns]
        if lost:
            src = where or catalog.attrs.get("path") or "catalogue"
            raise InputError(
                f"{src}: missing required column(s) {', '.join(lost + missing)}; expected "
                f"the calibrator catalogue schema (at least {', '.join(POSITION_COLUMNS)} "
                f"and {' and '.join(need)} for {channel_label(instrument)})"
            )
    if missing:
        src = where or catalog.attrs.get("path") or "catalogue"
        name = getattr(instrument, "name", "the instrument")
        raise InputError(
            f"{src}: missing column(s) {', '.join(missing)}: instrument {name} plans on "
            f"{channel_label(instrument)} and needs the predicted flux "
            f"{' and '.join(need)} (Jy); expected a catalogue written by "
            "'pointcal catalog build'"
        )


def source_snr(catalog: pd.DataFrame, instrument, where: str | None = None) -> np.ndarray:
    """The SNR the usability model is evaluated at, per catalogue row.

    ``SNR = ((1/N) sum_j (n_j / S_{f_j})^2)^(-1/2)`` over the instrument's ``N`` detectors
    (module docstring).  Rows with a missing, non-finite or non-positive flux in any of
    the instrument's channels get NaN (they cannot calibrate).

    Examples
    --------
    >>> from planner.instrument import Instrument
    >>> df = pd.DataFrame({"s857_jy": [28.4], "s545_jy": [25.1]})
    >>> float(source_snr(df, Instrument.load("planck-hfi-545"))[0])
    100.0
    """
    require_flux_columns(catalog, instrument, where)
    freq, noise = _freqs_and_noise(instrument)
    inv2 = np.zeros(len(catalog))
    for f in sorted({int(round(x)) for x in freq}):
        s = pd.to_numeric(catalog[flux_column(f)], errors="coerce").to_numpy(float)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(np.isfinite(s) & (s > 0), s, np.nan)
        n2 = float(np.sum(noise[np.round(freq).astype(int) == f] ** 2))
        inv2 = inv2 + n2 / s**2
    return np.sqrt(len(freq) / inv2)


def channel_snrs(catalog: pd.DataFrame, instrument) -> dict[int, np.ndarray]:
    """Per channel, the SNR of each row in that channel alone (flux / channel noise).

    The channel noise is the root-mean-square of its detectors' noise (one figure in the
    shipped presets).
    """
    freq, noise = _freqs_and_noise(instrument)
    out = {}
    for f in channels_ghz(instrument):
        n = float(np.sqrt(np.mean(noise[np.round(freq).astype(int) == f] ** 2)))
        s = pd.to_numeric(catalog[flux_column(f)], errors="coerce").to_numpy(float)
        out[f] = s / n
    return out


__all__ = [
    "POSITION_COLUMNS",
    "channel_label",
    "channel_snrs",
    "channels_ghz",
    "flux_column",
    "flux_columns",
    "require_flux_columns",
    "source_snr",
]
