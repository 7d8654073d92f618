"""``pointcal plan sweep``: many strategies x roll angles x requirements, on Dask."""

from __future__ import annotations

from pathlib import Path

import typer

from catalog.errors import Interrupted, PointcalError, UsageError


class SweepInterrupted(Interrupted):
    """Ctrl-C during a sweep: finished strategies are kept for ``--resume``."""


def _remove_if_only_manifest(parts: Path, out: Path | None) -> None:
    """Remove ``parts`` when it holds the manifest alone, then ``out`` (the folder the run
    created, None when it was there before) if that left it empty."""
    import contextlib

    with contextlib.suppress(OSError):
        if parts.is_dir() and {p.name for p in parts.iterdir()} <= {"manifest.json"}:
            (parts / "manifest.json").unlink(missing_ok=True)
            parts.rmdir()
        if out is not None and out.is_dir() and not any(out.iterdir()):
            out.rmdir()


def add_sweep(plan_app: typer.Typer) -> None:
    """Add the ``sweep`` command to the ``plan`` group."""

    @plan_app.command("sweep")
    def sweep_command(
        catalog: Path = typer.Option(
            Path("catalogs/calibrators.parquet"),
            "--catalog",
            help="Calibrator catalogue (parquet/FITS/CSV written by 'pointcal catalog build').",
        ),
        strategy: str = typer.Option(
            "sinusoidal",
            "--strategy",
            help="Strategy family; 'sinusoidal' sweeps the A x n x phi grid below.",
        ),
        amplitude_deg: str = typer.Option(
            "0:10:2.5",
            "--amplitude-deg",
            help="Amplitudes A (deg): a comma list, or an inclusive range FROM:TO:STEP.",
        ),
        periods: str = typer.Option("1,2,4", "--periods", help="Periods per year n."),
        phase_deg: str = typer.Option(
            "0:360:30",
            "--phase-deg",
            help="Phases phi (deg). Values equal modulo 360 are kept once (360 == 0).",
        ),
        rho: str = typer.Option("-1,0,2", "--rho", help="Roll angles rho (deg)."),
        requirement_arcmin: str = typer.Option(
            "4.4,4.0,3.7,3.4,3.0",
            "--requirement-arcmin",
            help="Roll-error requirements (arcmin).",
        ),
        out: Path = typer.Option(Path("reports/sweep"), "--out", help="Output folder."),
        scheduler: str | None = typer.Option(
            None,
            "--scheduler",
            help="tcp://HOST:PORT of an existing Dask scheduler (default: a LocalCluster; "
            "'synchronous': in this process, no Dask, for debugging).",
        ),
        resume: bool = typer.Option(
            False, "--resume", help="Keep finished strategies (out/parts/) and do the rest."
        ),
        workers: int | None = typer.Option(
            None, "--workers", help="LocalCluster worker processes (default: CPU count)."
        ),
        instrument: str = typer.Option(
            "planck-hfi-857",
            "--instrument",
            help="Instrument preset name or TOML file; its channel sets the flux column used.",
        ),
        usability: Path | None = typer.Option(
            None,
            "--usability",
            help="Usability model file (default: the cached model for the instrument).",
        ),
        mission_days: float = typer.Option(365.25, "--mission-days", help="Mission length."),
        force: bool = typer.Option(
            False, "--force", help="Allow A > 10 deg (beyond the solar-panel constraint)."
        ),
        json_out: bool = typer.Option(False, "--json", help="Print sweep.json on stdout."),
    ) -> None:
        """Sweep sinusoidal strategies (A, n, phi) x rho x requirement; write sweep.* and
        report.html."""
        from catalog.atomic import output_set
        from catalog.resources import check_plan, check_sweep
        from planner.cli._common import (
            check_list,
            check_number,
            err_console,
            load_model_announced,
            out_console,
            parse_float_list,
            print_json,
            usage_errors,
        )
        from planner.cli._common import progress as progress_bar
        from planner.sweep import load_inputs, run_sweep, sinusoidal_grid

        check_number(workers, "--workers", lo=1, integer=True)
        check_number(mission_days, "--mission-days", lo=0, lo_open=True)

        rhos = check_list(
            parse_float_list(rho, "--rho"), "--rho", lo=-90, hi=90, lo_open=True, hi_open=True
        )
        reqs = check_list(
            parse_float_list(requirement_arcmin, "--requirement-arcmin"),
            "--requirement-arcmin",
            lo=0,
            lo_open=True,
        )
        if strategy != "sinusoidal":
            raise UsageError(
                f"--strategy {strategy!r}: the sweep grid is defined for 'sinusoidal' "
                "(amplitude x periods x phase); expected --strategy sinusoidal"
            )
        grid = (
            parse_float_list(amplitude_deg, "--amplitude-deg"),
            parse_float_list(periods, "--periods"),
            parse_float_list(phase_deg, "--phase-deg"),
        )
        # the grid's size before it is built (millions of strategies take minutes)
        n_grid = len(set(grid[0])) * len(set(grid[1])) * len({round(p % 360.0, 9) for p in grid[2]})
        check_sweep(n_grid, len(rhos), len(reqs), mission_days)
        # Build (and so validate, e.g. A > 10 deg) every strategy before any heavy work;
        # a value the strategy refuses came from an option: a usage error
        with usage_errors():
            strategies = sinusoidal_grid(*grid, force=force)
        # Each worker plans one strategy at a time: the rings of the longest-sampled one.
        ring_hours = min(float(getattr(st, "ring_hours", 1.0)) for st in strategies)
        check_plan(mission_days, ring_hours, 0, what="plan sweep")
        client = None
        if scheduler == "synchronous":  # debugging / tiny sweeps: no Dask at all
            client = None
        elif scheduler is not None:
            # Fail fast (a few seconds) on an unreachable scheduler, before loading inputs.
            from planner.sweep import connect

            client, _ = connect(scheduler)
        out_existed = out.exists()
        try:
            # Every cheap check (catalogue, columns, instrument, model file) before the
            # progress display starts: a bad input is one clean error line.
            cat, inst, model, prov = load_inputs(
                catalog, instrument=instrument, usability=usability, build_model=False
            )
            check_plan(mission_days, ring_hours, len(cat), what="plan sweep (per worker)")
            # Part files (out/parts/) land at once, for --resume; the tables and the report
            # appear together at the end.
            with output_set(out, immediate=("parts",)), progress_bar(not json_out) as bar:
                if model is None:
                    model = load_model_announced(
                        inst, progress=bar, rho_deg=rhos, requirement_arcmin=reqs
                    )
                    prov["usability_settings_hash"] = str(getattr(model, "settings_hash", ""))
                    prov["usability_code_version"] = str(getattr(model, "code_version", ""))
                res = run_sweep(
                    cat,
                    strategies,
                    inst,
                    model,
                    rho_deg_list=rhos,
                    requirement_list=reqs,
                    out_dir=out,
                    scheduler=client if client is not None else scheduler,
                    resume=resume,
                    progress=bar,
                    mission_days=mission_days,
                    n_workers=workers,
                    provenance=prov,
                )
        except PointcalError:
            # a failed sweep (its cluster lost, a bad input met on the way) with nothing
            # finished leaves no folder of a manifest alone
            from planner.sweep import finished_strategies

            if finished_strategies(out / "parts") == 0:
                _remove_if_only_manifest(out / "parts", None if out_existed else out)
            raise
        except KeyboardInterrupt:
            # A PointcalError, not the KeyboardInterrupt itself: the CLI root then prints
            # this one line and exits 130 (typer would turn Ctrl-C into exit status 0).
            parts = out / "parts"
            from planner.sweep import finished_strategies

            n = finished_strategies(parts)
            if n == 0:
                # nothing to resume from: no folder of a manifest alone is left behind
                _remove_if_only_manifest(parts, None if out_existed else out)
                raise SweepInterrupted(
                    "sweep interrupted before any strategy finished; nothing was saved"
                ) from None
            raise SweepInterrupted(
                f"sweep interrupted: {n} finished strategies are saved in {parts}; run the "
                "same command with --resume to continue"
            ) from None
        finally:
            if client is not None:
                client.close()
        from planner.sweep import sweep_gap_warning

        gap_warning = sweep_gap_warning(res.summary)
        if gap_warning:
            err_console.print(f"[bold yellow]warning: {gap_warning}[/]", highlight=False)
        if json_out:
            print_json(res.summary)
            return
        s = res.summary
        label = " [bold red](SYNTHETIC SKY)[/]" if s.get("sky") == "synthetic" else ""
        out_console.print(
            f"sweep: {s['n_strategies']} strategies x {len(rhos)} rho x {len(reqs)} "
            f"requirements, channel {s.get('channel')}{label}; computed {res.n_computed}, "
            f"reused {res.n_reused}"
            + (
                f" ({s['strategies_per_s']:g} strategies/s)"
                if res.n_computed and s.get("strategies_per_s")
                else ""
            ),
            highlight=False,
            soft_wrap=True,
        )
        for e in s["by_rho_requirement"]:
            wm, wa = e["weekly_min"], e["weekly_mean"]
            out_console.print(
                f"  rho {e['rho_deg']:+g} deg, {e['requirement_arcmin']:g}': weekly min "
                f"{wm['min']:.2f}..{wm['max']:.2f} (mean {wm['mean']:.2f}); weekly mean "
                f"{wa['min']:.2f}..{wa['max']:.2f} (mean {wa['mean']:.2f})",
                highlight=False,
                soft_wrap=True,
            )
        out_console.print(f"report: {res.paths.get('report')}", highlight=False)
        err_console.print(f"tables: {res.paths['sweep']}, {res.paths['json']}", highlight=False)
