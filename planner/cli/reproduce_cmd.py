"""``pointcal reproduce``: recompute the 2003 study's published tables and compare."""

from __future__ import annotations

from pathlib import Path

import typer


def register(root: typer.Typer) -> None:
    """Add the ``reproduce`` command to the root app."""
    root.command("reproduce")(reproduce)


def reproduce(
    out: Path = typer.Option(
        Path("reports/reproduction"), "--out", help="Folder of reproduction.html/.json/.md."
    ),
    catalog: Path | None = typer.Option(
        None,
        "--catalog",
        help="Calibrator catalogue for the counts (default: the synthetic sky, built in memory).",
    ),
    realisations: int = typer.Option(
        200, "--realisations", help="Noise realisations of the two-ring simulation."
    ),
    seed: int = typer.Option(2003, "--seed", help="Seed of the simulation and the synthetic sky."),
    instrument: str = typer.Option(
        "planck-hfi-2003-nominal",
        "--instrument",
        help="Focal plane of the two-ring simulation (default: the study's, the 2003 design "
        "of the 857 GHz row; planck-hfi-857 is the row as flown).",
    ),
    workers: int | None = typer.Option(
        None,
        "--workers",
        help="Threads of the simulation (default: the usable cores, at most 2).",
    ),
    json_out: bool = typer.Option(False, "--json", help="Print reproduction.json on stdout."),
    no_cache: bool = typer.Option(
        False,
        "--no-cache",
        help="Simulate even when this code simulated the same settings before (the result "
        "is cached otherwise, and taken from the cache on the next run).",
    ),
    n_rows: int | None = typer.Option(
        None, "--n-rows", hidden=True, help="Rows of the synthetic sky (tests, demos)."
    ),
) -> None:
    """Recompute, offline, every published table of the 2003 study that pointcal can
    compute; write each published value beside ours with a verdict."""
    from planner.cli._common import check_number, check_seed, err_console, out_console, print_json
    from planner.cli._common import progress as progress_bar
    from planner.reproduce import run_reproduction, write_reproduction

    check_seed(seed)
    check_number(realisations, "--realisations", lo=1, integer=True)
    check_number(workers, "--workers", lo=1, integer=True)
    check_number(n_rows, "--n-rows", lo=1, integer=True)
    from catalog.atomic import check_out_dir

    # No folder is created before the run: the output set creates it with the files, and a
    # failed run leaves none behind; but one that cannot be written is refused first.
    check_out_dir(out)
    with progress_bar(not json_out) as bar:
        rep = run_reproduction(
            catalog=catalog,
            realisations=realisations,
            seed=seed,
            n_rows=n_rows,
            instrument=instrument,
            workers=workers,
            progress=bar,
            cache=not no_cache,
        )
    paths = write_reproduction(rep, out)
    if json_out:
        print_json(rep.to_dict())
        return
    vc = rep.verdict_counts()
    if rep.synthetic:
        out_console.print(
            "SYNTHETIC SKY: the counts come from the offline synthetic sky", style="bold red"
        )
    out_console.print(
        ", ".join(f"{k} {v}" for k, v in vc.items()) + f" (of {sum(vc.values())} values)",
        highlight=False,
    )
    err_console.print(f"wrote {', '.join(str(p) for p in paths.values())}", highlight=False)
