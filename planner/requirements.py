"""Accuracy requirements on the pointing and the roll angle (docs/science.md §3.1 and §5).

An unknown random pointing error ``sigma_p`` (per axis) smooths the sky like an extra
Gaussian beam and biases the recovered power spectrum low by ``1 - exp(-l^2 sigma_p^2)``.
The requirement is the largest ``sigma_p`` for which that bias stays below the
unsubtractable (cosmic variance + noise) error of a multipole bin of width 50,
``dC_l/C_l / sqrt(50)``, from Knox's formula, for every ``2 <= l <= 3000``. Dividing by the
distance ``r`` of a channel's outermost detector from the FRP turns it into a roll-angle
requirement; the error budget splits the pointing budget between the effective boresight and the
roll angle.

Everything is vectorised over multipoles; angles are radians inside, arcmin/arcsec/deg at
the public edge (the unit is in every public name).
"""

from __future__ import annotations

import functools
import math
import tomllib
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from importlib import resources

import numpy as np

from catalog.errors import InputError

ARCMIN_RAD = math.pi / (180.0 * 60.0)
ARCSEC_RAD = ARCMIN_RAD / 60.0
DEG_RAD = math.pi / 180.0
#: FWHM -> Gaussian sigma.
FWHM_TO_SIGMA = 1.0 / math.sqrt(8.0 * math.log(2.0))

DEFAULT_CHANNELS = (100, 143, 217, 353, 545)
DEFAULT_FSKY = (0.7, 1.0)
DEFAULT_LMIN = 2
DEFAULT_LMAX = 3000
DEFAULT_BIN_WIDTH = 50
#: Pointing errors drawn in the classic figure, arcmin.
DEFAULT_PLOT_SIGMAS_ARCMIN = (0.2, 0.5, 1.0, 2.0, 5.0)


@dataclass(frozen=True)
class Channel:
    """One HFI channel as used by the requirements (preset ``hfi_channels.toml``).

    Attributes
    ----------
    freq_ghz : int
    fwhm_arcmin : float
        Beam FWHM.
    noise_uk : float
        Noise per beam (white-noise rms in a beam-sized pixel), uK.
    radius_deg : float
        Distance of the outermost detector from the FRP.
    outer_detector : str
        Name of that detector in the RIMO.
    """

    freq_ghz: int
    fwhm_arcmin: float
    noise_uk: float
    radius_deg: float
    outer_detector: str = ""


# ------------------------------------------------------------------------------------------
# packaged data
# ------------------------------------------------------------------------------------------
def _preset_text(name: str) -> str:
    # importlib.resources so that the presets are found in an installed (non-editable) wheel.
    return resources.files("planner").joinpath("presets", name).read_text(encoding="utf-8")


@functools.lru_cache(maxsize=1)
def _channels_cached() -> tuple[dict[int, Channel], str]:
    data = tomllib.loads(_preset_text("hfi_channels.toml"))
    out = {}
    for key, row in data["channels"].items():
        out[int(key)] = Channel(
            freq_ghz=int(key),
            fwhm_arcmin=float(row["fwhm_arcmin"]),
            noise_uk=float(row["noise_uk"]),
            radius_deg=float(row["radius_deg"]),
            outer_detector=str(row.get("outer_detector", "")),
        )
    return out, str(data.get("meta", {}).get("source", ""))


def hfi_channels() -> dict[int, Channel]:
    """The HFI channels of the preset ``planner/presets/hfi_channels.toml``, by frequency.

    Examples
    --------
    >>> hfi_channels()[143].fwhm_arcmin
    7.1
    """
    return dict(_channels_cached()[0])


def get_channel(freq_ghz, *, name: str = "channel") -> Channel:
    """The preset :class:`Channel` at ``freq_ghz``; InputError naming the known ones if absent.

    ``name`` is the parameter named in the error message (e.g. ``"--channels"``).

    Examples
    --------
    >>> get_channel(143).outer_detector
    '143-5'
    """
    chans = hfi_channels()
    try:
        f = float(freq_ghz)
    except (TypeError, ValueError):
        f = float("nan")
    if not math.isfinite(f) or f != round(f) or int(f) not in chans:
        known = ", ".join(str(k) for k in sorted(chans))
        shown = f"{f:g}" if math.isfinite(f) else repr(freq_ghz)
        raise InputError(f"{name} {shown}: unknown HFI channel; expected one of {known} (GHz)")
    return chans[int(f)]


@dataclass(frozen=True)
class FiducialSpectrum:
    """The packaged fiducial TT spectrum.

    Attributes
    ----------
    ell : ndarray of int
    cl_uk2 : ndarray
        Raw ``C_l`` in uK^2.
    dl_uk2 : ndarray
        ``D_l = l(l+1) C_l / 2 pi`` in uK^2 (as tabulated).
    header : str
        The table's comment lines (CAMB version and cosmological parameters).
    """

    ell: np.ndarray
    cl_uk2: np.ndarray
    dl_uk2: np.ndarray
    header: str


def parse_cl_table(text: str, *, source: str = "table") -> FiducialSpectrum:
    r"""Parse a ``ell,dl_tt_uk2`` CSV table (``#`` comment lines, one header row).

    Parameters
    ----------
    text : str
        The file's content (``D_l = l(l+1)C_l/2pi`` in uK^2 per multipole).
    source : str
        Named in error messages (a file name).

    Examples
    --------
    >>> fid = parse_cl_table("# demo\nell,dl_tt_uk2\n2,1000\n3,960\n")
    >>> fid.ell.tolist(), round(float(fid.cl_uk2[0]), 3)
    ([2, 3], 1047.198)
    """
    lines = text.splitlines()
    header = "\n".join(ln[1:].strip() for ln in lines if ln.startswith("#"))
    rows = []
    for i, ln in enumerate(lines, start=1):
        if not ln.strip() or ln.startswith("#") or ln.startswith("ell"):
            continue
        try:
            ell_s, dl_s = ln.split(",")[:2]
            rows.append((float(ell_s), float(dl_s)))
        except ValueError:
            raise InputError(
                f"{source} row {i}: cannot read {ln!r}; expected 'ell,dl_tt_uk2' numbers"
            ) from None
    if not rows:
        raise InputError(f"{source}: no rows; expected 'ell,dl_tt_uk2' lines")
    arr = np.array(rows)
    ell = arr[:, 0].astype(np.int64)
    if np.any(ell < 2) or np.any(np.diff(ell) <= 0):
        raise InputError(f"{source} column ell: expected increasing multipoles >= 2")
    dl = arr[:, 1]
    cl = dl * 2.0 * np.pi / (ell * (ell + 1.0))
    for a in (ell, dl, cl):
        a.setflags(write=False)
    return FiducialSpectrum(ell=ell, cl_uk2=cl, dl_uk2=dl, header=header)


@functools.lru_cache(maxsize=1)
def load_fiducial_cl() -> FiducialSpectrum:
    """Read the packaged CAMB Planck-2018 lensed TT spectrum (``presets/fiducial_cl.csv``).

    Regenerate it with ``scripts/make_fiducial_cl.py`` (needs the optional extra ``camb``).

    Returns
    -------
    FiducialSpectrum
        Read-only arrays ``ell`` (2..3500), ``cl_uk2`` and ``dl_uk2``.

    Examples
    --------
    >>> fid = load_fiducial_cl()
    >>> int(fid.ell[np.argmax(fid.dl_uk2)])  # first acoustic peak
    220
    """
    return parse_cl_table(_preset_text("fiducial_cl.csv"), source="presets/fiducial_cl.csv")


# ------------------------------------------------------------------------------------------
# validation helpers
# ------------------------------------------------------------------------------------------
def _check_fsky(fsky) -> float:
    try:
        f = float(fsky)
    except (TypeError, ValueError):
        raise InputError(f"fsky {fsky!r}: expected a number in (0, 1]") from None
    if not (0.0 < f <= 1.0):
        raise InputError(f"fsky {fsky!r}: expected a sky fraction in (0, 1]")
    return f


def _check_positive(value, name: str, *, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} {value!r}: expected a number") from None
    ok = v >= 0 if allow_zero else v > 0
    if not (math.isfinite(v) and ok):
        raise InputError(
            f"{name} {value!r}: expected a finite number {'>=' if allow_zero else '>'} 0"
        )
    return v


def _spectrum(cl, lmin: int, lmax: int) -> tuple[np.ndarray, np.ndarray]:
    """``(ell, cl_uk2)`` for ``lmin <= l <= lmax`` from ``cl`` (None = packaged table)."""
    if cl is None:
        fid = load_fiducial_cl()
        ell, c = fid.ell, fid.cl_uk2
    elif isinstance(cl, FiducialSpectrum):
        ell, c = cl.ell, cl.cl_uk2
    else:
        try:
            ell, c = (np.asarray(a, dtype=float) for a in cl)
        except (TypeError, ValueError):
            raise InputError(
                "cl: expected None or a pair (ell, cl_uk2) of equal-length arrays"
            ) from None
        if ell.shape != c.shape or ell.ndim != 1:
            raise InputError("cl: expected a pair (ell, cl_uk2) of equal-length 1-d arrays")
    if not (2 <= lmin <= lmax):
        raise InputError(f"lmin/lmax {lmin}/{lmax}: expected 2 <= lmin <= lmax")
    sel = (ell >= lmin) & (ell <= lmax)
    missing = (lmax - lmin + 1) - np.count_nonzero(sel)
    if missing:
        raise InputError(
            f"cl: the spectrum covers l = {int(ell.min())}..{int(ell.max())}; expected every "
            f"multipole {lmin}..{lmax}"
        )
    c = np.asarray(c, dtype=float)[sel]
    if not np.all(np.isfinite(c) & (c > 0)):
        raise InputError(f"cl: expected finite C_l > 0 for l = {lmin}..{lmax}")
    return np.asarray(ell[sel], dtype=float), c


def _channel_params(channel, fwhm_arcmin, noise_uk) -> tuple[float, float]:
    if channel is not None:
        ch = channel if isinstance(channel, Channel) else get_channel(channel)
        return ch.fwhm_arcmin, ch.noise_uk
    if fwhm_arcmin is None or noise_uk is None:
        raise InputError("channel: give a channel (GHz) or both fwhm_arcmin and noise_uk")
    return (
        _check_positive(fwhm_arcmin, "fwhm_arcmin"),
        _check_positive(noise_uk, "noise_uk", allow_zero=True),
    )


# ------------------------------------------------------------------------------------------
# the physics
# ------------------------------------------------------------------------------------------
def knox_error(ell, cl_uk2, fwhm_arcmin, noise_uk, fsky):
    """Knox's fractional error on ``C_l`` for one multipole.

    ``dC_l/C_l = sqrt(2/((2l+1) f_sky)) (1 + w exp(l^2 sigma_b^2) / C_l)`` with
    ``w = (noise_uk * theta_fwhm)^2`` (uK^2 sr, theta in radians) and
    ``sigma_b = theta_fwhm / sqrt(8 ln 2)``.

    Parameters
    ----------
    ell, cl_uk2 : array_like
        Multipoles and raw ``C_l`` (uK^2), broadcastable.
    fwhm_arcmin : float
        Beam FWHM.
    noise_uk : float
        Noise per beam, uK.
    fsky : float
        Observed sky fraction, in (0, 1].

    Returns
    -------
    ndarray
        ``dC_l / C_l`` (dimensionless).

    Examples
    --------
    >>> round(float(knox_error(2, 1.0, 5.0, 0.0, 1.0)), 6)  # cosmic variance sqrt(2/5)
    0.632456
    """
    fsky = _check_fsky(fsky)
    fwhm_arcmin = _check_positive(fwhm_arcmin, "fwhm_arcmin")
    noise_uk = _check_positive(noise_uk, "noise_uk", allow_zero=True)
    ell = np.asarray(ell, dtype=float)
    cl = np.asarray(cl_uk2, dtype=float)
    theta = fwhm_arcmin * ARCMIN_RAD
    w = (noise_uk * theta) ** 2
    sigma_b = theta * FWHM_TO_SIGMA
    return np.sqrt(2.0 / ((2.0 * ell + 1.0) * fsky)) * (1.0 + w * np.exp(ell**2 * sigma_b**2) / cl)


def pointing_bias(ell, sigma_p_rad):
    """Fractional bias of ``C_l`` from a random pointing error ``sigma_p`` (per axis).

    ``1 - exp(-l^2 sigma_p^2)``; ``-expm1`` keeps it accurate when it is tiny.

    Examples
    --------
    >>> float(pointing_bias(0, 1e-3))
    0.0
    """
    from catalog.quantities import value_in

    ell = np.asarray(ell, dtype=float)
    s = np.asarray(value_in(sigma_p_rad, "rad", "sigma_p_rad"), dtype=float)
    return -np.expm1(-(ell**2) * s**2)


def sigma_p_per_multipole_rad(allowed_error) -> np.ndarray:
    """Per multipole, the ``sigma_p`` at which the bias equals ``allowed_error``.

    Solves ``1 - exp(-l^2 sigma_p^2) = e_l`` for ``sigma_p``:
    ``sigma_p(l) = sqrt(-ln(1 - e_l)) / l``; where ``e_l >= 1`` every pointing error passes
    (the bias is always below 1) and the result is ``inf``.

    Parameters
    ----------
    allowed_error : tuple (ell, e_l) of arrays
    """
    ell, e = (np.asarray(a, dtype=float) for a in allowed_error)
    out = np.full(np.broadcast(ell, e).shape, np.inf)
    ok = e < 1.0
    ell_b, e_b = np.broadcast_arrays(ell, e)
    out[ok] = np.sqrt(-np.log1p(-e_b[ok])) / ell_b[ok]
    return out


@dataclass(frozen=True)
class PointingRequirement:
    """Result of :func:`pointing_requirement`.

    Attributes
    ----------
    sigma_p_rad : float
        Largest random pointing error (per axis) allowed.
    binding_ell : int
        Multipole at which the bias reaches the bin error.
    fwhm_arcmin, noise_uk, fsky : float
    lmin, lmax, bin_width : int
    """

    sigma_p_rad: float
    binding_ell: int
    fwhm_arcmin: float
    noise_uk: float
    fsky: float
    lmin: int
    lmax: int
    bin_width: int

    @property
    def sigma_p_arcmin(self) -> float:
        return self.sigma_p_rad / ARCMIN_RAD

    @property
    def sigma_p_arcsec(self) -> float:
        return self.sigma_p_rad / ARCSEC_RAD


def pointing_requirement(
    channel=None,
    *,
    fwhm_arcmin=None,
    noise_uk=None,
    fsky=1.0,
    cl=None,
    lmin: int = DEFAULT_LMIN,
    lmax: int = DEFAULT_LMAX,
    bin_width: int = DEFAULT_BIN_WIDTH,
) -> PointingRequirement:
    """Largest ``sigma_p`` with ``1 - exp(-l^2 sigma_p^2) <= dC_l/C_l / sqrt(bin_width)``
    for all ``lmin <= l <= lmax``, and the multipole where it binds.

    The bias grows monotonically with ``sigma_p`` at every ``l``, so the set of allowed
    ``sigma_p`` is ``[0, min_l sigma_p(l)]`` with ``sigma_p(l)`` the per-multipole solution
    of :func:`sigma_p_per_multipole_rad`.

    Parameters
    ----------
    channel : int or Channel, optional
        HFI channel (GHz) of the preset; otherwise give ``fwhm_arcmin`` and ``noise_uk``.
    fsky : float
        Sky fraction in (0, 1].
    cl : None, FiducialSpectrum or (ell, cl_uk2)
        Spectrum (raw C_l in uK^2); None = the packaged Planck 2018 table.

    Examples
    --------
    >>> req = pointing_requirement(143, fsky=1.0)
    >>> 0.1 < req.sigma_p_arcmin < 0.3
    True
    """
    fwhm, noise = _channel_params(channel, fwhm_arcmin, noise_uk)
    fsky = _check_fsky(fsky)
    if int(bin_width) < 1:
        raise InputError(f"bin_width {bin_width!r}: expected an integer >= 1")
    ell, c = _spectrum(cl, int(lmin), int(lmax))
    e_bin = knox_error(ell, c, fwhm, noise, fsky) / math.sqrt(int(bin_width))
    sp = sigma_p_per_multipole_rad((ell, e_bin))
    i = int(np.argmin(sp))
    return PointingRequirement(
        sigma_p_rad=float(sp[i]),
        binding_ell=int(ell[i]),
        fwhm_arcmin=fwhm,
        noise_uk=noise,
        fsky=fsky,
        lmin=int(lmin),
        lmax=int(lmax),
        bin_width=int(bin_width),
    )


def max_pointing_error_arcmin(
    channel=None,
    *,
    fwhm_arcmin=None,
    noise_uk=None,
    fsky=1.0,
    cl=None,
    lmin: int = DEFAULT_LMIN,
    lmax: int = DEFAULT_LMAX,
    bin_width: int = DEFAULT_BIN_WIDTH,
) -> float:
    """The maximum random pointing error (arcmin) of :func:`pointing_requirement`.

    Examples
    --------
    >>> a = max_pointing_error_arcmin(143, fsky=0.7)
    >>> b = max_pointing_error_arcmin(fwhm_arcmin=7.1, noise_uk=6.5, fsky=0.7)
    >>> a == b
    True
    """
    return pointing_requirement(
        channel,
        fwhm_arcmin=fwhm_arcmin,
        noise_uk=noise_uk,
        fsky=fsky,
        cl=cl,
        lmin=lmin,
        lmax=lmax,
        bin_width=bin_width,
    ).sigma_p_arcmin


def roll_requirement_arcmin(max_error_arcmin, radius_deg):
    """Roll-angle requirement: the pointing requirement divided by ``r`` (in radians).

    A roll ``rho`` about the FRP moves a detector at distance ``r`` by ``r rho``.

    Examples
    --------
    >>> round(float(roll_requirement_arcmin(1.0, 180 / np.pi)), 12)
    1.0
    """
    from catalog.quantities import value_in

    r = np.asarray(value_in(radius_deg, "deg", "radius_deg"), dtype=float)
    if np.any(~np.isfinite(r) | (r <= 0)):
        raise InputError(f"radius_deg {radius_deg!r}: expected a distance > 0 deg")
    p = value_in(max_error_arcmin, "arcmin", "max_error_arcmin")
    return np.asarray(p, dtype=float) / (r * DEG_RAD)


def allowed_source_position_error_arcsec(
    sigma_alpha_arcsec, sigma_c_arcsec=3.0, sigma_sa_arcsec=1.0
):
    """Source-position error allowed by an effective-boresight budget.

    Inverts ``sigma_alpha^2 = (sigma_pt^2 + sigma_sa^2)/2 + sigma_c^2``:
    ``sigma_pt = sqrt(2 (sigma_alpha^2 - sigma_c^2) - sigma_sa^2)``; NaN where that is
    impossible (the other terms alone exceed ``sigma_alpha``).

    Examples
    --------
    >>> round(float(allowed_source_position_error_arcsec(5.0, 3.0, 1.0)), 4)  # sqrt(31)
    5.5678
    """
    from catalog.quantities import value_in

    sa = np.asarray(value_in(sigma_alpha_arcsec, "arcsec", "sigma_alpha_arcsec"), dtype=float)
    sc = float(value_in(sigma_c_arcsec, "arcsec", "sigma_c_arcsec"))
    ssa = float(value_in(sigma_sa_arcsec, "arcsec", "sigma_sa_arcsec"))
    arg = 2.0 * (sa**2 - sc**2) - ssa**2
    return np.where(arg >= 0, np.sqrt(np.maximum(arg, 0.0)), np.nan)


def allowed_roll_error_arcmin(sigma_alpha_arcsec, max_error_arcmin, radius_deg):
    """Roll error allowed once the boresight takes ``sigma_alpha`` of the pointing budget.

    From ``sigma_alpha^2 + (r sigma_rho)^2 <= P^2``:
    ``sigma_rho = sqrt(P^2 - sigma_alpha^2) / r``; NaN where ``sigma_alpha > P``.

    Examples
    --------
    >>> float(allowed_roll_error_arcmin(0.0, 1.0, 180 / np.pi))  # all the budget to roll
    1.0
    """
    from catalog.quantities import value_in

    p_arcsec = np.asarray(value_in(max_error_arcmin, "arcmin", "max_error_arcmin"), float) * 60.0
    sa = np.asarray(value_in(sigma_alpha_arcsec, "arcsec", "sigma_alpha_arcsec"), dtype=float)
    arg = p_arcsec**2 - sa**2
    rest_arcmin = np.where(arg >= 0, np.sqrt(np.maximum(arg, 0.0)), np.nan) / 60.0
    return roll_requirement_arcmin(rest_arcmin, radius_deg)


def _as_list(values) -> list:
    """A list of the values; one value (a number, or a string such as "143") is a list of
    one, not a sequence of characters."""
    if isinstance(values, str | bytes) or np.ndim(values) == 0:
        return [values]
    return list(values)


def fsky_key(fsky: float) -> str:
    """``"0.7"``, ``"1.0"`` (at least one decimal), used in the budget's column names."""
    s = f"{float(fsky):g}"
    return s if "." in s or "e" in s else f"{float(fsky):.1f}"


def error_budget(
    sigma_alpha_arcsec_list: Iterable[float] = (4, 5, 6, 7),
    sigma_c_arcsec: float = 3.0,
    sigma_sa_arcsec: float = 1.0,
    channel=143,
    *,
    fsky_list: Sequence[float] = DEFAULT_FSKY,
    cl=None,
) -> list[dict]:
    """The error-budget table for one channel.

    For each effective-boresight error ``sigma_alpha``: the allowed roll error at each
    ``f_sky`` (``sigma_rho_arcmin_fsky<f>``, NaN when ``sigma_alpha`` alone exceeds the
    pointing requirement; ``feasible_fsky<f>`` says which) and the allowed source-position
    error ``sigma_pt_arcsec`` (NaN when impossible).

    Examples
    --------
    >>> rows = error_budget((4,), channel=143)
    >>> sorted(rows[0])[:2]
    ['feasible_fsky0.7', 'feasible_fsky1.0']
    """
    ch = channel if isinstance(channel, Channel) else get_channel(channel)
    sc = _check_positive(sigma_c_arcsec, "sigma_c_arcsec", allow_zero=True)
    ssa = _check_positive(sigma_sa_arcsec, "sigma_sa_arcsec", allow_zero=True)
    sig = np.array(
        [
            _check_positive(s, "sigma_alpha_arcsec", allow_zero=True)
            for s in _as_list(sigma_alpha_arcsec_list)
        ]
    )
    fskies = [_check_fsky(f) for f in _as_list(fsky_list)]
    p_arcmin = {f: max_pointing_error_arcmin(ch, fsky=f, cl=cl) for f in fskies}
    roll = {f: allowed_roll_error_arcmin(sig, p_arcmin[f], ch.radius_deg) for f in fskies}
    pt = allowed_source_position_error_arcsec(sig, sc, ssa)
    rows = []
    for i, s in enumerate(sig):
        row: dict = {"sigma_alpha_arcsec": float(s)}
        for f in fskies:
            row[f"sigma_rho_arcmin_fsky{fsky_key(f)}"] = float(roll[f][i])
            row[f"feasible_fsky{fsky_key(f)}"] = bool(np.isfinite(roll[f][i]))
        row["sigma_pt_arcsec"] = float(pt[i])
        rows.append(row)
    return rows


def _nan_to_none(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def requirements_report(
    channels: Iterable = DEFAULT_CHANNELS,
    fsky_list: Sequence[float] = DEFAULT_FSKY,
    *,
    budget_channel=143,
    sigma_alpha_arcsec_list: Iterable[float] = (4, 5, 6, 7),
    sigma_c_arcsec: float = 3.0,
    sigma_sa_arcsec: float = 1.0,
    cl=None,
) -> dict:
    """The ``pointcal requirements --json`` document.

    Returns
    -------
    dict
        ``pointing``: one row per channel and f_sky (``freq_ghz, fwhm_arcmin, noise_uk,
        fsky, max_error_arcmin, max_error_arcsec, binding_ell, roll_requirement_arcmin,
        radius_deg, outer_detector``); ``budget``: the :func:`error_budget` rows of
        ``budget_channel`` (impossible entries are ``null``); ``budget_channel``: which
        channel and inputs the budget uses; ``inputs``: the criterion and the spectrum.

    Examples
    --------
    >>> rep = requirements_report(channels=(143,), fsky_list=(1.0,))
    >>> rep["pointing"][0]["freq_ghz"], rep["budget_channel"]["freq_ghz"]
    (143, 143)
    """
    chans = [get_channel(c) for c in _as_list(channels)]
    if not chans:
        raise InputError("channels: no channel given; expected e.g. 100,143,217,353,545")
    fskies = [_check_fsky(f) for f in _as_list(fsky_list)]
    if not fskies:
        raise InputError("fsky: no value given; expected e.g. 0.7,1.0")
    pointing = []
    for ch in chans:
        for f in fskies:
            req = pointing_requirement(ch, fsky=f, cl=cl)
            pointing.append(
                {
                    "freq_ghz": ch.freq_ghz,
                    "fwhm_arcmin": ch.fwhm_arcmin,
                    "noise_uk": ch.noise_uk,
                    "fsky": f,
                    "max_error_arcmin": req.sigma_p_arcmin,
                    "max_error_arcsec": req.sigma_p_arcsec,
                    "binding_ell": req.binding_ell,
                    "roll_requirement_arcmin": float(
                        roll_requirement_arcmin(req.sigma_p_arcmin, ch.radius_deg)
                    ),
                    "radius_deg": ch.radius_deg,
                    "outer_detector": ch.outer_detector,
                }
            )
    bch = get_channel(budget_channel) if not isinstance(budget_channel, Channel) else budget_channel
    budget = [
        {k: _nan_to_none(v) for k, v in row.items()}
        for row in error_budget(
            sigma_alpha_arcsec_list,
            sigma_c_arcsec,
            sigma_sa_arcsec,
            bch,
            fsky_list=fskies,
            cl=cl,
        )
    ]
    fid_header = load_fiducial_cl().header if cl is None else "user-supplied spectrum"
    return {
        "pointing": pointing,
        "budget": budget,
        "budget_channel": {
            **asdict(bch),
            "sigma_c_arcsec": float(sigma_c_arcsec),
            "sigma_sa_arcsec": float(sigma_sa_arcsec),
            "max_error_arcmin": {
                fsky_key(f): max_pointing_error_arcmin(bch, fsky=f, cl=cl) for f in fskies
            },
        },
        "inputs": {
            "criterion": "1 - exp(-l^2 sigma_p^2) <= (dC_l/C_l)/sqrt(bin_width) for lmin <= l <= lmax",
            "lmin": DEFAULT_LMIN,
            "lmax": DEFAULT_LMAX,
            "bin_width": DEFAULT_BIN_WIDTH,
            "spectrum": fid_header,
            "channels_source": _channels_cached()[1],
        },
    }


# ------------------------------------------------------------------------------------------
# the classic figure
# ------------------------------------------------------------------------------------------
def plot_requirements(
    path,
    channel=143,
    *,
    fsky_list: Sequence[float] = DEFAULT_FSKY,
    sigma_p_arcmin_list: Sequence[float] = DEFAULT_PLOT_SIGMAS_ARCMIN,
    cl=None,
):
    """Write the classic requirements figure (log-log) for one channel.

    Curves: the unsubtractable error per multipole ``dC_l/C_l`` and per bin of 50
    (``/sqrt(50)``) at each ``f_sky``, and the extra error ``1 - exp(-l^2 sigma_p^2)`` for a
    few pointing errors plus the requirement itself (dashed). Written atomically.

    Returns
    -------
    pathlib.Path

    Examples
    --------
    >>> plot_requirements("req143.png", 143)  # doctest: +SKIP
    """
    from pathlib import Path

    import matplotlib
    from matplotlib.figure import Figure

    from catalog.atomic import atomic_path, ensure_writable_dir

    path = Path(path)
    if path.suffix.lower() not in {".png", ".pdf", ".svg"}:
        raise InputError(f"plot file {path}: expected a .png (or .pdf/.svg) file name")
    ch = channel if isinstance(channel, Channel) else get_channel(channel)
    fskies = [_check_fsky(f) for f in fsky_list]
    sigmas = [_check_positive(s, "sigma_p_arcmin") for s in sigma_p_arcmin_list]
    ensure_writable_dir(path.parent if str(path.parent) else ".")
    ell, c = _spectrum(cl, DEFAULT_LMIN, DEFAULT_LMAX)

    fig = Figure(figsize=(10.5, 5.5))
    ax = fig.add_subplot()
    for f, ls in zip(fskies, ("-", "--", ":", "-."), strict=False):
        e = knox_error(ell, c, ch.fwhm_arcmin, ch.noise_uk, f)
        ax.loglog(ell, e, color="k", ls=ls, lw=1.2, label=f"dC/C per multipole, f_sky={f:g}")
        ax.loglog(
            ell,
            e / math.sqrt(DEFAULT_BIN_WIDTH),
            color="tab:red",
            ls=ls,
            lw=1.4,
            label=f"per bin of {DEFAULT_BIN_WIDTH}, f_sky={f:g}",
        )
    cmap = matplotlib.colormaps["viridis"]
    for k, s in enumerate(sigmas):
        ax.loglog(
            ell,
            pointing_bias(ell, s * ARCMIN_RAD),
            color=cmap(k / max(len(sigmas) - 1, 1)),
            lw=1.0,
            label=f"pointing error {s:g}'",
        )
    for f, ls in zip(fskies, ("-", "--", ":", "-."), strict=False):
        req = pointing_requirement(ch, fsky=f, cl=cl)
        ax.loglog(
            ell,
            pointing_bias(ell, req.sigma_p_rad),
            color="tab:orange",
            ls=ls,
            lw=1.8,
            label=f'requirement {req.sigma_p_arcsec:.1f}" (f_sky={f:g}, binds at l={req.binding_ell})',
        )
    ax.set_xlim(DEFAULT_LMIN, DEFAULT_LMAX)
    ax.set_ylim(1e-6, 2.0)
    ax.set_xlabel("multipole l")
    ax.set_ylabel("fractional error on C_l")
    ax.set_title(f"{ch.freq_ghz} GHz (FWHM {ch.fwhm_arcmin:g}', noise {ch.noise_uk:g} uK per beam)")
    ax.grid(True, which="both", alpha=0.25)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    return path
