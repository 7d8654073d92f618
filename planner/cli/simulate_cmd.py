"""``pointcal simulate``: the two-ring Monte Carlo and the usability model."""

from __future__ import annotations

from pathlib import Path

import typer

from planner.cli import _common


def register(root: typer.Typer) -> None:
    """Add ``simulate`` to the root app."""
    root.command("simulate")(simulate)


def simulate(
    instrument: str = typer.Option(
        "planck-hfi-857", "--instrument", help="Preset name or TOML file."
    ),
    out: Path = typer.Option(..., "--out", help="Output folder."),
    criterion: str = typer.Option(
        "signed", "--criterion", help="paper (criteria i and ii) or signed (only i)."
    ),
    search: str = typer.Option(
        None,
        "--search",
        help="Scan-pair search: any|symmetric|fixed (default: symmetric for paper, any for signed).",
    ),
    gap_origin: str = typer.Option(
        None,
        "--gap-origin",
        help="Track the source positions are uniform between: row (the row's centre) or pair "
        "(the first aligned pair); default: pair for paper, row for signed.",
    ),
    area_weighting: str = typer.Option(
        None,
        "--area-weighting",
        help="How phase bins combine into the area figure: gap (real area between the scans), "
        "bins (equal) or strip (a band one spin-axis step wide, as the 2003 table reads); "
        "default: strip for paper, gap for signed.",
    ),
    decision: str = typer.Option(
        "amplitudes",
        "--decision",
        help="Judge criterion ii (and the pair choice) from truth|amplitudes.",
    ),
    snr: str = typer.Option(
        None,
        "--snr",
        help="SNR list, e.g. 50,100,200,400 (default: 5 to 400, ten nodes per octave, then "
        "three per octave to 25,600).",
    ),
    rho: str = typer.Option(
        "-4:4:0.5", "--rho", help="Roll angles (deg): a list, or a range like -4:4:0.5."
    ),
    realisations: int = typer.Option(
        None, "--realisations", help="Noise realisations per cell (default 32)."
    ),
    seed: int = typer.Option(2003, "--seed", help="Random seed."),
    requirement_arcmin: float = typer.Option(
        4.4, "--requirement-arcmin", help="Roll-error requirement (arcmin)."
    ),
    s12: str = typer.Option("exact", "--s12", help="S12 formula: exact|paper."),
    positions: int = typer.Option(12, "--positions", help="Source positions across the gap."),
    max_repointings: int = typer.Option(24, "--max-repointings", help="Largest pair separation."),
    as_json: bool = typer.Option(
        False, "--json", help="Print the headline JSON to stdout (instead of the table)."
    ),
) -> None:
    """Run the Monte Carlo of the two-ring method; write the usability model and plots.

    Prints the headline table (area available and mean roll error by SNR and roll) to
    stdout, or the headline JSON with --json.
    """
    from catalog.atomic import ensure_writable_dir, output_set
    from catalog.errors import InputError
    from catalog.resources import check_simulation
    from planner import simulation_settings as ss
    from planner.instrument import Instrument
    from planner.simulation import SimulationSettings, run_simulation, write_outputs
    from planner.usability import UsabilityModel, store_model

    _common.check_seed(seed)
    for value, name, allowed in (
        (criterion, "--criterion", ss.CRITERIA),
        (search, "--search", ss.SEARCHES),
        (decision, "--decision", ss.DECISIONS),
        (s12, "--s12", ss.S12_MODES),
        (gap_origin, "--gap-origin", ss.GAP_ORIGINS),
        (area_weighting, "--area-weighting", ss.AREA_WEIGHTINGS),
    ):
        _common.check_choice(value, name, allowed)
    snrs = None
    if snr is not None:
        snrs = _common.check_list(
            _common.parse_float_list(snr, "--snr"), "--snr", lo=0, lo_open=True, increasing=True
        )
    rhos = _common.check_list(
        _common.parse_float_list(rho, "--rho"),
        "--rho",
        lo=-90,
        hi=90,
        lo_open=True,
        hi_open=True,
        increasing=True,
    )
    for value, name in (
        (realisations, "--realisations"),
        (positions, "--positions"),
        (max_repointings, "--max-repointings"),
    ):
        _common.check_number(value, name, lo=1, integer=True)
    from planner.simulation import DEFAULT_REQUIREMENT_AXIS

    # (the model tabulates P_use on this axis: a default requirement beyond it would be
    # refused by every plan that uses the model)
    _common.check_number(
        requirement_arcmin,
        "--requirement-arcmin",
        lo=min(DEFAULT_REQUIREMENT_AXIS),
        hi=max(DEFAULT_REQUIREMENT_AXIS),
    )
    optional = {
        "snr": None if snrs is None else tuple(snrs),
        "realisations": realisations,
    }
    settings = SimulationSettings(
        **{k: v for k, v in optional.items() if v is not None},
        rho_deg=tuple(rhos),
        seed=seed,
        criterion=criterion,
        search=search,
        gap_origin=gap_origin,
        area_weighting=area_weighting,
        decision=decision,
        requirement_arcmin=requirement_arcmin,
        s12=s12,
        n_positions=positions,
        max_repointings=max_repointings,
    )
    inst = Instrument.load(instrument)
    check_simulation(settings, inst.n_detectors)
    total = len(settings.snr) * len(settings.rho_deg)
    with output_set(Path(out)):
        ensure_writable_dir(Path(out))
        # said once the output folder is held (a second run into it has been refused)
        _common.err_console.print(
            f"simulating {len(settings.snr)} SNR x {len(settings.rho_deg)} roll cells "
            f"({settings.criterion}/{settings.search}, {inst.name})"
        )
        with _common.progress(True) as prog:
            task = prog.add_task("simulating", total=total)
            # the callback's total includes the wide-gap extension run
            result = run_simulation(
                inst,
                settings,
                progress=lambda done, tot: prog.update(task, completed=done, total=tot),
            )
        model = UsabilityModel.from_result(result)
        paths = write_outputs(result, model, Path(out))
    try:
        # the planner (plan weekly, run, sweep) then reuses it instead of simulating again
        cached = store_model(model, inst, settings)
    except (OSError, InputError) as exc:  # costs a later command a simulation, no more
        cached = None
        _common.err_console.print(
            f"note: the model was not cached for the planner ({exc})", highlight=False
        )
    if as_json:
        _common.print_json(result.headline())
    else:
        _common.out_console.print(headline_table(result))
    _common.err_console.print(
        f"wrote {len(paths)} files to {out} (settings hash {result.settings_hash})"
        + (f"; cached for the planner in {cached}" if cached is not None else ""),
        highlight=False,
        soft_wrap=True,
    )


def headline_table(result):
    """A rich table of the headline: one row per roll, per reported SNR the area
    available (%) and the mean |roll error| (arcmin) of the usable area."""
    from rich.table import Table

    st = result.settings
    area = result.area_percent()
    mae = result.pooled_errors("rho")["roll_mae_grid"]
    table = Table(
        title=f"area available (%) / mean |roll error| (arcmin) - {result.instrument_name}, "
        f"criterion {st.criterion}, search {st.search}, decision {st.decision}, "
        f"area weighting {st.area_weighting}",
        title_justify="left",
    )
    table.add_column("rho (deg)", justify="right")
    rep = result.report_index()
    for i in rep:
        table.add_column(f"SNR {result.snr[i]:g}", justify="right")
    for j, rho in enumerate(result.rho_deg):
        cells = []
        for i in rep:
            e = mae[i, j]
            err = f"{e:.2f}'" if e == e else "-"
            cells.append(f"{area[i, j]:.1f} / {err}")
        table.add_row(f"{rho:g}", *cells)
    return table
