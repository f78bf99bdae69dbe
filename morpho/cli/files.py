"""Commands on morphology files: `simulate` (one trial), `validate`, `schema`, `list` and `new`
(an editable copy of a bundled robot)."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path
from typing import Annotated

import typer

from .. import bundled
from ..errors import MorphologyError
from ..experiments import load
from ..fitness import score
from ..morphology import schema_text
from ..report import trial_lines
from ..trial import run_trial
from . import options as opt
from ._common import EXIT_BAD_INPUT, experiment_number, guard, read_genome, replay_settings

__all__ = ["list_", "new", "schema", "simulate", "validate"]


@guard
def simulate(
    morphology: opt.MorphologyArg,
    genome: opt.Genome = None,
    experiment: opt.Experiment = None,
    trial_time: opt.TrialTime = None,
    engine: opt.Engine = None,
    dt: opt.Dt = None,
    as_json: opt.Json = False,
) -> None:
    """Run one trial and print its fitness terms.

    A genome from a run (--genome RUN/best.json) is replayed with that run's engine, time step
    and trial time; --engine, --dt and --trial-time change them, with a warning.

    Example: morpho simulate quadruped.json --genome runs/try/best.json
    """
    robot = load(morphology, experiment_number(experiment))
    params = read_genome(genome, robot)
    replay = replay_settings(genome, robot, engine, dt, trial_time)
    result = run_trial(robot, params, replay.trial)
    total, values = score(result, robot.environment.fitness)
    if as_json:
        typer.echo(json.dumps({"fitness": total, "terms": values, "trial": result.summary()}))
        return
    typer.echo("\n".join(trial_lines(result, total, values)))


def validate(
    files: Annotated[list[str], typer.Argument(help="Morphology files (or bundled names).")],
) -> None:
    """Check morphology files; print every problem with its JSON path; exit 2 on any.

    Example: morpho validate morphologies/quadruped.json
    """
    bad = False
    for name in files:
        try:
            robot = bundled.load(name)
        except MorphologyError as e:
            bad = True
            for line in str(e).splitlines():
                typer.echo(f"error: {line}", err=True)
            continue
        typer.echo(f"{name}: ok ({robot.parts()})")
    if bad:
        raise typer.Exit(EXIT_BAD_INPUT)


def schema() -> None:
    """Print the JSON Schema of morphology files (for editor validation and completion).

    The same file ships in the package as morpho/morphology.schema.json; its $id is the
    "$schema" that `morpho new` writes.

    Example: morpho schema > morphology.schema.json
    """
    typer.echo(schema_text(), nl=False)


def list_() -> None:
    """List the bundled morphologies (usable by name anywhere a file is expected).

    Example: morpho list
    """
    for name, path in bundled.bundled_morphologies().items():
        robot = bundled.load(path)
        about = textwrap.shorten(robot.description, 58, placeholder=" …")
        typer.echo(f"{name:12s} {len(robot.masses):3d} masses  {about}")


@guard
def new(
    robot: Annotated[str, typer.Argument(help="A bundled robot (see `morpho list`).")],
    file: Annotated[Path, typer.Argument(help="The file to write, e.g. robots/mine.json.")],
    force: Annotated[bool, typer.Option("--force", help="Replace FILE if it exists.")] = False,
) -> None:
    """Write an editable copy of a bundled robot, named after FILE, in a compact layout (one
    mass, spring or muscle per line) with a "$schema" for editors.

    Example: morpho new quadruped robots/mine.json
    """
    bundled.write_copy(robot, file, force)
    typer.echo(f"wrote {file} (a copy of {robot}); check it with: morpho validate {file}")
