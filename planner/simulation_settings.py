"""Settings of the two-ring Monte Carlo: the grid, the criteria and the readings.

:class:`SimulationSettings` holds every knob of :func:`planner.simulation.run_simulation`
(re-exported there); the named values of each choice and the default grid are here.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from catalog.errors import InputError

ARCMIN = np.pi / (180.0 * 60.0)
ARCSEC = ARCMIN / 60.0
FWHM_TO_SIGMA = 1.0 / (2.0 * np.sqrt(2.0 * np.log(2.0)))

CRITERIA = ("paper", "signed")
SEARCHES = ("any", "symmetric", "fixed")
DECISIONS = ("truth", "amplitudes")
S12_MODES = ("exact", "paper")
GAP_ORIGINS = ("row", "pair")
AREA_WEIGHTINGS = ("gap", "bins", "strip")

#: The reading of each step of the search that a criterion implies when the setting is
#: not given (docs/simulation.md, "Reproducing the 2003 area table"): for ``paper`` the
#: reading that reproduces the 2003 study's area table on its focal plane.
CRITERION_DEFAULTS = {
    "paper": {"search": "symmetric", "gap_origin": "pair", "area_weighting": "strip"},
    "signed": {"search": "any", "gap_origin": "row", "area_weighting": "gap"},
}

#: Requirement axis (arcmin) on which P_use is tabulated: 0.1' steps hold 4.4, 4.0, 3.7,
#: 3.4, 3.0 exactly; any value in between is interpolated linearly.
DEFAULT_REQUIREMENT_AXIS = tuple(round(0.1 * i, 1) for i in range(1, 151))

#: Gap/step ratios of the wide-gap extension: up to 1.6 x 2.5' = 4.0', beyond the longest
#: step of a sinusoidal strategy with A <= 10 deg and up to 6 periods (3.6').
DEFAULT_GAP_EXT_RATIOS = (1.1, 1.2, 1.3, 1.45, 1.6)


#: SNR values the headline table, the per-SNR plots and the contour data report.
DEFAULT_REPORT_SNR = (50.0, 100.0, 200.0, 400.0)

#: Nodes per factor of two in SNR of the default grid, up to ``SNR_DENSE_TOP``.
SNR_NODES_PER_OCTAVE = 10

#: Nodes per factor of two above ``SNR_DENSE_TOP``, up to ``SNR_TOP``: there ``P_use`` is a
#: smooth, slowly rising curve (at large roll it still rises from SNR 400 to ~10^4).
SNR_BRIGHT_NODES_PER_OCTAVE = 3

#: Where the default grid's dense part ends (the top of the 2003 study's SNR range).
SNR_DENSE_TOP = 400.0

#: The default grid's top node: the brightest calibrators of the 857 GHz channel reach
#: SNR ~10^4; above it P_use is held at the top node's value (a lower bound; the planner
#: counts and reports the passages there).
SNR_TOP = 25600.0


def default_snr_grid(
    lo: float = 5.0, hi: float = SNR_TOP, dense_hi: float = SNR_DENSE_TOP
) -> tuple[float, ...]:
    """The default SNR axis: ``lo`` (the detection limit), then geometric nodes
    ``50 x 2^(k/10)`` from just above ``lo`` up to ``dense_hi`` (so 50, 100, 200 and 400
    are nodes), then ``dense_hi x 2^(k/3)`` up to ``hi``.

    Ten nodes per octave keep the change of the phase-averaged ``P_use`` between adjacent
    nodes below 0.05 at the faint end; above ``dense_hi`` three per octave keep the error
    of interpolating it below 0.01 (docs/simulation.md, "The faint end" and "The bright
    end").

    Examples
    --------
    >>> g = default_snr_grid()
    >>> g[0], g[-1], len(g), 50.0 in g, 400.0 in g
    (5.0, 25600.0, 82, True, True)
    """
    n = SNR_NODES_PER_OCTAVE
    top = min(float(hi), float(dense_hi))
    k0 = int(np.floor(n * np.log2(lo / 50.0))) + 1
    k1 = int(np.floor(n * np.log2(top / 50.0) + 1e-9))
    nodes = [round(50.0 * 2.0 ** (k / n), 4) for k in range(k0, k1 + 1)]
    nb = SNR_BRIGHT_NODES_PER_OCTAVE
    if hi > dense_hi:
        kb = int(np.floor(nb * np.log2(hi / dense_hi) + 1e-9))
        nodes += [round(dense_hi * 2.0 ** (k / nb), 4) for k in range(1, kb + 1)]
    # a node closer to ``lo`` than half a step would only duplicate it
    return (float(lo), *[x for x in nodes if x > lo * 2.0 ** (0.5 / n)])


def _default_rho() -> tuple[float, ...]:
    return tuple(round(-4.0 + 0.5 * i, 1) for i in range(17))


@dataclass(frozen=True)
class SimulationSettings:
    """Every knob of the two-ring Monte Carlo (defaults: the documented default grid).

    Parameters
    ----------
    snr : tuple of float
        Peak SNR values (peak amplitude / binned-ring noise); > 0.
    rho_deg : tuple of float
        Roll angles (deg); ``|rho| < 90``.
    phase_bin_deg : float
        Width of the phase bins covering 0-90 deg (bin centres are simulated).
    n_positions : int
        Source positions across the gap between two successive scans.
    max_repointings : int
        Largest number of repointings between the two scans of a pair.
    realisations : int
        Noise realisations per combination (>= 1).
    seed : int
        Seed of every random draw.
    spin_axis_err_arcsec, phase_err_arcmin : float
        1-sigma spin-axis position error (per axis) and reference-phase error.
    criterion : {"paper", "signed"}
        ``paper``: criteria (i) and (ii) of the 2003 study; ``signed``: only (i).
    search : {"any", "symmetric", "fixed"} or None
        Scan-pair search; None = the criterion's reading (:data:`CRITERION_DEFAULTS`:
        ``symmetric`` for paper, ``any`` for signed).
    decision : {"truth", "amplitudes"}
    s12 : {"exact", "paper"}
    requirement_arcmin : float
        Default roll-error requirement of the usability model.
    step_arcmin : float or None
        Spin-axis step between successive scans; None = the instrument's nominal step.
    detect_sigma : float
        Detection threshold of criterion (i), in noise sigmas.
    requirement_axis_arcmin : tuple of float
        Requirement values on which P_use is tabulated (increasing).
    noise_free : bool
        Switch the amplitude noise off (the detection threshold stays at
        ``detect_sigma / SNR``): separates geometry errors from noise; used by tests.
    gap_origin : {"row", "pair"} or None
        Reference track of the "gap between two successive scans" across which the
        source positions are uniform, and hence which scan pair the search starts with:
        the row's centre, or the track of the first aligned pair.  None = the
        criterion's reading (``pair`` for paper, ``row`` for signed).
    area_weighting : {"gap", "bins", "strip"} or None
        How the phase bins combine into the headline area figure
        (:meth:`SimulationResult.area_weights`); it does not change ``P_use``.  None =
        the criterion's reading (``strip`` for paper, ``gap`` for signed).
    report_snr : tuple of float
        SNR values reported in the headline table, the per-SNR plots and the contour
        data (grid nodes not listed are still simulated and tabulated).
    gap_ext_ratios : tuple of float
        Cross-scan gaps wider than the nominal step, as multiples of it (each > 1), at
        which ``P_use`` is also simulated, for crossings whose actual spin-axis step is
        longer than the nominal one (sinusoidal strategies); ``()`` switches this off.
        One extra run with the step ``max(ratios) x step`` at the phases where its gap
        ``step |cos psi|`` equals each ratio (see :mod:`planner.usability`).

    Examples
    --------
    >>> s = SimulationSettings(snr=(100.0,), rho_deg=(0.0,), realisations=20)
    >>> s.criterion
    'signed'
    """

    snr: tuple[float, ...] = field(default_factory=default_snr_grid)
    rho_deg: tuple[float, ...] = field(default_factory=_default_rho)
    phase_bin_deg: float = 2.0
    n_positions: int = 12
    max_repointings: int = 24
    realisations: int = 32
    seed: int = 2003
    spin_axis_err_arcsec: float = 1.0
    phase_err_arcmin: float = 20.0
    criterion: str = "signed"
    search: str | None = None
    decision: str = "amplitudes"
    s12: str = "exact"
    requirement_arcmin: float = 4.4
    step_arcmin: float | None = None
    detect_sigma: float = 5.0
    requirement_axis_arcmin: tuple[float, ...] = DEFAULT_REQUIREMENT_AXIS
    noise_free: bool = False
    gap_ext_ratios: tuple[float, ...] = DEFAULT_GAP_EXT_RATIOS
    gap_origin: str | None = None
    area_weighting: str | None = None
    report_snr: tuple[float, ...] = DEFAULT_REPORT_SNR

    def __post_init__(self) -> None:
        from catalog.quantities import value_in  # noqa: PLC0415

        # Quantities in the unit of the name; numpy scalars as plain numbers (JSON, hash):
        # seed=2003.0 and seed=np.int64(2003) are the default settings, with its hash.
        for name, unit in (("rho_deg", "deg"), ("requirement_axis_arcmin", "arcmin"),
                           ("requirement_arcmin", "arcmin"), ("step_arcmin", "arcmin"),
                           ("phase_bin_deg", "deg"), ("phase_err_arcmin", "arcmin"),
                           ("spin_axis_err_arcsec", "arcsec")):  # fmt: skip
            if hasattr(self, name):
                object.__setattr__(self, name, value_in(getattr(self, name), unit, name))
        for name in ("seed", "realisations", "n_positions", "max_repointings"):
            v = getattr(self, name, None)
            if isinstance(v, float | np.floating | np.integer) and not isinstance(v, bool):
                if float(v) != int(v):
                    raise InputError(f"{name}: expected an integer, got {v!r}")
                object.__setattr__(self, name, int(v))
        for name in ("seed", "realisations", "n_positions", "max_repointings"):
            v = getattr(self, name, None)
            if isinstance(v, bool) or not isinstance(v, int):
                raise InputError(f"{name}: expected an integer, got {v!r}")
        if not 0 <= self.seed < 2**63:
            raise InputError(f"seed: expected an integer in [0, 2**63), got {self.seed}")
        for name in ("requirement_arcmin", "step_arcmin", "detect_sigma", "phase_bin_deg",
                     "phase_err_arcmin", "spin_axis_err_arcsec"):  # fmt: skip
            v = getattr(self, name, None)
            if v is None and name == "step_arcmin":
                continue
            if isinstance(v, bool) or not isinstance(v, int | float | np.floating | np.integer):
                raise InputError(f"{name}: expected a number, got {v!r}")
            object.__setattr__(self, name, float(v))
        # the reading of each step that the criterion implies, unless set explicitly
        if self.criterion in CRITERION_DEFAULTS:
            for name, val in CRITERION_DEFAULTS[self.criterion].items():
                if getattr(self, name) is None:
                    object.__setattr__(self, name, val)

        # Normalise sequences to tuples of floats so hashing / JSON are canonical.
        def _tup(name):
            val = getattr(self, name)
            arr = np.atleast_1d(np.asarray(val, dtype=float))
            object.__setattr__(self, name, tuple(float(x) for x in arr))

        for name in ("snr", "rho_deg", "requirement_axis_arcmin", "gap_ext_ratios", "report_snr"):
            if name == "gap_ext_ratios" and len(np.atleast_1d(self.gap_ext_ratios)) == 0:
                object.__setattr__(self, name, ())
                continue
            try:
                _tup(name)
            except (TypeError, ValueError):
                raise InputError(
                    f"{name}: expected a list of numbers, got {getattr(self, name)!r}"
                ) from None
        self.validate()

    def validate(self) -> None:
        """Raise :class:`InputError` naming the first bad parameter."""
        snr = np.asarray(self.snr)
        if snr.size == 0 or not np.all(np.isfinite(snr)) or np.any(snr <= 0):
            raise InputError(f"snr: every SNR must be a finite number > 0, got {list(self.snr)}")
        rho = np.asarray(self.rho_deg)
        if rho.size == 0 or not np.all(np.isfinite(rho)) or np.any(np.abs(rho) >= 90):
            raise InputError(
                f"rho_deg: every roll angle must satisfy |rho| < 90 deg, got {list(self.rho_deg)}"
            )
        for name in ("snr", "rho_deg"):  # the model's axes: interpolation needs them sorted
            ax = np.asarray(getattr(self, name))
            if ax.size > 1 and not np.all(np.diff(ax) > 0):
                raise InputError(
                    f"{name}: expected strictly increasing values, got {list(getattr(self, name))}"
                )
        if int(self.realisations) != self.realisations or self.realisations < 1:
            raise InputError(f"realisations: expected an integer >= 1, got {self.realisations}")
        if int(self.n_positions) != self.n_positions or self.n_positions < 1:
            raise InputError(f"n_positions: expected an integer >= 1, got {self.n_positions}")
        if int(self.max_repointings) != self.max_repointings or self.max_repointings < 1:
            raise InputError(
                f"max_repointings: expected an integer >= 1, got {self.max_repointings}"
            )
        nbins = 90.0 / self.phase_bin_deg if self.phase_bin_deg > 0 else 0.0
        if not (self.phase_bin_deg > 0 and abs(nbins - round(nbins)) < 1e-9):
            raise InputError(
                f"phase_bin_deg: expected a width > 0 that divides 90 deg, got {self.phase_bin_deg}"
            )
        for name in ("spin_axis_err_arcsec", "phase_err_arcmin"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise InputError(f"{name}: expected a number >= 0, got {v}")
        if not (np.isfinite(self.requirement_arcmin) and self.requirement_arcmin > 0):
            raise InputError(
                f"requirement_arcmin: expected a number > 0, got {self.requirement_arcmin}"
            )
        axis = np.asarray(self.requirement_axis_arcmin, float)
        if axis.size and np.all(np.isfinite(axis)):
            lo, hi = float(axis.min()), float(axis.max())
            if not lo - 1e-9 <= self.requirement_arcmin <= hi + 1e-9:
                # the model's default requirement must be one it tabulates, or every plan
                # with the default would be refused after the simulation
                raise InputError(
                    f"requirement_arcmin: {self.requirement_arcmin:g}' is outside the "
                    f"requirement axis P_use is tabulated on ({lo:g} to {hi:g}'); expected a "
                    "requirement within it (or widen requirement_axis_arcmin)"
                )
        if self.step_arcmin is not None and not (
            np.isfinite(self.step_arcmin) and self.step_arcmin > 0
        ):
            raise InputError(f"step_arcmin: expected a number > 0, got {self.step_arcmin}")
        if not (np.isfinite(self.detect_sigma) and self.detect_sigma > 0):
            raise InputError(f"detect_sigma: expected a number > 0, got {self.detect_sigma}")
        g = np.asarray(self.gap_ext_ratios, dtype=float)
        if g.size and (np.any(~np.isfinite(g)) or np.any(g <= 1.0) or np.any(np.diff(g) <= 0)):
            raise InputError(
                "gap_ext_ratios: expected increasing gap/step ratios > 1 (or an empty list), "
                f"got {list(self.gap_ext_ratios)}"
            )
        q = np.asarray(self.requirement_axis_arcmin)
        if q.size < 2 or np.any(np.diff(q) <= 0) or q[0] <= 0:
            raise InputError("requirement_axis_arcmin: expected at least two increasing values > 0")
        for name, allowed in (
            ("criterion", CRITERIA),
            ("search", SEARCHES),
            ("decision", DECISIONS),
            ("s12", S12_MODES),
            ("gap_origin", GAP_ORIGINS),
            ("area_weighting", AREA_WEIGHTINGS),
        ):
            if getattr(self, name) not in allowed:
                raise InputError(
                    f"{name}: expected one of {', '.join(allowed)}, got {getattr(self, name)!r}"
                )

    # -- derived -----------------------------------------------------------------------
    def report_mask(self) -> np.ndarray:
        """(snr,) bool: the grid nodes the headline, the per-SNR plots and the contour
        data report (those in ``report_snr``; every node if none is)."""
        snr = np.asarray(self.snr)
        rep = np.asarray(self.report_snr)
        mask = np.isclose(snr[:, None], rep[None, :], rtol=1e-9, atol=0).any(axis=1)
        return mask if mask.any() else np.ones(snr.size, bool)

    @property
    def phase_deg(self) -> np.ndarray:
        """Phase-bin centres (deg)."""
        n = int(round(90.0 / self.phase_bin_deg))
        return (np.arange(n) + 0.5) * self.phase_bin_deg

    def resolved_step_arcmin(self, instrument=None) -> float:
        """The spin-axis step used: ``step_arcmin`` or the instrument's nominal step."""
        if self.step_arcmin is not None:
            return float(self.step_arcmin)
        if instrument is None:
            raise InputError("step_arcmin: not set and no instrument given")
        return float(instrument.step_arcmin)

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON dictionary of every setting."""
        d = dataclasses.asdict(self)
        for k, v in d.items():
            if isinstance(v, tuple):
                d[k] = list(v)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SimulationSettings:
        """Inverse of :meth:`to_dict` (unknown keys raise InputError)."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise InputError(f"simulation settings: unknown key(s) {sorted(unknown)}")
        return cls(**d)

    def replace(self, **changes) -> SimulationSettings:
        """A copy with some settings changed (validated).

        Changing ``criterion`` re-derives the readings it implies (``search``,
        ``gap_origin``, ``area_weighting``) unless they are changed too.
        """
        if "criterion" in changes and changes["criterion"] != self.criterion:
            for name in ("search", "gap_origin", "area_weighting"):
                changes.setdefault(name, None)
        return dataclasses.replace(self, **changes)

    def hash(self, instrument) -> str:
        """sha256 (16 hex) of the instrument's hash and every setting (step resolved)."""
        d = self.to_dict()
        d["step_arcmin"] = self.resolved_step_arcmin(instrument)
        text = json.dumps({"instrument": instrument.hash(), "settings": d}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]
