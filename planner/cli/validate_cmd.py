"""``pointcal catalog validate``: SED extrapolation versus measured submm fluxes."""

from __future__ import annotations

from pathlib import Path

import typer


def add_validate(catalog_app: typer.Typer) -> None:
    """Add the ``validate`` command to the ``catalog`` group."""

    @catalog_app.command("validate")
    def validate_cmd(
        dustpedia: Path | None = typer.Option(
            None,
            "--dustpedia",
            help="DustPedia combined photometry CSV (Jy, DustPedia_Combined_Photometry_2.2"
            ".csv); default: the cached copy, else downloaded once and cached.",
        ),
        hatlas: Path | None = typer.Option(
            None,
            "--hatlas",
            help="RIFSCz x H-ATLAS iras_sample_data.csv (mJy); default: the cached copy, "
            "else downloaded once and cached.",
        ),
        sed: str = typer.Option(
            "paper",
            "--sed",
            help="'paper': the 2003 model only; 'calibrated': also the calibrated model "
            "on held-out galaxies (DustPedia cross-validated, H-ATLAS independent), side "
            "by side with the 2003 model.",
        ),
        folds: int = typer.Option(
            None, "--folds", help="Folds of the cross-validation (--sed calibrated; default 5)."
        ),
        processes: int | None = typer.Option(
            None,
            "--processes",
            min=1,
            help="Processes for the calibrated model's fits (default: one per core; the "
            "numbers are the same with any).",
        ),
        plot_dir: Path = typer.Option(
            Path("reports/validation"), "--plot-dir", help="Folder for the scatter plots."
        ),
        band: bool = typer.Option(
            True,
            "--band/--no-band",
            help="Also compare colour-corrected band-integrated predictions.",
        ),
        json_out: bool = typer.Option(False, "--json", help="Print JSON only on stdout."),
    ) -> None:
        """Predicted / measured 857/545/353 GHz (DustPedia) and 350 um (H-ATLAS) fluxes."""
        from catalog.errors import InputError, UsageError
        from catalog.validate import run_validation
        from planner.cli._common import check_choice, check_number, print_json, progress

        check_choice(sed, "--sed", ("paper", "calibrated"))
        if folds is not None and sed != "calibrated":
            raise UsageError(
                f"--folds {folds}: the cross-validation folds apply to --sed calibrated only; "
                "expected --sed calibrated, or no --folds"
            )
        check_number(folds, "--folds", lo=2, integer=True)
        folds = 5 if folds is None else folds
        with progress(enabled=True) as bar:  # stderr only: --json output stays clean
            task = bar.add_task("validation", total=3)

            def on_stage(stage: str, i: int, n: int) -> None:
                bar.update(task, description=f"validation: {stage}", completed=i, total=n)

            try:
                report = run_validation(
                    dustpedia, hatlas, plot_dir=plot_dir, band=band, progress=on_stage,
                    sed_model=sed, k_folds=folds, processes=processes,
                )  # fmt: skip
            except InputError as exc:
                if str(exc).startswith("cross-validation folds"):
                    # more folds than galaxies: the option's value is out of range
                    raise UsageError(f"--folds: {exc}") from None
                raise
        if json_out:
            print_json(report)
            return
        _print_table(report)


def _fmt(v) -> str:
    return "-" if v is None else f"{v:.3f}"


def _cell(r, sub="") -> str:
    """``median`` over ``(p16-p84)`` over ``n=``: three short lines keep the table narrow."""
    suf = f"_{sub}" if sub else ""
    med = r.get(f"median_ratio{suf}")
    n = r.get(f"n{suf}", 0)
    if med is None:
        return f"-\nn={n}"
    return f"{med:.2f}\n({r[f'p16{suf}']:.2f}-{r[f'p84{suf}']:.2f})\nn={n}"


def _print_table(report: dict) -> None:
    from rich.table import Table

    from planner.cli._common import out_console

    rows = report["sets"]
    models = sorted({r.get("model", "paper") for r in rows}, key=lambda m: m != "paper")
    t = Table(title="SED validation: predicted/measured, median (p16-p84)", show_lines=True)
    t.add_column("set")
    t.add_column("band")
    t.add_column("model")
    t.add_column("all", justify="right")
    t.add_column("S25 det.", justify="right")
    t.add_column("S25 limit", justify="right")
    if any("median_ratio_band" in r for r in rows):
        t.add_column("band-int.", justify="right")
    keys = []
    for r in rows:
        if (r["set"], r["band"]) not in keys:
            keys.append((r["set"], r["band"]))
    by = {(r["set"], r["band"], r.get("model", "paper")): r for r in rows}
    for set_name, band in keys:
        for m in models:
            r = by.get((set_name, band, m))
            if r is None:
                continue
            label = "350um" if r.get("wavelength_um") == 350 else f"{band}GHz"
            cells = [set_name, label, m, _cell(r), _cell(r, "s25_detected"),
                     _cell(r, "s25_upper_limit")]  # fmt: skip
            if len(t.columns) == 7:
                cells.append(_fmt(r.get("median_ratio_band")))
            t.add_row(*cells)
    out_console.print(t)
    evaluations = {r["evaluation"]: None for r in rows if r.get("evaluation")}
    for ev in evaluations:
        out_console.print(f"calibrated model scored by {ev}", highlight=False)
    for r in rows:
        if r.get("model", "paper") != "paper":
            continue
        dropped = ", ".join(f"{k} {v}" for k, v in r.get("dropped", {}).items())
        label = "350 um" if r.get("wavelength_um") == 350 else f"{r['band']} GHz"
        out_console.print(
            f"{r['set']} {label}: of {r.get('n_input', '?')} rows dropped: {dropped or 'none'}",
            highlight=False,
        )
    _print_unselected(rows)
    dec = report.get("decision")
    if dec is not None:
        checks = dec["checks"]
        lost = [
            f"{c['set']} {c['band']} {c['subset']}"
            + ("" if c["median_closer"] else " (median)")
            + ("" if c["narrower"] else " (spread)")
            for c in checks
            if not (c["median_closer"] and c["narrower"])
        ]
        out_console.print(
            "calibrated model "
            + ("beats" if dec["calibrated_wins"] else "does not beat")
            + " the 2003 model on held-out galaxies (every band and 25 um subset)"
            + (f"; loses: {', '.join(lost)}" if lost else ""),
            highlight=False,
        )
        missed = [
            f"{c['set']} {c['band']} {c['subset']} (median {c['median_calibrated']:.2f}, "
            f"target {c['median_range'][0]:g}-{c['median_range'][1]:g})"
            for c in checks
            if not c["median_ok"] and c["median_calibrated"] is not None
        ]
        out_console.print(
            "accuracy targets: "
            + ("all met" if dec["meets_targets"] else f"missed in {', '.join(missed) or 'spread'}"),
            highlight=False,
        )
    for k, note in report.get("file_sources", {}).items():
        out_console.print(f"{k}: {note}", highlight=False)
    for p in report.get("plots", []):
        out_console.print(f"plot: {p}", highlight=False)


def _print_unselected(rows) -> None:
    """Scores not conditioned on the measured flux, where the measured set is flux-limited."""
    from planner.cli._common import out_console

    def med(r, key):
        v = r.get(key)
        return "-" if v is None else f"{v:.2f}"

    for r in rows:
        if "median_ratio_cens" not in r and "median_ratio_spire" not in r:
            continue
        parts = []
        for sub, label in (("s25_detected", "S25 det."), ("s25_upper_limit", "S25 limit")):
            bits = []
            if f"median_ratio_cens_{sub}" in r:
                bits.append(f"censored {med(r, f'median_ratio_cens_{sub}')} "
                            f"(n={r[f'n_cens_{sub}']}, {r[f'n_missing_{sub}']} without a value)")  # fmt: skip
            if f"median_ratio_spire_{sub}" in r:
                bits.append(f"{r['spire_column']} {med(r, f'median_ratio_spire_{sub}')} "
                            f"(n={r[f'n_spire_{sub}']})")  # fmt: skip
            parts.append(f"{label}: " + ", ".join(bits))
        out_console.print(
            f"{r['set']} {r['band']} GHz {r.get('model', 'paper')}, all galaxies: "
            + "; ".join(parts),
            highlight=False,
        )
