"""Monte Carlo of the two-ring method (docs/science.md §3-4): where, and how well, it works.

The simulated data are the peak transit amplitudes of a channel's detectors (four at
857 GHz) in the scans that pass either side of a point source.  Five parameters vary:

1. the source's cross-scan position across the gap between two successive scans
   (``n_positions`` points, uniform in the gap between the tracks of the row's centre,
   ``gap_origin="row"``, or of the first aligned pair, ``"pair"``);
2. its phase ``psi`` (bins of ``phase_bin_deg`` over 0-90 deg, bin centres);
3. its SNR (peak amplitude / binned-ring noise);
4. the number of repointings between the two scans used (up to ``max_repointings``);
5. the focal-plane roll angle ``rho``;

with ``realisations`` seeded noise realisations per combination.

Geometry (exact, docs/science.md §2.3): spin axes ``z_k`` step by ``step_arcmin`` along a
great circle (the ecliptic); the source is placed at phase ``psi`` measured from that plane and its
cross-scan position in scan ``k`` is ``C_k = omega_k - alpha`` with
``cos omega_k = p . z_k``.  Scans ``k >= 1`` pass with the source *below* the row
(estimator's scan 1), scans ``k <= 0`` with the source *above* (scan 2); a pair ``(m, n)``
uses scan ``1 + m`` and scan ``-n``: ``m + n + 1`` repointings apart.

Errors: each spin axis is displaced by a 2-D Gaussian of ``spin_axis_err_arcsec`` per axis,
and the source's phase by a Gaussian of ``phase_err_arcmin``; both enter the estimate only
through the estimator's ``S12`` (computed from the perturbed geometry, ``s12="exact"``, or
with the original study's formula, ``s12="paper"``).  Amplitude noise is Gaussian with
sigma = 1/SNR of the peak amplitude.

Common random numbers: the same standard-normal draws are used for every SNR and roll
angle (scaled by 1/SNR); each cell is an unbiased estimate and differences between cells
are much less noisy (e.g. the area available is exactly non-decreasing with SNR under the
``any`` search with truth decisions).

Usable pairs (docs/science.md §3):

- ``criterion="paper"``: (i) every detector >= ``detect_sigma`` sigma in both scans, and
  (ii) the source above all detectors in scan 2 and below all in scan 1, judged from the
  truth (``decision="truth"``) or from the observed amplitude ratios
  (``decision="amplitudes"``: ``x_1j = (S12 - d_j)/2 > 0`` and ``x_2j = (S12 + d_j)/2 > 0``
  with ``d_j = 2 sigma_j^2 ln(A_1j/A_2j) / S12``; no knowledge of ``rho``).
  Searches: ``any`` (start with the bracketing pair; while (i) holds and (ii) fails, move
  the failing side(s) one scan outward), ``symmetric`` (move both sides), ``fixed`` (one
  separation ``N`` per phase bin for every position, the centred pair of that separation;
  the ``N`` giving the largest usable area is taken).
- ``criterion="signed"``: only (i); each side's candidates are its scans from the
  bracketing one outward up to the first that fails (i), pairs within ``max_repointings``
  (``any``: all; ``symmetric``: ``m == n``; ``fixed``: the centred pair of the best ``N``);
  take the one minimising the predicted variance of the roll estimate,
  ``sum_j sigma_j^4 (1/A_1j^2 + 1/A_2j^2) / S12^2`` (amplitudes observed with
  ``decision="amplitudes"``, noise-free model amplitudes with ``decision="truth"``).

Each criterion implies a reading of the steps the 2003 text leaves open (search, gap
origin, area weighting: ``CRITERION_DEFAULTS``); for ``paper`` the one that reproduces
the study's area table on its focal plane (docs/simulation.md).

Area weighting: within a phase bin the positions are uniform across the gap, so the area
fraction is the plain mean over positions and realisations.  Phase-averaged figures weight
each bin (``SimulationResult.area_weights``) by the real sky area between the two scans in
it (``"gap"``: proportional to the gap width ``omega_0 - omega_1``, ``= step |cos psi|`` to
first order), equally (``"bins"``), or by that area over a band one step wide
(``"strip"``).  Pooled error statistics always use the real area.

The scan-pair searches are in :mod:`planner.pair_search`, the settings in
:mod:`planner.simulation_settings`, the output files in :mod:`planner.simulation_outputs`.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from catalog.errors import InputError
from catalog.provenance import pointcal_version
from planner.pair_search import SearchContext, all_rows, cross_scan, estimate_pairs, select_pairs
from planner.simulation_settings import (  # the settings' public names, re-exported
    ARCMIN,
    ARCSEC,
    AREA_WEIGHTINGS,
    CRITERIA,
    CRITERION_DEFAULTS,
    DECISIONS,
    DEFAULT_GAP_EXT_RATIOS,
    DEFAULT_REPORT_SNR,
    DEFAULT_REQUIREMENT_AXIS,
    FWHM_TO_SIGMA,
    GAP_ORIGINS,
    S12_MODES,
    SEARCHES,
    SNR_BRIGHT_NODES_PER_OCTAVE,
    SNR_DENSE_TOP,
    SNR_NODES_PER_OCTAVE,
    SNR_TOP,
    SimulationSettings,
    default_snr_grid,
)

#: Raised with any change to the simulation that changes its results for the same settings
#: (a fix, another estimator or random stream): the usability cache then rebuilds the
#: models simulated by the code before, which an unchanged settings hash cannot tell apart.
SIMULATION_VERSION = 1


def code_version() -> str:
    """The code a simulation's results depend on: pointcal's version and ``SIMULATION_VERSION``.

    Examples
    --------
    >>> code_version().endswith(f"simulation {SIMULATION_VERSION}")
    True
    """
    return f"pointcal {pointcal_version()}, simulation {SIMULATION_VERSION}"


def is_current(made, instrument, settings) -> bool:
    """Whether ``made`` (a usability model, a reproduction summary: anything with
    ``settings_hash``, ``instrument_hash`` and ``code_version``) was simulated with
    ``settings`` for ``instrument`` by this code: what a cache may hand out."""
    return (
        made.settings_hash == settings.hash(instrument)
        and made.instrument_hash == instrument.hash()
        and made.code_version == code_version()
    )


@dataclass
class SimulationResult:
    """Outputs of :func:`run_simulation` (axes first, then per-cell arrays).

    Arrays indexed ``[snr, rho, phase]`` unless stated; errors in arcmin (roll) and
    arcsec (cross-scan), ``nan`` where no realisation is usable.
    """

    settings: SimulationSettings
    instrument_name: str
    instrument_hash: str
    settings_hash: str
    step_arcmin: float
    snr: np.ndarray
    rho_deg: np.ndarray
    phase_deg: np.ndarray
    requirement_axis_arcmin: np.ndarray
    separations: np.ndarray  #: 1..max_repointings
    phase_weight: np.ndarray  #: (phase,) real sky area between the scans, normalised
    area_frac: np.ndarray  #: usable fraction (0-1)
    p_use: np.ndarray  #: (snr, phase, rho, requirement) usable AND |roll err| <= q
    n_usable: np.ndarray
    repointings_mean: np.ndarray
    roll_bias_arcmin: np.ndarray
    roll_rms_arcmin: np.ndarray
    roll_mae_arcmin: np.ndarray
    cross_bias_arcsec: np.ndarray
    cross_rms_arcsec: np.ndarray
    cross_mae_arcsec: np.ndarray
    separation_area_frac: np.ndarray  #: (snr, rho, phase, separation), centred pair of N
    sums: dict[str, np.ndarray]  #: raw per-cell sums for pooled statistics
    #: wide-gap extension: gap/step ratios (G,), P_use (snr, G, rho, requirement) and the
    #: usable fraction (snr, rho, G); empty when ``gap_ext_ratios`` is ``()``
    gap_ext_ratio: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: (phase,) cross-scan gap between the two successive scans (arcmin), exact geometry
    gap_arcmin: np.ndarray | None = None
    p_use_ext: np.ndarray | None = None
    area_frac_ext: np.ndarray | None = None
    #: the code that simulated it (:func:`code_version`): a cached model of other code is
    #: rebuilt
    code_version: str = ""

    # -- pooled summaries --------------------------------------------------------------
    def area_weights(self, weighting: str | None = None) -> np.ndarray:
        """Weights (phase,) combining the phase bins into one area figure.

        ``"gap"``: the real sky area between the two scans in each bin (sum 1);
        ``"bins"``: every bin alike (sum 1); ``"strip"``: the bin's real area over the
        area it would have if the scans stayed one spin-axis step apart (sum < 1: the
        area is then a fraction of a band one step wide, not of the area between the
        scans).  Default: ``settings.area_weighting``.
        """
        kind = self.settings.area_weighting if weighting is None else weighting
        if kind not in AREA_WEIGHTINGS:
            raise InputError(
                f"area_weighting: expected one of {', '.join(AREA_WEIGHTINGS)}, got {kind!r}"
            )
        F = self.phase_deg.size
        if kind == "gap":
            return self.phase_weight
        if kind == "bins":
            return np.full(F, 1.0 / F)
        gap = self.gap_arcmin if self.gap_arcmin is not None else self.phase_weight * F
        return np.asarray(gap, float) / (self.step_arcmin * F)

    def area_percent(self, weighting: str | None = None) -> np.ndarray:
        """Phase-averaged percent area available, ``[snr, rho]`` (see :meth:`area_weights`)."""
        return 100.0 * np.einsum("srf,f->sr", self.area_frac, self.area_weights(weighting))

    def pooled_errors(self, over: str) -> dict[str, np.ndarray]:
        """Roll / cross-scan error statistics pooled over the axes other than ``over``.

        ``over`` is "snr", "rho" or "phase"; samples are weighted by the sky area of
        their phase bin.  Returns bias, rms and mean-absolute arrays along that axis and,
        for ``over="snr"``/``"rho"``, also ``[snr, rho]`` tables (key suffix ``_grid``).
        """
        w = self.phase_weight[None, None, :]
        s = {k: v * w for k, v in self.sums.items()}
        axes = {"snr": (1, 2), "rho": (0, 2), "phase": (0, 1)}[over]
        out = {}
        n = s["n"].sum(axis=axes)
        with np.errstate(invalid="ignore", divide="ignore"):
            for q in ("roll", "cross"):
                out[f"{q}_bias"] = s[f"{q}_sum"].sum(axis=axes) / n
                out[f"{q}_rms"] = np.sqrt(s[f"{q}_sq"].sum(axis=axes) / n)
                out[f"{q}_mae"] = s[f"{q}_abs"].sum(axis=axes) / n
            ng = s["n"].sum(axis=2)
            for q in ("roll", "cross"):
                out[f"{q}_bias_grid"] = s[f"{q}_sum"].sum(axis=2) / ng
                out[f"{q}_rms_grid"] = np.sqrt(s[f"{q}_sq"].sum(axis=2) / ng)
                out[f"{q}_mae_grid"] = s[f"{q}_abs"].sum(axis=2) / ng
        return out

    def report_index(self) -> np.ndarray:
        """Indices of the SNR nodes the headline and the per-SNR plots report."""
        return np.flatnonzero(self.settings.report_mask())

    def headline(self) -> dict[str, Any]:
        """The headline JSON: area available and roll error (mean |error|, bias, rms) by
        reported SNR and roll, the detection-edge bias, and every setting.

        ``area_percent`` rows carry the reading used (criterion, search, decision, gap
        origin, area weighting).
        """
        st = self.settings
        area = self.area_percent()
        pooled = self.pooled_errors("rho")
        rows_a, rows_e = [], []
        for i in self.report_index():
            snr = self.snr[i]
            for j, rho in enumerate(self.rho_deg):
                rows_a.append(
                    {
                        "snr": float(snr),
                        "rho_deg": float(rho),
                        "percent": float(area[i, j]),
                        "criterion": st.criterion,
                        "decision": st.decision,
                        "search": st.search,
                        "gap_origin": st.gap_origin,
                        "area_weighting": st.area_weighting,
                    }
                )
                rows_e.append(
                    {
                        "snr": float(snr),
                        "rho_deg": float(rho),
                        "mean": _f(pooled["roll_mae_grid"][i, j]),
                        "bias": _f(pooled["roll_bias_grid"][i, j]),
                        "rms": _f(pooled["roll_rms_grid"][i, j]),
                    }
                )
        return {
            "area_percent": rows_a,
            "roll_error_arcmin": rows_e,
            "edge_bias": self.edge_bias(),
            "instrument": self.instrument_name,
            "instrument_hash": self.instrument_hash,
            "settings_hash": self.settings_hash,
            "code_version": self.code_version,
            "settings": st.to_dict() | {"step_arcmin": self.step_arcmin},
        }

    def p_use_percent(self, requirement_arcmin: float | None = None) -> np.ndarray:
        """Phase-averaged percent usable AND within the requirement, [snr, rho].

        Weighted as :meth:`area_percent` (so it never exceeds the area available), and
        interpolated linearly on the requirement axis.

        Raises
        ------
        InputError
            A requirement outside the requirement axis.
        """
        q = self.settings.requirement_arcmin if requirement_arcmin is None else requirement_arcmin
        ax = np.asarray(self.requirement_axis_arcmin, float)
        q = float(q)
        if not ax[0] - 1e-9 <= q <= ax[-1] + 1e-9:
            raise InputError(
                f"requirement_arcmin: {q:g}' is outside the simulated requirement axis "
                f"({ax[0]:g} to {ax[-1]:g}'); expected a requirement within it"
            )
        i = int(np.clip(np.searchsorted(ax, q) - 1, 0, max(ax.size - 2, 0)))
        if ax.size == 1:
            p = self.p_use[..., 0]
        else:
            t = float(np.clip((q - ax[i]) / (ax[i + 1] - ax[i]), 0.0, 1.0))
            p = (1.0 - t) * self.p_use[..., i] + t * self.p_use[..., i + 1]
        return 100.0 * np.einsum("sfr,f->sr", p, self.area_weights())

    def summary(self, levels=(50.0, 90.0)) -> dict[str, Any]:
        """Headline numbers for comparing criteria / searches / decisions (docs).

        Per SNR: the roll range where the phase-averaged area available (and P_use) is at
        least each of ``levels`` percent, the area at the roll nearest 0; pooled roll error
        bias / rms / mean |error| (area weighted), and the detection-edge bias.
        """
        area = self.area_percent()
        puse = self.p_use_percent()
        pe = self.pooled_errors("snr")

        def rng(row, lev):
            ok = self.rho_deg[row >= lev]
            return [float(ok.min()), float(ok.max())] if ok.size else None

        j0 = int(np.argmin(np.abs(self.rho_deg)))
        per_snr = []
        for i, snr in enumerate(self.snr):
            per_snr.append(
                {
                    "snr": float(snr),
                    "area_percent_rho0": float(area[i, j0]),
                    "area_percent_mean": float(area[i].mean()),
                    "p_use_percent_mean": float(puse[i].mean()),
                    **{f"rho_range_area{lev:g}": rng(area[i], lev) for lev in levels},
                    **{f"rho_range_p_use{lev:g}": rng(puse[i], lev) for lev in levels},
                    "roll_bias_arcmin": _f(pe["roll_bias"][i]),
                    "roll_rms_arcmin": _f(pe["roll_rms"][i]),
                    "roll_mean_abs_arcmin": _f(pe["roll_mae"][i]),
                    "cross_bias_arcsec": _f(pe["cross_bias"][i]),
                    "cross_mean_abs_arcsec": _f(pe["cross_mae"][i]),
                }
            )
        st = self.settings
        return {
            "criterion": st.criterion,
            "search": st.search,
            "decision": st.decision,
            "s12": st.s12,
            "requirement_arcmin": st.requirement_arcmin,
            "area_percent_mean": float(area.mean()),
            "p_use_percent_mean": float(puse.mean()),
            "per_snr": per_snr,
            "edge_bias": self.edge_bias(),
        }

    def edge_bias(self, edge_frac: float = 0.5) -> dict[str, Any]:
        """Detection-edge bias of the roll estimate, reported rather than hidden.

        Cells whose usable fraction is positive but below ``edge_frac`` of their phase
        bin are "edge" cells (the source is near the detection limit in some scan); the
        roll-error bias pooled over those and over the rest is returned, and the largest
        |bias| of any cell with at least 20 usable samples.
        """
        s = self.sums
        edge = (self.area_frac > 0) & (self.area_frac < edge_frac)
        core = self.area_frac >= edge_frac

        def pooled(mask):
            n = s["n"][mask].sum()
            if n == 0:
                return None, 0
            return float(s["roll_sum"][mask].sum() / n), int(n)

        be, ne = pooled(edge)
        bc, nc = pooled(core)
        good = s["n"] >= 20
        worst = None
        if np.any(good):
            b = np.where(good, self.roll_bias_arcmin, 0.0)
            idx = np.unravel_index(np.argmax(np.abs(b)), b.shape)
            worst = {
                "bias_arcmin": float(b[idx]),
                "snr": float(self.snr[idx[0]]),
                "rho_deg": float(self.rho_deg[idx[1]]),
                "phase_deg": float(self.phase_deg[idx[2]]),
                "area_frac": float(self.area_frac[idx]),
            }
        return {
            "edge_frac": edge_frac,
            "edge_cells_bias_arcmin": be,
            "edge_cells_samples": ne,
            "core_cells_bias_arcmin": bc,
            "core_cells_samples": nc,
            "worst_cell": worst,
        }


def _f(x) -> float | None:
    x = float(x)
    return None if not np.isfinite(x) else x


# ----------------------------------------------------------------------------------------
# Instrument access (only documented attributes of planner.instrument.Instrument)
# ----------------------------------------------------------------------------------------
def _instrument_arrays(instrument):
    dets = instrument.detectors
    u = np.array([d.u_arcmin for d in dets]) * ARCMIN
    v = np.array([d.v_arcmin for d in dets]) * ARCMIN
    sigma = np.array([d.fwhm_arcmin for d in dets]) * ARCMIN * FWHM_TO_SIGMA
    pairs = tuple(tuple(int(i) for i in p) for p in instrument.pairs)
    if len(pairs) < 1:
        raise InputError(f"instrument {instrument.name}: needs at least one aligned pair")
    if hasattr(instrument, "pair_offsets_rad"):
        du, dv = instrument.pair_offsets_rad()
    else:  # pragma: no cover - the real Instrument has it
        du = np.mean([u[b] - u[a] for a, b in pairs])
        dv = np.mean([v[b] - v[a] for a, b in pairs])
    return u, v, sigma, pairs, float(du), float(dv)


_cross_scan = cross_scan


# ----------------------------------------------------------------------------------------
# The Monte Carlo
# ----------------------------------------------------------------------------------------
class _Geometry:
    """Exact ring geometry of one roll angle: spin axes, source directions, true C_k."""

    def __init__(self, settings, alpha, step, ybar, phase_deg):
        m = settings.max_repointings
        self.M = m
        k = np.arange(-(m - 1), m + 1)  # scan indices; index M + m is scan 1+m, M-1-n is -n
        self.k = k
        ang = k * step
        self.z = np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], -1)  # (K,3)
        self.et = np.stack([-np.sin(ang), np.cos(ang), np.zeros_like(ang)], -1)
        psi = np.deg2rad(phase_deg)
        t = (np.arange(settings.n_positions) + 0.5) / settings.n_positions
        # source between the row-centre tracks of scans 0 and 1 (first-order gap)
        self.omega0 = alpha + ybar + t[:, None] * step * np.cos(psi)[None, :]  # (P,F)
        self.psi = psi
        self.p = _source_dir(self.omega0, psi)  # (P,F,3)
        cosw = np.einsum("pfi,ki->pfk", self.p, self.z)
        self.omega = np.arccos(np.clip(cosw, -1.0, 1.0))  # (P,F,K)
        self.c = self.omega - alpha
        gap = self.omega[:, :, m - 1] - self.omega[:, :, m]  # scan 0 minus scan 1
        self.gap = gap.mean(axis=0)  # (F,)


def _source_dir(omega0, psi):
    """Unit vector at angle omega0 from z0 = x, at phase psi from the x-y plane."""
    so = np.sin(omega0)
    return np.stack([np.cos(omega0) * np.ones_like(psi), so * np.cos(psi), so * np.sin(psi)], -1)


def signals_to_the_main_thread() -> None:
    """Block SIGINT and SIGTERM in the calling (worker) thread.

    The kernel hands a signal sent to the process to any thread that does not block it.
    When a worker thread took a Ctrl-C, the main thread, waiting for the rolls, was
    neither woken nor told (the interpreter notes the signal, but only the main thread can
    run its handler, and it slept on a lock): the run went on to its end, minutes later.
    A thread pool's ``initializer``: with the workers blocking them, the signals reach
    the main thread, which raises ``KeyboardInterrupt`` at once.
    """
    import signal  # noqa: PLC0415

    if hasattr(signal, "pthread_sigmask"):  # (POSIX)
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})


def run_simulation(
    instrument,
    settings: SimulationSettings | None = None,
    progress: Callable[[int, int], None] | None = None,
    workers: int | None = None,
) -> SimulationResult:
    """Run the two-ring Monte Carlo (docs/science.md §4) for one instrument.

    Parameters
    ----------
    instrument : planner.instrument.Instrument
        Focal plane (detector offsets and beams, aligned pairs, boresight, nominal step).
    settings : SimulationSettings, optional
        Grid and options; default: the documented default grid.
    progress : callable, optional
        Called as ``progress(done, total)`` after each (SNR, roll) cell (from worker
        threads when ``workers > 1``, one call at a time).
    workers : int, optional
        Threads over the roll angles (default: up to 2, the cores numpy's array work can
        use in parallel).  The result does not depend on it: every roll draws on the same
        seeded random numbers and writes only its own slices.

    Returns
    -------
    SimulationResult

    Examples
    --------
    >>> from planner.instrument import Instrument  # doctest: +SKIP
    >>> res = run_simulation(Instrument.load("planck-hfi-857"),
    ...                      SimulationSettings(snr=(100,), rho_deg=(0,), realisations=10))  # doctest: +SKIP
    >>> res.area_percent().shape  # doctest: +SKIP
    (1, 1)
    """
    st = settings or SimulationSettings()
    st.validate()
    step_arcmin = st.resolved_step_arcmin(instrument)
    ratios = np.asarray(st.gap_ext_ratios, float)
    n_main = len(st.snr) * len(st.rho_deg)
    total = n_main * (2 if ratios.size else 1)

    def prog(offset):
        if progress is None:
            return None
        return lambda done, _total: progress(offset + done, total)

    n_workers = min(2, os.cpu_count() or 1) if workers is None else int(workers)
    if n_workers < 1:
        raise InputError(f"workers: expected an integer >= 1, got {workers}")
    res = _run_core(instrument, st, st.phase_deg, step_arcmin, prog(0), n_workers)
    if ratios.size:
        # Wide gaps: one run whose step is the widest gap; phase psi_g has the gap
        # g x step there (step_ext |cos psi_g| = g x step).
        rmax = float(ratios.max())
        phases = np.degrees(np.arccos(np.clip(ratios / rmax, -1.0, 1.0)))
        ext = _run_core(instrument, st, phases, rmax * step_arcmin, prog(n_main), n_workers)
        res.gap_ext_ratio = ratios
        res.p_use_ext = ext.p_use
        res.area_frac_ext = ext.area_frac
    return res


def _run_core(instrument, st, phases, step_arcmin, progress, workers=1) -> SimulationResult:
    """The Monte Carlo on the phase-bin centres ``phases`` (deg) with spin-axis step
    ``step_arcmin`` (the nominal grid, or the wide-gap extension)."""
    u, v, sigma, pairs, du, dv = _instrument_arrays(instrument)
    alpha = np.deg2rad(float(instrument.boresight_deg))
    phases = np.asarray(phases, float)
    step = step_arcmin * ARCMIN
    from planner import geometry as geo  # noqa: PLC0415
    from planner import two_ring as tr  # noqa: PLC0415

    snrs = np.asarray(st.snr, float)
    rhos = np.asarray(st.rho_deg, float)
    qaxis = np.asarray(st.requirement_axis_arcmin, float)
    R, P, F, M, J = st.realisations, st.n_positions, phases.size, st.max_repointings, u.size
    K = 2 * M
    S, RH, Q = snrs.size, rhos.size, qaxis.size

    # Common random numbers for every (SNR, rho): amplitude noise, spin-axis and phase errors.
    # Samples b = (phase, realisation, position) are flattened (phase slowest, so a phase
    # bin is one contiguous block), b fastest in memory so that gathers "scan k of sample
    # b" touch contiguous slabs (the hot path of every search).
    B, PF = R * P * F, P * F
    rng = np.random.default_rng(st.seed)
    z_noise = rng.standard_normal((K, J, B), dtype=np.float32)
    e_sa = rng.standard_normal((R, K, 2)) * (st.spin_axis_err_arcsec * ARCSEC)
    d_psi = rng.standard_normal(B) * (st.phase_err_arcmin * ARCMIN)

    shape_c = (S, RH, F)
    area = np.zeros(shape_c)
    n_use = np.zeros(shape_c)
    rep_sum = np.zeros(shape_c)
    sums = {
        k: np.zeros(shape_c)
        for k in ("n", "roll_sum", "roll_sq", "roll_abs", "cross_sum", "cross_sq", "cross_abs")
    }
    p_use = np.zeros((S, F, RH, Q))
    sep_area = np.full((S, RH, F, M), np.nan)
    report = st.report_mask()
    total = S * RH
    b_all = np.arange(B)
    f_of_b = b_all // (R * P)
    r_of_b = (b_all // P) % R
    p_of_b = b_all % P
    pf_of_b = p_of_b * F + f_of_b  # index into (P, F) arrays
    psi_est = np.deg2rad(phases)[f_of_b] + d_psi
    gaps = [None] * RH
    lock = threading.Lock()
    counter = [0]
    stop = threading.Event()

    def one_roll(ir):
        """Every SNR at roll ``rhos[ir]``; writes only the ``ir`` slices of the outputs
        (so rolls can run in parallel threads: numpy releases the GIL in the array work)."""
        rho = np.deg2rad(rhos[ir])
        y = _cross_scan(u, v, rho)  # (J,)
        # the reference track the positions are uniform between: the row's centre, or the
        # track of the first aligned pair (its two detectors share a track at rho = 0)
        ref = float(y.mean()) if st.gap_origin == "row" else float(y[list(pairs[0])].mean())
        g = _Geometry(st, alpha, step, ref, phases)
        gaps[ir] = g.gap
        # noise-free amplitudes (K, J, P*F) and criterion (ii) from the truth (K, P*F)
        c_kq = g.c.reshape(PF, K).T
        truth = np.exp(
            -((c_kq[:, None, :] - y[None, :, None]) ** 2) / (2.0 * sigma**2)[None, :, None]
        )
        truth = truth.astype(np.float32)
        below = np.all(c_kq[:, None, :] < y[None, :, None], axis=1)  # below every detector
        above = np.all(c_kq[:, None, :] > y[None, :, None], axis=1)
        # estimated geometry: perturbed spin axes (R,K,3), source at the perturbed phase
        z_est = g.z[None] + e_sa[..., 0:1] * g.et[None] + e_sa[..., 1:2] * np.array([0, 0, 1.0])
        z_est /= np.linalg.norm(z_est, axis=-1, keepdims=True)
        ctx = SearchContext(
            st=st, g=g, y=y, u=u, v=v, sigma=sigma, pairs=pairs, du=du, dv=dv, alpha=alpha,
            rho=rho, truth=truth, below=below, above=above, c_kq=c_kq, tr=tr, geo=geo,
            R=R, P=P, F=F, M=M, K=K, J=J, B=B, PF=PF, pf=pf_of_b, f_of_b=f_of_b, p_of_b=p_of_b,
            psi_est=psi_est,
        )  # fmt: skip
        if st.s12 == "exact":
            # omega of the phase-perturbed source from every perturbed spin axis, (K,B);
            # S12 = omega_2 - omega_1 as geometry.s12_exact_rad (arccos is exact enough at
            # omega ~ 85 deg: error ~1e-16 rad)
            p_est = _source_dir(g.omega0.reshape(PF)[pf_of_b], psi_est).reshape(F, R, P, 3)
            dots = np.einsum("frpi,rki->kfrp", p_est, z_est).reshape(K, B)
            ctx.omega_est = np.arccos(np.clip(dots, -1.0, 1.0))
        else:
            zz = np.einsum("rki,rli->rkl", z_est, z_est)
            ctx.phi_flat = np.arccos(np.clip(zz, -1.0, 1.0)).reshape(-1)
            ctx.rkk = r_of_b * K * K
        truth_exp = np.empty((K, J, B), np.float32)  # per roll: threads do not share them
        obs_full = np.empty((K, J, B), np.float32)
        truth_exp.reshape(K, J, F, R, P)[...] = truth.reshape(K, J, P, F).transpose(0, 1, 3, 2)[
            :, :, :, None, :
        ]
        ctx.obs_flat = obs_full.reshape(-1)
        for isn, snr in enumerate(snrs):
            if stop.is_set():
                return
            ctx.snr = float(snr)
            ctx.want_contour = bool(report[isn])
            ctx.inv_snr = np.float32(1.0 / snr)
            ctx.thr = np.float32(st.detect_sigma / snr)
            np.multiply(z_noise, ctx.inv_snr * (not st.noise_free), out=obs_full)
            obs_full += truth_exp
            ctx.obs_full = obs_full
            ctx.det_full = all_rows(np.moveaxis(obs_full, 1, 0), ctx.thr)  # (K,B)
            usable, m_sel, n_sel, sep_frac = select_pairs(ctx)
            sep_area[isn, ir] = sep_frac
            err_roll, err_cross = estimate_pairs(ctx, usable, m_sel, n_sel)
            shp = (F, R * P)
            usable, m_sel, n_sel = usable.reshape(shp), m_sel.reshape(shp), n_sel.reshape(shp)
            err_roll, err_cross = err_roll.reshape(shp), err_cross.reshape(shp)
            cnt = usable.sum(axis=1).astype(float)  # (F,)
            area[isn, ir] = cnt / (R * P)
            n_use[isn, ir] = cnt
            rep_sum[isn, ir] = np.where(usable, m_sel + n_sel + 1, 0).sum(axis=1)
            er = np.where(usable, err_roll, 0.0)
            ec = np.where(usable, err_cross, 0.0)
            sums["n"][isn, ir] = cnt
            sums["roll_sum"][isn, ir] = er.sum(axis=1)
            sums["roll_sq"][isn, ir] = (er**2).sum(axis=1)
            sums["roll_abs"][isn, ir] = np.abs(er).sum(axis=1)
            sums["cross_sum"][isn, ir] = ec.sum(axis=1)
            sums["cross_sq"][isn, ir] = (ec**2).sum(axis=1)
            sums["cross_abs"][isn, ir] = np.abs(ec).sum(axis=1)
            # P_use on the requirement axis: cumulative histogram of |roll error|
            a = np.where(usable, np.abs(err_roll), np.inf)
            qi = np.searchsorted(qaxis, a, side="left")  # first q >= |err|  (Q = never)
            fi = np.broadcast_to(np.arange(F)[:, None], a.shape)
            hist = np.bincount((fi * (Q + 1) + qi).ravel(), minlength=F * (Q + 1))
            hist = hist.reshape(F, Q + 1)[:, :Q]
            p_use[isn, :, ir, :] = np.cumsum(hist, axis=1) / (R * P)
            with lock:
                counter[0] += 1
                if progress is not None:
                    progress(counter[0], total)

    n_workers = max(1, min(int(workers or 1), RH))
    if n_workers == 1:
        for ir in range(RH):
            one_roll(ir)
    else:
        from concurrent.futures import FIRST_EXCEPTION, ThreadPoolExecutor, wait  # noqa: PLC0415

        pool = ThreadPoolExecutor(max_workers=n_workers, initializer=signals_to_the_main_thread)
        try:
            pending = {pool.submit(one_roll, ir) for ir in range(RH)}
            while pending:
                # a bounded wait: the main thread comes back to the interpreter twice a
                # second, where a Ctrl-C that reached it is raised (see
                # signals_to_the_main_thread)
                done, pending = wait(pending, timeout=0.5, return_when=FIRST_EXCEPTION)
                for f in done:
                    f.result()  # re-raises a worker's exception
        finally:
            # on an error or an interrupt: no new rolls, and the running ones stop at
            # their next SNR
            stop.set()
            pool.shutdown(wait=True, cancel_futures=True)
    weight = gaps[0] / gaps[0].sum()
    gap_arcmin = gaps[0] / ARCMIN

    with np.errstate(invalid="ignore", divide="ignore"):
        nn = sums["n"]
        rb = sums["roll_sum"] / nn
        rr = np.sqrt(sums["roll_sq"] / nn)
        rm = sums["roll_abs"] / nn
        cb = sums["cross_sum"] / nn
        cr = np.sqrt(sums["cross_sq"] / nn)
        cm = sums["cross_abs"] / nn
        rep = rep_sum / nn
    return SimulationResult(
        settings=st,
        instrument_name=str(instrument.name),
        instrument_hash=str(instrument.hash()),
        settings_hash=st.hash(instrument),
        step_arcmin=step_arcmin,
        snr=snrs,
        rho_deg=rhos,
        phase_deg=phases,
        requirement_axis_arcmin=qaxis,
        separations=np.arange(1, M + 1),
        phase_weight=weight,
        gap_arcmin=gap_arcmin,
        area_frac=area,
        p_use=np.clip(p_use, 0.0, 1.0),
        n_usable=n_use,
        repointings_mean=rep,
        roll_bias_arcmin=rb,
        roll_rms_arcmin=rr,
        roll_mae_arcmin=rm,
        cross_bias_arcsec=cb,
        cross_rms_arcsec=cr,
        cross_mae_arcsec=cm,
        separation_area_frac=sep_area,
        sums=sums,
        code_version=code_version(),
    )


# The output writers live in planner.simulation_outputs; re-exported for the callers of
# this module.
from planner.simulation_outputs import result_tables, write_outputs, write_plots  # noqa: E402

__all__ = [
    "AREA_WEIGHTINGS",
    "CRITERIA",
    "CRITERION_DEFAULTS",
    "DECISIONS",
    "DEFAULT_GAP_EXT_RATIOS",
    "DEFAULT_REPORT_SNR",
    "DEFAULT_REQUIREMENT_AXIS",
    "GAP_ORIGINS",
    "S12_MODES",
    "SEARCHES",
    "SNR_BRIGHT_NODES_PER_OCTAVE",
    "SNR_DENSE_TOP",
    "SNR_NODES_PER_OCTAVE",
    "SNR_TOP",
    "SIMULATION_VERSION",
    "SimulationResult",
    "SimulationSettings",
    "code_version",
    "default_snr_grid",
    "is_current",
    "result_tables",
    "run_simulation",
    "write_outputs",
    "write_plots",
]
