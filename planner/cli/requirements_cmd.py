"""``pointcal requirements``: pointing and roll-angle accuracy requirements (docs/science.md §3.1, §5)."""

from __future__ import annotations

import math
from pathlib import Path

import typer

from catalog.errors import UsageError


def _channel(value, name: str):
    """The preset channel; an unknown one is a usage error naming the option."""
    from planner.cli._common import usage_errors
    from planner.requirements import get_channel

    with usage_errors():
        return get_channel(value, name=name)


def _int_channels(text: str) -> list[int]:
    from planner.cli._common import parse_float_list

    values = parse_float_list(text, "--channels")
    return list(dict.fromkeys(_channel(v, "--channels").freq_ghz for v in values))


def _fmt(x, nd: int = 2) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "impossible"
    return f"{x:.{nd}f}"


def requirements(
    json_out: bool = typer.Option(False, "--json", help="Print the JSON document on stdout."),
    plot: Path | None = typer.Option(
        None,
        "--plot",
        help="Write the classic requirements figure to this .png, .pdf or .svg file.",
    ),
    fsky: str = typer.Option("0.7,1.0", "--fsky", help="Sky fractions in (0, 1], comma list."),
    channels: str = typer.Option(
        "100,143,217,353,545", "--channels", help="HFI channels (GHz), comma list."
    ),
    channel: int = typer.Option(
        143, "--channel", help="Channel used for the error budget and the plot (GHz)."
    ),
) -> None:
    """Maximum random pointing error and roll-angle requirement per HFI channel (Knox's
    formula, bins of 50, 2 <= l <= 3000), and the effective-boresight / roll error budget."""
    from planner.cli._common import out_console, parse_float_list, print_json
    from planner.requirements import plot_requirements, requirements_report

    fsky_list = list(dict.fromkeys(parse_float_list(fsky, "--fsky")))  # each once
    for f in fsky_list:
        if not (0.0 < f <= 1.0):
            raise UsageError(f"--fsky {f:g}: expected a sky fraction in (0, 1]")
    if plot is not None and plot.suffix.lower() not in (".png", ".pdf", ".svg"):
        raise UsageError(f"--plot {plot}: expected a file name ending in .png, .pdf or .svg")
    chans = _int_channels(channels)
    bch = _channel(channel, "--channel")
    report = requirements_report(chans, fsky_list, budget_channel=bch.freq_ghz)
    if plot is not None:
        plot_requirements(plot, bch.freq_ghz, fsky_list=fsky_list)
        report["plot"] = str(plot)
    if json_out:
        print_json(report)
        return

    from rich.table import Table

    from planner.requirements import fsky_key

    t = Table(
        title="Pointing requirement per channel (bias <= dC_l/C_l / sqrt(50), 2 <= l <= 3000)"
    )
    for col in (
        "GHz",
        "FWHM '",
        "noise uK",
        "f_sky",
        "max error '",
        'max error "',
        "binding l",
        "r deg",
        "roll req. '",
    ):
        t.add_column(col, justify="right")
    for row in report["pointing"]:
        t.add_row(
            str(row["freq_ghz"]),
            f"{row['fwhm_arcmin']:g}",
            f"{row['noise_uk']:g}",
            f"{row['fsky']:g}",
            f"{row['max_error_arcmin']:.4f}",
            f"{row['max_error_arcsec']:.2f}",
            str(row["binding_ell"]),
            f"{row['radius_deg']:.4f}",
            f"{row['roll_requirement_arcmin']:.3f}",
        )
    out_console.print(t)
    b = report["budget_channel"]
    tb = Table(
        title=(
            f"Error budget at {b['freq_ghz']} GHz (r = {b['radius_deg']:.4f} deg, "
            f'sigma_c = {b["sigma_c_arcsec"]:g}", sigma_sa = {b["sigma_sa_arcsec"]:g}")'
        )
    )
    tb.add_column('sigma_alpha "', justify="right")
    for f in fsky_list:
        tb.add_column(f"sigma_rho ' (f_sky {fsky_key(f)})", justify="right")
    tb.add_column('sigma_pt "', justify="right")
    for row in report["budget"]:
        tb.add_row(
            f"{row['sigma_alpha_arcsec']:g}",
            *[_fmt(row[f"sigma_rho_arcmin_fsky{fsky_key(f)}"]) for f in fsky_list],
            _fmt(row["sigma_pt_arcsec"]),
        )
    out_console.print(tb)
    if plot is not None:
        out_console.print(f"plot written to {plot}")


def register(root: typer.Typer) -> None:
    """Add the ``requirements`` command to the root app."""
    root.command("requirements")(requirements)
