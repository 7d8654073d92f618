"""The published tables of the 2003 study beside ours, one builder per table.

Each builder takes the published values (``catalog.published.load_published()``) and our
inputs (the requirement functions, a catalogue, a
:class:`planner.reproduce_sim.SimulationSummary`) and returns
:class:`planner.reproduce_compare.Table` objects whose rows carry the verdicts.
:mod:`planner.reproduce` runs them all.
"""

from __future__ import annotations

import math

import numpy as np

from planner.reproduce_compare import (
    NSIGMA,
    Row,
    Table,
    check_row,
    compare_check,
    make_row,
    poisson_sigma,
)

#: Area-available threshold (percent) below which a roll angle counts as unusable when
#: reading where the usable roll range ends (the zero of a Monte Carlo curve).
USABLE_AREA_PERCENT = 1.0
#: |rho| (deg) counted as "small" in the qualitative roll-error check.
SMALL_RHO_DEG = 0.5
#: The published channel of the area table and of the extragalactic availability.
AREA_CHANNEL = "857"
#: The channel of the published error budget.
BUDGET_CHANNEL = 143


def _dec(published: dict, name: str) -> int:
    """Decimals the study prints for table ``name`` (``[printed_decimals]`` of the TOML)."""
    return int(published["printed_decimals"][name])


#: The study's two sky fractions and the suffix of their TOML keys.
_FSKY_COLS = ((0.7, "fsky07"), (1.0, "fsky10"))


def requirement_tables(published: dict, *, cl=None) -> list[Table]:
    """Pointing and roll requirements per channel and f_sky, ours against the study's.

    Three tables: the pointing requirement; the roll requirement from our (unrounded)
    pointing requirement over the channel's outermost-detector radius; and the roll
    requirement from the *published* (rounded) pointing requirement over the same radius.
    """
    from planner.requirements import get_channel, pointing_requirement, roll_requirement_arcmin

    req = published["requirements"]
    d_p = _dec(published, "pointing_arcmin")
    d_r = _dec(published, "roll_arcmin")
    rows_p, rows_r, rows_rp = [], [], []
    for i, ch_name in enumerate(req["channels"]):
        ch = get_channel(int(ch_name))
        for fsky, col in _FSKY_COLS:
            key = f"{ch_name} GHz, f_sky {fsky:.1f}"
            p_pub = float(req[f"pointing_arcmin_{col}"][i])
            r_pub = float(req[f"roll_arcmin_{col}"][i])
            ours_p = pointing_requirement(ch, fsky=fsky, cl=cl).sigma_p_arcmin
            rows_p.append(make_row(key, p_pub, ours_p, decimals=d_p, unit="arcmin"))
            ours_r = float(roll_requirement_arcmin(ours_p, ch.radius_deg))
            rows_r.append(make_row(key, r_pub, ours_r, decimals=d_r, unit="arcmin"))
            from_pub = float(roll_requirement_arcmin(p_pub, ch.radius_deg))
            rows_rp.append(
                make_row(
                    f"{key}: {p_pub:.2f}' / {ch.radius_deg:.4f} deg",
                    r_pub,
                    from_pub,
                    decimals=d_r,
                    unit="arcmin",
                    note=_radius_note(p_pub, r_pub, ch.radius_deg, d_p, d_r),
                )
            )
            rows_rp[-1].kind = "step check"
    radii = ", ".join(
        f"{c} GHz {get_channel(int(c)).radius_deg:.4f} deg ({get_channel(int(c)).outer_detector})"
        for c in req["channels"]
    )
    return [
        Table(
            "pointing_requirement",
            "Pointing requirement (arcmin)",
            "Largest random pointing error whose bias 1 - exp(-l^2 sigma_p^2) stays below "
            "the unsubtractable error of a bin of 50 multipoles, 2 <= l <= 3000 (Knox's "
            "formula, packaged Planck 2018 spectrum).",
            rows_p,
        ),
        Table(
            "roll_requirement",
            "Roll requirement (arcmin): our pointing requirement / outermost-detector radius",
            f"Our unrounded pointing requirement divided by the radius of the channel's "
            f"outermost detector from the focal-plane reference point ({radii}).",
            rows_r,
        ),
        Table(
            "roll_requirement_from_published_pointing",
            "Roll requirement (arcmin): the published (rounded) pointing requirement / radius",
            "The study's roll requirements follow from its pointing requirements as printed "
            "(two decimals) divided by the outermost-detector radius, e.g. at 143 GHz, "
            "f_sky 1.0: 0.16' / 2.094 deg = 4.38', printed 4.4'.",
            rows_rp,
        ),
    ]


def _radius_note(p_pub: float, r_pub: float, radius_deg: float, d_p: int, d_r: int) -> str:
    """The radius range the published pair (P, roll) implies, from both rounding intervals."""
    hp, hr = 0.5 * 10.0**-d_p, 0.5 * 10.0**-d_r
    lo = math.degrees((p_pub - hp) / (r_pub + hr))
    hi = math.degrees((p_pub + hp) / (r_pub - hr))
    inside = "contains" if lo <= radius_deg <= hi else "excludes"
    return (
        f"the printed pair implies r in [{lo:.3f}, {hi:.3f}] deg, which {inside} our "
        f"{radius_deg:.4f} deg"
    )


def budget_tables(published: dict, *, cl=None) -> list[Table]:
    """The error budget at 143 GHz (sigma_rho at f_sky 0.7 / 1.0 and sigma_pt per sigma_alpha).

    Two tables: with our pointing requirement, and with the published (rounded) one.
    The budget equations are ``sigma_alpha^2 + (r sigma_rho)^2 <= P^2`` and
    ``sigma_alpha^2 = (sigma_pt^2 + sigma_sa^2)/2 + sigma_c^2`` (sigma_c = 3",
    sigma_sa = 1"), evaluated by :func:`planner.requirements.error_budget` and
    :func:`planner.requirements.allowed_roll_error_arcmin`.
    """
    from planner import requirements as rq

    eb = published["error_budget"]
    req = published["requirements"]
    d = _dec(published, "error_budget")
    ch = rq.get_channel(BUDGET_CHANNEL)
    sig = [float(s) for s in eb["sigma_alpha_arcsec"]]
    ours = rq.error_budget(sig, channel=ch, fsky_list=(0.7, 1.0), cl=cl)
    i_ch = [int(c) for c in req["channels"]].index(BUDGET_CHANNEL)
    rows, rows_pub = [], []
    for fsky, col in _FSKY_COLS:
        fk = rq.fsky_key(fsky)
        p_pub = float(req[f"pointing_arcmin_{col}"][i_ch])
        from_pub = rq.allowed_roll_error_arcmin(np.array(sig), p_pub, ch.radius_deg)
        for j, s in enumerate(sig):
            key = f'sigma_rho, f_sky {fsky:.1f}, sigma_alpha {s:g}"'
            pub = float(eb[f"sigma_rho_arcmin_{col}"][j])
            rows.append(make_row(key, pub, ours[j][f"sigma_rho_arcmin_fsky{fk}"], decimals=d))
            rows_pub.append(
                make_row(f"{key} (P = {p_pub:.2f}')", pub, float(from_pub[j]), decimals=d)
            )
            rows_pub[-1].kind = "step check"
    for j, s in enumerate(sig):
        rows.append(
            make_row(
                f'sigma_pt, sigma_alpha {s:g}"',
                float(eb["sigma_pt_arcsec"][j]),
                ours[j]["sigma_pt_arcsec"],
                decimals=d,
                unit="arcsec",
            )
        )
    for r in rows + rows_pub:
        r.unit = r.unit or "arcmin"
    return [
        Table(
            "error_budget",
            f"Error budget at {BUDGET_CHANNEL} GHz (our pointing requirement)",
            "For each effective-boresight error sigma_alpha: the roll error allowed, "
            "sigma_rho = sqrt(P^2 - sigma_alpha^2) / r, and the source-position error "
            "allowed, sigma_pt = sqrt(2 (sigma_alpha^2 - sigma_c^2) - sigma_sa^2) with "
            'sigma_c = 3", sigma_sa = 1"; r = '
            f"{ch.radius_deg:.4f} deg ({ch.outer_detector}).",
            rows,
        ),
        Table(
            "error_budget_from_published_pointing",
            f"Error budget at {BUDGET_CHANNEL} GHz with the published (rounded) pointing "
            "requirement",
            "The same roll-error equation with P = the study's printed pointing "
            "requirement at 143 GHz (0.18' at f_sky 0.7, 0.16' at f_sky 1.0).",
            rows_pub,
        ),
    ]


def count_tables(published: dict, catalog_df, *, synthetic: bool, sed_model: str) -> list[Table]:
    """Flux thresholds, binned-ring noise and N(>= S) per class and channel."""
    from catalog.counts import counts_table
    from catalog.sensitivity import HFI_RING_NOISE_JY

    snrs = [float(s) for s in published["meta"]["snr_levels"]]
    ct = counts_table(catalog_df, snrs=snrs)
    by = {(r["freq_ghz"], float(r["snr"])): r for r in ct["rows"]}
    rows_noise, rows_thr = [], []
    for ch, pub in published["noise_jy"].items():
        rows_noise.append(
            make_row(
                f"{ch} GHz",
                float(pub),
                HFI_RING_NOISE_JY.get(int(ch)),
                decimals=_dec(published, "noise_jy"),
                unit="Jy",
            )
        )
        rows_noise[-1].kind = "input"  # the instrument presets take the study's noise
    for ch, vals in published["count_thresholds_jy"].items():
        for s, pub in zip(snrs, vals, strict=True):
            rows_thr.append(
                make_row(
                    f"{ch} GHz, SNR {s:g}",
                    float(pub),
                    by[(int(ch), s)]["flux_jy"],
                    decimals=_dec(published, "count_thresholds_jy"),
                    unit="Jy",
                )
            )
            rows_thr[-1].kind = "input"  # SNR x the study's noise
    note = "synthetic sky: a model of the sky, not the IRAS catalogue" if synthetic else ""
    tables = [
        Table(
            "noise",
            "Binned-ring noise (Jy)",
            "Noise of one binned ring per channel; SNR = flux / noise.",
            rows_noise,
        ),
        Table(
            "count_thresholds",
            "Flux thresholds of the count table (Jy)",
            "S = SNR x binned-ring noise.",
            rows_thr,
        ),
    ]
    sky = "the synthetic sky" if synthetic else "the catalogue"
    for cls in ("extragalactic", "galactic"):
        rows = []
        for ch, vals in published["counts"][cls].items():
            for s, pub in zip(snrs, vals, strict=True):
                n = by[(int(ch), s)][f"n_{cls}"]
                rows.append(
                    make_row(
                        f"{ch} GHz, SNR {s:g}",
                        int(pub),
                        n,
                        decimals=0,
                        # a sky model scatters like Poisson; the same sources do not
                        noise=poisson_sigma(pub, n) if synthetic else None,
                        note=note,
                    )
                )
                rows[-1].ours = int(n)
        tables.append(
            Table(
                f"counts_{cls}",
                f"N(>= S), {cls} sources",
                f"Selected {cls} sources of {sky} whose predicted flux (SED model: "
                f"{sed_model}) is at least SNR x noise; "
                + (
                    "noise = Poisson, sqrt(N_published + N_ours), as the synthetic sky is one "
                    "realisation of a model."
                    if synthetic
                    else "no noise: the same catalogue, so any difference is the flux model."
                ),
                rows,
                notes=[note] if note else [],
            )
        )
    return tables


def catalogue_table(
    published: dict,
    catalog_df,
    flagged_rows: int | None,
    *,
    synthetic: bool,
    stellar: dict | None = None,
):
    """Selected calibrators (all, and in PSCz), PSC rows read and, when the whole PSC table
    was at hand, the stellar control sample (``catalog.selection.stellar_controls``)."""
    cat = published["catalogue"]
    df = catalog_df
    if "selected" in df.columns:
        df = df[df["selected"].astype(bool).to_numpy()]
    n_sel = len(df)
    n_x = int((df["class"].astype(str) == "extragalactic").sum()) if "class" in df else None
    note = (
        "synthetic sky: a model of the sky whose calibration targets these statistics"
        if synthetic
        else ""
    )
    rows = []
    if flagged_rows is not None:
        rows.append(
            make_row(
                "PSC rows read",
                int(cat["psc_rows"]),
                flagged_rows,
                decimals=0,
                noise=poisson_sigma(cat["psc_rows"], flagged_rows) if synthetic else None,
                note=note,
            )
        )
        if synthetic:
            rows[-1].kind = "input"  # the synthetic sky is made with that many rows
    rows.append(
        make_row(
            "selected calibrators",
            int(cat["selected_total"]),
            n_sel,
            decimals=0,
            noise=poisson_sigma(cat["selected_total"], n_sel) if synthetic else None,
            note=note,
        )
    )
    rows.append(
        make_row(
            "selected and in PSCz (extragalactic)",
            int(cat["selected_pscz"]),
            n_x,
            decimals=0,
            noise=poisson_sigma(cat["selected_pscz"], n_x or 0) if synthetic else None,
            note=note,
        )
    )
    if stellar is not None:
        sc = cat["stellar_control"]
        n_st = int(stellar.get("count", 0))
        rows.append(
            make_row(
                "stellar control sample (about 450)",
                int(sc["n_stars"]),
                n_st,
                decimals=0,
                noise=poisson_sigma(sc["n_stars"], n_st),  # "about": a count's scatter
                note=note,
            )
        )
        g100 = stellar.get("grade_100", {})
        for grade, pub in sc["grade100"].items():
            n_g = int(g100.get(grade, 0))
            rows.append(
                make_row(
                    f"stellar control, 100 um grade {grade}",
                    int(pub),
                    n_g,
                    decimals=0,
                    noise=poisson_sigma(pub, n_g) if synthetic else None,
                    note=note,
                )
            )
        g60 = stellar.get("grade_60", {})
        frac_a = g60.get("A", 0) / n_st if n_st else None
        rows.append(
            make_row(
                "stellar control, fraction with 60 um grade A",
                float(sc["grade60_a_fraction"]),
                frac_a,
                decimals=2,
                note=note,
            )
        )
    for r in rows:
        if r.ours is not None and r.decimals == 0:
            r.ours = int(r.ours)
    notes = [note] if note else []
    if stellar is None:
        notes.append(
            "the stellar control sample is not shown: it needs every PSC row (the calibrator "
            "cuts remove the stars), and the catalogue given holds only the selected "
            "calibrators; give psc_flagged.parquet for it"
        )
    return Table(
        "catalogue",
        "Calibrator selection",
        "IRAS PSC rows, the sources passing the calibrator cuts (60 um grade A, 100 um "
        "grade A or B, both detected, log10(S100/S60) > -0.3) and the stellar control "
        "sample (stellar colours, S100 >= 2 Jy) with its correlation grades.",
        rows,
        notes=notes,
    )


def _rho_index(result, rho: float) -> int | None:
    hits = np.nonzero(np.isclose(result.rho_deg, rho))[0]
    return int(hits[0]) if hits.size else None


def _snr_index(result, snr: float) -> int | None:
    hits = np.nonzero(np.isclose(result.snr, snr))[0]
    return int(hits[0]) if hits.size else None


def area_tables(published: dict, result, catalog_df, *, synthetic: bool) -> list[Table]:
    """% area at rho = 0 and the extragalactic availability (our area x published / our N)."""
    from catalog.counts import counts_table

    ar = published["area"]
    av = published["availability_extragalactic"]
    area = result.area_percent
    sig = result.area_sigma
    j0 = _rho_index(result, float(ar["rho_deg"]))
    d_a = _dec(published, "area_percent")
    d_v = _dec(published, "availability")
    rows_a, rows_v1, rows_v2 = [], [], []
    ct = counts_table(catalog_df, snrs=[float(s) for s in av["snr"]])
    n_ours = {
        float(r["snr"]): r["n_extragalactic"]
        for r in ct["rows"]
        if str(r["freq_ghz"]) == AREA_CHANNEL
    }
    for s, pub in zip(ar["snr"], ar["percent"], strict=True):
        i = _snr_index(result, float(s))
        ok = i is not None and j0 is not None
        rows_a.append(
            make_row(
                f"SNR {s:g}",
                float(pub),
                float(area[i, j0]) if ok else None,
                decimals=d_a,
                noise=float(sig[i, j0]) if ok else None,
                unit="%",
                note="" if ok else "SNR or roll angle not simulated",
            )
        )
    consistency = []
    for s, n_pub, v_pub in zip(av["snr"], av["n_sources"], av["n_available"], strict=True):
        i = _snr_index(result, float(s))
        ok = i is not None and j0 is not None
        frac = float(area[i, j0]) / 100.0 if ok else float("nan")
        fsig = float(sig[i, j0]) / 100.0 if ok else float("nan")
        rows_v1.append(
            make_row(
                f"SNR {s:g}: {n_pub} x our area",
                float(v_pub),
                frac * float(n_pub),
                decimals=d_v,
                noise=fsig * float(n_pub),
            )
        )
        rows_v1[-1].kind = "step check"  # (with the study's own source counts)
        n = n_ours.get(float(s), 0)
        pois = poisson_sigma(n_pub, n) if synthetic else 0.0
        rows_v2.append(
            make_row(
                f"SNR {s:g}: our {n} x our area",
                float(v_pub),
                frac * n,
                decimals=d_v,
                noise=math.hypot(frac * pois, fsig * n) if ok else None,
                note="synthetic sky counts" if synthetic else "",
            )
        )
        a_pub = dict(zip(ar["snr"], ar["percent"], strict=True)).get(s)
        if a_pub is not None:
            consistency.append(f"{n_pub} x {a_pub:.2f} % = {n_pub * a_pub / 100.0:.2f}")
    note = (
        "The published table itself: published N x published area gives "
        + "; ".join(consistency)
        + f" (printed: {', '.join(f'{v:.{d_v}f}' for v in av['n_available'])})."
    )
    st = result.settings
    sim_text = (
        f"{result.instrument_name}, criterion {st.get('criterion')}, search {st.get('search')}, "
        f"decision {st.get('decision')}, {st.get('realisations')} realisations, seed "
        f"{st.get('seed')}; Monte Carlo standard error from the binomial variance of each "
        "phase bin."
    )
    return [
        Table(
            "area_rho0",
            f"% area available at rho = {float(ar['rho_deg']):g} deg ({AREA_CHANNEL} GHz)",
            "Percentage of the sky area between two successive scans where the two-ring "
            f"method finds a usable scan pair, phase-averaged by area. Simulation: {sim_text}",
            rows_a,
        ),
        Table(
            "availability_published_counts",
            f"Extragalactic calibrators available at rho = 0 ({AREA_CHANNEL} GHz): published "
            "N(>= S) x our area",
            "The published extragalactic count above each SNR times our area fraction.",
            rows_v1,
            notes=[note],
        ),
        Table(
            "availability_our_counts",
            f"Extragalactic calibrators available at rho = 0 ({AREA_CHANNEL} GHz): our "
            "N(>= S) x our area",
            "Our extragalactic count above each SNR times our area fraction; noise combines "
            "the Poisson error of the counts and the Monte Carlo error of the area.",
            rows_v2,
            notes=["synthetic sky counts: a model of the sky"] if synthetic else [],
        ),
    ]


def _fmt_range(lo, hi) -> str:
    if lo is None:
        return "no usable roll angle"
    return f"{lo:+g} to {hi:+g} deg"


def usable_roll_range(rho_deg, area_percent, threshold=USABLE_AREA_PERCENT):
    """Outermost roll angles (deg) of the contiguous run around the best roll whose area
    available is at least ``threshold`` percent; ``(None, None)`` when none is.

    Examples
    --------
    >>> usable_roll_range([-2, -1, 0, 1, 2], [0.0, 5.0, 90.0, 3.0, 0.5])
    (-1.0, 1.0)
    """
    rho = np.asarray(rho_deg, dtype=float)
    a = np.asarray(area_percent, dtype=float)
    ok = np.isfinite(a) & (a >= threshold)
    if not ok.any():
        return None, None
    k = int(np.nanargmax(np.where(np.isfinite(a), a, -np.inf)))
    lo = hi = k
    while lo - 1 >= 0 and ok[lo - 1]:
        lo -= 1
    while hi + 1 < rho.size and ok[hi + 1]:
        hi += 1
    return float(rho[lo]), float(rho[hi])


def qualitative_table(published: dict, result) -> Table:
    """The study's qualitative results, each checked against our numbers."""
    q = published["qualitative"]
    area = result.area_percent
    sig = result.area_sigma
    roll = result.roll_rms_arcmin
    cross = result.cross_rms_arcsec
    rho = result.rho_deg
    rows: list[Row] = []
    req = float(q["roll_error_below_arcmin"])
    s_from = float(q["roll_error_below_from_snr"])
    above = result.snr >= s_from - 1e-9
    small = np.abs(rho) <= SMALL_RHO_DEG + 1e-9
    sub = roll[np.ix_(above, small)]
    worst = float(np.nanmax(sub)) if np.isfinite(sub).any() else float("nan")
    holds = bool(worst < req) if math.isfinite(worst) else None
    rows.append(
        check_row(
            f"roll error below {req:g}' from SNR {s_from:g} at small |rho|",
            f"< {req:g}'",
            worst if math.isfinite(worst) else None,
            compare_check(
                holds,
                ours_text=(
                    f"largest rms roll error at SNR >= {s_from:g}, |rho| <= {SMALL_RHO_DEG:g} "
                    f"deg: {worst:.2f}'"
                ),
            ),
            unit="arcmin",
        )
    )
    j0 = _rho_index(result, 0.0)
    parts, rises = [], []
    for i, s in enumerate(result.snr):
        fin = np.nonzero(np.isfinite(roll[i]))[0]
        if j0 is None or fin.size == 0 or not np.isfinite(roll[i, j0]):
            continue
        lo_j, hi_j = int(fin[0]), int(fin[-1])
        edge = max(roll[i, lo_j], roll[i, hi_j])
        rises.append(bool(edge > roll[i, j0]))
        parts.append(
            f"SNR {s:g}: {roll[i, j0]:.2f}' at 0, {roll[i, lo_j]:.2f}' at {rho[lo_j]:+g}, "
            f"{roll[i, hi_j]:.2f}' at {rho[hi_j]:+g} deg"
        )
    rows.append(
        check_row(
            "roll error rises at large |rho|",
            "rises",
            None,
            compare_check(all(rises) if rises else None, ours_text="; ".join(parts) or "none"),
        )
    )
    jp, jm = _rho_index(result, 2.0), _rho_index(result, -1.0)
    for i, s in enumerate(result.snr):
        if jp is None or jm is None:
            break
        d = float(area[i, jp] - area[i, jm])
        ds = float(math.hypot(sig[i, jp], sig[i, jm]))
        text = f"SNR {s:g}: {area[i, jp]:.2f} % at +2 vs {area[i, jm]:.2f} % at -1 deg"
        rows.append(
            check_row(
                f"area at rho = +2 exceeds area at rho = -1 (SNR {s:g})",
                bool(q["area_rho_plus2_exceeds_rho_minus1"]),
                d,
                compare_check(d > 0, ours_text=text, undecided=abs(d) <= NSIGMA * ds),
                unit="% (difference)",
            )
        )
    i_hi = int(np.argmax(result.snr))
    lo, hi = usable_roll_range(rho, area[i_hi])
    pub_lo, pub_hi = (float(x) for x in q["usable_roll_range_deg"])
    grid = float(np.min(np.diff(rho))) if rho.size > 1 else 0.5
    for name, pub, ours in (("lower", pub_lo, lo), ("upper", pub_hi, hi)):
        r = make_row(
            f"usable roll range, {name} end (SNR {result.snr[i_hi]:g})",
            pub,
            ours,
            decimals=0,
            unit="deg",
            note=f"range {_fmt_range(lo, hi)} (area >= {USABLE_AREA_PERCENT:g} %, "
            f"grid step {grid:g} deg)",
        )
        rows.append(r)
        if ours is not None and ours in (float(rho[0]), float(rho[-1])):
            r.reason += f"; the simulated grid ends at {ours:+g} deg"
    i50 = _snr_index(result, 50.0)
    if i50 is not None:
        ok = np.isfinite(cross[i50]) & (area[i50] >= USABLE_AREA_PERCENT)
        w = float(np.max(cross[i50][ok])) if ok.any() else None
        where = f" (at rho {rho[ok][np.argmax(cross[i50][ok])]:+g} deg)" if ok.any() else ""
        rows.append(
            make_row(
                "worst-case cross-scan error at SNR 50",
                float(q["worst_cross_scan_error_arcsec_snr50"]),
                w,
                decimals=0,
                unit="arcsec",
                note=(
                    "largest phase-averaged rms cross-scan error over the roll angles with "
                    f"area >= {USABLE_AREA_PERCENT:g} %{where}"
                ),
            )
        )
    return Table(
        "qualitative",
        "Qualitative results of the study",
        f"Roll and cross-scan errors are area-weighted rms over phase and realisations; a roll "
        f"angle is usable where the area available is at least {USABLE_AREA_PERCENT:g} %; "
        f"'small |rho|' is |rho| <= {SMALL_RHO_DEG:g} deg. Range ends are compared to the "
        "nearest degree, the cross-scan error to the nearest arcsec.",
        rows,
    )
