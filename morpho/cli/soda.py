"""`morpho import` and `morpho export`: sodaconstructor / Sodarace XML models to morphology files
and back (`morpho.apps.soda`), a warning line for each thing the other format cannot carry."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from . import options as opt
from ._common import UserError, guard

__all__ = ["export", "import_"]

# Ranges: soda.UNIT_RANGES, checked (with a one-line error naming the option) by soda.Units.
ScaleOpt = Annotated[
    float, typer.Option(help="Pixels per metre, 0.001 to 1e6 (120: OpenConstructor's model area).")
]
FrameRateOpt = Annotated[
    float, typer.Option(help="sodaconstructor physics steps (frames) per second, 0.001 to 1e6.")
]
OutOpt = Annotated[Path, opt.out_option("The file to write.")]
ForceOpt = Annotated[bool, typer.Option("--force", help="Replace OUT if it exists.")]


def _warn(source: str, warnings) -> None:
    for w in warnings:
        typer.echo(f"warning: {source}: {w}", err=True)


@guard
def import_(
    file: Annotated[Path, typer.Argument(help="A sodaconstructor / Sodarace XML model.")],
    out: OutOpt,
    scale: ScaleOpt = 120.0,
    frame_rate: FrameRateOpt = 60.0,
    mass: Annotated[float, typer.Option(help="Mass of every mass, kg (1e-6 to 1e6).")] = 0.1,
    radius: Annotated[
        float, typer.Option(help="Contact radius of every mass, m (1e-6 to 1000).")
    ] = 0.03,
    rest_lengths: Annotated[
        str,
        typer.Option(
            help="relax: move masses so start distances equal the restlengths; "
            "positions: keep the file's positions."
        ),
    ] = "relax",
    force: ForceOpt = False,
) -> None:
    """Convert a sodaconstructor XML model into a morphology file (SI units).

    Pixels become metres at --scale px/m, frames seconds at --frame-rate; every warning names
    what morpho cannot represent. The robot is named after FILE (its first 100 printable
    characters). The mapping is written out in docs/sodaconstructor.md.

    Example: morpho import walker.xml -o walker.json
    """
    from ..apps.soda import RestLengths, Units, check_out, import_file, write_out
    from ..morphology import dumps

    if rest_lengths not in ("relax", "positions"):
        raise UserError(f"--rest-lengths: {rest_lengths!r} is not relax or positions")
    mode: RestLengths = "relax" if rest_lengths == "relax" else "positions"
    check_out(out, force)
    units = Units(scale=scale, frame_rate=frame_rate, mass=mass, radius=radius)
    result = import_file(file, units, mode)
    _warn(str(file), result.warnings)
    robot = result.morphology
    write_out(out, dumps(robot))
    typer.echo(f"wrote {out} ({robot.parts()}; {len(result.warnings)} warnings)")


@guard
def export(
    morphology: opt.MorphologyArg,
    out: OutOpt,
    scale: ScaleOpt = 120.0,
    frame_rate: FrameRateOpt = 60.0,
    force: ForceOpt = False,
) -> None:
    """Write a morphology as a sodaconstructor XML model.

    Every warning names what the XML format cannot carry (the task, damping, unequal masses,
    ...). The mapping is written out in docs/sodaconstructor.md.

    Example: morpho export quadruped -o quadruped.xml
    """
    from .. import bundled
    from ..apps.soda import Units, check_out, export_warnings, to_xml, write_out
    from ..morphology import load

    check_out(out, force)
    path = bundled.resolve(morphology)
    robot = load(path)
    units = Units(scale=scale, frame_rate=frame_rate)
    text = to_xml(robot, units, str(path))  # before any warning: a refusal is its one line
    warnings = export_warnings(robot, units)
    _warn(str(path), warnings)
    write_out(out, text)
    typer.echo(f"wrote {out} ({len(robot.masses)} masses; {len(warnings)} warnings)")
