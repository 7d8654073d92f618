"""Synthetic IRAS-like sky: a PSC-format table and a PSCz-like galaxy list.

The synthetic sky lets every code path run at full scale (245,889 rows) with no network.
It is calibrated to the published statistics of the real IRAS PSC and PSCz (the selected
total and PSCz galaxies, the stellar control sample and its grades, the N(>= S) table of
each class at 857/545/353 GHz under the 2003 SED model, the PSCz size) and its galactic
calibrators follow published Galactic distributions; see ``docs/catalogue.md``. The
parameters are package data (``catalog/data/synthetic_sky.toml``, fitted once by
``scripts/calibrate_synthetic.py``); :func:`catalog.sky_calibration.calibration_summary`
compares a built catalogue with each target. It cannot stand for the real positions of
individual sources, nor for real confusion. Every table it makes carries
``attrs["sky"] = "synthetic"``, ``attrs["synthetic"] = True`` and
``attrs["source"] = "synthetic seed=N"``.

Populations (shares of the rows in the parameter file; ``n_galaxies`` overrides the
galaxy count):

- ``star``: stellar photospheres (Rayleigh-Jeans colours, the stellar control sample);
- ``evolved``: dusty evolved (AGB) stars, placed as the tabulated evolved-star target;
- ``compact_hii``: compact HII regions / star-forming cores, beta = 2.3 greybodies with a
  hot-dust excess at 12/25 um, a broken power law in their 350 um flux, placed as the
  tabulated compact-HII target;
- ``galaxy``: isotropic, Euclidean counts in S60 (flatter above a fitted break: the
  local excess of bright galaxies), colours S25/S60 and S60/S100 drawn from real IRAS
  galaxies (DustPedia and RIFSCz);
- ``cirrus``: cold, extended, confused detections (mostly 100 um only, poor grades).

No source lies in the IRAS coverage gaps. The PSCz-like list masks the gaps and a zone of
avoidance at low galactic latitude (wider toward the inner Galaxy).

Measurement model per band: a detection limit (worse in the plane, by confusion), Gaussian
noise plus a 5 % calibration scatter; a band below its limit is an upper limit (``q = 1``,
quoted flux = the larger of the limit and the measurement + 3 sigma, so that it bounds the
true flux), a band detected below 1.6 x its limit is moderate (``q = 2``),
else high (``q = 3``). Errors are generated as IRAS-style integer percents and converted to
Jy. The correlation grade (A-E) follows a latent correlation coefficient that drops with
the source's extent (more at 100 um, where the beam is largest), with low SNR and with a
per-band random term (a Weibull variate; exponential except at 100 um).

Variance reduction: within a population, the quantiles that decide the calibrated counts
(flux, colours or temperature, extent, the 100 um grade term, the 60/100 um noise; for
galaxies also the position, the 25 um noise and the calibration error) are one randomised
Halton set rather than independent draws, so counts above a threshold sit near their
expectation and one seed meets the targets; other seeds scatter less than Poisson.
"""

from __future__ import annotations

import csv
import tomllib
from functools import cache
from importlib import resources

import numpy as np
import pandas as pd
from scipy.special import ndtri

from catalog.errors import InputError

BANDS_UM: tuple[int, ...] = (12, 25, 60, 100)


#: Populations, in the order they are generated (each from its own random stream).
POPULATIONS: tuple[str, ...] = ("star", "evolved", "compact_hii", "galaxy", "cirrus")

_HC_K_UM = 14387.77  # h c / k in K um: x = hc / (lambda k T)
_GRADE_EDGES = np.array([0.87, 0.90, 0.94, 0.98])  # E < .87 <= D < .90 <= C < .94 <= B < .98 <= A
_GRADES = np.array(["E", "D", "C", "B", "A"])


# ------------------------------------------------------------------ package data
@cache
def _params_cached() -> dict:
    text = resources.files("catalog").joinpath("data/synthetic_sky.toml").read_text("utf-8")
    return tomllib.loads(text)


#: Nominal point-source detection limits (Jy) away from the plane, by band (um); the
#: 25 um one is fitted (see the parameter file).
DETECTION_LIMIT_JY: dict[int, float] = {
    b: float(v) for b, v in zip(BANDS_UM, _params_cached()["detection"]["limits_jy"], strict=True)
}


def load_parameters() -> dict:
    """The synthetic sky's parameters (``catalog/data/synthetic_sky.toml``), a fresh copy."""
    import copy

    return copy.deepcopy(_params_cached())


@cache
def galaxy_colour_table() -> dict[str, np.ndarray]:
    """Colours of real IRAS galaxies the synthetic galaxies are drawn from.

    Returns
    -------
    dict
        ``sample`` (dustpedia | rifscz), ``log_s25_s60``, ``log_s60_s100``,
        ``s25_detected`` (False: ``log_s25_s60`` is a 3-sigma bound) and ``log_s60_jy``,
        one entry a galaxy, sorted by S60.
    """
    text = resources.files("catalog").joinpath("data/synthetic_galaxy_colours.csv")
    rows = [r for r in csv.reader(text.read_text("utf-8").splitlines()) if r and r[0][0] != "#"]
    body = rows[1:]
    return {
        "sample": np.array([r[0] for r in body]),
        "log_s25_s60": np.array([float(r[1]) for r in body]),
        "log_s60_s100": np.array([float(r[2]) for r in body]),
        "s25_detected": np.array([r[3] == "1" for r in body]),
        "log_s60_jy": np.array([float(r[4]) for r in body]),
    }


@cache
def _colour_window_order(k: int) -> np.ndarray:
    """Per window of ``k`` neighbours in S60 (by its first index), the order of its
    galaxies from the warmest to the coldest S60/S100, shape (m - k + 1, k)."""
    c = galaxy_colour_table()["log_s60_s100"]
    win = np.lib.stride_tricks.sliding_window_view(c, k)
    return np.argsort(-win, axis=1, kind="stable")


@cache
def galactic_position_targets() -> dict[str, dict[str, np.ndarray]]:
    """Tabulated target CDFs in ``l`` and ``|b|`` of the galactic calibrator populations.

    Returns
    -------
    dict
        ``{"compact_hii": {...}, "evolved": {...}}``, each with ``absb_deg, absb_cdf,
        l_deg, l_cdf`` (arrays) and ``quadrant_shares``; sources in the file header.
    """
    text = resources.files("catalog").joinpath("data/synthetic_galactic_positions.toml")
    raw = tomllib.loads(text.read_text("utf-8"))
    return {k: {kk: np.asarray(vv, dtype=float) for kk, vv in v.items()} for k, v in raw.items()}


def target_cdf(population: str, coord: str, x_deg) -> np.ndarray:
    """The tabulated target CDF of ``population`` at ``x_deg`` (``coord`` "l" or "absb")."""
    t = galactic_position_targets()[population]
    return np.interp(np.asarray(x_deg, dtype=float), t[f"{coord}_deg"], t[f"{coord}_cdf"])


# ------------------------------------------------------------------ helpers
def _greybody_shape(lam_um, t_k, beta):
    """S_nu of a greybody up to a constant: nu^(3+beta) / (exp(h nu / k T) - 1)."""
    x = _HC_K_UM / (lam_um * t_k)
    return lam_um ** (-(3.0 + beta)) / np.expm1(np.minimum(x, 700.0))


_HALTON_BASES = (2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37)


def _halton(rng, n, dims):
    """n points of a randomised Halton sequence in [0, 1)^dims, shape (dims, n).

    Variance reduction: the quantiles that decide a population's counts (flux,
    temperature or colours, extent, grade and noise terms) are spread evenly over their
    joint distribution (a low-discrepancy set, not independent draws), so the number of
    sources in any flux/colour range sits near its expectation. Randomised by a random
    start and a random permutation of the digits per base and digit position, so each
    point is still uniform and every seed gives a different set.
    """
    start = int(rng.integers(0, 2**20))
    idx = np.arange(start, start + n, dtype=np.int64)
    out = np.empty((dims, n))
    for d, base in enumerate(_HALTON_BASES[:dims]):
        i = idx.copy()
        x = np.zeros(n)
        scale = 1.0 / base
        while True:
            digit = i % base
            x += rng.permutation(base)[digit] * scale
            i //= base
            scale /= base
            if scale < 1e-16 or not i.any():
                # the remaining (zero) digits, scrambled too: a uniform offset below scale
                x += rng.random(n) * scale * base
                break
        out[d] = x
    return np.clip(out, 1e-12, np.nextafter(1.0, 0.0))


def _broken_power_law(u, s_min, slope, s_break=np.inf, slope_bright=None):
    """Flux of quantile ``u`` of N(>S) ~ S^-slope above ``s_min``, S^-slope_bright above
    ``s_break`` (continuous at the break)."""
    y = 1.0 - np.asarray(u, dtype=float)  # survival fraction, in (0, 1]
    s = s_min * y ** (-1.0 / slope)
    if slope_bright is None or not np.isfinite(s_break):
        return s
    y_b = (s_break / s_min) ** (-slope)
    return np.where(y > y_b, s, s_break * (y / y_b) ** (-1.0 / slope_bright))


def _sphere_lat_deg(rng, n):
    return np.degrees(np.arcsin(rng.uniform(-1.0, 1.0, n)))


def _plane_lat_deg(rng, n, scale_deg):
    """Latitudes concentrated to the plane (Laplace), the rare |b| >= 90 tail redrawn
    isotropically (clipping would pile sources up at the poles)."""
    b = rng.laplace(0.0, scale_deg, n)
    bad = np.abs(b) >= 89.9
    b[bad] = _sphere_lat_deg(rng, int(bad.sum()))
    return b


def _wrap_lon(l_deg):
    return np.mod(l_deg, 360.0)


def _from_table(rng, population, n):
    """(l, b) drawn from the tabulated target CDFs (inverse CDF, random sign of b)."""
    t = galactic_position_targets()[population]
    lon = np.interp(rng.random(n), t["l_cdf"], t["l_deg"])
    # The generator's |b| law: the target divided by the selection efficiency in |b| (the
    # plane's confusion removes faint low-latitude sources), so that the *calibrators*
    # follow the target (``gen_absb_cdf``, fitted by the calibration script).
    absb = np.interp(rng.random(n), t.get("gen_absb_cdf", t["absb_cdf"]), t["absb_deg"])
    b = np.where(rng.random(n) < 0.5, -absb, absb)
    return _wrap_lon(lon), np.clip(b, -89.9, 89.9)


@cache
def _gal_to_ecl_matrix() -> np.ndarray:
    """Rotation from galactic to ecliptic (J2000) unit vectors, built once with astropy."""
    import astropy.units as u
    from astropy.coordinates import BarycentricTrueEcliptic, SkyCoord

    c = SkyCoord(l=[0.0, 90.0, 0.0] * u.deg, b=[0.0, 0.0, 90.0] * u.deg, frame="galactic")
    e = c.transform_to(BarycentricTrueEcliptic(equinox="J2000"))
    lon, lat = e.lon.rad, e.lat.rad
    cols = np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)])
    return cols  # column i = image of galactic basis vector i


def ecliptic_from_galactic(l_deg, b_deg) -> tuple[np.ndarray, np.ndarray]:
    """Ecliptic (lon, lat) in degrees of galactic positions (a fixed rotation)."""
    lr, br = np.radians(l_deg), np.radians(b_deg)
    v = np.stack([np.cos(br) * np.cos(lr), np.cos(br) * np.sin(lr), np.sin(br)])
    w = _gal_to_ecl_matrix() @ v
    return np.degrees(np.arctan2(w[1], w[0])) % 360.0, np.degrees(np.arcsin(np.clip(w[2], -1, 1)))


def in_coverage_gap(l_deg, b_deg, params: dict | None = None) -> np.ndarray:
    """True where a galactic position falls in the (schematic) IRAS coverage gaps."""
    p = (params or _params_cached())["coverage_gaps"]
    elon, elat = ecliptic_from_galactic(l_deg, b_deg)
    out = np.zeros(np.shape(elon), dtype=bool)
    for c in p["elon_centre_deg"]:
        d = np.abs((elon - c + 180.0) % 360.0 - 180.0)
        out |= (d < p["width_deg"] / 2.0) & (np.abs(elat) < p["max_abs_elat_deg"])
    return out


def in_pscz_mask(l_deg, b_deg, params: dict | None = None) -> np.ndarray:
    """True where the PSCz-like list has no galaxies: the coverage gaps and the zone of
    avoidance (``|b| < b_all`` everywhere, ``|b| < b_inner`` toward the inner Galaxy)."""
    p = params or _params_cached()
    z = p["pscz"]
    ab = np.abs(np.asarray(b_deg, dtype=float))
    lw = np.asarray(l_deg, dtype=float) % 360.0
    inner = (lw < z["inner_l_deg"]) | (lw > 360.0 - z["inner_l_deg"])
    zoa = (ab < z["zoa_abs_b_deg"]) | (inner & (ab < z["zoa_inner_abs_b_deg"]))
    return zoa | in_coverage_gap(l_deg, b_deg, p)


def _positions_outside_gaps(rng, n, draw, params):
    """n positions from ``draw(rng, m)``, none in the coverage gaps (oversample, keep)."""
    lon_all, lat_all = [np.zeros(0)], [np.zeros(0)]  # (a tiny sky may have none of them)
    got = 0
    while got < n:
        m = int((n - got) * 1.08) + 16
        lon, lat = draw(rng, m)
        ok = ~in_coverage_gap(lon, lat, params)
        lon_all.append(lon[ok])
        lat_all.append(lat[ok])
        got += int(ok.sum())
    return np.concatenate(lon_all)[:n], np.concatenate(lat_all)[:n]


# ------------------------------------------------------------------ populations
def _stellar_result(rng, l_deg, b_deg, s12, colours, ext_scale, u):
    """A stellar population's fluxes from S12 and its colours (log10 of S25/S12, S60/S25,
    S100/S60), its extent, and the quantiles of its 100 um grade and noise (``u[4:6]``)."""
    c1, c2, c3 = colours
    s25 = s12 * 10**c1
    s60 = s25 * 10**c2
    s100 = s60 * 10**c3
    ext = rng.exponential(ext_scale, s12.size)
    return (
        l_deg,
        b_deg,
        np.stack([s12, s25, s60, s100]),
        ext,
        {"grade_100": u[4], "noise_100": u[5]},
    )


def _star_population(rng, n, p):
    """Photospheres: Rayleigh-Jeans colours, S12 a power law; moderately flattened."""
    q = p["star"]

    def draw(r, m):
        lon = np.where(r.random(m) < 0.4, r.normal(0.0, 60.0, m), r.uniform(0.0, 360.0, m))
        return _wrap_lon(lon), _plane_lat_deg(r, m, q["b_scale_deg"])

    l_deg, b_deg = _positions_outside_gaps(rng, n, draw, p)
    u = _halton(rng, n, 6)
    s12 = _broken_power_law(u[0], q["s12_min_jy"], q["s12_slope"])
    c1 = -0.62 + 0.05 * ndtri(u[1])  # log10(S25/S12)
    c2 = -0.74 + 0.08 * ndtri(u[2])  # log10(S60/S25)
    c3 = -0.42 + 0.10 * ndtri(u[3])  # log10(S100/S60)
    return _stellar_result(rng, l_deg, b_deg, s12, (c1, c2, c3), q["ext_scale"], u)


def _evolved_population(rng, n, p):
    """Dusty evolved (AGB) stars: circumstellar shells, red colours, tabulated positions."""
    q = p["evolved"]
    l_deg, b_deg = _positions_outside_gaps(rng, n, lambda r, m: _from_table(r, "evolved", m), p)
    u = _halton(rng, n, 6)
    s12 = _broken_power_law(u[0], q["s12_min_jy"], q["s12_slope"])
    c1 = -0.10 + 0.20 * ndtri(u[1])
    c2 = -0.50 + 0.20 * ndtri(u[2])
    c3 = q["log_s100_s60_mean"] + q["log_s100_s60_sigma"] * ndtri(u[3])
    return _stellar_result(rng, l_deg, b_deg, s12, (c1, c2, c3), q["ext_scale"], u)


def _compact_hii_population(rng, n, p):
    """Compact HII regions / star-forming cores: beta = 2.3 greybodies whose 350 um
    (857 GHz) flux follows a broken power law, with a temperature law in that flux."""
    q = p["compact_hii"]
    l_deg, b_deg = _positions_outside_gaps(rng, n, lambda r, m: _from_table(r, "compact_hii", m), p)
    u = _halton(rng, n, 7)
    # The counts are set at 350 um, where the calibrators are used: a broken power law
    # (the bright end of the Galaxy's star-forming regions is steeper than the faint end).
    s350 = _broken_power_law(
        u[0], q["s350_min_jy"], q["s350_slope"], q["s350_break_jy"], q["s350_slope_bright"]
    )
    # Temperature: a trend with the 350 um flux and a Gaussian scatter.
    t_mid = q["t_mean_k"] + q["t_per_dex_k"] * np.log10(s350 / 10.0)
    t_k = np.clip(t_mid + q["t_sigma_k"] * ndtri(u[1]), q["t_min_k"], q["t_max_k"])
    shape = np.stack([_greybody_shape(lam, t_k, q["beta"]) for lam in (*BANDS_UM, 350)])
    s100 = np.minimum(s350 * shape[3] / shape[4], q["s100_max_jy"])
    s = s100 * shape[:4] / shape[3]
    # Hot dust / PAH excess at 12 and 25 um (ultracompact HII colours are red at 12-25 um).
    excess = -1.2 + 0.4 * ndtri(u[3])
    s[0] += s100 * 10 ** (excess - 0.3)
    s[1] += s100 * 10**excess
    ext = -q["ext_scale"] * np.log1p(-u[2])
    return l_deg, b_deg, s, ext, {"grade_100": u[4], "noise_60": u[5], "noise_100": u[6]}


def _galaxy_population(rng, n, p):
    """Isotropic galaxies, Euclidean counts at 60 um, colours of real IRAS galaxies."""
    q = p["galaxy"]
    # Positions are two more quantiles of the same set (uniform in l and sin b), so that
    # the share behind the PSCz mask sits near its expectation at every flux too; the
    # points in the coverage gaps are dropped (the rest stay evenly spread).
    m = int(n * 1.06) + 64
    while True:
        u = _halton(rng, m, 12)
        l_deg, b_deg = 360.0 * u[4], np.degrees(np.arcsin(2.0 * u[5] - 1.0))
        keep = np.flatnonzero(~in_coverage_gap(l_deg, b_deg, p))[:n]
        if keep.size == n:
            break
        m = 2 * m
    u, l_deg, b_deg = u[:, keep], l_deg[keep], b_deg[keep]
    # Euclidean N(>S) ~ S^-1.5 at 60 um, flatter above a break: the local excess of bright
    # galaxies (the Local Supercluster) over a uniform universe.
    s60 = _broken_power_law(
        u[0], q["s60_min_jy"], q["s60_slope"], q["s60_break_jy"], q["s60_slope_bright"]
    )
    tab = galaxy_colour_table()
    # Colours of a real galaxy of similar S60: one of the ``colour_neighbours`` sample
    # galaxies nearest in S60 (nearby bright galaxies are colder than faint distant ones).
    k = int(q["colour_neighbours"])
    m = tab["log_s60_s100"].size
    centre = np.searchsorted(tab["log_s60_jy"], np.log10(s60))
    start = np.clip(centre - k // 2, 0, m - k)
    # within the window, the quantile runs from the warmest to the coldest S60/S100 (so the
    # evenly spread quantiles give evenly spread colours, not a random permutation of them)
    j = np.minimum((u[1] * k).astype(np.int64), k - 1)
    pick = start + _colour_window_order(k)[start, j]
    jit = q["colour_jitter_dex"]
    c60_100 = tab["log_s60_s100"][pick] + rng.normal(0.0, jit, n)
    c25_60 = tab["log_s25_s60"][pick] + rng.normal(0.0, jit, n)
    # A 3-sigma bound in the sample: the true colour lies below it.
    bound = ~tab["s25_detected"][pick]
    # |N(0, drop)| from its quantile: the half-normal's inverse CDF
    drop = q["s25_bound_drop_dex"] * ndtri(0.5 + 0.5 * u[9])
    c25_60 = np.where(bound, c25_60 - drop, c25_60)
    s100 = s60 / 10**c60_100
    s25 = s60 * 10**c25_60
    # PAH emission dominates 12 um in normal galaxies: tie it to the 25 um flux.
    s12 = s25 * 10 ** rng.normal(0.0, 0.15, n)
    # Nearby (bright) galaxies are slightly resolved by IRAS.
    ext = -q["ext_scale"] * np.log1p(-u[2]) + q["ext_bright"] * np.clip(
        np.log10(s60 / 5.0), 0.0, None
    )
    return (
        l_deg, b_deg, np.stack([s12, s25, s60, s100]), ext,
        {"grade_100": u[3], "noise_60": u[6], "noise_100": u[7], "noise_25": u[8],
         "cal_60": u[10], "cal_100": u[11]},
    )  # fmt: skip


def _cirrus_population(rng, n, p):
    """Cirrus knots and confused junk: very cold, extended, mostly 100 um only."""
    q = p["cirrus"]

    def draw(r, m):
        return r.uniform(0.0, 360.0, m), _plane_lat_deg(r, m, q["b_scale_deg"])

    l_deg, b_deg = _positions_outside_gaps(rng, n, draw, p)
    s100 = q["s100_min_jy"] * rng.random(n) ** (-1.0 / q["s100_slope"])
    t_k = np.clip(rng.normal(18.0, 3.0, n), 10.0, 30.0)
    shape = np.stack([_greybody_shape(lam, t_k, 2.0) for lam in BANDS_UM])
    s = s100 * shape / shape[3]
    ext = 0.05 + rng.exponential(0.04, n)
    return l_deg, b_deg, s, ext, None


_MAKERS = {
    "star": _star_population,
    "evolved": _evolved_population,
    "compact_hii": _compact_hii_population,
    "galaxy": _galaxy_population,
    "cirrus": _cirrus_population,
}


def _measure(rng, s_true, b_deg, ext, grades: dict | None = None, limits_jy=None, grade_u=None):
    """Observe true fluxes (4, n): quoted flux, percent error, quality, grade per band.

    ``grade_u``, optional: ``{"grade_100": u, "noise_60": u, "cal_60": u, ...}``,
    quantiles (n,) of the sources' random grade term, noise or calibration error in a
    band, from the population's
    evenly spread set (the other bands and terms are independent draws)."""
    g = grades or _params_cached()["grades"]
    nominal = [DETECTION_LIMIT_JY[b] for b in BANDS_UM] if limits_jy is None else limits_jy
    n = s_true.shape[1]
    plane = np.exp(-np.abs(b_deg) / 3.0)
    confusion = np.array([1.0, 1.0, 4.0, 6.0])[:, None]  # confusion grows with wavelength
    lim = np.asarray(nominal, dtype=float)[:, None] * (1.0 + confusion * plane)
    sigma = lim / 4.0
    given = {} if grade_u is None else grade_u
    noise = rng.normal(0.0, 1.0, (4, n))
    for key, u in given.items():
        if key.startswith("noise_"):
            noise[BANDS_UM.index(int(key[6:]))] = ndtri(u)
    cal = rng.normal(0.0, 1.0, (4, n))
    for key, u in given.items():
        if key.startswith("cal_"):
            cal[BANDS_UM.index(int(key[4:]))] = ndtri(u)
    meas = s_true * (1.0 + 0.05 * cal) + noise * sigma
    detected = meas >= lim
    # Every PSC source is detected in at least one band: keep its best band.
    none = ~detected.any(axis=0)
    best = np.argmax(s_true / lim, axis=0)
    force = np.zeros_like(detected)
    force[best[none], np.nonzero(none)[0]] = True
    meas = np.where(force, np.maximum(meas, lim), meas)
    detected |= force
    # An upper limit bounds the true flux: the larger of the local detection threshold and
    # the measurement + 3 sigma (a source just below the threshold may be brighter than it).
    upper = np.maximum(lim, meas + 3.0 * sigma) * (1.0 + 0.2 * rng.random((4, n)))
    quoted = np.where(detected, meas, upper)
    q = np.where(detected, np.where(meas < 1.6 * lim, 2, 3), 1).astype(np.int8)
    # An upper limit is graded as a source at the detection threshold (SNR 4).
    snr = np.where(detected, meas / sigma, 4.0)
    pct = np.rint(100.0 * np.hypot(sigma / np.maximum(quoted, 1e-6), 0.05))
    pct = np.clip(pct, 3, 40)
    e = pct / 100.0 * quoted
    # Latent correlation coefficient: extent hurts most at 100 um (largest beam), low SNR
    # and a random per-band term (exponential: a tail of poorly correlated detections)
    # lower it.
    band_ext = np.asarray(g["band_extent"], dtype=float)[:, None]
    k_snr = np.asarray(g["k_snr"], dtype=float)[:, None]
    scatter = np.asarray(g["scatter"], dtype=float)[:, None]
    cc = 1.0 - ext[None, :] * band_ext - k_snr / np.maximum(snr, 0.5)
    # Weibull of shape k (k = 1: exponential); k < 1 gives the longer tail of poorly
    # correlated detections seen in the control sample at 100 um.
    shape = np.asarray(g.get("scatter_shape", [1.0] * 4), dtype=float)[:, None]
    w = rng.exponential(1.0, (4, n))
    for key, u in given.items():
        if key.startswith("grade_"):
            w[BANDS_UM.index(int(key[6:]))] = -np.log1p(-np.asarray(u, dtype=float))
    cc -= w ** (1.0 / shape) * scatter
    grade = _GRADES[np.searchsorted(_GRADE_EDGES, cc, side="right")]
    return quoted, e, q, grade


def _name_fields(ra_b1950_deg, dec_b1950_deg):
    """Integer fields of the IRAS name: tenths of RA minute, dec sign, dec arcmin."""
    tenth_min = np.floor(np.mod(ra_b1950_deg, 360.0) / 15.0 * 600.0).astype(np.int64) % 14400
    arcmin = np.floor(np.abs(dec_b1950_deg) * 60.0).astype(np.int64)
    arcmin = np.minimum(arcmin, 90 * 60 - 1)
    south = (dec_b1950_deg < 0).astype(np.int64)
    return tenth_min, south, arcmin


def _name_keys(ra_b1950_deg, dec_b1950_deg):
    """One int64 per distinct IRAS name (cheap to test for duplicates)."""
    tenth_min, south, arcmin = _name_fields(ra_b1950_deg, dec_b1950_deg)
    return (tenth_min * 2 + south) * 5400 + arcmin


def _duplicated(keys):
    """Mask of the entries whose key appeared earlier (stable: first one kept)."""
    order = np.argsort(keys, kind="stable")
    k = keys[order]
    dup_sorted = np.zeros(k.size, dtype=bool)
    dup_sorted[1:] = k[1:] == k[:-1]
    out = np.empty(k.size, dtype=bool)
    out[order] = dup_sorted
    return out


def _iras_names(ra_b1950_deg, dec_b1950_deg):
    """IRAS PSC names HHMMm+DDMM from B1950 positions (truncated, as IRAS does)."""
    tenth_min, south, arcmin = _name_fields(ra_b1950_deg, dec_b1950_deg)
    hh, mmm = np.divmod(tenth_min, 600)
    dd, dm = np.divmod(arcmin, 60)
    digits = np.stack(
        [
            hh // 10,
            hh % 10,
            mmm // 100,
            (mmm // 10) % 10,
            mmm % 10,
            dd // 10,
            dd % 10,
            dm // 10,
            dm % 10,
        ]
    )
    chars = np.empty((tenth_min.size, 10), dtype=np.uint8)
    chars[:, :5] = (digits[:5] + ord("0")).T
    chars[:, 5] = np.where(south == 1, ord("-"), ord("+"))
    chars[:, 6:] = (digits[5:] + ord("0")).T
    return chars.view("S10").ravel()


def _positions(l_deg, b_deg):
    """Galactic -> (J2000 FK5 ra, dec), (B1950 FK4 ra, dec), vectorised with astropy."""
    import astropy.units as u
    from astropy.coordinates import FK4, FK5, SkyCoord

    c = SkyCoord(l=l_deg * u.deg, b=b_deg * u.deg, frame="galactic")
    j = c.transform_to(FK5(equinox="J2000"))
    b = c.transform_to(FK4(equinox="B1950", obstime="B1950"))
    return j.ra.deg, j.dec.deg, b.ra.deg, b.dec.deg


def population_counts(n_rows: int, n_galaxies: int | None = None, params: dict | None = None):
    """Rows per population for a sky of ``n_rows`` (the shares of the parameter file)."""
    p = params or _params_cached()
    shares = p["shares"]
    counts = {k: int(round(shares[k] * n_rows)) for k in ("star", "evolved", "compact_hii")}
    counts["galaxy"] = (
        int(round(shares["galaxy"] * n_rows)) if n_galaxies is None else int(n_galaxies)
    )
    rest = n_rows - sum(counts.values())
    if rest < 0:  # tiny skies or many galaxies: shrink the other populations
        over = -rest
        for k in ("star", "evolved", "compact_hii"):
            take = min(over, counts[k])
            counts[k] -= take
            over -= take
        rest = 0
    counts["cirrus"] = rest
    return {k: counts[k] for k in POPULATIONS}


def generate_population(name: str, n: int, seed: int, params: dict | None = None):
    """True (l, b, fluxes (4, n), extent, 100 um grade quantile or None) of one
    population, from its own random stream.

    The stream is child ``POPULATIONS.index(name)`` of ``SeedSequence(seed)``: a
    population does not change when another one's size or parameters do.
    """
    p = params or _params_cached()
    child = np.random.SeedSequence(int(seed)).spawn(len(POPULATIONS) + 2)[POPULATIONS.index(name)]
    return _MAKERS[name](np.random.default_rng(child), int(n), p)


def measure_population(name, seed, s_true, b_deg, ext, params: dict | None = None, grade_u=None):
    """Measure one population with its own random stream: ``(fnu, e_fnu, q, cc, in_survey)``.

    ``in_survey`` is the PSCz completeness draw (galaxies only; False elsewhere).
    """
    p = params or _params_cached()
    rng = np.random.default_rng([int(seed), 99, POPULATIONS.index(name)])
    fnu, e, q, cc = _measure(
        rng, s_true, b_deg, ext, p["grades"], p["detection"]["limits_jy"], grade_u
    )
    n = s_true.shape[1]
    if name == "galaxy":
        in_survey = rng.random(n) < p["pscz"]["completeness"]
    else:
        in_survey = np.zeros(n, dtype=bool)
    return fnu, e, q, cc, in_survey


def make_synthetic_sky(
    n_rows: int = 245_889,
    seed: int = 2003,
    n_galaxies: int | None = None,
    params: dict | None = None,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Make a synthetic PSC-format table and a PSCz-like galaxy table.

    Parameters
    ----------
    n_rows : int
        Number of PSC rows (default: the real PSC's 245,889). Every population scales
        with it, so a reduced sky has the same statistics per row.
    seed : int
        Seed of the random generator; the same seed gives identical tables.
    n_galaxies : int, optional
        Number of galaxies among the rows (default: the calibrated share of ``n_rows``).
    params : dict, optional
        Generator parameters (default: :func:`load_parameters`).

    Returns
    -------
    psc_df : pandas.DataFrame
        Normalised PSC table (IFACES schema), sorted by name, plus the extra column
        ``synth_pop`` (the true population: star, evolved, compact_hii, galaxy, cirrus).
    pscz_df : pandas.DataFrame
        ``pscz_id, iras_name, ra_deg, dec_deg`` for the bright (S60 >= 0.6 Jy) synthetic
        galaxies outside the PSCz mask, 97 % complete; 5 % of its entries have no IRAS
        name (matched by position, within ~10 arcsec).

    Examples
    --------
    >>> psc, pscz = make_synthetic_sky(2000, seed=1)
    >>> len(psc), psc.attrs["sky"]
    (2000, 'synthetic')
    """
    n_rows = int(n_rows)
    if n_rows < 10:
        raise InputError(f"n_rows: got {n_rows}; expected at least 10 rows")
    if n_galaxies is not None and not 0 <= int(n_galaxies) <= n_rows:
        raise InputError(f"n_galaxies: got {n_galaxies}; expected 0 <= n_galaxies <= n_rows")
    p = params or _params_cached()
    counts = population_counts(n_rows, n_galaxies, p)
    parts = [generate_population(k, counts[k], seed, p) for k in POPULATIONS]
    children = np.random.SeedSequence(int(seed)).spawn(len(POPULATIONS) + 2)
    rng = np.random.default_rng(children[len(POPULATIONS)])
    l_deg = _wrap_lon(np.concatenate([q[0] for q in parts]))
    b_deg = np.concatenate([q[1] for q in parts])
    s_true = np.concatenate([q[2] for q in parts], axis=1)
    ext = np.concatenate([q[3] for q in parts])
    grade_u = [q[4] for q in parts]
    pop = np.repeat(np.array(POPULATIONS), [counts[k] for k in POPULATIONS])

    ra, dec, ra_b, dec_b = _positions(l_deg, b_deg)
    keys = _name_keys(ra_b, dec_b)
    # Names must be unique: nudge colliding sources by ~1.5 arcmin and recompute (a few
    # vectorised rounds over the few hundred collisions, never a loop over all rows).
    for _ in range(100):
        dup = _duplicated(keys)
        if not dup.any():
            break
        idx = np.nonzero(dup)[0]
        l_deg[idx] = _wrap_lon(l_deg[idx] + rng.normal(0.0, 0.025, idx.size))
        b_deg[idx] = np.clip(b_deg[idx] + rng.normal(0.0, 0.025, idx.size), -89.99, 89.99)
        ra[idx], dec[idx], ra_b[idx], dec_b[idx] = _positions(l_deg[idx], b_deg[idx])
        keys[idx] = _name_keys(ra_b[idx], dec_b[idx])
    else:  # pragma: no cover - would need an absurdly dense sky
        raise RuntimeError("synthetic sky: could not make unique IRAS names")
    names = _iras_names(ra_b, dec_b)

    # Each population is measured with its own stream (the calibration script measures
    # populations one at a time and must see the same sky).
    edges = np.cumsum([0] + [counts[k] for k in POPULATIONS])
    meas = [
        measure_population(k, seed, s_true[:, a:b], b_deg[a:b], ext[a:b], p, gu)
        for k, a, b, gu in zip(POPULATIONS, edges[:-1], edges[1:], grade_u, strict=True)
    ]
    fnu, e_fnu, q, cc = (np.concatenate([m[i] for m in meas], axis=1) for i in range(4))
    in_survey = np.concatenate([m[4] for m in meas])

    # key order is name order ("+" sorts before "-", as south = 0 before 1)
    order = np.argsort(keys, kind="stable")
    cols: dict[str, np.ndarray] = {
        "name": names[order].astype(str),
        "ra_deg": ra[order],
        "dec_deg": dec[order],
    }
    for i, band in enumerate(BANDS_UM):
        cols[f"fnu_{band}"] = fnu[i, order]
    for i, band in enumerate(BANDS_UM):
        cols[f"e_fnu_{band}"] = e_fnu[i, order]
    for i, band in enumerate(BANDS_UM):
        cols[f"q_{band}"] = q[i, order]
    for i, band in enumerate(BANDS_UM):
        cols[f"cc_{band}"] = cc[i, order]
    cols["synth_pop"] = pop[order]
    psc = pd.DataFrame(cols)
    for band in BANDS_UM:
        psc[f"cc_{band}"] = psc[f"cc_{band}"].astype(str)
    psc["name"] = psc["name"].astype(str)
    psc["synth_pop"] = psc["synth_pop"].astype(str)

    prng = np.random.default_rng(children[len(POPULATIONS) + 1])
    pscz = _make_pscz(prng, psc, l_deg[order], b_deg[order], in_survey[order], p)
    for df in (psc, pscz):
        df.attrs.update(sky="synthetic", synthetic=True, source=f"synthetic seed={seed}")
    return psc, pscz


def _make_pscz(rng, psc, l_deg, b_deg, in_survey, p):
    """PSCz-like list: bright galaxies outside the mask, mostly with IRAS names."""
    z = p["pscz"]
    bright = (
        (psc["synth_pop"].to_numpy() == "galaxy")
        & (psc["fnu_60"].to_numpy() >= z["s60_limit_jy"])
        & (psc["q_60"].to_numpy() >= 2)
        & ~in_pscz_mask(l_deg, b_deg, p)
    )
    bright &= in_survey  # survey incompleteness
    idx = np.nonzero(bright)[0]
    n = idx.size
    names = psc["name"].to_numpy()[idx].astype(str)
    no_name = rng.random(n) < 0.05
    iras_name = np.where(no_name, "", names)
    # Positions as measured by the redshift survey: ~10 arcsec from the PSC position.
    jitter_deg = rng.normal(0.0, 10.0 / 3600.0, (2, n))
    dec = np.clip(psc["dec_deg"].to_numpy()[idx] + jitter_deg[1], -90.0, 90.0)
    cosd = np.maximum(np.cos(np.radians(dec)), 1e-3)
    ra = np.mod(psc["ra_deg"].to_numpy()[idx] + jitter_deg[0] / cosd, 360.0)
    pscz_id = np.char.add("SZ", np.char.zfill(np.arange(1, n + 1).astype(str), 6)) if n else idx
    return pd.DataFrame(
        {
            "pscz_id": pscz_id.astype(str),
            "iras_name": iras_name.astype(str),
            "ra_deg": ra,
            "dec_deg": dec,
        }
    )
