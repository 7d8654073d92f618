"""The two-ring simulation behind the reproduction's area tables and qualitative checks.

:func:`simulate_summary` runs :func:`planner.simulation.run_simulation` and keeps what the
reproduction compares, as a :class:`SimulationSummary` on the ``[snr, rho]`` grid, cached
like the usability model: keyed by the settings' hash, and rebuilt when other code
simulated it (:func:`planner.simulation.code_version`).
"""

from __future__ import annotations

import io
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from catalog.atomic import atomic_path
from planner.reproduce_compare import area_percent_sigma

#: Roll angles of the reproduction's simulation (deg): wide enough to see where the
#: usable range ends (the study puts the ends near -3 and +4 deg).
REPRO_RHO_DEG = tuple(round(-5.0 + 0.5 * i, 1) for i in range(21))


def reproduction_settings(
    *, realisations: int = 200, seed: int = 2003, rho_deg: Sequence[float] = REPRO_RHO_DEG
):
    """Simulation settings of the reproduction: the ``paper`` criterion at the SNRs of the
    study's area table (50, 100, 200, 400), roll -5..+5 deg.

    Everything else is :class:`planner.simulation.SimulationSettings`' default (so that an
    improved ``paper`` reading is used as soon as it is the default); the wide-gap extension
    is off (the study's table is at the nominal step).
    """
    from catalog.published import load_published
    from planner.simulation import SimulationSettings

    return SimulationSettings(
        snr=tuple(float(x) for x in load_published()["area"]["snr"]),
        criterion="paper",
        rho_deg=tuple(float(r) for r in rho_deg),
        realisations=int(realisations),
        seed=int(seed),
        gap_ext_ratios=(),
    )


@dataclass
class SimulationSummary:
    """What the reproduction needs of a two-ring simulation, on its ``[snr, rho]`` grid.

    Built from a :class:`planner.simulation.SimulationResult` with :meth:`from_result`
    (public methods only), or by hand (tests).
    """

    snr: np.ndarray
    rho_deg: np.ndarray
    area_percent: np.ndarray  #: phase-averaged % area available
    area_sigma: np.ndarray  #: its Monte Carlo standard error (percentage points)
    roll_rms_arcmin: np.ndarray  #: area-weighted rms roll error (nan: no usable sample)
    cross_rms_arcsec: np.ndarray  #: area-weighted rms cross-scan error
    settings: dict = field(default_factory=dict)
    instrument_name: str = ""
    instrument_hash: str = ""
    step_arcmin: float | None = None
    settings_hash: str = ""
    code_version: str = ""  #: :func:`planner.simulation.code_version` of the simulation
    from_cache: bool = False  #: read from the cache (:func:`simulate_summary`), not simulated

    @classmethod
    def from_result(cls, result) -> SimulationSummary:
        """The summary of a :class:`planner.simulation.SimulationResult`."""
        st = result.settings
        pooled = result.pooled_errors("rho")
        return cls(
            snr=np.asarray(result.snr, float),
            rho_deg=np.asarray(result.rho_deg, float),
            area_percent=np.asarray(result.area_percent(), float),
            area_sigma=area_percent_sigma(
                result.area_frac, result.phase_weight, int(st.n_positions) * int(st.realisations)
            ),
            roll_rms_arcmin=np.asarray(pooled["roll_rms_grid"], float),
            cross_rms_arcsec=np.asarray(pooled["cross_rms_grid"], float),
            settings=st.to_dict(),
            instrument_name=str(result.instrument_name),
            instrument_hash=str(result.instrument_hash),
            step_arcmin=float(result.step_arcmin),
            settings_hash=str(result.settings_hash),
            code_version=str(result.code_version),
        )

    _ARRAYS = (
        "snr",
        "rho_deg",
        "area_percent",
        "area_sigma",
        "roll_rms_arcmin",
        "cross_rms_arcsec",
    )
    _META = (
        "settings",
        "instrument_name",
        "instrument_hash",
        "step_arcmin",
        "settings_hash",
        "code_version",
    )

    def save(self, path) -> Path:
        """Write the summary to ``path`` (.npz, atomically)."""
        path = Path(path)
        meta = {k: getattr(self, k) for k in self._META}
        buf = io.BytesIO()
        np.savez_compressed(
            buf,
            meta_json=np.array(json.dumps(meta, sort_keys=True)),
            **{k: np.asarray(getattr(self, k), float) for k in self._ARRAYS},
        )
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp:
            tmp.write_bytes(buf.getvalue())
        return path

    @classmethod
    def load(cls, path) -> SimulationSummary:
        """Read a summary written by :meth:`save` (``from_cache`` set)."""
        with np.load(Path(path), allow_pickle=False) as z:
            arrays = {k: np.asarray(z[k], float) for k in cls._ARRAYS}
            meta = json.loads(str(z["meta_json"]))
        return cls(**arrays, **{k: meta[k] for k in cls._META}, from_cache=True)


def summary_path(instrument, settings, cache_dir=None) -> Path:
    """Cache file of the reproduction's simulation summary for ``instrument``/``settings``.

    ``<cache_dir>/<settings hash>.npz``, by default in ``catalog.paths.cache_dir()/reproduce``.
    """
    from catalog.paths import cache_dir as default_cache

    root = Path(cache_dir) if cache_dir is not None else default_cache() / "reproduce"
    return root / f"{settings.hash(instrument)}.npz"


def _cached_summary(path: Path, instrument, settings) -> SimulationSummary | None:
    """The summary in ``path`` if it is current (these settings, instrument and code)."""
    from planner.simulation import is_current

    if not path.is_file():
        return None
    try:
        summary = SimulationSummary.load(path)
    except Exception:  # noqa: BLE001 - any unreadable cache file is simulated again
        return None
    return summary if is_current(summary, instrument, settings) else None


def simulate_summary(
    instrument: str,
    settings,
    *,
    workers: int | None = None,
    progress=None,
    cache: bool = True,
    cache_dir=None,
) -> SimulationSummary:
    """Run the two-ring simulation of ``settings`` and summarise it for the reproduction.

    Parameters
    ----------
    instrument : str
        Instrument preset or TOML file.
    settings : planner.simulation.SimulationSettings
    workers : int, optional
        Threads of :func:`planner.simulation.run_simulation` (its default when None; the
        results do not depend on it).
    progress : callable(done, total), optional
    cache : bool
        Take the summary from the cache when a current one is there (same settings and
        instrument, simulated by this code), and store a new one (default True).  False:
        always simulate, and leave the cache alone.
    cache_dir : path-like, optional
        Cache folder (default ``catalog.paths.cache_dir()/reproduce``).
    """
    from planner.instrument import Instrument
    from planner.simulation import run_simulation

    inst = Instrument.load(instrument)
    path = summary_path(inst, settings, cache_dir) if cache else None
    if path is not None:
        hit = _cached_summary(path, inst, settings)
        if hit is not None:
            return hit
    res = run_simulation(inst, settings, progress=progress, workers=workers)
    summary = SimulationSummary.from_result(res)
    if path is not None:
        try:
            summary.save(path)
        except OSError:
            pass  # a cache that cannot be written costs the next run a simulation, no more
    return summary
