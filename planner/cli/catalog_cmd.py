"""``pointcal catalog ...``: build, controls, counts (this file) and validate (validate_cmd)."""

from __future__ import annotations

from pathlib import Path

import typer

catalog_app = typer.Typer(
    help="Build and inspect the IRAS calibrator catalogue.", no_args_is_help=True
)

_SKY_HELP = (
    "Input sky: 'auto' (cached IRAS, else download, else the synthetic sky with a warning), "
    "'iras' (VizieR II/125 + VII/221, cached) or 'synthetic' (offline, seeded)."
)


@catalog_app.command("build")
def build_cmd(
    sky: str = typer.Option("auto", "--sky", help=_SKY_HELP),
    psc: Path | None = typer.Option(
        None,
        "--psc",
        help="Local PSC file (CDS ReadMe+dat, FITS, VOTable, CSV, Parquet, IPAC tbl).",
    ),
    pscz: Path | None = typer.Option(None, "--pscz", help="Local PSCz file."),
    out: Path = typer.Option(Path("catalogs"), "--out", help="Output folder."),
    seed: int = typer.Option(
        2003, "--seed", help="Seed of the synthetic sky and the flux Monte Carlo."
    ),
    mc: int = typer.Option(
        200,
        "--mc",
        help="Monte Carlo draws for the flux uncertainties (at least 10 for an uncertainty; "
        "fewer build without them, with a note).",
    ),
    band: bool = typer.Option(
        False, "--band/--no-band", help="Also compute colour-corrected band fluxes."
    ),
    sed: str = typer.Option(
        "paper",
        "--sed",
        help="Galaxy SED model: 'paper' (the 2003 two-component model, as in the "
        "original study) or 'calibrated' (fitted to measured Planck fluxes; far closer "
        "in median, see 'pointcal catalog validate --sed calibrated').",
    ),
    json_out: bool = typer.Option(
        False, "--json", help="Print the summary as JSON on stdout only."
    ),
) -> None:
    """Build the calibrator catalogue and write calibrators.{fits,parquet,csv,vot}."""
    from catalog.atomic import output_set
    from catalog.build import SED_MODELS, build_catalog
    from catalog.resources import TYPICAL_MAX_SELECTED, TYPICAL_MIN_SELECTED, check_flux_mc
    from planner.cli._common import (
        check_choice,
        check_number,
        check_seed,
        err_console,
        print_json,
        progress,
    )

    check_choice(sky, "--sky", ("auto", "iras", "synthetic"))
    check_choice(sed, "--sed", SED_MODELS)
    check_seed(seed)
    check_number(mc, "--mc", lo=1, integer=True)
    if psc is not None and pscz is None and sky == "synthetic":
        from catalog.errors import InputError

        # (the library says psc=/pscz=/sky=: here the flags are named)
        raise InputError(
            f"--psc {psc} with --sky synthetic: also give --pscz FILE (a synthetic PSCz "
            "cannot classify the sources of a real PSC file)"
        )
    if psc is None:
        # A whole sky selects thousands of calibrators: refuse an absurd --mc at once
        # (the exact check, on the selected count, runs before the draws).
        check_flux_mc(TYPICAL_MIN_SELECTED, mc, hint_sources=TYPICAL_MAX_SELECTED)
    with output_set(out), progress(enabled=True) as bar:
        task = bar.add_task("catalogue build", total=None)

        def on_stage(stage: str, i: int, n: int) -> None:
            bar.update(task, description=f"catalogue: {stage}", completed=i, total=n)

        res = build_catalog(
            sky=sky, psc=psc, pscz=pscz, out_dir=out, seed=seed, n_mc=mc, band=band,
            progress=on_stage, sed=sed,
        )  # fmt: skip
    s = res.summary
    if s.get("warning"):
        # The fallback warning of --sky auto says why and what to do: print it once, loudly.
        from rich.markup import escape

        text = str(s["warning"])
        prefix = "" if text.upper().startswith("WARNING") else "WARNING: "
        err_console.print(f"[bold yellow]{prefix}{escape(text)}[/]", highlight=False)
    if s["synthetic"]:
        err_console.print("[bold yellow]SYNTHETIC SKY[/] — not the real IRAS PSC")
    for note in s.get("notes") or ():
        # (e.g. --mc below the draws an uncertainty needs: the errors are NaN)
        err_console.print(f"note: {note}", highlight=False, soft_wrap=True, markup=False)
    if json_out:
        print_json(s)
        return
    _print_summary(s)


def _print_summary(s: dict) -> None:
    from rich.table import Table

    from planner.cli._common import out_console

    label = "SYNTHETIC SKY" if s["synthetic"] else str(s["sky"]).upper()
    t = Table(title=f"pointcal catalogue build — {label}", title_style="bold")
    t.add_column("step")
    t.add_column("passed", justify="right")
    t.add_column("kept (cumulative)", justify="right")
    t.add_row("rows read", f"{s['rows_read']:,}", f"{s['rows_read']:,}")
    for c in s["cuts"]:
        t.add_row(c["description"], f"{c['passed']:,}", f"{c['kept_cumulative']:,}")
    t.add_row("[bold]selected[/]", "", f"[bold]{s['selected']:,}[/]")
    t.add_row("  galactic", "", f"{s['galactic']:,}")
    t.add_row("  extragalactic (in PSCz)", "", f"{s['extragalactic']:,}")
    if s.get("sed_model"):
        t.add_row(f"  galaxy SED model: {s['sed_model']}", "", "")
    for m, n in s["sed"]["models"].items():
        t.add_row(f"  SED model {m}", "", f"{n:,}")
    t.add_row(
        "  galaxies with S25 upper limit (treated)",
        "",
        f"{s['sed']['extragalactic_q25_upper_limit']:,} ({s['sed']['s25_upper_limit_treated']:,})",
    )
    t.add_row("  no physical SED solution", "", f"{s['sed']['no_physical_solution']:,}")
    out_console.print(t)
    if s.get("synthetic_calibration"):
        _print_calibration(s["synthetic_calibration"])
    if s["synthetic"]:
        out_console.print("[bold yellow]SYNTHETIC SKY[/] — not the real IRAS PSC")
    out_console.print(f"PSC: {s['psc_source']}   PSCz: {s['pscz_source']}", highlight=False)
    for k, p in s["paths"].items():
        out_console.print(f"  {k:8s} {p}", highlight=False)
    out_console.print(f"total {s['timings_s'].get('total', float('nan')):.1f} s", highlight=False)


def _print_calibration(cal: dict) -> None:
    """The synthetic sky's calibration summary: target, sky value, difference, tolerance."""
    from rich.table import Table

    from planner.cli._common import out_console

    t = Table(
        title="synthetic sky vs published statistics (counts with the "
        f"{cal['sed_model']!r} SED model, as published, whatever --sed the build used)",
        title_style="bold",
    )
    for col in ("target", "target value", "sky", "difference", "tolerance", "ok"):
        t.add_column(col, justify="left" if col == "target" else "right")
    for r in cal["rows"]:
        rule = r["rule"]
        t.add_row(
            r["target"],
            "-" if rule.startswith("KS") else f"{r['expected']:g}",
            f"{r['value']:g}",
            f"{r['difference']:+g}",
            f"{r['tolerance']:g} ({rule})",
            "yes" if r["ok"] else "[bold red]no[/]",
        )
    out_console.print(t)
    out_console.print(
        f"{cal['n_ok']} of {cal['n_targets']} targets within tolerance", highlight=False
    )


def _read_any(path: Path):
    """A pointcal output file (with provenance) or any PSC file via catalog.ingest."""
    from catalog.errors import InputError
    from catalog.export import read_catalog, read_provenance

    if path.is_dir():
        if (path / "ReadMe").is_file():  # a CDS folder (ReadMe + data file)
            from catalog.ingest import load_psc

            return load_psc(path)
        raise InputError(
            f"{path}: is a folder; expected a catalogue or a PSC file (e.g. "
            f"{path / 'psc_flagged.parquet'}), or a CDS folder with a ReadMe"
        )
    if not path.is_file():
        raise InputError(f"{path}: no such file; expected a catalogue or a PSC file")
    try:
        prov = read_provenance(path)
    except InputError:
        prov = None
    if prov is not None:
        return read_catalog(path)
    from catalog.ingest import load_psc

    return load_psc(path)


@catalog_app.command("controls")
def controls_cmd(
    catalog_or_psc: Path = typer.Argument(
        ..., help="psc_flagged.parquet from a build, or any PSC file."
    ),
    json_out: bool = typer.Option(False, "--json", help="Print JSON on stdout only."),
) -> None:
    """The stellar control sample: count and 60/100 um correlation grades."""
    from catalog.selection import stellar_controls
    from planner.cli._common import err_console, out_console, print_json

    df = _read_any(catalog_or_psc)
    res = stellar_controls(df)
    res["sky"] = str(df.attrs.get("sky", "unknown"))
    res["file"] = str(catalog_or_psc)
    if "selected" in df.columns and bool(df["selected"].all()):
        err_console.print(
            "[yellow]warning:[/] this file holds only selected calibrators; the colour cut "
            "removes stars, so use psc_flagged.parquet or the PSC itself for the controls"
        )
    if res["sky"] == "synthetic":
        err_console.print("[bold yellow]SYNTHETIC SKY[/] — not the real IRAS PSC")
    if json_out:
        print_json(res)
        return
    from rich.table import Table

    t = Table(title=f"stellar control sample: {res['count']:,} stars")
    t.add_column("grade")
    t.add_column("60 um", justify="right")
    t.add_column("100 um", justify="right")
    for g in sorted(set(res["grade_60"]) | set(res["grade_100"])):
        t.add_row(g, str(res["grade_60"].get(g, 0)), str(res["grade_100"].get(g, 0)))
    out_console.print(t)


@catalog_app.command("counts")
def counts_cmd(
    catalog: Path = typer.Argument(..., help="A catalogue written by 'pointcal catalog build'."),
    json_out: bool = typer.Option(False, "--json", help="Print JSON on stdout only."),
) -> None:
    """N(>= S) of galactic and extragalactic calibrators at SNR 10-400 per channel."""
    from catalog.counts import counts_table
    from planner.cli._common import err_console, out_console, print_json

    res = counts_table(catalog)  # reads the file and checks its values
    if res["sky"] == "synthetic":
        err_console.print("[bold yellow]SYNTHETIC SKY[/] — not the real IRAS PSC")
    if json_out:
        print_json(res)
        return
    from rich.table import Table

    label = "SYNTHETIC SKY" if res["sky"] == "synthetic" else str(res["sky"]).upper()
    t = Table(title=f"calibrator counts N(>= S) — {label}")
    for col in ("GHz", "SNR", "S (Jy)", "galactic", "extragalactic"):
        t.add_column(col, justify="right")
    for r in res["rows"]:
        t.add_row(
            str(r["freq_ghz"]), str(r["snr"]), f"{r['flux_jy']:g}",
            f"{r['n_galactic']:,}", f"{r['n_extragalactic']:,}",
        )  # fmt: skip
    out_console.print(t)


def register(root: typer.Typer) -> None:
    """Add the ``catalog`` command group to the root app."""
    from planner.cli import validate_cmd

    validate_cmd.add_validate(catalog_app)
    root.add_typer(catalog_app, name="catalog")
