"""The usability model ``P_use(SNR, psi, rho)`` consumed by the weekly planner (docs/science.md §4).

``P_use`` is the fraction of the sky area between two successive scans, at phase ``psi``,
where the two-ring method finds a usable scan pair AND the roll-angle error is within the
requirement, for a source of peak SNR ``snr`` and a focal-plane roll ``rho``.  It is
tabulated by :func:`planner.simulation.run_simulation` on a grid over
``(snr, psi, rho, requirement)`` and interpolated here:

- ``snr``: linear in ``log(snr)`` between the simulated nodes (the default grid runs
  from the detection limit, 5 sigma, to 400 with ten nodes per octave).  At or below
  ``detect_sigma`` ``P_use = 0`` (no noise-free amplitude reaches the threshold: every
  amplitude is at most the peak).  Above the top node: held at the top node's value,
  a lower bound since ``P_use`` does not fall with SNR.  Between ``detect_sigma`` and a
  lowest node above it (a custom grid): refused, never interpolated;
- ``psi_deg``: folded to 0-90 deg (``geometry.fold_phase_deg``), linear between the bin
  centres, held at the first/last centre within the outer half-bins;
- ``rho_deg``: linear; outside the grid's roll range: refused
  (:class:`OutsideGridError`, naming the range and how to extend it;
  :func:`load_model` with ``rho_deg=`` builds and caches a model that covers it);
- ``requirement_arcmin``: linear on the requirement axis (0.1' steps by default, so 4.4,
  4.0, 3.7, 3.4 and 3.0 are nodes); outside it: refused likewise;
- ``step_arcmin`` (the actual spin-axis step at a crossing, when it differs from the step
  the model was built with, ``s0``): the two-ring geometry depends on the scans mainly
  through the cross-scan gap ``step |cos psi|``, so a crossing with step ``s`` at phase
  ``psi`` is evaluated at the same gap ratio ``g = (s / s0) |cos psi|``:

  * ``g <= cos(psi_1)`` (``psi_1`` the first phase-bin centre): the nominal table at the
    equivalent phase ``psi_eq = arccos(g)``;
  * wider gaps: the wide-gap table (``SimulationSettings.gap_ext_ratios``, simulated with
    the step ``max(ratios) x s0`` at the phases where its gap is each ratio; default ratios
    1.1-1.6, i.e. gaps up to 4.0' for s0 = 2.5'), linear in ``g`` from the nominal table's
    ``psi_1`` column;
  * beyond the widest simulated gap (or, for a model without a wide-gap table, beyond
    ``cos(psi_1)``): extrapolated linearly in ``g`` from the last two gap nodes (for the
    fallback: ``psi_1`` and the bin nearest ``g = 0.9``) and clipped to
    ``[0, P_use(widest gap)]``, so never above the widest simulated value (P_use falls with
    the gap: the bracketing scans are farther from the source).

  Checked against direct simulations with steps of 3.0' and 3.5'
  (``tests/planner/test_usability.py``).  The phase error's effect (``tan psi`` times 20')
  is taken at the equivalent phase, a second-order difference.
"""

from __future__ import annotations

import io
import itertools
import json
from pathlib import Path

import numpy as np

from catalog.atomic import atomic_path
from catalog.errors import InputError

FORMAT_VERSION = 2


class OutsideGridError(InputError):
    """A query outside the usability model's grid (roll, requirement or SNR).

    The model never clips such a query to its edge: the message names the parameter,
    the value, the grid's range and how to build a model that covers it.
    """


_KEYS = (
    "snr",
    "psi_deg",
    "rho_deg",
    "requirement_axis_arcmin",
    "grid",
    "settings_json",
    "settings_hash",
    "instrument_name",
    "instrument_hash",
    "requirement_arcmin",
    "step_arcmin",
    "detect_sigma",
)


def _first_outside(values, axis, eps: float) -> float | None:
    """The first of ``values`` outside ``[axis[0], axis[-1]]`` (by more than ``eps``), or None."""
    v = np.asarray(values, float)
    bad = (v < axis[0] - eps) | (v > axis[-1] + eps)
    return float(v[bad].flat[0]) if np.any(bad) else None


def _check_model_file(path) -> Path:
    """``path`` as a Path, if it names a file that starts like an .npz archive."""
    path = Path(path)
    if path.is_dir():
        raise InputError(
            f"{path}: is a folder; expected a usability model file (.npz, written by "
            "'pointcal simulate' as usability.npz)"
        )
    if not path.is_file():
        raise InputError(f"{path}: usability model file not found")
    try:
        with open(path, "rb") as fh:
            magic = fh.read(4)
    except OSError as exc:
        raise InputError(f"{path}: cannot read usability model ({exc.strerror})") from None
    if magic != b"PK\x03\x04":  # an .npz is a zip archive
        raise InputError(
            f"{path}: not an .npz archive; expected a usability model .npz written by "
            "'pointcal simulate' (usability.npz in its --out folder)"
        )
    return path


def _check_keys(path, files) -> None:
    """Refuse an archive without every field of a model."""
    missing = [k for k in _KEYS if k not in files]
    if missing:
        raise InputError(f"{path}: not a pointcal usability model (missing {', '.join(missing)})")


class UsabilityModel:
    """Tabulated ``P_use(snr, psi, rho)`` with a requirement axis.

    Parameters
    ----------
    snr, psi_deg, rho_deg, requirement_axis_arcmin : array_like
        Grid axes (increasing).
    grid : ndarray (snr, psi, rho, requirement)
        P_use in [0, 1].
    settings : dict
        The simulation settings (``SimulationSettings.to_dict()``).
    settings_hash, instrument_name, instrument_hash : str
    requirement_arcmin : float
        Default requirement used when a call does not give one.
    step_arcmin : float
        Spin-axis step the table was simulated with.
    detect_sigma : float
        Detection threshold of criterion (i) (the SNR below which P_use is 0).
    code_version : str
        The code that simulated the table (``planner.simulation.code_version()``; empty
        when not known): the cache rebuilds a model of other code.

    Examples
    --------
    >>> m = UsabilityModel.load("usability.npz")  # doctest: +SKIP
    >>> m([50, 200], 30.0, 0.0)  # the default planck-hfi-857 model  # doctest: +SKIP
    array([0.855, 1.   ])
    """

    def __init__(
        self,
        snr,
        psi_deg,
        rho_deg,
        requirement_axis_arcmin,
        grid,
        *,
        settings: dict,
        settings_hash: str,
        instrument_name: str,
        instrument_hash: str,
        requirement_arcmin: float,
        step_arcmin: float,
        detect_sigma: float = 5.0,
        area_frac=None,
        gap_ext_ratio=None,
        grid_ext=None,
        code_version: str = "",
    ):
        self.snr = np.asarray(snr, dtype=float)
        self.psi_deg = np.asarray(psi_deg, dtype=float)
        self.rho_deg = np.asarray(rho_deg, dtype=float)
        self.requirement_axis_arcmin = np.asarray(requirement_axis_arcmin, dtype=float)
        self.grid = np.clip(np.asarray(grid, dtype=float), 0.0, 1.0)
        shape = (
            self.snr.size,
            self.psi_deg.size,
            self.rho_deg.size,
            self.requirement_axis_arcmin.size,
        )
        if self.grid.shape != shape:
            raise InputError(f"usability grid: expected shape {shape}, got {self.grid.shape}")
        self.settings = dict(settings)
        self.settings_hash = str(settings_hash)
        self.instrument_name = str(instrument_name)
        self.instrument_hash = str(instrument_hash)
        self.requirement_arcmin = float(requirement_arcmin)
        self.step_arcmin = float(step_arcmin)
        self.detect_sigma = float(detect_sigma)
        self.code_version = str(code_version)
        self.area_frac = None if area_frac is None else np.asarray(area_frac, dtype=float)
        g = np.zeros(0) if gap_ext_ratio is None else np.asarray(gap_ext_ratio, dtype=float)
        self.gap_ext_ratio = g.reshape(-1)
        if self.gap_ext_ratio.size and grid_ext is not None:
            self.grid_ext = np.clip(np.asarray(grid_ext, dtype=float), 0.0, 1.0)
            want = (shape[0], self.gap_ext_ratio.size, shape[2], shape[3])
            if self.grid_ext.shape != want:
                raise InputError(
                    f"usability wide-gap grid: expected shape {want}, got {self.grid_ext.shape}"
                )
        else:
            self.gap_ext_ratio, self.grid_ext = np.zeros(0), None
        self._build_interp()

    # -- construction ------------------------------------------------------------------
    @classmethod
    def from_result(cls, result) -> UsabilityModel:
        """Model from a :class:`planner.simulation.SimulationResult`."""
        st = result.settings
        return cls(
            result.snr,
            result.phase_deg,
            result.rho_deg,
            result.requirement_axis_arcmin,
            result.p_use,
            settings=st.to_dict() | {"step_arcmin": result.step_arcmin},
            settings_hash=result.settings_hash,
            instrument_name=result.instrument_name,
            instrument_hash=result.instrument_hash,
            requirement_arcmin=st.requirement_arcmin,
            step_arcmin=result.step_arcmin,
            detect_sigma=st.detect_sigma,
            area_frac=np.transpose(result.area_frac, (0, 2, 1)),  # (snr, psi, rho)
            gap_ext_ratio=getattr(result, "gap_ext_ratio", None),
            grid_ext=getattr(result, "p_use_ext", None),
            code_version=getattr(result, "code_version", ""),
        )

    def _build_interp(self) -> None:
        self._axes, self._table = self._make_table(self.psi_deg, self.grid)
        # gap-ratio axis beyond the nominal table: its first phase column (the widest
        # nominal gap, ratio cos(psi_1)), then the wide-gap nodes
        c0 = float(np.cos(np.radians(self.psi_deg[0])))
        self._gap_c0 = c0
        if self.grid_ext is not None:
            ratios = np.concatenate([[c0], self.gap_ext_ratio])
            table = np.concatenate([self.grid[:, :1], self.grid_ext], axis=1)
        else:
            # fallback (no wide-gap table): the nominal bins at psi_1 and nearest g = 0.9
            cg = np.cos(np.radians(self.psi_deg))
            k = int(np.argmin(np.abs(cg - 0.9)))
            if k == 0 or cg[k] >= c0:
                ratios, table = np.array([c0]), self.grid[:, :1]
            else:
                ratios = np.array([cg[k], c0])
                table = np.concatenate([self.grid[:, k : k + 1], self.grid[:, :1]], axis=1)
        self._gap_axis = ratios
        self._gap_axes, self._gap_table = self._make_table(ratios, table)

    def _make_table(self, second_axis, table):
        """``(axes, table)`` of the linear interpolation in (log SNR, second axis, roll,
        requirement)."""
        logs = np.log(self.snr)
        # anchor P_use = 0 at the detection threshold below the lowest SNR node
        if self.snr[0] > self.detect_sigma:
            logs = np.concatenate([[np.log(self.detect_sigma)], logs])
            table = np.concatenate([np.zeros((1,) + table.shape[1:]), table], axis=0)
        axes = [logs, np.asarray(second_axis, float), self.rho_deg, self.requirement_axis_arcmin]
        # a single-node axis is duplicated so the linear interpolator accepts it
        for i, ax in enumerate(axes):
            if ax.size == 1:
                axes[i] = np.array([ax[0], ax[0] + 1.0])
                table = np.concatenate([table, table], axis=i)
        return axes, np.ascontiguousarray(table, dtype=float)

    # -- evaluation --------------------------------------------------------------------
    def __call__(self, snr, psi_deg, rho_deg, *, requirement_arcmin=None, step_arcmin=None):
        """``P_use`` for arrays of SNR, phase and roll (broadcast together), in [0, 1].

        Parameters
        ----------
        snr : array_like
            Peak SNR of the source in one binned ring (<= ``detect_sigma`` gives 0).
        psi_deg : array_like
            Phase (any value; folded to 0-90 deg).
        rho_deg : array_like
            Roll angle, within the grid's roll range.
        requirement_arcmin : float or array_like, optional
            Roll-error requirement, within the requirement axis; default the model's
            ``requirement_arcmin``.
        step_arcmin : float or array_like, optional
            Actual spin-axis step at the crossing; default the model's step
            (see the module docstring for the mapping).

        Returns
        -------
        ndarray
            Broadcast shape of the inputs.

        Raises
        ------
        OutsideGridError
            A roll, requirement or SNR the grid does not cover (:meth:`check_range`).
        """
        from catalog.quantities import value_in  # noqa: PLC0415

        psi_deg = value_in(psi_deg, "deg", "psi_deg")
        rho_deg = value_in(rho_deg, "deg", "rho_deg")
        requirement_arcmin = value_in(requirement_arcmin, "arcmin", "requirement_arcmin")
        step_arcmin = value_in(step_arcmin, "arcmin", "step_arcmin")
        req = self.requirement_arcmin if requirement_arcmin is None else requirement_arcmin
        step = self.step_arcmin if step_arcmin is None else step_arcmin
        snr, psi, rho, req, step = np.broadcast_arrays(
            np.asarray(snr, float),
            np.asarray(psi_deg, float),
            np.asarray(rho_deg, float),
            np.asarray(req, float),
            np.asarray(step, float),
        )
        self._check_query(snr, psi, rho, req, step)
        logs, psi, gap, wide = self._passage_terms(snr, psi, step)

        def ev(axes, table, second):
            pts = [logs, second, rho, req]
            return self._multilinear(axes, table, [p.reshape(-1) for p in pts]).reshape(snr.shape)

        out = ev(self._axes, self._table, psi)
        if np.any(wide):
            g = self._gap_axis
            gax, gtab = self._gap_axes, self._gap_table
            p_w = ev(gax, gtab, gap)
            if g.size >= 2:
                # beyond the widest simulated gap: linear extrapolation of the last two
                # nodes, never above the widest node's value
                p_last = ev(gax, gtab, np.full_like(gap, g[-1]))
                p_prev = ev(gax, gtab, np.full_like(gap, g[-2]))
                slope = (p_last - p_prev) / (g[-1] - g[-2])
                extra = np.clip(p_last + slope * (gap - g[-1]), 0.0, p_last)
                p_w = np.where(gap > g[-1], extra, p_w)
            out = np.where(wide, p_w, out)
        out = np.where(snr <= self.detect_sigma, 0.0, out)
        return np.clip(out, 0.0, 1.0)

    def evaluate_many(
        self, snr, psi_deg, rho_deg_list, requirement_list, *, step_arcmin=None
    ) -> np.ndarray:
        """``P_use`` of the same passages at every (roll, requirement): shape (R, Q, N).

        The same values as ``self(snr, psi_deg, rho, requirement_arcmin=req,
        step_arcmin=step_arcmin)`` for each ``rho`` in ``rho_deg_list`` and ``req`` in
        ``requirement_list`` (to float rounding), computed in one pass: the per-passage
        work (phase folding, gap ratio, equivalent phase, the SNR and phase cells and
        weights) is done once, and the table is first reduced to the (roll, requirement)
        pairs (multilinear interpolation is a tensor product, so the order of the axes
        does not change the value), leaving a bilinear gather per passage and pair.  The
        sweep evaluates each strategy at 3 rolls x 5 requirements: this is ~15x cheaper
        than 15 calls.

        Parameters
        ----------
        snr, psi_deg : array_like, shape (N,)
            Peak SNR and phase of each passage (as for :meth:`__call__`).
        rho_deg_list, requirement_list : sequence of float
            Rolls and requirements (``None`` in ``requirement_list``: the default).
        step_arcmin : float or array_like (N,), optional
            Actual spin-axis step at each passage; default the model's step.

        Returns
        -------
        ndarray (len(rho_deg_list), len(requirement_list), N)

        Examples
        --------
        >>> p = m.evaluate_many([50, 200], [30.0, 10.0], [0.0, 1.0], [4.4, 3.0])  # doctest: +SKIP
        >>> p.shape  # doctest: +SKIP
        (2, 2, 2)
        """
        from catalog.quantities import value_in, values_in  # noqa: PLC0415

        psi_deg = value_in(psi_deg, "deg", "psi_deg")
        rho_deg_list = values_in(rho_deg_list, "deg", "rho_deg_list")
        if requirement_list is not None:
            requirement_list = values_in(requirement_list, "arcmin", "requirement_list")
        step_arcmin = value_in(step_arcmin, "arcmin", "step_arcmin")
        step = self.step_arcmin if step_arcmin is None else step_arcmin
        snr, psi, step = np.broadcast_arrays(
            np.asarray(snr, float), np.asarray(psi_deg, float), np.asarray(step, float)
        )
        shape = snr.shape
        snr, psi, step = snr.reshape(-1), psi.reshape(-1), step.reshape(-1)
        rho = np.asarray(rho_deg_list, float).reshape(-1)
        req = np.array(
            [self.requirement_arcmin if q is None else q for q in np.atleast_1d(requirement_list)],
            dtype=float,
        ).reshape(-1)
        self._check_query(snr, psi, rho, req, step)
        n_r, n_q = rho.size, req.size
        out = np.zeros((n_r, n_q, snr.size))
        if snr.size == 0 or n_r == 0 or n_q == 0:
            return out.reshape((n_r, n_q) + shape)
        logs, psi, gap, wide = self._passage_terms(snr, psi, step)

        table = self._cached_pair_table("nominal", self._axes, self._table, rho, req)
        out[:] = self._bilinear_pairs(self._axes, table, logs, psi)
        if np.any(wide):
            g = self._gap_axis
            lw, gw = logs[wide], gap[wide]
            gax = self._gap_axes
            table = self._cached_pair_table("gap", gax, self._gap_table, rho, req)
            p_w = self._bilinear_pairs(gax, table, lw, gw)
            if g.size >= 2:
                p_last = self._bilinear_pairs(gax, table, lw, np.full_like(gw, g[-1]))
                p_prev = self._bilinear_pairs(gax, table, lw, np.full_like(gw, g[-2]))
                slope = (p_last - p_prev) / (g[-1] - g[-2])
                extra = np.clip(p_last + slope * (gw - g[-1]), 0.0, p_last)
                p_w = np.where(gw > g[-1], extra, p_w)
            out[:, :, wide] = p_w
        out[:, :, snr <= self.detect_sigma] = 0.0
        np.clip(out, 0.0, 1.0, out=out)
        return out.reshape((n_r, n_q) + shape)

    def _check_query(self, snr, psi, rho, req, step) -> None:
        """The checks of a query (finite values, positive requirement and step, the grid's
        range) shared by :meth:`__call__` and :meth:`evaluate_many`."""
        if np.any(~np.isfinite(snr)) or np.any(~np.isfinite(psi)) or np.any(~np.isfinite(rho)):
            raise InputError("usability: snr, psi_deg and rho_deg must be finite numbers")
        if np.any(~(req > 0)):
            raise InputError("usability: requirement_arcmin must be > 0")
        if np.any(~(step >= 0)) or np.any(~np.isfinite(step)):
            # 0 is a pair whose spin axes coincide (a trajectory that stood still): no gap
            # at any phase, which the tables hold at the phase where two scans cross
            raise InputError("usability: step_arcmin must be a finite number >= 0")
        self.check_range(snr=snr, rho_deg=rho, requirement_arcmin=req)

    def _passage_terms(self, snr, psi, step):
        """``(log snr, equivalent phase, gap ratio, wide)`` of each passage: the per-passage
        work of :meth:`__call__` and :meth:`evaluate_many`, before any table."""
        from planner.geometry import fold_phase_deg  # noqa: PLC0415

        psi = fold_phase_deg(psi)
        gap = self.gap_ratio(psi, step)
        wide = gap > self._gap_c0
        psi = self.equivalent_phase_deg(psi, step)
        with np.errstate(divide="ignore"):
            logs = np.log(np.where(snr > 0, snr, 1e-300))
        return logs, psi, gap, wide

    def check_range(self, *, snr=None, rho_deg=None, requirement_arcmin=None) -> None:
        """Raise :class:`OutsideGridError` for any value the grid does not cover.

        Covered: a roll within the grid's roll range, a requirement within its
        requirement axis, an SNR at or below the detection limit (``P_use = 0``: criterion
        (i) cannot pass), from the lowest SNR node up, or above the top node (held at the
        top node's value: ``P_use`` is non-decreasing in SNR, so this is a lower bound;
        the planner counts and reports the passages there).
        Not covered: SNRs between the detection limit and a lowest node above it, which
        only interpolation could fill.
        """
        eps = 1e-9
        rho_ax, q_ax = self.rho_deg, self.requirement_axis_arcmin
        r = None if rho_deg is None else _first_outside(rho_deg, rho_ax, eps)
        if r is not None:
            raise OutsideGridError(
                f"usability model: rho_deg = {r:g} is outside the "
                f"model's roll grid ({rho_ax[0]:g} to {rho_ax[-1]:g} deg); build a model "
                "that covers it: `pointcal simulate --rho LO:HI:STEP` (Python: "
                "SimulationSettings(rho_deg=...), or usability.load_model(..., "
                "rho_deg=[...]) to extend the cached model)"
            )
        q = None if requirement_arcmin is None else _first_outside(requirement_arcmin, q_ax, eps)
        if q is not None:
            raise OutsideGridError(
                f"usability model: requirement_arcmin = {q:g} is "
                f"outside the model's requirement axis ({q_ax[0]:g} to {q_ax[-1]:g}'); "
                "build a model that covers it: SimulationSettings("
                "requirement_axis_arcmin=...) or usability.load_model(..., "
                "requirement_arcmin=[...])"
            )
        # the lowest node at or above the detection limit: a node below it (a source never
        # detected there) says nothing about the SNRs between the limit and the next node
        above = self.snr[self.snr >= self.detect_sigma * (1 - eps)]
        lowest = float(above[0]) if above.size else np.inf
        if snr is not None and lowest > self.detect_sigma * (1 + eps):
            x = np.asarray(snr, float)
            bad = (x > self.detect_sigma) & (x < lowest * (1 - eps))
            if np.any(bad):
                raise OutsideGridError(
                    f"usability model: SNR {float(x[bad].flat[0]):g} lies between the "
                    f"detection limit ({self.detect_sigma:g}) and the model's lowest simulated "
                    f"SNR at or above it ({lowest:g}); rebuild the model with SNR nodes down "
                    f"to {self.detect_sigma:g} (the default grid has them; `pointcal simulate "
                    "--snr ...`)"
                )

    @staticmethod
    def _cell(axis, x, side: str = "left"):
        """Lower node index and weight of ``x`` (clipped to the axis) on a linear axis.

        ``side``: which cell a value on an inner node falls in, ``"left"`` (the cell below,
        weight 1) or ``"right"`` (the cell above, weight 0, as scipy's
        ``RegularGridInterpolator`` chooses; :meth:`_multilinear`).
        """
        x = np.clip(x, axis[0], axis[-1])
        i = np.clip(np.searchsorted(axis, x, side=side) - 1, 0, axis.size - 2)
        t = (x - axis[i]) / (axis[i + 1] - axis[i])
        return i, t

    @classmethod
    def _multilinear(cls, axes, values, points) -> np.ndarray:
        """Linear interpolation of ``values`` on the regular grid ``axes`` at ``points``.

        The floats of ``scipy.interpolate.RegularGridInterpolator(axes, values,
        method="linear")`` at the points clipped to the grid, bit for bit (checked in
        ``tests/planner/test_usability.py``): the same cells (a value on an inner node in the
        cell above it), the same weights, and the same sum, corner by corner in
        ``itertools.product`` order with each corner's weight multiplied axis by axis, as
        its ``_evaluate_linear`` does.  Done here in numpy because importing
        ``scipy.interpolate`` cost ``plan weekly`` ~0.4 s of CPU, more than it evaluates.
        :meth:`_bilinear_pairs` (:meth:`evaluate_many`) sums in another order (the roll and
        requirement axes first), so its values agree only to float rounding: it cannot
        stand in for this one without changing the plans' floats.

        Parameters
        ----------
        axes : sequence of ndarray
            Strictly increasing axes, each of two nodes or more.
        values : ndarray
            Table of shape ``tuple(a.size for a in axes)``.
        points : sequence of ndarray
            One coordinate array (N,) per axis (clipped to the axis).

        Returns
        -------
        ndarray (N,)
        """
        cells = [cls._cell(ax, x, side="right") for ax, x in zip(axes, points, strict=True)]
        lower = [(i, 1.0 - t) for i, t in cells]
        upper = [(i + 1, t) for i, t in cells]
        out = np.zeros(np.shape(points[0]))
        for corner in itertools.product(*zip(lower, upper, strict=True)):
            index, weights = zip(*corner, strict=True)
            w = weights[0]
            for wk in weights[1:]:
                w = w * wk
            out = out + values[index] * w
        return out

    @classmethod
    def _bilinear_many(cls, axes, values, logs, second, rho, req) -> np.ndarray:
        """The 4-D table at (logs, second) per passage x (rho, req) pairs: (R, Q, N)."""
        return cls._bilinear_pairs(axes, cls._pair_table(axes, values, rho, req), logs, second)

    @classmethod
    def _pair_table(cls, axes, values, rho, req) -> np.ndarray:
        """The table reduced to the (rho, req) pairs: ``(n_snr * n_second, R, Q)``, C order.

        Multilinear interpolation is a tensor product, so the roll and requirement axes are
        interpolated first, once for all passages; the rows are the (SNR, second) nodes, so
        a passage's corner is one contiguous gather of all its pairs.
        """
        ir, tr = cls._cell(axes[2], rho)
        iq, tq = cls._cell(axes[3], req)
        v = values.transpose(2, 3, 0, 1)  # (roll, requirement, snr, second)
        a, b = (1.0 - tr)[:, None, None, None], tr[:, None, None, None]
        c, d = (1.0 - tq)[None, :, None, None], tq[None, :, None, None]
        # one gather per corner straight to (R, Q, ...): indexing the roll first would copy
        # the whole table at each roll (~10 MB for the default grid) four times per call
        r0, r1, q0, q1 = ir[:, None], ir[:, None] + 1, iq[None, :], iq[None, :] + 1
        red = a * c * v[r0, q0] + a * d * v[r0, q1] + b * c * v[r1, q0] + b * d * v[r1, q1]
        out = np.ascontiguousarray(red.reshape(red.shape[0], red.shape[1], -1).transpose(2, 0, 1))
        out.flags.writeable = False
        return out

    @classmethod
    def _bilinear_pairs(cls, axes, table, logs, second) -> np.ndarray:
        """:meth:`_bilinear_many` from a :meth:`_pair_table`: (R, Q, N)."""
        i0, t0 = cls._cell(axes[0], logs)
        i1, t1 = cls._cell(axes[1], second)
        n1 = axes[1].size
        k = i0 * n1 + i1
        u0, u1 = 1.0 - t0, 1.0 - t1
        # the weights' products in the order of the four-term sum below (same floats)
        out = np.take(table, k, axis=0) * (u0 * u1)[:, None, None]
        out += np.take(table, k + 1, axis=0) * (u0 * t1)[:, None, None]
        out += np.take(table, k + n1, axis=0) * (t0 * u1)[:, None, None]
        out += np.take(table, k + n1 + 1, axis=0) * (t0 * t1)[:, None, None]
        return out.transpose(1, 2, 0)

    def _cached_pair_table(self, which: str, axes, values, rho, req) -> np.ndarray:
        """:meth:`_pair_table`, kept for the last few (rho, req) lists (a sweep asks for the
        same ones for every strategy)."""
        cache = self.__dict__.setdefault("_pair_tables", {})
        key = (which, rho.tobytes(), req.tobytes())
        hit = cache.get(key)
        if hit is None:
            if len(cache) >= 8:
                cache.clear()
            hit = cache[key] = self._pair_table(axes, values, rho, req)
        return hit

    def __getstate__(self):
        state = dict(self.__dict__)
        # derived on demand: not worth pickling to a worker
        state.pop("_pair_tables", None)
        return state

    @property
    def widest_gap_ratio(self) -> float:
        """The widest simulated gap, as a ratio to ``step_arcmin``: wider gaps (a longer
        ring, a faster drift) get an extrapolated ``P_use`` (see :meth:`__call__`)."""
        return float(np.max(self._gap_axis))

    def gap_ratio(self, psi_deg, step_arcmin) -> np.ndarray:
        """Cross-scan gap of a crossing over the model's widest gap: ``(s/s0) |cos psi|``."""
        ratio = np.asarray(step_arcmin, float) / self.step_arcmin
        return ratio * np.abs(np.cos(np.radians(np.asarray(psi_deg, float))))

    def equivalent_phase_deg(self, psi_deg, step_arcmin) -> np.ndarray:
        """Phase of the nominal table with the same cross-scan gap ``step |cos psi|``.

        Gaps wider than the nominal one map to 0 deg here; ``__call__`` uses the
        wide-gap table for them instead.

        Examples
        --------
        >>> # twice the nominal step at 60 deg has the nominal gap at 0 deg
        >>> m.equivalent_phase_deg(60.0, 2 * m.step_arcmin)  # doctest: +SKIP
        array(0.)
        """
        psi = np.asarray(psi_deg, float)
        ratio = np.asarray(step_arcmin, float) / self.step_arcmin
        c = np.clip(ratio * np.abs(np.cos(np.radians(psi))), 0.0, 1.0)
        same = np.isclose(ratio, 1.0, rtol=1e-12, atol=0.0)
        return np.where(same, psi, np.degrees(np.arccos(c)))

    def for_pairs(self, rho_deg_list, requirement_list) -> UsabilityModel:
        """A copy holding only the roll and requirement nodes these values interpolate
        between (what a sweep sends to its workers).

        :meth:`evaluate_many` at these rolls and requirements gives the same values as
        this model, bit for bit: each value's cell and weight are computed from the same
        two nodes (the nodes around each value are kept, and none is added between them),
        and the SNR and phase axes are whole.  For the default grid (17 rolls x 150
        requirements) at 3 rolls x 5 requirements the table is ~40x smaller (73 MB ->
        ~2 MB pickled): scattering it to every worker and unpickling it there cost more
        client CPU than anything else while the workers computed.  Other rolls and
        requirements are outside the copy's grid (:class:`OutsideGridError`).

        Parameters
        ----------
        rho_deg_list, requirement_list : sequence of float
            As for :meth:`evaluate_many` (``None`` requirement: the default).

        Raises
        ------
        OutsideGridError
            A roll or requirement this model does not cover.
        """
        rho = np.asarray(rho_deg_list, float).reshape(-1)
        req = np.array(
            [self.requirement_arcmin if q is None else q for q in np.atleast_1d(requirement_list)],
            dtype=float,
        ).reshape(-1)
        self.check_range(rho_deg=rho, requirement_arcmin=req)

        def kept(axis, values):
            if axis.size < 2 or values.size == 0:
                return np.arange(axis.size)
            i, _ = self._cell(axis, values)
            return np.unique(np.concatenate([i, i + 1]))

        kr, kq = kept(self.rho_deg, rho), kept(self.requirement_axis_arcmin, req)

        def cut(table):  # (snr, second, roll, requirement)
            return None if table is None else table[:, :, kr][:, :, :, kq]

        area = self.area_frac
        if area is not None and area.ndim == 3 and area.shape[2] == self.rho_deg.size:
            area = area[:, :, kr]  # (snr, psi, roll)
        return UsabilityModel(
            self.snr,
            self.psi_deg,
            self.rho_deg[kr],
            self.requirement_axis_arcmin[kq],
            cut(self.grid),
            settings=self.settings,
            settings_hash=self.settings_hash,
            instrument_name=self.instrument_name,
            instrument_hash=self.instrument_hash,
            requirement_arcmin=self.requirement_arcmin,
            step_arcmin=self.step_arcmin,
            detect_sigma=self.detect_sigma,
            area_frac=area,
            gap_ext_ratio=self.gap_ext_ratio if self.grid_ext is not None else None,
            grid_ext=cut(self.grid_ext),
            code_version=self.code_version,
        )

    # -- persistence -------------------------------------------------------------------
    def save(self, path) -> Path:
        """Write the model to ``path`` (.npz, atomically)."""
        path = Path(path)
        buf = io.BytesIO()
        extra = {} if self.area_frac is None else {"area_frac": self.area_frac}
        if self.grid_ext is not None:
            extra |= {"gap_ext_ratio": self.gap_ext_ratio, "grid_ext": self.grid_ext}
        np.savez_compressed(
            buf,
            format_version=np.int64(FORMAT_VERSION),
            snr=self.snr,
            psi_deg=self.psi_deg,
            rho_deg=self.rho_deg,
            requirement_axis_arcmin=self.requirement_axis_arcmin,
            grid=self.grid,
            settings_json=np.array(json.dumps(self.settings, sort_keys=True)),
            settings_hash=np.array(self.settings_hash),
            instrument_name=np.array(self.instrument_name),
            instrument_hash=np.array(self.instrument_hash),
            requirement_arcmin=np.float64(self.requirement_arcmin),
            step_arcmin=np.float64(self.step_arcmin),
            detect_sigma=np.float64(self.detect_sigma),
            code_version=np.array(self.code_version),
            **extra,
        )
        with atomic_path(path) as tmp:
            tmp.write_bytes(buf.getvalue())
        return path

    @staticmethod
    def read_stamp(path) -> dict[str, str]:
        """Which simulation made the model file ``path``, read without its tables.

        An .npz is a zip archive whose members ``np.load`` inflates one at a time, when
        asked: this reads three short strings where :meth:`load` inflates every table
        (~0.2 s of CPU for the default grid's 5 MB file).  What a cache needs to know
        whether a file is current (:func:`planner.usability.has_current_model`).

        Returns
        -------
        dict
            ``settings_hash``, ``instrument_hash`` and ``code_version`` (empty when the
            file predates it, as in :meth:`load`).

        Raises
        ------
        InputError
            Not a model file :meth:`load` could read (its tables are not read, so a
            corrupt table goes unnoticed here).
        """
        path = _check_model_file(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                _check_keys(path, z.files)
                stamp = {k: str(z[k]) for k in ("settings_hash", "instrument_hash")}
                stamp["code_version"] = str(z["code_version"]) if "code_version" in z else ""
        except InputError:
            raise
        except Exception as exc:  # zip/npz corruption of any kind
            raise InputError(f"{path}: cannot read usability model ({exc})") from None
        return stamp

    @classmethod
    def load(cls, path) -> UsabilityModel:
        """Read a model written by :meth:`save` (InputError naming the file if bad)."""
        path = _check_model_file(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                _check_keys(path, z.files)
                d = {k: z[k] for k in z.files}
        except InputError:
            raise
        except Exception as exc:  # zip/npz corruption of any kind
            raise InputError(f"{path}: cannot read usability model ({exc})") from None
        return cls(
            d["snr"],
            d["psi_deg"],
            d["rho_deg"],
            d["requirement_axis_arcmin"],
            d["grid"],
            settings=json.loads(str(d["settings_json"])),
            settings_hash=str(d["settings_hash"]),
            instrument_name=str(d["instrument_name"]),
            instrument_hash=str(d["instrument_hash"]),
            requirement_arcmin=float(d["requirement_arcmin"]),
            step_arcmin=float(d["step_arcmin"]),
            detect_sigma=float(d["detect_sigma"]),
            area_frac=d.get("area_frac"),
            gap_ext_ratio=d.get("gap_ext_ratio"),
            grid_ext=d.get("grid_ext"),
            # (absent from files written before it was recorded: not known)
            code_version=str(d.get("code_version", "")),
        )

    def __repr__(self) -> str:
        return (
            f"UsabilityModel({self.instrument_name}, snr={self.snr.tolist()}, "
            f"psi={self.psi_deg.size} bins, rho={self.rho_deg.tolist()}, "
            f"requirement={self.requirement_arcmin}', hash={self.settings_hash})"
        )
