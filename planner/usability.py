"""The usability model the weekly planner consumes: found, cached or built.

:class:`UsabilityModel` (``P_use(SNR, psi, rho)`` with a requirement axis, and how it is
interpolated) is defined in :mod:`planner.usability_model` and importable from here.
This module finds the model to plan with: :func:`load_model` (a file, or the cache, or a
simulation; extended to cover the rolls and requirements asked for),
:func:`get_or_build` (the cache keyed by the simulation settings' hash; a model
simulated by other code is rebuilt, :func:`cached_model`, :func:`has_current_model`),
:func:`store_model` (a model ``pointcal simulate`` made, for the planner to reuse),
:func:`covering_settings`, :func:`model_path`, :func:`check_compatible` and
:func:`quick_settings` (a small grid for tests and ``pointcal run --quick``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from catalog.errors import InputError
from planner._light import CacheNotWritten
from planner.usability_model import FORMAT_VERSION, OutsideGridError, UsabilityModel

__all__ = [
    "CacheNotWritten",
    "FORMAT_VERSION",
    "MAX_EXTRA_NODES",
    "OutsideGridError",
    "UsabilityModel",
    "cached_model",
    "check_compatible",
    "covering_settings",
    "get_or_build",
    "has_current_model",
    "load_model",
    "model_path",
    "quick_settings",
    "store_model",
]


def quick_settings():
    """A small grid that builds in a couple of seconds (tests, ``pointcal run --quick``).

    Examples
    --------
    >>> quick_settings().realisations
    40
    """
    from planner.simulation import SimulationSettings  # noqa: PLC0415

    # SNR from the detection limit, two nodes per octave (no interpolation from 5 sigma)
    # to 640, then one per octave to 20,480 (the bright end still rises at large roll)
    snr = tuple(round(5.0 * 2.0 ** (k / 2.0), 3) for k in range(15))
    snr += tuple(640.0 * 2.0**k for k in range(1, 6))
    return SimulationSettings(
        snr=snr,
        rho_deg=(-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0),
        phase_bin_deg=5.0,
        n_positions=8,
        max_repointings=24,
        realisations=40,
    )


def check_compatible(model: UsabilityModel, instrument) -> None:
    """Raise InputError when ``model`` was not built for ``instrument`` (hash mismatch)."""
    h = instrument.hash()
    if model.instrument_hash != h:
        raise InputError(
            f"usability model was built for instrument {model.instrument_name} "
            f"(hash {model.instrument_hash}) but instrument {instrument.name} (hash {h}) is "
            "in use; rebuild it with `pointcal simulate --instrument ...`"
        )


def model_path(instrument, settings=None, cache_dir=None) -> Path:
    """Cache file of the model for ``instrument`` and ``settings``."""
    from catalog.paths import cache_dir as default_cache  # noqa: PLC0415
    from planner.simulation import SimulationSettings  # noqa: PLC0415

    st = settings or SimulationSettings()
    root = Path(cache_dir) if cache_dir is not None else default_cache() / "usability"
    return root / f"{st.hash(instrument)}.npz"


#: Most nodes a model is extended by on one side of an axis (beyond: refused as a typo).
MAX_EXTRA_NODES = 200


def covering_settings(settings=None, *, rho_deg=None, requirement_arcmin=None):
    """``settings`` with the roll grid and requirement axis widened to cover the values.

    The roll grid is extended outward in its own step (its spacing if uniform, else
    0.5 deg) until it covers every ``rho_deg``; the requirement axis likewise (0.1'
    steps by default).  Settings that already cover them are returned unchanged, so the
    cache key (the settings hash) only changes when nodes must be added.

    Examples
    --------
    >>> from planner.simulation import SimulationSettings
    >>> covering_settings(SimulationSettings(), rho_deg=[6.2]).rho_deg[-1]
    6.5
    """
    from catalog.quantities import values_in  # noqa: PLC0415
    from planner.simulation import SimulationSettings  # noqa: PLC0415

    st = settings or SimulationSettings()
    changes = {}
    if rho_deg is not None:
        rho_deg = values_in(rho_deg, "deg", "rho_deg")
    if requirement_arcmin is not None:
        requirement_arcmin = values_in(requirement_arcmin, "arcmin", "requirement_arcmin")

    def widen(axis, values, default_step, name, lo_limit=None, hi_limit=None):
        ax = np.asarray(axis, float)
        v = np.asarray(values, float).reshape(-1)
        if v.size == 0 or not np.all(np.isfinite(v)):
            raise InputError(f"{name}: expected finite numbers, got {list(v)}")
        d = np.diff(ax)
        step = float(d[0]) if d.size and np.allclose(d, d[0]) else default_step
        lo, hi = float(ax[0]), float(ax[-1])
        # Limits first: a value far outside them would otherwise ask for a huge node list.
        if lo_limit is not None and v.min() <= lo_limit:
            raise InputError(f"{name}: {v.min():g} cannot be simulated (must be > {lo_limit:g})")
        if hi_limit is not None and v.max() >= hi_limit:
            raise InputError(f"{name}: {v.max():g} cannot be simulated (must be < {hi_limit:g})")
        n_lo_f = np.ceil((lo - v.min()) / step - 1e-9)
        n_hi_f = np.ceil((v.max() - hi) / step - 1e-9)
        if max(n_lo_f, n_hi_f) > MAX_EXTRA_NODES:
            raise InputError(
                f"{name}: {v.min():g}..{v.max():g} is more than {MAX_EXTRA_NODES} grid steps"
                f" ({step:g}) outside the model's grid {lo:g}..{hi:g}"
            )
        n_lo, n_hi = max(0, int(n_lo_f)), max(0, int(n_hi_f))
        if n_lo == n_hi == 0:
            return None
        new = [lo - step * k for k in range(n_lo, 0, -1)] + list(ax)
        new += [hi + step * k for k in range(1, n_hi + 1)]
        new = [round(x, 9) for x in new]
        # the widened grid keeps its step: its outer node may pass a limit the value does not
        if lo_limit is not None and new[0] <= lo_limit:
            raise InputError(
                f"{name}: {v.min():g} needs a grid node at {new[0]:g}, which cannot be "
                f"simulated (must be > {lo_limit:g}); expected {name} >= {lo_limit + step:g} "
                "with this model's grid step"
            )
        if hi_limit is not None and new[-1] >= hi_limit:
            raise InputError(
                f"{name}: {v.max():g} needs a grid node at {new[-1]:g}, which cannot be "
                f"simulated (must be < {hi_limit:g}); expected {name} <= {hi_limit - step:g} "
                "with this model's grid step"
            )
        return tuple(new)

    if rho_deg is not None:
        new = widen(st.rho_deg, rho_deg, 0.5, "rho_deg", -90.0, 90.0)
        if new is not None:
            changes["rho_deg"] = new
    if requirement_arcmin is not None:
        new = widen(st.requirement_axis_arcmin, requirement_arcmin, 0.1, "requirement_arcmin", 0)
        if new is not None:
            changes["requirement_axis_arcmin"] = new
    return st.replace(**changes) if changes else st


def load_model(
    instrument,
    path=None,
    settings=None,
    *,
    cache_dir=None,
    progress=None,
    rho_deg=None,
    requirement_arcmin=None,
) -> UsabilityModel:
    """The usability model to plan with, checked against ``instrument``.

    Read from ``path`` when given, else taken from the cache or simulated with
    ``settings`` (:func:`get_or_build`). This is the one loader the CLI, the sweep and
    ``pointcal run`` share.

    Parameters
    ----------
    instrument : planner.instrument.Instrument, str or path-like
        The instrument the model must have been built for (a preset name or an
        instrument TOML file is loaded).
    path : path-like, optional
        A model file written by :meth:`UsabilityModel.save` (``pointcal simulate``).
    settings : planner.simulation.SimulationSettings, optional
        Settings when the model is taken from the cache or built (default: the default simulation grid).
    cache_dir : path-like, optional
        Cache folder (default ``catalog.paths.cache_dir()/usability``).
    progress : None, callable(done, total) or rich.progress.Progress
        Progress report while a model is being simulated.
    rho_deg, requirement_arcmin : sequence of float, optional
        Rolls and requirements the caller will query.  A cached/built model is extended
        to cover them (:func:`covering_settings`: more roll nodes or requirement nodes,
        cached under the widened settings' hash); a model read from ``path`` that does
        not cover them is refused (:class:`OutsideGridError`), never clipped.

    Raises
    ------
    InputError
        Missing or unreadable ``path``; a model built for another instrument; a model
        file that does not cover ``rho_deg`` / ``requirement_arcmin``.

    Examples
    --------
    >>> from planner.instrument import Instrument  # doctest: +SKIP
    >>> m = load_model(Instrument.load("planck-hfi-857"), "reports/sim/usability.npz")  # doctest: +SKIP
    >>> m = load_model("planck-hfi-857")  # a preset name or TOML path works too  # doctest: +SKIP
    """
    from catalog.quantities import values_in  # noqa: PLC0415

    if rho_deg is not None:
        rho_deg = values_in(rho_deg, "deg", "rho_deg")
    if requirement_arcmin is not None:
        requirement_arcmin = values_in(requirement_arcmin, "arcmin", "requirement_arcmin")
    from planner.instrument import as_instrument  # noqa: PLC0415

    instrument = as_instrument(instrument)
    if path is not None:
        model = UsabilityModel.load(path)
        try:
            check_compatible(model, instrument)
        except InputError as exc:  # name the file the user gave
            raise InputError(f"{path}: {exc}") from None
        model.check_range(rho_deg=rho_deg, requirement_arcmin=requirement_arcmin)
    else:
        settings = covering_settings(
            settings, rho_deg=rho_deg, requirement_arcmin=requirement_arcmin
        )
        from planner.progress import done_total_callback  # noqa: PLC0415

        cb, finish = done_total_callback(progress, "usability model (cached after first use)")
        try:
            model = get_or_build(instrument, settings, cache_dir=cache_dir, progress=cb)
        finally:
            finish()
    check_compatible(model, instrument)
    return model


def cached_model(instrument, settings=None, cache_dir=None) -> UsabilityModel | None:
    """The cached model for ``instrument``/``settings`` if it is current, else None.

    Current: readable, simulated with these settings for this instrument (both hashes),
    and by this code (:func:`planner.simulation.code_version`; a model of another pointcal
    version or simulation is stale even when the settings are the same).

    Examples
    --------
    >>> from planner.instrument import Instrument
    >>> cached_model(Instrument.load("planck-hfi-857"), quick_settings(), "/nonexistent")
    """
    from planner.simulation import SimulationSettings, is_current  # noqa: PLC0415

    st = settings or SimulationSettings()
    path = model_path(instrument, st, cache_dir)
    if not path.is_file():
        return None
    try:
        model = UsabilityModel.load(path)
    except InputError:
        return None  # unreadable: rebuilt by get_or_build
    return model if is_current(model, instrument, st) else None


def has_current_model(instrument, settings=None, cache_dir=None) -> bool:
    """Whether the cache holds a current model for ``instrument``/``settings``.

    The test of :func:`cached_model` (the same hashes and code version) on the file's
    stamp alone (:meth:`UsabilityModel.read_stamp`), without reading the model: a command
    that only has to say whether a build is coming (``announce_model_build``) then reads
    the 5 MB file once, when it loads the model, not twice.  A file whose stamp is current
    but whose tables are corrupt passes here and is rebuilt by :func:`get_or_build`.

    Examples
    --------
    >>> from planner.instrument import Instrument
    >>> has_current_model(Instrument.load("planck-hfi-857"), quick_settings(), "/nonexistent")
    False
    """
    from types import SimpleNamespace  # noqa: PLC0415

    from planner.simulation import SimulationSettings, is_current  # noqa: PLC0415

    st = settings or SimulationSettings()
    path = model_path(instrument, st, cache_dir)
    if not path.is_file():
        return False
    try:
        stamp = UsabilityModel.read_stamp(path)
    except InputError:
        return False  # unreadable: rebuilt by get_or_build
    return is_current(SimpleNamespace(**stamp), instrument, st)


def get_or_build(instrument, settings=None, *, cache_dir=None, progress=None) -> UsabilityModel:
    """The usability model for ``instrument``/``settings``: from the cache, or simulated.

    The cache file is ``<cache_dir>/<settings hash>.npz`` (default
    ``catalog.paths.cache_dir()/usability``; ``POINTCAL_CACHE_DIR`` moves it).  A cached
    file that is not current (:func:`cached_model`: unreadable, other hashes, or simulated
    by other code) is rebuilt and replaced.

    Examples
    --------
    >>> from planner.instrument import Instrument  # doctest: +SKIP
    >>> m = get_or_build(Instrument.load("planck-hfi-857"), quick_settings())  # doctest: +SKIP
    """
    from planner.simulation import SimulationSettings, run_simulation  # noqa: PLC0415

    st = settings or SimulationSettings()
    model = cached_model(instrument, st, cache_dir)
    if model is not None:
        return model
    result = run_simulation(instrument, st, progress=progress)
    model = UsabilityModel.from_result(result)
    from catalog.errors import OutputError  # noqa: PLC0415

    try:
        store_model(model, instrument, st, cache_dir)
    except (OSError, OutputError) as exc:
        # a cache that cannot be written costs the next run a simulation, not this run
        # its plan (the model is in hand)
        import warnings  # noqa: PLC0415

        why = getattr(exc, "strerror", None) or str(exc)
        where = getattr(exc, "filename", None) or model_path(instrument, st, cache_dir)
        warnings.warn(
            f"the usability model was not cached ({why}: {where}); the next run "
            "simulates it again (set POINTCAL_CACHE_DIR to a writable folder)",
            CacheNotWritten,
            stacklevel=2,
        )
    return model


def store_model(model: UsabilityModel, instrument, settings=None, cache_dir=None) -> Path:
    """Put ``model`` in the cache, where :func:`get_or_build` looks for ``settings``.

    ``pointcal simulate`` uses it, so that the planner reuses the model it simulated
    instead of simulating the same settings again.

    Raises
    ------
    InputError
        ``model`` was simulated with other settings or for another instrument (its
        hashes differ): it would be found under the wrong key.
    """
    from planner.simulation import SimulationSettings  # noqa: PLC0415

    st = settings or SimulationSettings()
    h = st.hash(instrument)
    if model.settings_hash != h or model.instrument_hash != instrument.hash():
        raise InputError(
            f"usability model (settings hash {model.settings_hash}, instrument "
            f"{model.instrument_name}) was not simulated with these settings (hash {h}) for "
            f"instrument {instrument.name}; it cannot be cached under them"
        )
    path = model_path(instrument, st, cache_dir)
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_temporaries(path.parent)
    return model.save(path)


def _remove_stale_temporaries(folder: Path, older_than_s: float = 3600.0) -> None:
    """Remove the temporary files of cache writes killed before their rename (a model is
    written in seconds: an hour-old one has no writer left)."""
    import contextlib  # noqa: PLC0415
    import time  # noqa: PLC0415

    now = time.time()
    for t in folder.glob(".*.tmp.*"):
        with contextlib.suppress(OSError):
            if now - t.stat().st_mtime > older_than_s:
                t.unlink()
