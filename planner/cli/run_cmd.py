"""``pointcal run``: build or reuse everything and plan the ecliptic baseline."""

from __future__ import annotations

from pathlib import Path

import typer


def register(root: typer.Typer) -> None:
    """Add the ``run`` command to the root app."""

    @root.command("run")
    def run_command(
        out: Path = typer.Option(Path("reports"), "--out", help="Reports folder."),
        sky: str = typer.Option(
            "auto",
            "--sky",
            help="auto (IRAS when cached/reachable, else synthetic), iras or synthetic.",
        ),
        quick: bool = typer.Option(
            False, "--quick", help="Small usability grid, fewer flux draws (a first look)."
        ),
        catalog_dir: Path = typer.Option(
            Path("catalogs"), "--catalog-dir", help="Where the catalogue is kept."
        ),
        instrument: str = typer.Option(
            "planck-hfi-857", "--instrument", help="Instrument preset name or TOML file."
        ),
        rebuild: bool = typer.Option(
            False, "--rebuild", help="Rebuild the catalogue even when one matches."
        ),
        json_out: bool = typer.Option(False, "--json", help="Print run.json on stdout."),
        n_rows: int | None = typer.Option(
            None,
            "--n-rows",
            hidden=True,
            help="Rows of the synthetic sky when one is built (tests, demos).",
        ),
    ) -> None:
        """The main job: catalogue, usability model, ecliptic plan at rho = 0, report."""
        from catalog.atomic import check_out_dir, output_set
        from planner import usability
        from planner.channels import require_predicted_channels
        from planner.cli._common import announce_model_build, err_console, out_console, print_json
        from planner.cli._common import progress as progress_bar
        from planner.instrument import Instrument
        from planner.run import headline_lines, run_main

        check_out_dir(out)  # before announcing a simulation the run could not save
        check_out_dir(catalog_dir)
        inst = Instrument.load(instrument)
        require_predicted_channels(inst)
        announce_model_build(inst, usability.quick_settings() if quick else None)
        # The reports appear as one set; the catalogue folder is locked (the run reads back
        # the catalogue it builds, whose files are written as one set by the builder).
        with (
            output_set(out),
            output_set(catalog_dir, defer=False),
            progress_bar(not json_out) as bar,
        ):
            info = run_main(
                out,
                sky=sky,
                quick=quick,
                progress=bar,
                catalog_dir=catalog_dir,
                instrument=instrument,
                rebuild=rebuild,
                n_rows=n_rows,
            )
        if info.get("warning"):
            err_console.print(f"[bold yellow]{info['warning']}[/]", highlight=False)
        if json_out:
            print_json(info)
            return
        for i, line in enumerate(headline_lines(info)):
            style = "bold red" if i == 0 and info.get("synthetic") else None
            out_console.print(line, style=style, highlight=False, soft_wrap=True)
