#!/usr/bin/env python
"""Calibrate the synthetic sky to the published statistics of the IRAS PSC and PSCz.

Run once; it rewrites the package data of :mod:`catalog.synthetic`:

- ``catalog/data/synthetic_galaxy_colours.csv``: IRAS colours of real galaxies (DustPedia,
  Clark et al. 2018, A&A 609, A37; RIFSCz galaxies in H-ATLAS fields, Drew & Casey 2022,
  from Wang & Rowan-Robinson's IRAS FSC redshift catalogue), the galaxies' colours the
  synthetic sky draws from (``--data`` names the folder holding both samples);
- ``catalog/data/synthetic_galactic_positions.toml``: the tabulated target distributions
  in galactic longitude and |latitude| of compact HII regions and dusty evolved stars,
  projected from the published Galactic distributions (references in the file);
- ``catalog/data/synthetic_sky.toml``: the generator's parameters, those fitted here
  marked as such, with the published targets they are fitted to.

Fitted, each to published catalogue statistics only (``catalog.published``, and the PSCz
size of Saunders et al. 2000): the number of galaxies (PSCz size), the 60 um grade scale
(selected PSCz galaxies), the photosphere count (control-sample size), the 100 um grade
parameters (control-sample grades), and the compact-source population (number, 100 um
counts and temperatures) against the selected total and the galactic N(>= S) table at
857/545/353 GHz under the 2003 SED model. No weekly-availability number enters.

Usage::

    python scripts/calibrate_synthetic.py --data ../shared/data        # tables + fit
    python scripts/calibrate_synthetic.py --fit-only                   # refit parameters
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "catalog" / "data"
sys.path.insert(0, str(ROOT))

R0_KPC = 8.5  # Sun's galactocentric distance adopted for the projections


# ----------------------------------------------------------------- galaxy colours
def _float(v):
    try:
        x = float(v)
    except (TypeError, ValueError):
        return math.nan
    return x


def galaxy_colours(data_dir: Path) -> list[tuple[str, float, float, int, float]]:
    """(sample, log10 S25/S60, log10 S60/S100, s25_detected, log10 S60/Jy) of real IRAS
    galaxies, sorted by S60.

    Galaxies with S60 and S100 detected (> 3 sigma). Where S25 is not detected the colour
    is the 3-sigma bound (``s25_detected = 0``): the generator draws below it.
    """
    rows = []
    dp = data_dir / "dustpedia_chrisfit" / "DustPedia_Combined_Photometry_2.2.csv"
    with open(dp, newline="") as fh:
        for r in csv.DictReader(fh):
            s25, s60, s100 = (_float(r[f"IRAS_{b}"]) for b in (25, 60, 100))
            e25, e60, e100 = (_float(r[f"IRAS_{b}_err"]) for b in (25, 60, 100))
            if not (s60 > 3 * e60 and s100 > 3 * e100 and s60 > 0 and s100 > 0):
                continue
            det = s25 > 3 * e25
            lim = s25 if det else 3 * e25
            if not lim > 0:
                continue
            rows.append(("dustpedia", math.log10(lim / s60), math.log10(s60 / s100), int(det),
                         math.log10(s60)))  # fmt: skip
    rf = data_dir / "mcirsed_iras_hatlas" / "iras_sample_data.csv"
    with open(rf, newline="") as fh:
        for r in csv.DictReader(fh):
            s25, s60, s100 = (_float(r[f"IRAS_S{b}"]) for b in (25, 60, 100))
            e25, e60, e100 = (_float(r[f"IRAS_E{b}"]) for b in (25, 60, 100))
            if not (s60 > 3 * e60 and s100 > 3 * e100 and s60 > 0 and s100 > 0):
                continue
            det = s25 > 0 and s25 > 3 * e25
            lim = s25 if det else 3 * e25
            if not lim > 0:
                continue
            rows.append(("rifscz", math.log10(lim / s60), math.log10(s60 / s100), int(det),
                         math.log10(s60 / 1000.0)))  # fmt: skip
    return sorted(rows, key=lambda r: r[4])


def write_colours(rows, path: Path) -> None:
    with open(path, "w", newline="") as fh:
        fh.write(
            "# IRAS colours of real galaxies (S60 and S100 > 3 sigma), the synthetic sky's\n"
            "# galaxy colour distribution. sample: dustpedia = DustPedia photometry (IRAS\n"
            "# SCANPI; Clark et al. 2018, A&A 609, A37); rifscz = RIFSCz galaxies in H-ATLAS\n"
            "# fields (Drew & Casey 2022, ApJ 930, 142; IRAS FSC fluxes). s25_detected = 0:\n"
            "# log_s25_s60 is the 3-sigma bound. Sorted by S60 (the generator draws each\n"
            "# galaxy's colours from the sample galaxies nearest in S60).\n"
            "# Written by scripts/calibrate_synthetic.py.\n"
        )
        w = csv.writer(fh)
        w.writerow(["sample", "log_s25_s60", "log_s60_s100", "s25_detected", "log_s60_jy"])
        for s, a, b, d, f in rows:
            w.writerow([s, f"{a:.4f}", f"{b:.4f}", d, f"{f:.4f}"])


# ------------------------------------------------------- galactic target positions
def _project(x_kpc, y_kpc, z_kpc):
    """Galactic (l, b) in degrees of points in a frame centred on the Galactic centre,
    the Sun at (R0, 0, 0), l increasing toward +y."""
    dx, dy = R0_KPC - x_kpc, y_kpc
    d = np.hypot(dx, dy)
    lon = np.degrees(np.arctan2(dy, dx)) % 360.0
    lat = np.degrees(np.arctan2(z_kpc, d))
    return lon, lat


def hii_positions(rng, n, d0_kpc):
    """Massive star formation (Bronfman et al. 2000): face-on surface density with a
    maximum at R = 0.55 R0, Gaussian (FWHM 0.28 R0) inside it and exponential (scale
    length 0.21 R0) outside; a Gaussian layer of 73 pc FWHM. A source at distance d is in
    the flux-limited sample with probability min(1, (d0 / d)^2) (a luminosity function
    N(>L) ~ 1/L above a flux limit)."""
    r_pk, sig, h = 0.55 * R0_KPC, 0.28 * R0_KPC / 2.3548, 0.21 * R0_KPC
    out_l, out_b = [], []
    got = 0
    while got < n:
        m = 8 * n
        r = rng.uniform(0, 2.0 * R0_KPC, m)
        sigma_r = np.where(
            r < r_pk, np.exp(-0.5 * ((r - r_pk) / sig) ** 2), np.exp(-(r - r_pk) / h)
        )
        keep = rng.uniform(0, 2.0 * R0_KPC, m) < r * sigma_r
        r = r[keep]
        phi = rng.uniform(0, 2 * np.pi, r.size)
        z = rng.normal(0.0, 0.073 / 2.3548, r.size)
        x, y = r * np.cos(phi), r * np.sin(phi)
        d = np.sqrt((R0_KPC - x) ** 2 + y**2 + z**2)
        ok = rng.random(r.size) < np.minimum(1.0, (d0_kpc / np.maximum(d, 1e-3)) ** 2)
        lon, lat = _project(x[ok], y[ok], z[ok])
        out_l.append(lon)
        out_b.append(lat)
        got += lon.size
    return np.concatenate(out_l)[:n], np.concatenate(out_b)[:n]


def evolved_positions(rng, n, r_flat_kpc, r_scale_kpc, h_z_pc, d_max_kpc):
    """Dusty AGB stars (Jackson, Ivezic & Knapp 2002): density flat to 5 kpc, then
    exponential with a 1.6 kpc scale length; exponential vertical profile, 300 pc scale
    height; detected out to d_max (a narrow luminosity function above a flux limit)."""
    out_l, out_b = [], []
    got = 0
    while got < n:
        m = 4 * n
        # radial density Sigma(R) R dR: rejection sampling on R in [0, 20] kpc
        r = rng.uniform(0, 20.0, m)
        sig = np.where(r < r_flat_kpc, 1.0, np.exp(-(r - r_flat_kpc) / r_scale_kpc))
        keep = rng.uniform(0, 20.0, m) < r * sig
        r = r[keep]
        phi = rng.uniform(0, 2 * np.pi, r.size)
        z = rng.laplace(0.0, h_z_pc / 1000.0, r.size)
        x, y = r * np.cos(phi), r * np.sin(phi)
        d = np.sqrt((R0_KPC - x) ** 2 + y**2 + z**2)
        ok = d < d_max_kpc
        lon, lat = _project(x[ok], y[ok], z[ok])
        out_l.append(lon)
        out_b.append(lat)
        got += lon.size
    return np.concatenate(out_l)[:n], np.concatenate(out_b)[:n]


def quadrant_shares(lon):
    q = np.floor(np.mod(lon, 360.0) / 90.0).astype(int)
    return [float(np.mean(q == k)) for k in range(4)]


ABSB_GRID = [0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0, 1.25, 1.5, 2, 2.5, 3, 4, 5, 6, 8,
             10, 12.5, 15, 20, 25, 30, 40, 50, 60, 75, 90]  # fmt: skip


def cdf_tables(lon, lat):
    absb = np.abs(lat)
    b_cdf = [float(np.mean(absb <= g)) for g in ABSB_GRID]
    b_cdf[-1] = 1.0
    l_grid = list(range(0, 361, 5))
    l_cdf = [float(np.mean(lon <= g)) for g in l_grid]
    l_cdf[0], l_cdf[-1] = 0.0, 1.0
    return b_cdf, l_grid, l_cdf


def write_positions(path: Path, seed: int = 1) -> dict:
    rng = np.random.default_rng(seed)
    # Bronfman et al. (2000): of the 843 CS-detected WC89 sources, 37 / 10 / 11 / 42 % lie
    # in quadrants I-IV. The completeness distance d0 is chosen so the projection gives
    # that share in the outer quadrants (II + III = 21 %); the disc model is theirs.
    target_outer = 0.21
    best = None
    for d0 in np.arange(0.5, 12.01, 0.25):
        lon, _ = hii_positions(np.random.default_rng(seed), 100_000, d0)
        q = quadrant_shares(lon)
        err = abs(q[1] + q[2] - target_outer)
        if best is None or err < best[0]:
            best = (err, float(d0))
    d0 = best[1]
    lon_h, lat_h = hii_positions(rng, 400_000, d0)
    lon_e, lat_e = evolved_positions(rng, 400_000, 5.0, 1.6, 300.0, 10.0)
    tables = {}
    lines = [
        "# Target distributions in galactic longitude and |latitude| of the synthetic sky's",
        "# galactic calibrator populations, tabulated as cumulative distributions. Written by",
        "# scripts/calibrate_synthetic.py by projecting published Galactic distributions from",
        f"# the Sun at R0 = {R0_KPC} kpc:",
        "#  compact_hii: massive star formation traced by IRAS ultracompact HII candidates",
        "#    (Wood & Churchwell 1989 colour selection); Bronfman, Casassus, May & Nyman 2000",
        "#    (A&A 358, 521): surface density peaking at R = 0.55 R0 (Gaussian inside, FWHM",
        "#    0.28 R0; exponential outside, scale length 0.21 R0), a layer of 73 pc FWHM;",
        f"#    flux-limited: detected with probability min(1, (d0/d)^2), d0 = {d0} kpc, set",
        "#    so that quadrants II+III hold 21 % (their CS-detected sample: 37/10/11/42 %).",
        "#  evolved: dusty AGB stars, Jackson, Ivezic & Knapp 2002 (MNRAS 337, 749): density",
        "#    flat to R = 5 kpc then exponential (1.6 kpc scale length), exponential vertical",
        "#    profile with a 300 pc scale height; detected out to 10 kpc (our assumption: a",
        "#    narrow luminosity function, ~3500 Lsun, above the IRAS flux limit).",
        "",
    ]
    for name, lon, lat in (("compact_hii", lon_h, lat_h), ("evolved", lon_e, lat_e)):
        b_cdf, l_grid, l_cdf = cdf_tables(lon, lat)
        q = quadrant_shares(lon)
        tables[name] = {"quadrants": q}
        lines += [
            f"[{name}]",
            "absb_deg = [" + ", ".join(f"{g:g}" for g in ABSB_GRID) + "]",
            "absb_cdf = [" + ", ".join(f"{v:.5f}" for v in b_cdf) + "]",
            "l_deg = [" + ", ".join(str(g) for g in l_grid) + "]",
            "l_cdf = [" + ", ".join(f"{v:.5f}" for v in l_cdf) + "]",
            "quadrant_shares = [" + ", ".join(f"{v:.3f}" for v in q) + "]",
            "",
        ]
    path.write_text("\n".join(lines))
    return tables


# ------------------------------------------------------------------ parameter file
TEMPLATE = Path(__file__).resolve().parent / "synthetic_sky_template.toml"
INITIAL = dict(
    fit_seeds="[1, 2, 3]", fit_oversample=2, lim25=1.6, star_slope=0.9601, hii_share=0.0346,
    galaxy_share=0.1089, hii_s350_min=0.63, hii_slope=0.717, hii_t_mean=22.55,
    hii_t_dex=1.95, hii_t_sigma=4.26, hii_break=106.0, hii_slope_bright=1.121,
    gal_break=15.85, gal_slope_bright=1.2, k60=0.1339, k100=0.0312, s100=0.0095,
    shape100=0.702,
)  # fmt: skip


def write_params(values: dict, path: Path = DATA / "synthetic_sky.toml") -> None:
    path.write_text(TEMPLATE.read_text().format(**values))


# ------------------------------------------------------------------ fitting
N_FULL = 245_889


def population_frame(name, n, params, seed):
    """A flagged-like table of one population alone: measured, classed, cut."""
    import pandas as pd

    from catalog import synthetic as syn
    from catalog.selection import apply_cuts

    lon, lat, s_true, ext, grade_u = syn.generate_population(name, n, seed, params)
    fnu, e, q, cc, in_survey = syn.measure_population(name, seed, s_true, lat, ext, params,
                                                      grade_u)  # fmt: skip
    cols = {"glon_deg": lon, "glat_deg": lat, "synth_pop": np.full(n, name)}
    for i, b in enumerate(syn.BANDS_UM):
        cols[f"fnu_{b}"] = fnu[i]
        cols[f"e_fnu_{b}"] = e[i]
        cols[f"q_{b}"] = q[i]
        cols[f"cc_{b}"] = cc[i]
    df = pd.DataFrame(cols)
    in_pscz = np.zeros(n, dtype=bool)
    if name == "galaxy":
        z = params["pscz"]
        in_pscz = (fnu[2] >= z["s60_limit_jy"]) & (q[2] >= 2) & ~syn.in_pscz_mask(lon, lat, params)
        in_pscz &= in_survey
    df["class"] = np.where(in_pscz, "extragalactic", "galactic")
    df["pscz_id"] = np.where(in_pscz, "x", "")
    return apply_cuts(df)


class Model:
    """Per-population statistics at the full PSC size: the mean over the fit's seeds of
    skies ``oversample`` times the PSC (the model's expectation, not one draw)."""

    def __init__(self, params, seeds, oversample):
        self.p = params
        self.seeds = tuple(seeds) if np.iterable(seeds) else (int(seeds),)
        self.over = oversample

    def n_gen(self, name):
        from catalog.synthetic import population_counts

        # oversample 1: exactly the populations of the sky of this seed
        return population_counts(int(round(N_FULL * self.over)), None, self.p)[name]

    def stats(self, name, seed):
        from catalog.sky_calibration import sky_statistics

        n = self.n_gen(name)
        st = sky_statistics(population_frame(name, n, self.p, seed))
        return st, n

    def per_row(self, name):
        """Statistics per generated row (fractions), averaged over the seeds."""
        rows = [self._per_row(name, s) for s in self.seeds]
        return {k: sum(r[k] for r in rows) / len(rows) for k in rows[0]}

    def _per_row(self, name, seed):
        st, n = self.stats(name, seed)
        out = {
            "selected_total": st["selected_total"] / n,
            "selected_pscz": st["selected_pscz"] / n,
            "pscz_rows": st["pscz_rows"] / n,
            "control": st["control"]["count"] / n,
            "ctrl_A": st["control"]["grade_100"]["A"] / n,
            "ctrl_B": st["control"]["grade_100"]["B"] / n,
            "ctrl_C": st["control"]["grade_100"]["C"] / n,
            "ctrl60_A": st["control"]["grade_60"]["A"] / n,
        }
        for cls in ("galactic", "extragalactic"):
            for ch in ("857", "545", "353"):
                out[f"{cls}_{ch}"] = np.asarray(st["counts"][cls][ch], float) / n
        return out


def absb_generator_cdf(params, name, seeds, n=200_000):
    """The generator's |b| CDF that makes the selected sources of ``name`` follow the
    target: the target's probability per |b| bin divided by the selection efficiency in
    that bin (floored at 5 % of its maximum), renormalised."""
    import pandas as pd

    from catalog.synthetic import galactic_position_targets

    t = galactic_position_targets()[name]
    df = pd.concat([population_frame(name, n, params, s) for s in seeds], ignore_index=True)
    absb = np.abs(df["glat_deg"].to_numpy())
    sel = df["selected"].to_numpy() & (df["class"].to_numpy() == "galactic")
    edges = t["absb_deg"]
    n_all = np.histogram(absb, edges)[0].astype(float)
    n_sel = np.histogram(absb[sel], edges)[0].astype(float)
    # where the generator put (almost) nothing, take the nearest bin's efficiency
    eff = np.where(n_all >= 50, n_sel / np.maximum(n_all, 1.0), np.nan)
    good = np.flatnonzero(np.isfinite(eff))
    eff = np.interp(np.arange(eff.size), good, eff[good])
    eff = np.maximum(eff, 0.05 * eff.max())
    pdf = np.diff(t["absb_cdf"]) / eff
    cdf = np.concatenate([[0.0], np.cumsum(pdf) / pdf.sum()])
    return cdf


def write_generator_cdfs(cdfs: dict, path: Path = DATA / "synthetic_galactic_positions.toml"):
    """Add (or replace) ``gen_absb_cdf`` in each population's table."""
    out, section = [], None
    for line in path.read_text().splitlines():
        if line.startswith("["):
            section = line.strip("[] ")
        if line.startswith("gen_absb_cdf"):
            continue
        out.append(line)
        if line.startswith("absb_cdf") and section in cdfs:
            out.append("gen_absb_cdf = [" + ", ".join(f"{v:.5f}" for v in cdfs[section]) + "]")
    path.write_text("\n".join(out) + "\n")


def _combine(per_row, rows):
    keys = next(iter(per_row.values())).keys()
    return {k: sum(per_row[p][k] * rows[p] for p in per_row) for k in keys}


CHANNELS = ("857", "545", "353")


def _params_of(v):

    return tomllib.loads(TEMPLATE.read_text().format(**v))


def _tolerance_sigma(counts):
    """Half the tolerance of each cell (15 % at N >= 20, else 2 Poisson sigma)."""
    return np.where(counts >= 20, 0.15 * counts, 2 * np.sqrt(counts + 1.0)) / 2


class Fitter:
    """The fit, one step a method; ``vals`` holds the template values."""

    POPS = ("star", "evolved", "compact_hii", "galaxy", "cirrus")

    def __init__(self, seeds, oversample, log=print):
        from catalog.published import load_published

        self.seed, self.over, self.log = tuple(seeds), oversample, log
        self.pub = load_published()
        self.cat = self.pub["catalogue"]
        self.ctrl = self.cat["stellar_control"]
        self.vals = dict(INITIAL, fit_seeds=str(list(self.seed)), fit_oversample=oversample)
        self.gal_counts = np.concatenate(
            [np.asarray(self.pub["counts"]["galactic"][c], float) for c in CHANNELS]
        )
        self.x_counts = np.concatenate(
            [np.asarray(self.pub["counts"]["extragalactic"][c], float) for c in CHANNELS]
        )

    def model(self, **changes):
        return Model(_params_of(dict(self.vals, **changes)), self.seed, self.over)

    def per_all(self):
        m = self.model()
        return {k: m.per_row(k) for k in self.POPS}

    def set_rows(self):
        p = _params_of(self.vals)
        self.rows = {k: p["shares"].get(k, 0.0) * N_FULL for k in self.POPS}
        self.rows["cirrus"] = N_FULL - sum(self.rows[k] for k in self.POPS if k != "cirrus")

    def ctrl_loss(self, x):
        """Control-sample 100 um grade fractions against the published ones."""
        mm = self.model(k100=abs(x[0]), s100=abs(x[1]), shape100=min(1.5, max(0.3, x[2])))
        pr = {k: mm.per_row(k) for k in ("star", "evolved")}
        tot = _combine(pr, {k: self.rows[k] for k in pr})
        g100, n_pub = self.ctrl["grade100"], self.ctrl["n_stars"]
        loss = 0.0
        for g, w in (("A", 0.02), ("B", 0.02), ("C", 0.01)):
            loss += ((tot[f"ctrl_{g}"] / tot["control"] - g100[g] / n_pub) / w) ** 2
        return loss

    def fit_control_grades(self):
        from scipy.optimize import minimize

        grid = [(k, sc, sh) for k in (0.0, 0.03, 0.06)
                for sc in (0.006, 0.010, 0.014, 0.018) for sh in (0.6, 0.8, 1.0)]  # fmt: skip
        v = self.vals
        grid.append((v["k100"], v["s100"], v["shape100"]))  # the current values, too
        losses = [self.ctrl_loss(g) for g in grid]
        x0 = np.array(grid[int(np.argmin(losses))])
        simplex = [x0, x0 + (0.01, 0, 0), x0 + (0, 0.002, 0), x0 + (0, 0, 0.1)]
        res = minimize(self.ctrl_loss, x0, method="Nelder-Mead",
                       options={"xatol": 1e-4, "fatol": 1e-3, "maxiter": 80,
                                "initial_simplex": simplex})  # fmt: skip
        self.vals["k100"], self.vals["s100"] = abs(res.x[0]), abs(res.x[1])
        self.vals["shape100"] = min(1.5, max(0.3, res.x[2]))
        self.log(f"  100 um grades k_snr={self.vals['k100']:.4f} "
                 f"scatter={self.vals['s100']:.4f} shape={self.vals['shape100']:.3f} "
                 f"(loss {res.fun:.3g})")  # fmt: skip

    def n_ctrl(self, slope, bg):
        pr = self.model(star_slope=slope).per_row("star")
        return pr["control"] * self.rows["star"] + bg - self.ctrl["n_stars"]

    def fit_stars_and_galaxies(self):
        """Photosphere slope (control count, evolved stars stay) and the PSCz size."""
        from scipy.optimize import brentq

        from catalog.sky_calibration import PSCZ_GALAXIES

        per = self.per_all()
        bg = sum(per[k]["control"] * self.rows[k] for k in ("evolved", "cirrus"))
        self.vals["star_slope"] = brentq(self.n_ctrl, 0.6, 1.6, args=(bg,), xtol=1e-4)
        self.vals["galaxy_share"] = PSCZ_GALAXIES / per["galaxy"]["pscz_rows"] / N_FULL
        self.set_rows()
        self.log(f"  star S12 slope {self.vals['star_slope']:.4f}, "
                 f"galaxy share {self.vals['galaxy_share']:.4f}")  # fmt: skip

    def sel_gal(self, k60):
        pr = self.model(k60=k60).per_row("galaxy")
        return pr["selected_pscz"] * self.rows["galaxy"] - self.cat["selected_pscz"]

    def fit_galaxy_grades(self):
        from scipy.optimize import brentq

        lo, hi = 0.0, 0.6
        self.vals["k60"] = lo if self.sel_gal(lo) < 0 else brentq(self.sel_gal, lo, hi, xtol=1e-4)
        self.log(f"  60 um k_snr {self.vals['k60']:.4f}")

    def fit_positions(self):
        """The generator's |b| laws, so that the calibrators follow the targets."""
        import catalog.synthetic as syn

        p = _params_of(self.vals)
        cdfs = {k: absb_generator_cdf(p, k, self.seed) for k in ("compact_hii", "evolved")}
        write_generator_cdfs(cdfs)
        syn.galactic_position_targets.cache_clear()

    def _hii_vals(self, x):
        return dict(hii_slope=x[0], hii_t_mean=x[1], hii_t_sigma=abs(x[2]), hii_t_dex=x[3],
                    hii_break=10 ** x[4], hii_slope_bright=x[5],
                    hii_s350_min=10 ** x[6])  # fmt: skip

    def hii_design(self, x):
        mm = self.model(**self._hii_vals(x))
        pr = mm.per_row("compact_hii")
        return np.concatenate([pr[f"galactic_{c}"] for c in CHANNELS]), pr["selected_total"]

    def best_rows(self, cells, seltot):
        """Weighted least squares for the number of compact sources (a linear scale)."""
        sig = _tolerance_sigma(self.gal_counts)
        n_target = self.cat["selected_total"] - self.cat["selected_pscz"]
        sig_tot = 0.02 * n_target
        a = np.concatenate([cells / sig, [seltot / sig_tot]])
        y = np.concatenate([(self.gal_counts - self.bg_cells) / sig,
                            [(n_target - self.bg_sel) / sig_tot]])  # fmt: skip
        n = max(0.0, float(a @ y / (a @ a)))
        return n, float(np.sum((a * n - y) ** 2))

    def hii_loss(self, x):
        return self.best_rows(*self.hii_design(x))[1]

    def fit_compact(self):
        """Compact sources: the galactic count table and the selected galactic total."""
        from scipy.optimize import minimize

        per = self.per_all()
        others = [k for k in self.POPS if k != "compact_hii"]
        self.bg_cells = sum(np.concatenate([per[k][f"galactic_{c}"] for c in CHANNELS])
                            * self.rows[k] for k in others)  # fmt: skip
        # selected galactic = selected minus those in the PSCz
        self.bg_sel = sum((per[k]["selected_total"] - per[k]["selected_pscz"]) * self.rows[k]
                          for k in others)  # fmt: skip
        v = self.vals
        x0 = np.array([v["hii_slope"], v["hii_t_mean"], v["hii_t_sigma"], v["hii_t_dex"],
                       np.log10(v["hii_break"]), v["hii_slope_bright"],
                       np.log10(v["hii_s350_min"])])  # fmt: skip
        steps = np.array([0.1, 2.0, 1.5, 2.0, 0.3, 0.2, 0.2])
        simplex = [x0] + [x0 + np.eye(x0.size)[i] * steps[i] for i in range(x0.size)]
        res = minimize(self.hii_loss, x0, method="Nelder-Mead",
                       options={"xatol": 1e-3, "fatol": 1e-2, "maxiter": self.hii_iter,
                                "initial_simplex": simplex})  # fmt: skip
        v.update({k: float(val) for k, val in self._hii_vals(res.x).items()})
        cells, seltot = self.hii_design(res.x)
        n_hii, loss = self.best_rows(cells, seltot)
        v["hii_share"] = n_hii / N_FULL
        self.set_rows()
        self.log(f"  compact: S350 from {v['hii_s350_min']:.2f} Jy slope {v['hii_slope']:.3f}, "
                 f"above {v['hii_break']:.0f} Jy "
                 f"{v['hii_slope_bright']:.3f}; T {v['hii_t_mean']:.2f} K "
                 f"{v['hii_t_dex']:+.2f} K/dex, scatter {v['hii_t_sigma']:.2f} K, "
                 f"share {v['hii_share']:.4f} (chi2 {loss:.1f})")  # fmt: skip
        fitted = cells * n_hii + self.bg_cells
        self.log("  galactic cells: " + " ".join(f"{int(round(c))}" for c in fitted))

    def x_loss(self, lim25, log_break=None, slope_bright=None):
        v = {"lim25": lim25}
        if log_break is not None:
            v.update(gal_break=10**log_break, gal_slope_bright=slope_bright)
        pr = self.model(**v).per_row("galaxy")
        cells = np.concatenate([pr[f"extragalactic_{c}"] for c in CHANNELS]) * self.rows["galaxy"]
        return float(np.sum(((cells - self.x_counts) / _tolerance_sigma(self.x_counts)) ** 2))

    def fit_galaxy_counts(self):
        """The extragalactic count table: the 25 um detection limit (two-component vs
        warm-only predictions hinge on whether S25 is detected) and the bright end of the
        60 um counts (break and slope above it)."""
        v = self.vals
        best = None
        for lim25 in np.arange(1.00, 2.01, 0.10):
            for lb in np.arange(0.8, 1.81, 0.2):
                for a2 in (0.8, 0.9, 1.0, 1.1, 1.2, 1.5):
                    loss = self.x_loss(lim25, lb, a2)
                    if best is None or loss < best[0]:
                        best = (loss, float(lim25), float(lb), a2)
        loss, v["lim25"], lb, v["gal_slope_bright"] = best
        v["gal_break"] = 10**lb
        self.log(
            f"  25 um limit {v['lim25']:.2f} Jy; galaxy S60 slope above "
            f"{v['gal_break']:.1f} Jy {v['gal_slope_bright']:.2f} (loss {loss:.1f})"
        )

    def run(self, rounds):
        for rnd in range(rounds):
            self.log(f"round {rnd}")
            self.set_rows()
            self.fit_control_grades()
            self.fit_stars_and_galaxies()
            self.fit_galaxy_grades()
            self.fit_positions()
            self.fit_compact()
            self.fit_galaxy_counts()
        return self.vals


def fit(seeds=(1, 2, 3), oversample: float = 2.0, rounds: int = 2, log=print, hii_iter=300):
    """Fit the free parameters (see the module docstring); returns the template values."""
    f = Fitter(seeds, oversample, log)
    f.hii_iter = hii_iter
    return f.run(rounds)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--data",
        type=Path,
        default=ROOT.parent / "shared" / "data",
        help="folder holding dustpedia_chrisfit/ and mcirsed_iras_hatlas/",
    )
    ap.add_argument("--fit-only", action="store_true", help="keep the tables, refit")
    ap.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        default=[1, 2],
        help="seeds of the fit's own skies (the fit uses their mean)",
    )
    ap.add_argument(
        "--oversample",
        type=float,
        default=2.0,
        help="the fit's sky is this many times the PSC (expectations, not one draw)",
    )
    ap.add_argument("--rounds", type=int, default=1)
    args = ap.parse_args(argv)  # fmt: skip
    if not args.fit_only:
        rows = galaxy_colours(args.data)
        write_colours(rows, DATA / "synthetic_galaxy_colours.csv")
        print(f"galaxy colours: {len(rows)} galaxies ({sum(r[3] for r in rows)} with S25)")
        tables = write_positions(DATA / "synthetic_galactic_positions.toml")
        for k, t in tables.items():
            print(f"{k}: quadrant shares " + " ".join(f"{q:.3f}" for q in t["quadrants"]))
        write_params(INITIAL)
    import catalog.synthetic as syn

    vals = fit(seeds=args.seeds, oversample=args.oversample, rounds=args.rounds)
    write_params(vals)
    syn._params_cached.cache_clear()
    print(f"wrote {DATA / 'synthetic_sky.toml'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
