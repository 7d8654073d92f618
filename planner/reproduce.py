"""Reproduce the published tables of the 2003 study, offline, and say how close we come.

:func:`run_reproduction` recomputes every table of the study that pointcal can compute
(the pointing and roll requirements, the error budget, the calibrator selection and counts
N(>= S), the area available to the two-ring method at roll 0, the extragalactic
availability and the study's qualitative results) and sets each of our numbers beside the
published one (``catalog.published.load_published()``), with the difference and a verdict
(reproduced / within noise / differs, :mod:`planner.reproduce_compare`).

:func:`write_reproduction` writes ``reproduction.json``, ``reproduction.md`` and
``reproduction.html`` (rendered by :mod:`planner.reproduce_report`).

Examples
--------
>>> rep = run_reproduction(realisations=4, n_rows=20000)  # doctest: +SKIP
>>> write_reproduction(rep, "reports/reproduction")  # doctest: +SKIP
"""

from __future__ import annotations

import datetime as _dt
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from catalog.errors import InputError
from catalog.provenance import version_info
from planner.reproduce_compare import NSIGMA, ROW_KINDS, VERDICTS, Table
from planner.reproduce_sim import reproduction_settings, simulate_summary
from planner.reproduce_tables import (
    area_tables,
    budget_tables,
    catalogue_table,
    count_tables,
    qualitative_table,
    requirement_tables,
)

FILES = ("reproduction.json", "reproduction.md", "reproduction.html")


# ------------------------------------------------------------------------------------------
# the whole reproduction
# ------------------------------------------------------------------------------------------
@dataclass
class Reproduction:
    """Result of :func:`run_reproduction`: the tables and where the numbers come from."""

    tables: list[Table]
    provenance: dict
    synthetic: bool
    #: the :class:`planner.reproduce_sim.SimulationSummary` behind the area tables
    simulation: Any = None

    def verdict_counts(self) -> dict[str, int]:
        """Computed rows per verdict over every table (inputs and step checks are
        shown, not counted: :meth:`kind_counts`)."""
        out = dict.fromkeys(VERDICTS, 0)
        for t in self.tables:
            for k, v in t.verdict_counts().items():
                out[k] += v
        return out

    def kind_counts(self) -> dict[str, int]:
        """Rows per kind (computed, input, step check) over every table."""
        out = dict.fromkeys(ROW_KINDS, 0)
        for t in self.tables:
            for k, v in t.kind_counts().items():
                out[k] += v
        return out

    def to_dict(self) -> dict:
        """The ``reproduction.json`` document."""
        return {
            "synthetic": self.synthetic,
            "verdict_counts": self.verdict_counts(),
            # every row's kind: only the computed ones are in verdict_counts
            "row_kinds": self.kind_counts(),
            "tolerances": {
                "reproduced": "our value rounded to the digits the study prints equals it",
                "within_noise": f"|difference| <= {NSIGMA:g} x standard error + half a unit "
                "of the last printed digit",
                "differs": "otherwise",
            },
            "tables": [
                {
                    "id": t.id,
                    "title": t.title,
                    "description": t.description,
                    "notes": list(t.notes),
                    "verdict_counts": t.verdict_counts(),
                    "rows": [asdict(r) for r in t.rows],
                }
                for t in self.tables
            ],
            "provenance": self.provenance,
        }


def default_workers() -> int:
    """Simulation threads of ``pointcal reproduce``: the usable cores, at most 2."""
    n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(2, int(n or 1)))


def _progress_adapter(progress):
    """``(step(description, done, total), finish())`` for None, a callable or a rich Progress."""
    if progress is None:
        return (lambda desc, done, total: None), (lambda: None)
    if hasattr(progress, "add_task"):
        task = progress.add_task("reproducing", total=None)

        def step(desc, done, total):
            progress.update(task, description=f"reproducing: {desc}", completed=done, total=total)

        return step, (lambda: progress.remove_task(task))
    return (lambda desc, done, total: progress(done, total)), (lambda: None)


def _sed_label(prov: dict) -> str:
    """The SED model a catalogue's provenance records, in words."""
    sed = prov.get("sed")
    model = sed.get("galaxies", {}).get("model") if isinstance(sed, dict) else sed
    if model == "paper":
        return "paper (the 2003 SED model)"
    if model:
        return str(model)
    ver = prov.get("pointcal_version")
    return f"not recorded (pointcal {ver} build)" if ver else "not recorded in the catalogue"


def _build_default_catalog(seed: int, n_rows: int | None, progress_cb):
    """The synthetic sky with the 2003 SED model, built in memory."""
    from catalog.build import build_catalog

    res = build_catalog(
        sky="synthetic",
        out_dir=None,
        seed=int(seed),
        n_mc=20,  # the draws only set flux uncertainties, which the counts do not use
        n_rows=n_rows,
        progress=progress_cb,
        sed="paper",
    )
    prov = dict(res.provenance) | {"stellar_controls": res.summary.get("stellar_controls")}
    return res.catalog, len(res.flagged), prov, _sed_label(prov)


def _load_catalog_file(path):
    from planner.availability import load_catalog
    from planner.crossings import require_columns

    df = load_catalog(path)
    # the count tables need every channel's flux and the class: refused naming the file
    require_columns(df, ("class", "s353_jy", "s545_jy", "s857_jy"), where=str(path))
    prov = dict(df.attrs.get("provenance") or {})
    whole = "selected" in df.columns and not bool(df["selected"].astype(bool).all())
    if prov.get("stellar_controls") is None and whole:
        # every PSC row is at hand (psc_flagged): the stellar control sample is computable
        from catalog.selection import stellar_controls

        prov["stellar_controls"] = stellar_controls(df)
    return df, prov.get("n_rows"), prov, _sed_label(prov)


def run_reproduction(
    *,
    catalog: str | os.PathLike | None = None,
    realisations: int = 200,
    seed: int = 2003,
    n_rows: int | None = None,
    settings=None,
    instrument: str = "planck-hfi-2003-nominal",
    workers: int | None = None,
    progress=None,
    cache: bool = True,
) -> Reproduction:
    """Recompute every published table pointcal can compute and compare.

    Parameters
    ----------
    catalog : path-like, optional
        A calibrator catalogue file for the counts and the availability; default: the
        synthetic sky with the 2003 SED model, built in memory (labelled synthetic).
    realisations, seed : int
        Noise realisations and seed of the two-ring simulation (and seed of the sky).
    n_rows : int, optional
        Rows of the synthetic sky (default full size; for tests and quick looks).
    settings : planner.simulation.SimulationSettings, optional
        Simulation settings (default :func:`reproduction_settings`).
    instrument : str
        Instrument preset or TOML of the two-ring simulation (default: the study's own
        focal plane, the 2003 design of the 857 GHz row: pairs exactly aligned 1.5' apart,
        FWHM 5'; ``"planck-hfi-857"`` is the row as flown).
    workers : int, optional
        Threads of the simulation (None: :func:`default_workers`).
    progress : None, callable(done, total) or rich.progress.Progress
    cache : bool
        Take the two-ring simulation from the cache when the same settings were simulated
        before by this code (default True; :func:`planner.reproduce_sim.simulate_summary`).

    Returns
    -------
    Reproduction

    Examples
    --------
    >>> rep = run_reproduction(realisations=4, n_rows=20000)  # doctest: +SKIP
    >>> rep.verdict_counts()  # doctest: +SKIP
    """
    from catalog.published import load_published
    from planner.instrument import Instrument

    if int(realisations) != realisations or int(realisations) < 1:
        raise InputError(f"realisations: got {realisations!r}; expected an integer >= 1")
    if workers is None:
        workers = default_workers()
    if int(workers) < 1:
        raise InputError(f"workers: got {workers!r}; expected an integer >= 1")
    t0 = time.perf_counter()
    published = load_published()
    st = settings or reproduction_settings(realisations=realisations, seed=seed)
    inst = Instrument.load(instrument)  # fail early on a bad instrument
    settings_hash = st.hash(inst)
    n_cells = len(st.snr) * len(st.rho_deg) * (2 if st.gap_ext_ratios else 1)
    n_build = 6
    total = n_build + 2 + n_cells
    step, finish = _progress_adapter(progress)
    try:
        step("catalogue", 0, total)
        if catalog is None:
            cat, n_read, cat_prov, sed_model = _build_default_catalog(
                seed, n_rows, lambda stage, i, n: step(f"catalogue ({stage})", i, total)
            )
        else:
            cat, n_read, cat_prov, sed_model = _load_catalog_file(catalog)
        sky = str(cat.attrs.get("sky", cat_prov.get("sky", "unknown")))
        synthetic = sky == "synthetic" or bool(cat.attrs.get("synthetic"))
        step("requirements", n_build, total)
        tables = requirement_tables(published)
        tables += budget_tables(published)
        tables.append(
            catalogue_table(
                published,
                cat,
                n_read,
                synthetic=synthetic,
                stellar=cat_prov.get("stellar_controls"),
            )
        )
        tables += count_tables(published, cat, synthetic=synthetic, sed_model=sed_model)
        step("two-ring simulation", n_build + 1, total)
        result = simulate_summary(
            instrument,
            st,
            workers=int(workers),
            progress=lambda d, t: step("two-ring simulation", n_build + 1 + d, total),
            cache=cache,
        )
        tables += area_tables(published, result, cat, synthetic=synthetic)
        tables.append(qualitative_table(published, result))
        step("done", total, total)
    finally:
        finish()
    provenance = {
        **version_info(),
        "created_utc": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "published_reference": published["meta"]["reference"],
        "sky": sky,
        "synthetic": synthetic,
        "sed_model": sed_model,
        "catalog": str(catalog) if catalog is not None else None,
        "catalog_provenance": cat_prov,
        "catalog_rows": len(cat),
        "instrument": result.instrument_name,
        "instrument_hash": result.instrument_hash,
        "simulation_settings": st.to_dict() | {"step_arcmin": result.step_arcmin},
        "simulation_settings_hash": settings_hash,
        "simulation_workers": int(workers),
        "simulation_code_version": result.code_version,
        "simulation_from_cache": bool(result.from_cache),
        "elapsed_s": round(time.perf_counter() - t0, 2),
    }
    return Reproduction(tables, provenance, synthetic, simulation=result)


def write_reproduction(rep: Reproduction, out_dir) -> dict[str, Path]:
    """Write ``reproduction.json``, ``.md`` and ``.html`` into ``out_dir``.

    All three are rendered before any is written, and each is written atomically, so a
    failure leaves the previous set in place.

    Parameters
    ----------
    rep : Reproduction
    out_dir : path-like
        Output folder (created).

    Returns
    -------
    dict
        ``{"json": path, "md": path, "html": path}``.
    """
    from catalog.atomic import atomic_write_text, output_set
    from catalog.jsonutil import dumps_json
    from planner.reproduce_report import render_html, render_markdown

    out = Path(out_dir)
    texts = {
        "json": dumps_json(rep.to_dict()) + "\n",
        "md": render_markdown(rep),
        "html": render_html(rep),
    }
    paths = {}
    with output_set(out):
        for kind, name in zip(("json", "md", "html"), FILES, strict=True):
            paths[kind] = atomic_write_text(out / name, texts[kind])
    return paths
