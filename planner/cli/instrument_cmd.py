"""``pointcal instrument show|list``: inspect instrument presets and user TOML files."""

from __future__ import annotations

import math

import typer

from planner.cli._common import parse_float_list, print_json

instrument_app = typer.Typer(
    name="instrument",
    help="Inspect instrument focal planes (presets or user TOML files).",
    no_args_is_help=True,
)

_DEFAULT_RHO = "-4:4:0.5"


def instrument_summary(inst, rho_deg) -> dict:
    """The JSON document of ``pointcal instrument show`` for an instrument.

    Detectors with cross-scan ``u`` / in-scan ``v`` offsets from the FRP (arcmin), FWHM,
    ``NS_sep``, noise and the row's cross-scan extent (centre to centre) per roll angle.
    """
    import numpy as np  # here, not at the top: `pointcal --help` imports this module

    rho = np.asarray(rho_deg, dtype=float)
    extent = inst.row_extent_arcmin(rho)
    y = inst.cross_scan_rad(np.radians(rho)) / (math.pi / 180 / 60)
    du, dv = inst.pair_offsets_rad()
    to_arcmin = 180 * 60 / math.pi
    from planner.channels import channel_label, flux_columns

    noise = inst.noise_jy_per_detector
    freq = inst.freq_ghz_per_detector
    return {
        "name": inst.name,
        "channel": channel_label(inst),
        "flux_columns": list(flux_columns(inst)),
        "description": inst.description,
        "source": inst.source,
        "hash": inst.hash(),
        "freq_ghz": inst.freq_ghz,
        "boresight_deg": inst.boresight_deg,
        "step_arcmin": inst.step_arcmin,
        "noise_jy": inst.noise_jy,
        "ns_sep_arcmin": inst.ns_sep_arcmin,
        "pair_du_arcmin": du * to_arcmin,
        "pair_dv_arcmin": dv * to_arcmin,
        "outer_radius_deg": inst.outer_radius_deg,
        "detectors": [
            {
                "name": d.name,
                "cross_scan_arcmin": d.u_arcmin,
                "in_scan_arcmin": d.v_arcmin,
                "radius_arcmin": math.hypot(d.u_arcmin, d.v_arcmin),
                "fwhm_arcmin": d.fwhm_arcmin,
                "noise_jy": float(noise[k]),
                "freq_ghz": float(freq[k]),
            }
            for k, d in enumerate(inst.detectors)
        ],
        "pairs": [
            {
                "a": inst.detectors[a].name,
                "b": inst.detectors[b].name,
                "du_arcmin": inst.detectors[b].u_arcmin - inst.detectors[a].u_arcmin,
                "dv_arcmin": inst.detectors[b].v_arcmin - inst.detectors[a].v_arcmin,
            }
            for a, b in inst.pairs
        ],
        "row_extent": [
            {
                "rho_deg": float(r),
                "extent_arcmin": float(e),
                "cross_scan_arcmin": [float(v) for v in yy],
            }
            for r, e, yy in zip(rho, extent, y, strict=True)
        ],
    }


@instrument_app.command("show")
def show(
    name_or_toml: str = typer.Argument(..., help="Preset name or path to an instrument TOML."),
    rho: str = typer.Option(
        _DEFAULT_RHO,
        "--rho",
        help="Roll angles (deg) for the extent table: a comma list or FROM:TO:STEP.",
    ),
    json_out: bool = typer.Option(False, "--json", help="Print JSON only, on stdout."),
) -> None:
    """Show a focal plane: offsets from the FRP, FWHM, NS_sep, noise, extent versus roll."""
    from planner.cli._common import usage_errors
    from planner.instrument import Instrument
    from planner.two_ring import check_rho_deg

    with usage_errors():  # an option value out of range
        rho_deg = check_rho_deg(parse_float_list(rho, "--rho"), "--rho")
    inst = Instrument.load(name_or_toml)
    doc = instrument_summary(inst, rho_deg)
    if json_out:
        print_json(doc)
        return
    _print_rich(doc)


def _print_rich(doc: dict) -> None:
    from rich.table import Table

    from planner.cli._common import out_console

    out_console.print(f"[bold]{doc['name']}[/]  {doc['description']}", soft_wrap=True)
    out_console.print(
        f"plans on channel {doc['channel']} (catalogue column(s) {', '.join(doc['flux_columns'])})",
        soft_wrap=True,
        highlight=False,
    )
    # a row of several channels: each channel's frequency and noise, in detector order
    chans = {}
    for d in doc["detectors"]:
        chans.setdefault(d["freq_ghz"], d["noise_jy"])
    if len(chans) > 1:
        freq = " + ".join(f"{f:g}" for f in chans) + " GHz"
        noise = " / ".join(f"{n:g}" for n in chans.values()) + " Jy/ring (per channel)"
    else:
        freq, noise = f"{doc['freq_ghz']:g} GHz", f"{doc['noise_jy']:g} Jy/ring"
    out_console.print(
        f"freq {freq}, boresight {doc['boresight_deg']:g} deg, "
        f"step {doc['step_arcmin']:g}', noise {noise}, "
        f"NS_sep {doc['ns_sep_arcmin']:.2f}', outer radius {doc['outer_radius_deg']:.3f} deg, "
        f"hash {doc['hash']}",
        soft_wrap=True,
    )
    t = Table(title="Detectors (offsets from the FRP at zero roll)")
    for col in ("name", "cross-scan u'", "in-scan v'", "radius'", "FWHM'", "noise Jy"):
        t.add_column(col, justify="right")
    for d in doc["detectors"]:
        t.add_row(
            d["name"],
            f"{d['cross_scan_arcmin']:.3f}",
            f"{d['in_scan_arcmin']:.3f}",
            f"{d['radius_arcmin']:.3f}",
            f"{d['fwhm_arcmin']:.3f}",
            f"{d['noise_jy']:g}",
        )
    out_console.print(t)
    p = Table(title="Aligned pairs \\[a, b]")  # (escaped: Rich markup)
    for col in ("a", "b", "du'", "dv'"):
        p.add_column(col, justify="right")
    for q in doc["pairs"]:
        p.add_row(q["a"], q["b"], f"{q['du_arcmin']:.3f}", f"{q['dv_arcmin']:.3f}")
    out_console.print(p)
    e = Table(title="Row extent vs roll")
    e.add_column("rho deg", justify="right")
    e.add_column("max Y - min Y'", justify="right")
    for r in doc["row_extent"]:
        e.add_row(f"{r['rho_deg']:+.2f}", f"{r['extent_arcmin']:.3f}")
    out_console.print(e)


@instrument_app.command("list")
def list_cmd(
    json_out: bool = typer.Option(False, "--json", help="Print JSON only, on stdout."),
) -> None:
    """List the instrument presets."""
    from planner.channels import channel_label
    from planner.instrument import Instrument, list_instruments

    rows = []
    for name in list_instruments():
        inst = Instrument.load(name)
        rows.append(
            {
                "name": name,
                "description": inst.description,
                "freq_ghz": inst.freq_ghz,
                "channel": channel_label(inst),
                "n_detectors": inst.n_detectors,
                "ns_sep_arcmin": inst.ns_sep_arcmin,
                "hash": inst.hash(),
            }
        )
    if json_out:
        print_json(rows)
        return
    from planner.cli._common import out_console

    for r in rows:
        out_console.print(
            f"[bold]{r['name']}[/]  ({r['n_detectors']} detectors, channel {r['channel']})  "
            f"{r['description']}",
            highlight=False,
            soft_wrap=True,
        )


def register(root: typer.Typer) -> None:
    """Add the ``instrument`` command group to the root app."""
    root.add_typer(instrument_app, name="instrument")
