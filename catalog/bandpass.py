"""Instrument bandpasses and colour-corrected band fluxes (Planck HFI, SPIRE, IRAS).

Planck HFI (like IRAS and SPIRE) quotes a flux density at the band centre ``nu_c`` for a
reference spectrum ``S_nu ~ nu^-1``. The flux a source of spectrum ``S_nu`` shows in such a
catalogue is therefore::

    S_band = int S_nu tau(nu) dnu / int (nu_c / nu) tau(nu) dnu

(``tau``: the spectral transmission per unit frequency). A nu^-1 spectrum gets back exactly
``S(nu_c)``; any other spectrum differs from its monochromatic ``S(nu_c)`` by the colour
factor ``S_band / S(nu_c)``.

Data (shipped in ``catalog/data/bandpasses/``, sources and licences in its ``SOURCE.md``):
the channel-averaged HFI bandpasses of the 2018 release (Planck Legacy Archive RIMO R3.00,
``planck_hfi_{353,545,857}.csv``: wavenumber in cm^-1, transmission) and the IRAS and SPIRE
transmission curves of ChrisFit's ``Transmissions.dat`` (``transmissions.dat``). Any other
file of the same formats, or ``HFI_RIMO_R3.00.fits`` (HDUs ``BANDPASS_F353`` ...), can be
passed explicitly. A missing or malformed file raises :class:`~catalog.errors.InputError`.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np

from catalog.errors import InputError
from catalog.quantities import value_in
from catalog.sed import C_LIGHT, greybody_jy

PLANCK_CHANNELS_GHZ = (353, 545, 857)


def package_bandpass_dir() -> Path:
    """Folder of the bandpasses shipped with pointcal (``catalog/data/bandpasses``)."""
    return Path(str(resources.files("catalog").joinpath("data", "bandpasses")))


def _package_file(name: str, what: str, how: str) -> Path:
    p = package_bandpass_dir() / name
    if not p.is_file():
        raise InputError(
            f"{what}: package data file {p} is missing (a broken install?); reinstall "
            f"pointcal, or {how}"
        )
    return p


@dataclass(frozen=True, eq=False)
class Bandpass:
    """A band transmission curve on a frequency grid.

    Attributes
    ----------
    name : str
        E.g. ``"planck_857"``.
    nu_c_hz : float
        Nominal centre frequency of the quoted fluxes (Hz).
    nu_hz : ndarray
        Increasing frequency grid (Hz), all > 0.
    transmission : ndarray
        Transmission per unit frequency (any normalisation).
    source : str
        Where the curve was read from.
    """

    name: str
    nu_c_hz: float
    nu_hz: np.ndarray
    transmission: np.ndarray
    source: str = ""
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def band_flux_jy(self, s_nu_jy) -> np.ndarray:
        """Quoted band flux (nu^-1 convention) of spectra sampled on ``self.nu_hz``.

        Parameters
        ----------
        s_nu_jy : array_like, shape (..., len(nu_hz))
            Flux densities (Jy, or a Quantity of any flux-density unit) on the bandpass grid.

        Examples
        --------
        >>> bp = load_planck_bandpass(857)  # doctest: +SKIP
        >>> bp.band_flux_jy(bp.nu_c_hz / bp.nu_hz)  # a nu^-1 spectrum -> 1.0  # doctest: +SKIP
        """
        s = np.asarray(value_in(s_nu_jy, "Jy", "s_nu_jy"), dtype=float)
        num = np.trapezoid(s * self.transmission, self.nu_hz, axis=-1)
        return num / self._norm()

    def _norm(self) -> float:
        if "norm" not in self._cache:
            self._cache["norm"] = float(
                np.trapezoid(self.nu_c_hz / self.nu_hz * self.transmission, self.nu_hz)
            )
        return self._cache["norm"]

    def greybody_factor(self, t_k, beta) -> np.ndarray:
        """Colour factor ``S_band / S(nu_c)`` of a greybody of temperature ``t_k``.

        Interpolated (cubic spline in log T, log factor) from a table computed once per
        ``beta`` on 2-20,000 K; relative interpolation error below 1e-7. NaN outside.
        ``t_k`` may be a temperature Quantity (converted to K).
        """
        from scipy.interpolate import CubicSpline

        key = ("grey", float(beta))
        if key not in self._cache:
            log_t = np.linspace(np.log(2.0), np.log(2.0e4), 700)
            fac = np.empty(log_t.size)
            for i0 in range(0, log_t.size, 100):  # chunks bound memory (100 x n_nu)
                t = np.exp(log_t[i0 : i0 + 100])[:, None]
                spec = greybody_jy(self.nu_hz[None, :], 1.0, t, beta)
                mono = greybody_jy(self.nu_c_hz, 1.0, t[:, 0], beta)
                fac[i0 : i0 + 100] = self.band_flux_jy(spec) / mono
            self._cache[key] = (log_t, CubicSpline(log_t, np.log(fac)))
        log_t, spline = self._cache[key]
        t = np.asarray(value_in(t_k, "K", "t_k"), dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            lt = np.log(t)
        inside = np.isfinite(lt) & (lt >= log_t[0]) & (lt <= log_t[-1])
        return np.where(inside, np.exp(spline(np.where(inside, lt, log_t[0]))), np.nan)

    def greybody_band_jy(self, n, t_k, beta) -> np.ndarray:
        """Quoted band flux (Jy) of the greybody ``(n, t_k, beta)`` (see :mod:`catalog.sed`)."""
        return greybody_jy(self.nu_c_hz, n, t_k, beta) * self.greybody_factor(t_k, beta)


def _clean(name, nu_c_hz, nu_hz, tr, source) -> Bandpass:
    nu_hz = np.asarray(nu_hz, float)
    tr = np.asarray(tr, float)
    good = np.isfinite(nu_hz) & np.isfinite(tr) & (nu_hz > 0)
    nu_hz, tr = nu_hz[good], tr[good]
    order = np.argsort(nu_hz)
    nu_hz, tr = nu_hz[order], tr[order]
    if nu_hz.size < 3 or not np.any(tr > 0):
        raise InputError(f"{source}: bandpass {name} has no usable (frequency, transmission) rows")
    return Bandpass(name=name, nu_c_hz=float(nu_c_hz), nu_hz=nu_hz, transmission=tr, source=source)


def _planck_channel(freq_ghz) -> int:
    """The HFI channel (GHz, an int of PLANCK_CHANNELS_GHZ) that ``freq_ghz`` names, exactly."""
    f = value_in(freq_ghz, "GHz", "freq_ghz")
    if isinstance(f, np.ndarray | np.generic) and np.ndim(f) == 0 and f.dtype.kind in "iuf":
        f = float(f)  # (a 0-d array or numpy scalar, e.g. from a table cell)
    expected = (
        f"expected one of the available channels {', '.join(map(str, PLANCK_CHANNELS_GHZ))} GHz"
    )
    if isinstance(f, bool) or not isinstance(f, numbers.Real) or not math.isfinite(f):
        raise InputError(f"freq_ghz: got {freq_ghz!r}; {expected} (a number or a Quantity)")
    for ch in PLANCK_CHANNELS_GHZ:
        # the tolerance only absorbs round-off (0.857 THz -> 857.0000000000001; a float32
        # Quantity converted: 857.00005), not a neighbouring frequency (857.5 is refused)
        if abs(f - ch) <= 1e-6 * ch:
            return ch
    raise InputError(f"freq_ghz: got {freq_ghz!r}, not an available channel; {expected}")


def load_planck_bandpass(freq_ghz, path: str | None = None) -> Bandpass:
    """Channel-averaged Planck HFI bandpass (RIMO R3.00) for 353, 545 or 857 GHz.

    Parameters
    ----------
    freq_ghz : int or Quantity
        353, 545 or 857 (GHz), or a frequency Quantity equal to one of them
        (``0.857 * u.THz``). Any other frequency is refused, not rounded to a channel.
    path : str, optional
        A ``bandpass<F>__planck2018.csv`` file (columns ``wavenumber_invcm``,
        ``transmission``) or ``HFI_RIMO_R3.00.fits``; default: the copy shipped with
        pointcal (``catalog/data/bandpasses/planck_hfi_<F>.csv``).

    Raises
    ------
    InputError
        When ``freq_ghz`` is not one of the channels (the message lists them), or the
        file is missing or lacks its columns / HDU.

    Examples
    --------
    >>> bp = load_planck_bandpass(857)
    >>> round(float(bp.band_flux_jy(bp.nu_c_hz / bp.nu_hz)), 12)  # a nu^-1 spectrum
    1.0
    """
    return _load_planck_bandpass(_planck_channel(freq_ghz), path)


@lru_cache(maxsize=16)
def _load_planck_bandpass(freq_ghz: int, path: str | None) -> Bandpass:
    name = f"planck_{freq_ghz}"
    nu_c = freq_ghz * 1e9
    if path is None:
        p = _package_file(
            f"planck_hfi_{freq_ghz}.csv",
            f"Planck bandpass for {freq_ghz} GHz",
            "pass a bandpass file (bandpass<F>__planck2018.csv or HFI_RIMO_R3.00.fits), "
            "or run without band integration",
        )
    else:
        p = Path(path)
        if not p.exists():
            raise InputError(f"bandpass file {p}: not found")
    if p.suffix.lower() in (".fits", ".fit"):
        from astropy.io import fits

        ext = f"BANDPASS_F{freq_ghz}"
        try:
            with fits.open(p) as hdul:
                data = hdul[ext].data
                k = np.asarray(data["WAVENUMBER"], float)
                tr = np.asarray(data["TRANSMISSION"], float)
        except KeyError as exc:
            raise InputError(
                f"{p}: missing HDU {ext} or its WAVENUMBER/TRANSMISSION columns ({exc})"
            ) from None
    else:
        import pandas as pd

        df = pd.read_csv(p)
        missing = [c for c in ("wavenumber_invcm", "transmission") if c not in df.columns]
        if missing:
            raise InputError(f"{p}: missing column(s) {', '.join(missing)}")
        k = df["wavenumber_invcm"].to_numpy(float)
        tr = df["transmission"].to_numpy(float)
    # wavenumber (cm^-1) -> frequency: nu = c k, c in cm/s.
    return _clean(name, nu_c, k * C_LIGHT * 100.0, tr, str(p))


# the cache is keyed by the validated channel (a Quantity is not hashable)
load_planck_bandpass.cache_clear = _load_planck_bandpass.cache_clear
load_planck_bandpass.cache_info = _load_planck_bandpass.cache_info


@lru_cache(maxsize=16)
def load_transmission_dat(band: str, path: str | None = None) -> Bandpass:
    """A band from ChrisFit's ``Transmissions.dat`` (e.g. ``"SPIRE_350"``, ``"IRAS_60"``).

    The file has blocks ``band,<NAME>`` followed by ``wavelength_um,transmission`` rows. The
    transmission is taken per unit frequency; ``nu_c`` is ``c / lambda`` with lambda the
    number in the band name (um). Default file: the copy shipped with pointcal
    (``catalog/data/bandpasses/transmissions.dat``: IRAS 12/25/60/100 and SPIRE
    250/350/500 um); pass ChrisFit's full ``Transmissions.dat`` for other bands.
    """
    if path is None:
        p = _package_file(
            "transmissions.dat",
            f"transmission curve {band}",
            "pass ChrisFit's Transmissions.dat as the path",
        )
    else:
        p = Path(path)
        if not p.exists():
            raise InputError(f"transmission file {p}: not found")
    lam, tr = [], []
    inside = False
    with open(p, encoding="utf-8") as fh:
        for line in fh:
            if line.startswith("band,"):
                if inside:
                    break
                inside = line.strip().split(",", 1)[1] == band
                continue
            if inside:
                parts = line.strip().split(",")
                try:
                    lam.append(float(parts[0]))
                    tr.append(float(parts[1]))
                except (ValueError, IndexError):
                    continue  # a header row such as "wavelength_um,transmission"
    if not lam:
        raise InputError(f"{p}: no block 'band,{band}' with wavelength_um,transmission rows")
    try:
        lam_c_um = float(band.rsplit("_", 1)[1])
    except (IndexError, ValueError):
        raise InputError(f"band {band!r}: expected a name ending in _<wavelength um>") from None
    lam = np.asarray(lam)
    return _clean(band, C_LIGHT / (lam_c_um * 1e-6), C_LIGHT / (lam * 1e-6), tr, str(p))
