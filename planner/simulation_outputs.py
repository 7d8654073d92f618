"""Output files of ``pointcal simulate --out DIR``: CSV tables, JSON and PNG plots."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

import numpy as np

from catalog.jsonutil import dumps_json

if TYPE_CHECKING:
    from planner.simulation import SimulationResult


# ----------------------------------------------------------------------------------------
# Output files (``pointcal simulate --out DIR``)
# ----------------------------------------------------------------------------------------
def result_tables(result: SimulationResult) -> dict[str, Any]:
    """The CSV tables of a result as pandas DataFrames.

    ``area`` (snr, rho: phase-averaged percent), ``area_by_phase`` (snr, rho, phase:
    percent, repointings used, sky-area weight), ``errors`` (snr, rho, phase: roll and
    cross-scan bias / rms / mean |error|, usable samples), ``errors_pooled`` (versus
    snr, rho or phase, pooled over the other two, area weighted), ``separation``
    (snr, rho, phase, repointings: usable percent of the centred pair of that separation).
    """
    import pandas as pd  # noqa: PLC0415

    st = result.settings
    S, RH, F = result.area_frac.shape
    si, ri, fi = np.meshgrid(np.arange(S), np.arange(RH), np.arange(F), indexing="ij")
    area = result.area_percent()
    s2, r2 = np.meshgrid(np.arange(S), np.arange(RH), indexing="ij")
    t_area = pd.DataFrame(
        {
            "snr": result.snr[s2.ravel()],
            "rho_deg": result.rho_deg[r2.ravel()],
            "area_percent": area.ravel(),
            "criterion": st.criterion,
            "search": st.search,
            "decision": st.decision,
        }
    )
    base = {
        "snr": result.snr[si.ravel()],
        "rho_deg": result.rho_deg[ri.ravel()],
        "phase_deg": result.phase_deg[fi.ravel()],
    }
    t_phase = pd.DataFrame(
        base
        | {
            "area_percent": 100.0 * result.area_frac.ravel(),
            "repointings_mean": result.repointings_mean.ravel(),
            "area_weight": result.phase_weight[fi.ravel()],
        }
    )
    t_err = pd.DataFrame(
        base
        | {
            "n_usable": result.n_usable.ravel().astype(int),
            "roll_bias_arcmin": result.roll_bias_arcmin.ravel(),
            "roll_rms_arcmin": result.roll_rms_arcmin.ravel(),
            "roll_mean_abs_arcmin": result.roll_mae_arcmin.ravel(),
            "cross_bias_arcsec": result.cross_bias_arcsec.ravel(),
            "cross_rms_arcsec": result.cross_rms_arcsec.ravel(),
            "cross_mean_abs_arcsec": result.cross_mae_arcsec.ravel(),
        }
    )
    rows = []
    for over, axis in (("snr", result.snr), ("rho", result.rho_deg), ("phase", result.phase_deg)):
        pe = result.pooled_errors(over)
        for i, val in enumerate(axis):
            rows.append(
                {
                    "over": over,
                    "value": float(val),
                    "roll_bias_arcmin": pe["roll_bias"][i],
                    "roll_rms_arcmin": pe["roll_rms"][i],
                    "roll_mean_abs_arcmin": pe["roll_mae"][i],
                    "cross_bias_arcsec": pe["cross_bias"][i],
                    "cross_rms_arcsec": pe["cross_rms"][i],
                    "cross_mean_abs_arcsec": pe["cross_mae"][i],
                }
            )
    t_pool = pd.DataFrame(rows)
    N = result.separations.size
    # contour data exist at the reported SNRs only
    s4, r4, f4, n4 = np.meshgrid(
        result.report_index(), np.arange(RH), np.arange(F), np.arange(N), indexing="ij"
    )
    t_sep = pd.DataFrame(
        {
            "snr": result.snr[s4.ravel()],
            "rho_deg": result.rho_deg[r4.ravel()],
            "phase_deg": result.phase_deg[f4.ravel()],
            "repointings": result.separations[n4.ravel()],
            "separation_arcmin": result.separations[n4.ravel()] * result.step_arcmin,
            "usable_percent": 100.0 * result.separation_area_frac[result.report_index()].ravel(),
        }
    )
    return {
        "area": t_area,
        "area_by_phase": t_phase,
        "errors": t_err,
        "errors_pooled": t_pool,
        "separation": t_sep,
    }


def write_outputs(result: SimulationResult, model, out_dir) -> dict[str, Any]:
    """Write usability.npz, CSV tables, settings.json, headline.json and PNG plots.

    Every file is written atomically.  Returns ``{name: Path}``.

    Examples
    --------
    >>> paths = write_outputs(res, UsabilityModel.from_result(res), "sim")  # doctest: +SKIP
    """
    from pathlib import Path  # noqa: PLC0415

    from catalog.atomic import atomic_path, atomic_write_text, ensure_writable_dir  # noqa: PLC0415

    out = Path(out_dir)
    ensure_writable_dir(out)
    paths: dict[str, Any] = {}
    paths["usability"] = model.save(out / "usability.npz")
    for name, table in result_tables(result).items():
        p = out / f"{name}.csv"
        with atomic_path(p) as tmp:
            table.to_csv(tmp, index=False, float_format="%.6g")
        paths[name] = p
    settings = result.settings.to_dict() | {
        "step_arcmin": result.step_arcmin,
        "settings_hash": result.settings_hash,
        "instrument": result.instrument_name,
        "instrument_hash": result.instrument_hash,
    }
    atomic_write_text(out / "settings.json", json.dumps(settings, indent=2) + "\n")
    paths["settings"] = out / "settings.json"

    atomic_write_text(out / "headline.json", dumps_json(result.headline()) + "\n")
    paths["headline"] = out / "headline.json"
    from catalog.provenance import version_info  # noqa: PLC0415

    prov = version_info() | {
        k: settings[k] for k in ("settings_hash", "instrument", "instrument_hash")
    }
    prov["code_version"] = result.code_version
    atomic_write_text(out / "provenance.json", dumps_json(prov) + "\n")
    paths["provenance"] = out / "provenance.json"
    paths.update(write_plots(result, out))
    return paths


def _tidy_error_axes(axs) -> None:
    """Ticks and legends of the three error panels (vs rho, vs phase: log y; vs SNR)."""
    from matplotlib.ticker import LogLocator, NullFormatter, ScalarFormatter  # noqa: PLC0415

    for k, a in enumerate(axs):
        if k < 2:  # log axes: ticks at 1-2-5 so that a short range still has labels
            a.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        for axis in (a.xaxis, a.yaxis) if k == 2 else (a.yaxis,):
            axis.set_major_formatter(ScalarFormatter())
            axis.set_minor_formatter(NullFormatter())
        a.legend(fontsize=7)


def write_plots(result: SimulationResult, out_dir, prefix: str = "sim_") -> dict[str, Any]:
    """PNG plots: area vs roll (per SNR), area vs phase, repointings vs phase, mean roll
    error vs roll / phase / SNR, cross-scan error, and the (phase, spin-axis separation)
    contour map of the usable fraction.  Returns ``{name: Path}``."""
    from pathlib import Path  # noqa: PLC0415

    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    from catalog.atomic import atomic_path  # noqa: PLC0415

    out = Path(out_dir)
    st = result.settings
    tag = f"criterion={st.criterion}, search={st.search}, decision={st.decision}, s12={st.s12}"
    paths = {}

    def save(fig, name):
        p = out / f"{prefix}{name}.png"
        with atomic_path(p) as tmp:
            fig.savefig(tmp, dpi=80, format="png")
        plt.close(fig)
        paths[name] = p

    rep = result.report_index()  # per-SNR curves: the reported SNRs only
    area = result.area_percent()
    fig, ax = plt.subplots(figsize=(6, 4), layout="constrained")
    for i in rep:
        s = result.snr[i]
        ax.plot(result.rho_deg, area[i], marker="o", ms=3, label=f"SNR {s:g}")
    ax.set(xlabel="roll angle rho (deg)", ylabel="area available (%)", ylim=(-2, 102))
    ax.set_title(tag, fontsize=8)
    ax.legend(fontsize=8)
    save(fig, "area_vs_rho")

    j0 = int(np.argmin(np.abs(result.rho_deg)))
    j2 = int(np.argmin(np.abs(result.rho_deg + 2.0)))  # a negative roll, where area varies
    fig, axs = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
    for c, i in enumerate(rep):
        s = result.snr[i]
        for j, ls in ((j0, "-"), (j2, "--")) if j2 != j0 else ((j0, "-"),):
            lab = f"SNR {s:g}, rho {result.rho_deg[j]:g}"
            axs[0].plot(
                result.phase_deg, 100 * result.area_frac[i, j], ls=ls, color=f"C{c}", label=lab
            )
            axs[1].plot(
                result.phase_deg, result.repointings_mean[i, j], ls=ls, color=f"C{c}", label=lab
            )
    axs[0].set(xlabel="phase (deg)", ylabel="area available (%)", ylim=(-2, 102))
    axs[1].set(xlabel="phase (deg)", ylabel="repointings used (mean)")
    for a in axs:
        a.set_title(tag, fontsize=7)
        a.legend(fontsize=6)
    save(fig, "area_repointings_vs_phase")

    fig, axs = plt.subplots(1, 3, figsize=(13, 4.2), layout="constrained")
    w = result.phase_weight[None, None, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        mae_sr = (result.sums["roll_abs"] * w).sum(2) / (result.sums["n"] * w).sum(2)
        mae_sf = result.sums["roll_abs"].sum(1) / result.sums["n"].sum(1)
    for i in rep:
        s = result.snr[i]
        axs[0].plot(result.rho_deg, mae_sr[i], marker="o", ms=3, label=f"SNR {s:g}")
        axs[1].plot(result.phase_deg, mae_sf[i], label=f"SNR {s:g}")
    pe = result.pooled_errors("snr")
    axs[2].plot(result.snr, pe["roll_mae"], marker="o", label="mean |error|")
    axs[2].plot(result.snr, pe["roll_bias"], marker="s", label="bias")
    axs[2].set_xscale("log")
    axs[2].set_xticks(result.snr[rep])
    axs[0].set(xlabel="rho (deg)", ylabel="mean |roll error| (arcmin)", yscale="log")
    axs[0].set_title("pooled over phase (area weighted)", fontsize=8)
    axs[1].set(xlabel="phase (deg)", ylabel="mean |roll error| (arcmin)", yscale="log")
    axs[1].set_title("pooled over rho", fontsize=8)
    axs[2].set(xlabel="SNR", ylabel="roll error (arcmin)")
    axs[2].set_title("pooled over rho and phase (area weighted)", fontsize=8)
    for a in axs:
        a.axhline(
            st.requirement_arcmin,
            color="k",
            lw=0.8,
            ls="--",
            label=f"requirement {st.requirement_arcmin:g}'",
        )
    _tidy_error_axes(axs)
    fig.suptitle(tag, fontsize=8)
    save(fig, "roll_error")

    # cross-scan position error of C_1: versus rho (per SNR), phase (per SNR) and SNR
    fig, axs = plt.subplots(1, 3, figsize=(13, 4.2), layout="constrained")
    with np.errstate(invalid="ignore", divide="ignore"):
        cm_sr = (result.sums["cross_abs"] * w).sum(2) / (result.sums["n"] * w).sum(2)
        cm_sf = result.sums["cross_abs"].sum(1) / result.sums["n"].sum(1)
    for i in rep:
        s = result.snr[i]
        axs[0].plot(result.rho_deg, cm_sr[i], marker="o", ms=3, label=f"SNR {s:g}")
        axs[1].plot(result.phase_deg, cm_sf[i], label=f"SNR {s:g}")
    axs[2].plot(result.snr, pe["cross_mae"], marker="o", label="mean |error|")
    axs[2].plot(result.snr, pe["cross_bias"], marker="s", label="bias")
    axs[2].set_xscale("log")
    axs[2].set_xticks(result.snr[rep])
    axs[0].set(xlabel="rho (deg)", ylabel="mean |error of C_1| (arcsec)", yscale="log")
    axs[0].set_title("pooled over phase (area weighted)", fontsize=8)
    axs[1].set(xlabel="phase (deg)", ylabel="mean |error of C_1| (arcsec)", yscale="log")
    axs[1].set_title("pooled over rho", fontsize=8)
    axs[2].set(xlabel="SNR", ylabel="error of C_1 (arcsec)")
    axs[2].set_title("pooled over rho and phase (area weighted)", fontsize=8)
    _tidy_error_axes(axs)
    fig.suptitle(tag, fontsize=8)
    save(fig, "cross_scan_error")

    # a contour map needs two separations and two phase bins (--max-repointings 1, or
    # one 90 deg phase bin, has a line of cells: separation.csv holds them)
    if result.separations.size >= 2 and result.phase_deg.size >= 2:
        ns = rep.size
        fig, axs = plt.subplots(
            1, ns, figsize=(3.2 * ns + 1, 3.8), squeeze=False, sharey=True, layout="constrained"
        )
        sep = result.separations * result.step_arcmin
        for c, i in enumerate(rep):
            a = axs[0, c]
            cs = a.contourf(
                result.phase_deg,
                sep,
                100 * result.separation_area_frac[i, j0].T,
                levels=[0, 10, 25, 50, 75, 90, 99, 100.001],
                cmap="viridis",
            )
            a.set(
                xlabel="phase (deg)",
                xticks=[0, 30, 60, 90],
                title=f"SNR {result.snr[i]:g}, rho {result.rho_deg[j0]:g}",
            )
            if c == 0:  # (the first panel: the y axis is shared)
                a.set_ylabel("spin-axis separation (arcmin)")
        fig.colorbar(cs, ax=axs[0, -1], label="usable (%)")
        fig.suptitle(f"centred pair of each separation; {tag}", fontsize=8)
        save(fig, "contour")
    return paths
