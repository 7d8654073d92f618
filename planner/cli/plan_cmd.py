"""``pointcal plan ...``: weekly and strategies (this file) and sweep (sweep_cmd)."""

from __future__ import annotations

import warnings
from pathlib import Path

import typer

from catalog.errors import InputError, UsageError

plan_app = typer.Typer(
    help="Plan the survey: weekly calibrator availability.", no_args_is_help=True
)

USER_STRATEGY_HELP = """\
A user strategy is either
  * a TOML file:   class = "sinusoidal"            (or "ecliptic")
                   [params]
                   amplitude_deg = 7.5
                   periods = 2
  * a TOML file naming Python code:  python = "mypkg.strategies:Wobble"  (+ optional [params])
  * a Python path given directly:    --strategy mypkg.strategies:Wobble  or  --strategy my.py:Wobble
A Python strategy class implements spin_axis(t_days) -> (N, 3) unit vectors in ecliptic
cartesian coordinates (t in days since mission start); an optional ring_hours attribute sets
the repointing period (default 1 h)."""


def _strategy_from_options(strategy, amplitude_deg, periods, phase_deg, force):
    from planner import scanning

    params = {"amplitude_deg": amplitude_deg, "periods": periods, "phase_deg": phase_deg}
    params = {k: v for k, v in params.items() if v is not None}
    if force:
        params["force"] = True
    try:
        try:
            return scanning.load_strategy(strategy, **params)
        except InputError as exc:
            # --force is a switch for strategies that have it; ignored by the others.
            if force and "unknown parameter(s) force;" in str(exc):
                params.pop("force")
                return scanning.load_strategy(strategy, **params)
            raise
    except InputError as exc:
        raise option_error(exc, params) from None


#: The strategy parameters set by options, and their options.
_PARAM_OPTIONS = {
    "amplitude_deg": "--amplitude-deg",
    "periods": "--periods",
    "phase_deg": "--phase-deg",
}


def option_error(exc: InputError, params: dict) -> InputError:
    """A strategy's refusal of a value given as an option is a usage error naming the
    option; any other (a strategy file's own value) stays an input error."""
    msg = str(exc)
    for key, opt in _PARAM_OPTIONS.items():
        if key in params and f"{key}=" in msg:
            return UsageError(f"{opt} {params[key]:g}: {msg}")
    return exc


@plan_app.command("weekly")
def weekly(
    catalog: Path = typer.Option(
        Path("catalogs/calibrators.parquet"), "--catalog", help="Calibrator catalogue file."
    ),
    strategy: str = typer.Option(
        "ecliptic", "--strategy", help="Preset name, strategy TOML file, or module:Class."
    ),
    rho: float = typer.Option(0.0, "--rho", help="Focal-plane roll angle (deg)."),
    out: Path = typer.Option(None, "--out", help="Output folder (default reports/<strategy>/)."),
    instrument: str = typer.Option(
        "planck-hfi-857",
        "--instrument",
        help="Instrument preset or TOML; its channel (857, 545 or 857+545 GHz) sets the "
        "catalogue flux column and noise used.",
    ),
    usability: Path = typer.Option(
        None, "--usability", help="Usability model .npz (default: cached/built for the instrument)."
    ),
    galactic_spread: str = typer.Option(
        "positions",
        "--galactic-spread",
        help="positions (catalogue) or paper (|b|<=5 per 10-deg l bin).",
    ),
    snr_min: float = typer.Option(
        None,
        "--snr-min",
        help="Drop sources whose SNR in the instrument's channel is below this.",
    ),
    requirement_arcmin: float = typer.Option(
        None,
        "--requirement-arcmin",
        help="Roll-error requirement (arcmin; default the model's 4.4).",
    ),
    mission_days: float = typer.Option(365.25, "--mission-days", help="Mission length (days)."),
    start: str = typer.Option(
        None, "--start", help="Mission start date (sets the anti-Sun longitude at start)."
    ),
    amplitude_deg: float = typer.Option(None, "--amplitude-deg", help="Sinusoidal A (deg, <= 10)."),
    periods: float = typer.Option(None, "--periods", help="Sinusoidal n (periods per year)."),
    phase_deg: float = typer.Option(None, "--phase-deg", help="Sinusoidal phi (deg)."),
    force: bool = typer.Option(
        False, "--force", help="Allow A > 10 deg (ignores the solar-panel limit)."
    ),
    seed: int = typer.Option(0, "--seed", help="Seed of the paper galactic spread."),
    no_report: bool = typer.Option(False, "--no-report", help="Skip report.html."),
    json_out: bool = typer.Option(False, "--json", help="Print summary.json on stdout only."),
) -> None:
    """Weekly expected usable calibrators of one strategy (writes weekly.csv, crossings.parquet,
    summary.json, provenance.json, report.html)."""
    from catalog.atomic import output_set
    from catalog.paths import safe_name
    from catalog.resources import check_plan
    from planner import availability
    from planner.channels import require_flux_columns
    from planner.cli._common import (
        check_number,
        check_seed,
        load_model_announced,
        print_json,
        progress,
        usage_errors,
    )
    from planner.instrument import Instrument

    check_seed(seed)
    check_number(rho, "--rho", lo=-90, hi=90, lo_open=True, hi_open=True)
    check_number(mission_days, "--mission-days / mission_days", lo=0, lo_open=True)
    check_number(snr_min, "--snr-min", lo=0)
    check_number(requirement_arcmin, "--requirement-arcmin", lo=0, lo_open=True)
    strat = _strategy_from_options(strategy, amplitude_deg, periods, phase_deg, force)
    # cheap checks first: the usability model may take a while to build
    check_plan(mission_days, strat.ring_hours, 0, what="plan weekly")
    with usage_errors():  # a mission shorter than two rings: --mission-days is out of range
        strat.ring_times_days(mission_days)
    if galactic_spread not in availability.GALACTIC_SPREAD_MODES:
        raise InputError(
            f"--galactic-spread / galactic_spread: {galactic_spread!r}; expected one of "
            f"{', '.join(availability.GALACTIC_SPREAD_MODES)}"
        )
    inst = Instrument.load(instrument)
    cat = availability.load_catalog(catalog)
    require_flux_columns(cat, inst, where=str(catalog), positions=True)
    check_plan(mission_days, strat.ring_hours, len(cat), what="plan weekly")
    out_dir = out if out is not None else Path("reports") / safe_name(strat.name, "strategy")
    if start is not None:
        strat = strat.at_start(start)  # for the label; plan_weekly applies it too
    # A model file is read and checked against the instrument before the progress display
    # starts, so that a mismatch is one clean error line.
    # the roll and requirement asked for: a cached model is extended to cover them, a
    # model file that does not cover them is refused (never clipped)
    cover = {
        "rho_deg": [rho],
        "requirement_arcmin": None if requirement_arcmin is None else [requirement_arcmin],
    }
    model = load_model_announced(inst, usability, **cover) if usability is not None else None
    with output_set(out_dir), progress(True) as p:
        if model is None:
            model = load_model_announced(inst, progress=p, **cover)
        task = p.add_task(f"crossings ({strat.name})", total=max(len(cat), 1))
        with warnings.catch_warnings():
            # printed below as "warning:" lines
            warnings.simplefilter("ignore", availability.ModelRangeWarning)
            result = availability.plan_weekly(
                cat,
                strat,
                inst,
                model,
                rho_deg=rho,
                requirement_arcmin=requirement_arcmin,
                mission_days=mission_days,
                start=start,
                snr_min=snr_min,
                galactic_spread=galactic_spread,
                seed=seed,
                progress=(p, task),
            )
        p.update(task, completed=max(len(cat), 1))
        paths = availability.write_weekly_outputs(result, out_dir, report=not no_report)
    s = result.summary
    for text in availability.model_range_warnings(result):
        from planner.cli._common import err_console

        err_console.print(f"[bold yellow]warning: {text}[/]", highlight=False)
    if json_out:
        print_json(s)
        return
    sky = str(s.get("sky"))
    label = " (SYNTHETIC SKY)" if sky == "synthetic" else ""
    typer.echo(
        f"strategy {strat.label()}, rho = {rho + 0.0:g} deg, instrument {inst.name} "
        f"(channel {s.get('channel')}), sky = {sky}{label}"
    )
    typer.echo(
        f"expected usable calibrators: total {s['total']:.1f}; weekly min {s['weekly_min']:.2f}, "
        f"mean {s['weekly_mean']:.2f}, max {s['weekly_max']:.2f}; "
        f"weeks below one: {s['weeks_below_one']}"
    )
    typer.echo(
        f"  galactic {s['galactic']['total']:.1f}, extragalactic {s['extragalactic']['total']:.1f}"
    )
    if not result.weekly["complete"].any():
        typer.echo(
            "  note: the mission is shorter than a week: the weekly figures describe its one "
            "partial week"
        )
    for key, path in paths.items():
        typer.echo(f"  {key}: {path}")


@plan_app.command("strategies")
def strategies(
    json_out: bool = typer.Option(False, "--json", help="Print the list as JSON."),
) -> None:
    """List the scanning strategies and their parameters (and how to write your own)."""
    from planner import scanning
    from planner.cli._common import print_json

    items = scanning.list_strategies()
    if json_out:
        print_json({"strategies": items, "user_strategy": USER_STRATEGY_HELP})
        return
    for s in items:
        typer.echo(f"{s['name']}: {s['description']}")
        for k, v in s["params"].items():
            typer.echo(f"    {k} = {v}")
    typer.echo("")
    typer.echo(
        f"Sinusoidal amplitude is limited to {scanning.MAX_AMPLITUDE_DEG:g} deg (solar-panel "
        "constraint); --force overrides it for studies."
    )
    typer.echo(USER_STRATEGY_HELP)


def register(root: typer.Typer) -> None:
    """Add the ``plan`` command group to the root app."""
    from planner.cli import sweep_cmd

    sweep_cmd.add_sweep(plan_app)
    root.add_typer(plan_app, name="plan")
