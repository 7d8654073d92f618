"""``pointcal run``: the main job in one call, with defaults.

1. The calibrator catalogue: ``<catalog_dir>/calibrators.parquet`` is reused when it exists,
   is a pointcal catalogue with the planner's columns, and its sky matches ``sky``
   (``auto`` accepts any sky; ``iras`` / ``synthetic`` require that sky). Otherwise it is
   built (:func:`catalog.build.build_catalog`, ``sky``; offline ``auto`` falls back to the
   synthetic sky, labelled so everywhere).
2. The usability model: :func:`planner.usability.load_model` (cached on disk, keyed by
   the instrument and settings hash; default settings, or
   :func:`planner.usability.quick_settings` with ``quick=True``).
3. The ecliptic baseline at ``rho = 0``: :func:`planner.availability.plan_weekly`, written
   by :func:`planner.availability.write_weekly_outputs` into ``<out_dir>/ecliptic/``
   (``weekly.csv``, ``crossings.parquet``, ``summary.json``, ``report.html``; the same
   layout as ``pointcal plan weekly --out <out_dir>/ecliptic/``, so further strategies can
   sit beside it), plus ``<out_dir>/run.json`` (the dict this returns).

``quick=True`` uses the small usability grid and 20 flux Monte Carlo draws when a
catalogue has to be built (the draws only set the flux uncertainties, which the planner
does not use): minutes become seconds. Nothing here needs the network when the sky is
synthetic or the IRAS tables are cached.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from catalog.atomic import atomic_write_text, ensure_writable_dir
from catalog.errors import InputError
from catalog.jsonutil import dumps_json

#: Monte Carlo draws of the flux uncertainties for a catalogue built by ``run --quick``.
QUICK_N_MC = 20
SKIES = ("auto", "iras", "synthetic")


def _catalog_matches(path: Path, sky: str, n_rows: int | None = None) -> tuple[bool, str]:
    """Whether an existing catalogue file can be reused for ``sky`` (and why not).

    A synthetic catalogue built from a reduced sky (``synthetic_n_rows`` in its
    provenance) is reused only when the same ``n_rows`` is asked, and vice versa.
    """
    from catalog.export import read_provenance
    from planner.crossings import REQUIRED_COLUMNS

    if not path.is_file():
        return False, "no catalogue yet"
    try:
        prov = read_provenance(path)
    except InputError as exc:
        return False, str(exc)
    if prov is None:
        return False, f"{path} has no pointcal provenance"
    have = str(prov.get("sky", "unknown"))
    if sky != "auto" and have != sky:
        return False, f"{path} was built from the {have} sky, --sky {sky} asked"
    built_rows = prov.get("synthetic_n_rows")
    if have == "synthetic" and built_rows != n_rows:
        return False, f"{path} was built from {_size(built_rows)}, {_size(n_rows)} asked"
    from catalog.build import DEFAULT_SED

    model = (prov.get("sed") or {}).get("galaxies", {}).get("model", "paper")
    if model != DEFAULT_SED:
        return False, f"{path} has {model}-model galaxy fluxes; the default is {DEFAULT_SED}"
    try:
        import pyarrow.parquet as pq

        names = set(pq.read_schema(path).names)
    except (OSError, ValueError) as exc:
        return False, f"{path}: unreadable ({exc})"
    missing = [c for c in REQUIRED_COLUMNS if c not in names]
    if missing:
        return False, f"{path} lacks column(s) {', '.join(missing)}"
    return True, f"reusing {path} ({have} sky)"


def _size(n_rows) -> str:
    return "the full synthetic sky" if n_rows is None else f"{int(n_rows):,} synthetic rows"


def _stage_progress(progress, description: str):
    """A ``progress(stage, i, n)`` callback for build_catalog, drawing on a rich Progress."""
    if progress is None or not hasattr(progress, "add_task"):
        return None, None
    task = progress.add_task(description, total=None)

    def cb(stage, i, n):
        progress.update(task, description=f"{description}: {stage}", completed=i, total=n)

    return cb, task


def run_main(
    out_dir: str | os.PathLike = "reports",
    *,
    sky: str = "auto",
    quick: bool = False,
    progress=None,
    catalog_dir: str | os.PathLike = "catalogs",
    instrument: str = "planck-hfi-857",
    rebuild: bool = False,
    n_rows: int | None = None,
) -> dict:
    """Build or reuse the catalogue and the usability model, plan the ecliptic baseline.

    Parameters
    ----------
    out_dir : path-like
        Reports folder; the plan goes to ``<out_dir>/ecliptic/``, the run summary to
        ``<out_dir>/run.json``.
    sky : {"auto", "iras", "synthetic"}
        Sky of the catalogue when one is built (and required of a reused one unless auto).
    quick : bool
        Small usability grid and fewer flux Monte Carlo draws (tests, first look).
    progress : rich Progress, optional
        Progress display (a ``rich.progress.Progress``).
    catalog_dir : path-like
        Where the catalogue is looked for and built (``calibrators.parquet``...).
    instrument : str
        Instrument preset or TOML file.
    rebuild : bool
        Build the catalogue even when a matching one exists.
    n_rows : int, optional
        Rows of the synthetic sky when one is built (default: full size; for tests and
        demos, see :func:`catalog.build.build_catalog`).

    Returns
    -------
    dict
        ``report`` (path of report.html), ``out_dir``, ``sky``, ``synthetic``, ``catalog``
        (path, reused, reason, n_sources), ``usability`` (settings hash, quick), the
        headline numbers ``total, weekly_min, weekly_mean, weekly_max, weeks_below_one``,
        ``galactic`` / ``extragalactic`` stats, ``strategy``, ``rho_deg``,
        ``requirement_arcmin``, ``paths``, ``warning`` and ``elapsed_s``.

    Examples
    --------
    >>> info = run_main("reports", quick=True)  # doctest: +SKIP
    >>> info["report"]  # doctest: +SKIP
    'reports/ecliptic/report.html'
    """
    t0 = time.perf_counter()
    if sky not in SKIES:
        raise InputError(f"sky (--sky): got {sky!r}; expected one of {', '.join(SKIES)}")
    from planner.availability import load_catalog, plan_weekly, write_weekly_outputs
    from planner.instrument import Instrument
    from planner.scanning import Ecliptic

    out = ensure_writable_dir(out_dir)
    cat_dir = ensure_writable_dir(catalog_dir)
    inst = Instrument.load(instrument)
    from planner.channels import require_flux_columns, require_predicted_channels

    require_predicted_channels(inst)  # before a build or a simulation that could not be used
    cat_path = cat_dir / "calibrators.parquet"

    # 1. catalogue ------------------------------------------------------------------------
    reuse, reason = (
        (False, "--rebuild asked") if rebuild else _catalog_matches(cat_path, sky, n_rows)
    )
    warning = None
    if not reuse:
        from catalog.atomic import output_set
        from catalog.build import build_catalog

        cb, task = _stage_progress(progress, "catalogue")
        # the catalogue's files as one set (journalled: a run killed while renaming them
        # is finished by the next, never a mix of two builds); the plan reads them after
        with output_set(cat_dir, within=True):
            res = build_catalog(
                sky=sky,
                out_dir=cat_dir,
                n_mc=QUICK_N_MC if quick else 200,
                progress=cb,
                n_rows=n_rows,
            )
        if task is not None:
            progress.remove_task(task)
        warning = res.provenance.get("warning")
        built_path = Path(res.paths.get("parquet", cat_path))
        reason = f"built {built_path} ({res.provenance.get('sky')} sky"
        if res.provenance.get("synthetic_n_rows") is not None:
            reason += f", {res.provenance['synthetic_n_rows']:,} rows only"
        reason += ")"
        cat_path = built_path
    catalog = load_catalog(cat_path)
    require_flux_columns(catalog, inst, str(cat_path))  # (before the model is simulated)
    cat_prov = dict(catalog.attrs.get("provenance") or {})
    if warning is None and cat_prov.get("warning"):
        # the reused catalogue's own build fell back; this run downloaded nothing
        warning = (
            f"the reused catalogue {cat_path} was built without IRAS data: {cat_prov['warning']}"
        )

    # 2. usability model ------------------------------------------------------------------
    from planner import usability as us

    settings = us.quick_settings() if quick else None
    model = us.load_model(inst, settings=settings, progress=progress)

    # 3. the ecliptic baseline at rho = 0 ---------------------------------------------------
    task = None
    if progress is not None and hasattr(progress, "add_task"):
        task = progress.add_task("plan: ecliptic, rho = 0", total=len(catalog))
    import warnings  # noqa: PLC0415

    from planner.availability import ModelRangeWarning, model_range_warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelRangeWarning)  # (joined into the run's warning)
        result = plan_weekly(
            catalog,
            Ecliptic(),
            inst,
            model,
            rho_deg=0.0,
            progress=(progress, task) if task is not None else None,
        )
    if task is not None:
        progress.remove_task(task)
    paths = write_weekly_outputs(result, out / "ecliptic")
    # (an instrument whose step_arcmin is far from the hourly ring's step: P_use
    # extrapolated; sources brighter than the model's top SNR: P_use held there)
    for text in model_range_warnings(result):
        warning = f"{warning}; {text}" if warning else text

    s = result.summary
    sky_used = str(s.get("sky", catalog.attrs.get("sky", "unknown")))
    info = {
        "report": str(paths["report"]),
        "out_dir": str(out),
        "sky": sky_used,
        "synthetic": sky_used == "synthetic",
        "warning": warning,
        "catalog": {
            "path": str(cat_path),
            "reused": bool(reuse),
            "reason": reason,
            "n_sources": int(len(catalog)),
            # those with a predicted flux in the planned channel (the rest have no SED)
            "n_sources_used": int(result.provenance["settings"]["n_sources_used"]),
        },
        "usability": {
            "settings_hash": str(getattr(model, "settings_hash", "")),
            "code_version": str(getattr(model, "code_version", "")),
            "instrument": inst.name,
            "quick": bool(quick),
        },
        "instrument": {"name": inst.name, "hash": inst.hash()},
        "channel": s.get("channel"),
        "strategy": s.get("strategy"),
        "rho_deg": s.get("rho_deg"),
        "requirement_arcmin": s.get("requirement_arcmin"),
        "total": s.get("total"),
        "weekly_min": s.get("weekly_min"),
        "weekly_mean": s.get("weekly_mean"),
        "weekly_max": s.get("weekly_max"),
        "weeks_below_one": s.get("weeks_below_one"),
        "galactic": s.get("galactic"),
        "extragalactic": s.get("extragalactic"),
        "paths": {k: str(v) for k, v in paths.items()},
    }
    from catalog.provenance import version_info  # noqa: PLC0415

    info["provenance"] = version_info()
    info["elapsed_s"] = round(time.perf_counter() - t0, 2)

    atomic_write_text(out / "run.json", dumps_json(info) + "\n")
    info["paths"]["run"] = str(out / "run.json")
    return info


def _calibrators_text(cat: dict, channel) -> str:
    n, used = cat["n_sources"], cat.get("n_sources_used", cat["n_sources"])
    if used == n:
        return f"{n:,} calibrators"
    return f"{n:,} calibrators, {used:,} with a predicted {channel or 'channel'} flux"


def headline_lines(info: dict) -> list[str]:
    """Human lines for the CLI: where the report is and the headline numbers."""
    tag = "SYNTHETIC SKY — " if info.get("synthetic") else ""
    lines = [
        f"{tag}ecliptic baseline, rho = {info.get('rho_deg', 0):g} deg, requirement "
        f"{info.get('requirement_arcmin') or 0:g}', channel {info.get('channel') or '?'} "
        f"({_calibrators_text(info['catalog'], info.get('channel'))}, {info['sky']} sky)",
        f"  expected usable calibrators: total {info['total']:.1f}; weekly min "
        f"{info['weekly_min']:.2f}, mean {info['weekly_mean']:.2f}, max "
        f"{info['weekly_max']:.2f}; weeks below one: {info['weeks_below_one']}",
    ]
    gal, ext = info.get("galactic") or {}, info.get("extragalactic") or {}
    if gal and ext:
        lines.append(
            f"  galactic: total {gal['total']:.1f}, weekly mean {gal['weekly_mean']:.2f}; "
            f"extragalactic: total {ext['total']:.1f}, weekly mean {ext['weekly_mean']:.2f}"
        )
    lines += [
        f"  catalogue: {info['catalog']['reason']}",
        f"report: {info['report']}",
    ]
    return lines


__all__ = ["QUICK_N_MC", "headline_lines", "run_main"]
