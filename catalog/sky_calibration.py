"""How close the synthetic sky comes to the published statistics it is calibrated to.

The targets are facts of the 2003 study (``catalog.published``: the selected total and
PSCz galaxies, the stellar control sample and its grades, the N(>= S) table per class at
857/545/353 GHz) and of the PSCz survey (its size, Saunders et al. 2000), plus the
tabulated target distributions in ``l`` and ``|b|`` of the galactic calibrator populations
(:func:`catalog.synthetic.galactic_position_targets`). The published counts are the 2003
SED model applied to the real PSC, so the comparison predicts fluxes with that model
(:data:`SED_MODEL`), whatever model a catalogue build uses.

:func:`calibration_summary` gives, per target, the value the sky gives, the difference
and the tolerance it is held to: 3 % for the selected total and the PSCz galaxies, 5 % for
the control sample (per grade; 2 Poisson sigma for a grade with fewer than 20 stars),
15 % for an N(>= S) cell with N >= 20, else 2 Poisson sigma, and a KS test at the 1 %
level for the positions.

Examples
--------
>>> rows = calibration_summary(flagged_df)  # doctest: +SKIP
>>> print(format_summary(rows))  # doctest: +SKIP
"""

from __future__ import annotations

import inspect
import math

import numpy as np
import pandas as pd

from catalog.published import load_published

#: The SED model the published counts were made with (the 2003 study's).
SED_MODEL = "paper"

#: Size of the PSCz (galaxies and possible galaxies; Saunders et al. 2000, MNRAS 317, 55).
PSCZ_GALAXIES = 15411

CHANNELS: tuple[str, ...] = ("857", "545", "353")
GALACTIC_POPULATIONS: tuple[str, ...] = ("compact_hii", "evolved")
#: Kolmogorov-Smirnov critical value coefficient at the 1 % level (asymptotic).
KS_COEFF_1PC = 1.628


def predict_paper_fluxes(df: pd.DataFrame, sed: str = SED_MODEL) -> pd.DataFrame:
    """:func:`catalog.flux.predict_fluxes` without Monte Carlo, with the SED model ``sed``.

    The model is passed explicitly where ``predict_fluxes`` takes one (``sed_model=``);
    a version without that choice has only the 2003 model.
    """
    from catalog.flux import predict_fluxes

    kwargs: dict = {"n_mc": 0}
    params = inspect.signature(predict_fluxes).parameters
    if "sed_model" in params:
        kwargs["sed_model"] = sed
    elif "sed" in params:
        kwargs["sed"] = sed
    elif sed != SED_MODEL:
        raise ValueError(f"sed={sed!r}: this catalog.flux has only the {SED_MODEL!r} model")
    return predict_fluxes(df, **kwargs)


def _thresholds() -> dict[str, list[float]]:
    return {ch: list(v) for ch, v in load_published()["count_thresholds_jy"].items()}


def sky_statistics(flagged: pd.DataFrame, *, sed: str = SED_MODEL, predict: bool = True) -> dict:
    """The calibrated statistics of a flagged catalogue table (every PSC row).

    Parameters
    ----------
    flagged : pandas.DataFrame
        Every row, with ``class``, ``selected`` and the PSC columns (``psc_flagged``).
    sed : str
        SED model the counts are computed with (default the 2003 study's).
    predict : bool
        Recompute the selected rows' fluxes with ``sed`` (True), or use the table's
        ``s*_jy`` as they are (False; only when they were made with that model).

    Returns
    -------
    dict
        ``selected_total``, ``selected_pscz``, ``pscz_rows`` (rows with a PSCz id),
        ``control`` (count, grade_60, grade_100), ``counts`` ({class: {channel: [N]}}).
    """
    from catalog.selection import stellar_controls

    sel = flagged["selected"].to_numpy(bool)
    cls = flagged["class"].astype(str).to_numpy()
    sub = flagged.loc[sel]
    if not len(sub):
        fluxes = {ch: np.zeros(0) for ch in CHANNELS}
    elif predict:
        pred = predict_paper_fluxes(sub, sed=sed)
        fluxes = {ch: pred[f"s{ch}_jy"].to_numpy(float) for ch in CHANNELS}
    else:
        fluxes = {ch: pd.to_numeric(sub[f"s{ch}_jy"]).to_numpy(float) for ch in CHANNELS}
    thr = _thresholds()
    counts: dict[str, dict[str, list[int]]] = {}
    for name in ("extragalactic", "galactic"):
        m = cls[sel] == name
        counts[name] = {
            ch: [int(np.sum(fluxes[ch][m] >= t - 1e-9)) for t in thr[ch]] for ch in CHANNELS
        }
    pscz = flagged["pscz_id"].astype(str).to_numpy() if "pscz_id" in flagged else cls
    return {
        "selected_total": int(sel.sum()),
        "selected_pscz": int(np.sum(sel & (cls == "extragalactic"))),
        "pscz_rows": int(np.sum((pscz != "") & (cls == "extragalactic"))),
        "control": stellar_controls(flagged),
        "counts": counts,
    }


def ks_statistic(sample, cdf) -> float:
    """Kolmogorov-Smirnov D of a sample against a CDF (a callable)."""
    x = np.sort(np.asarray(sample, dtype=float))
    n = x.size
    if n == 0:
        return math.nan
    f = np.asarray(cdf(x), dtype=float)
    i = np.arange(1, n + 1)
    return float(max(np.max(i / n - f), np.max(f - (i - 1) / n)))


def position_tests(flagged: pd.DataFrame) -> list[dict]:
    """KS tests of the selected galactic calibrators' ``l`` and ``|b|`` per population.

    Needs ``synth_pop`` (the synthetic sky's truth) and ``glon_deg, glat_deg``; returns
    one dict per population and coordinate: ``population, coord, n, ks_d, ks_crit_1pc``.
    """
    from catalog.synthetic import target_cdf

    if "synth_pop" not in flagged.columns:
        return []
    sel = flagged["selected"].to_numpy(bool) & (flagged["class"].astype(str) == "galactic")
    pop = flagged["synth_pop"].astype(str).to_numpy()
    out = []
    for name in GALACTIC_POPULATIONS:
        m = sel & (pop == name)
        lon = flagged.loc[m, "glon_deg"].to_numpy(float) % 360.0
        absb = np.abs(flagged.loc[m, "glat_deg"].to_numpy(float))
        for coord, x in (("l", lon), ("absb", absb)):
            n = int(x.size)
            d = ks_statistic(x, lambda v, c=coord, p=name: target_cdf(p, c, v))
            crit = KS_COEFF_1PC / math.sqrt(n) if n else math.nan
            out.append({"population": name, "coord": coord, "n": n, "ks_d": d, "ks_crit_1pc": crit})
    return out


def _row(target, source, published, value, tol_kind, scale=1.0):
    """One comparison; tolerances are scaled by ``scale`` (a reduced sky)."""
    expected = published * scale
    diff = value - expected
    if (
        tol_kind == "poisson"
        or (tol_kind == "cell" and expected < 20)
        or (tol_kind == "grade" and expected < 20)
    ):
        tol = 2.0 * math.sqrt(max(expected, 1.0))
        rule = "2 Poisson sigma"
    else:
        frac = {"total": 0.03, "grade": 0.05, "cell": 0.15}[tol_kind]
        tol = frac * expected
        rule = f"{frac:.0%}"
    return {
        "target": target,
        "source": source,
        "published": published,
        "expected": round(expected, 3),
        "value": value,
        "difference": round(diff, 3),
        "tolerance": round(tol, 3),
        "rule": rule,
        "ok": bool(abs(diff) <= tol),
    }


def calibration_summary(
    flagged: pd.DataFrame, *, sed: str = SED_MODEL, n_rows_full: int | None = None
) -> list[dict]:
    """Each calibration target, the value the sky gives, the difference and tolerance.

    Parameters
    ----------
    flagged : pandas.DataFrame
        Every row of a synthetic-sky build (``psc_flagged``).
    sed : str
        SED model of the counts (the published ones are the 2003 model's).
    n_rows_full : int, optional
        Rows of the full PSC (default the published 245,889): a reduced sky is compared
        with the targets scaled by ``len(flagged) / n_rows_full``.

    Returns
    -------
    list of dict
        ``target, source, published, expected (scaled), value, difference, tolerance,
        rule, ok``; the position rows carry the KS statistic as ``value`` and its 1 %
        critical value as ``tolerance``.
    """
    pub = load_published()
    full = int(n_rows_full or pub["catalogue"]["psc_rows"])
    scale = len(flagged) / full
    st = sky_statistics(flagged, sed=sed)
    study = "Harrison et al. 2003"
    rows = [
        _row("PSC rows", study, full, len(flagged), "total", scale),
        _row("PSCz galaxies", "Saunders et al. 2000", PSCZ_GALAXIES, st["pscz_rows"], "total", scale),
        _row("selected total", study, pub["catalogue"]["selected_total"], st["selected_total"],
             "total", scale),
        _row("selected PSCz galaxies", study, pub["catalogue"]["selected_pscz"],
             st["selected_pscz"], "total", scale),
    ]  # fmt: skip
    ctrl = pub["catalogue"]["stellar_control"]
    rows.append(
        _row("control stars", study, ctrl["n_stars"], st["control"]["count"], "grade", scale)
    )
    # "all 60 um grade A": a share of the sky's own control stars (an absolute count on
    # the 100 um grades' base failed whenever the sky had a few more stars than ~450)
    frac60 = float(ctrl["grade60_a_fraction"])
    row60 = _row("control 60 um grade A (share of the control stars)", study, frac60,
                 st["control"]["grade_60"]["A"], "grade", st["control"]["count"])  # fmt: skip
    rows.append(row60)
    for g, n in ctrl["grade100"].items():
        rows.append(_row(f"control 100 um grade {g}", study, n,
                         st["control"]["grade_100"].get(g, 0), "grade", scale))  # fmt: skip
    snrs = pub["meta"]["snr_levels"]
    for name in ("galactic", "extragalactic"):
        for ch in CHANNELS:
            for k, snr in enumerate(snrs):
                rows.append(
                    _row(f"N {name} {ch} GHz SNR {snr}", study, pub["counts"][name][ch][k],
                         st["counts"][name][ch][k], "cell", scale)
                )  # fmt: skip
    for t in position_tests(flagged):
        coord = "l" if t["coord"] == "l" else "|b|"
        rows.append(
            {
                "target": f"{t['population']} {coord} distribution (KS D, n={t['n']})",
                "source": "catalog/data/synthetic_galactic_positions.toml",
                "published": None,
                "expected": 0.0,
                "value": round(t["ks_d"], 4),
                "difference": round(t["ks_d"], 4),
                "tolerance": round(t["ks_crit_1pc"], 4),
                "rule": "KS 1 %",
                "ok": bool(t["ks_d"] <= t["ks_crit_1pc"]),
            }
        )
    return rows


def format_summary(rows: list[dict]) -> str:
    """The calibration summary as a plain-text table (one target a line)."""
    head = f"{'target':<44} {'target value':>12} {'sky':>9} {'diff':>9} {'tol':>8}  ok"
    lines = ["synthetic sky calibration (SED model of the 2003 study)", head]
    for r in rows:
        exp = "-" if r["published"] is None else f"{r['expected']:.1f}"
        lines.append(
            f"{r['target']:<44} {exp:>12} {r['value']:>9} {r['difference']:>9.4g} "
            f"{r['tolerance']:>8.4g}  {'yes' if r['ok'] else 'NO'}"
        )
    n_ok = sum(r["ok"] for r in rows)
    lines.append(f"{n_ok} of {len(rows)} targets within tolerance")
    return "\n".join(lines)
