"""`morpho crosscheck`: one result on two engines, or the closed-form cases. Exit status 1 when
a gap exceeds its tolerance, 2 for bad input."""

from __future__ import annotations

import json
from typing import Annotated

import typer

from ..crosscheck import crosscheck as run_crosscheck
from ..crosscheck import crosscheck_lines, perturbation_spread
from ..engines import DEFAULT_ENGINE, Numerics
from ..experiments import load
from . import options as opt
from ._common import (
    UserError,
    engine_name,
    experiment_number,
    given,
    guard,
    read_genome,
    renamed_option,
    replay_settings,
)

__all__ = ["crosscheck"]

EXIT_GAP = 1
#: The old name of --gap-tolerance (hidden; warns).
OldToleranceOpt = Annotated[float | None, typer.Option("--tolerance", min=0.0, hidden=True)]


def _analytic(engine: str | None, dt: float | None, as_json: bool) -> bool:
    """Print the closed-form cases' errors on `engine` (a table, or JSON); whether all pass."""
    from ..analytic import compare, comparison_json, comparison_lines

    numerics = Numerics(**given(dt=dt))
    engine = engine or DEFAULT_ENGINE
    rows = compare(engine, numerics)
    if as_json:
        typer.echo(json.dumps(comparison_json(rows, engine)))
    else:
        typer.echo("\n".join(comparison_lines(rows, engine, numerics.dt)))
    return all(r.ok for r in rows)


@guard
def crosscheck(
    morphology: Annotated[
        str | None,
        typer.Argument(help="Morphology file, or a bundled name (none with --analytic)."),
    ] = None,
    genome: opt.Genome = None,
    experiment: opt.Experiment = None,
    engine: opt.Engine = None,
    trial_time: opt.TrialTime = None,
    dt: opt.Dt = None,
    crosscheck_step: opt.CrosscheckStep = None,
    tolerance: Annotated[
        float | None, opt.keyword(run_crosscheck, "tolerance", "--gap-tolerance", min=0.0)
    ] = None,
    old_tolerance: OldToleranceOpt = None,
    analytic: Annotated[
        bool, typer.Option("--analytic", help="Run the closed-form cases instead.")
    ] = False,
    as_json: opt.Json = False,
) -> None:
    """Re-run a result on the reference engine and print both engines' fitness side by side,
    the trajectory gap, and the engine's fitness with dt, k and friction nudged.

    Exits 1 when the fitness gap exceeds the tolerance (or, with --analytic, when the
    reference misses a closed-form solution by more than 1e-9).

    A genome from a run (--genome RUN/best.json) is replayed with that run's engine, time
    step, trial time and reference step; the options change them, with a warning.

    Example: morpho crosscheck quadruped --experiment 3 --genome runs/try/best.json
    """
    engine_id = engine_name(engine)
    tolerance = renamed_option(tolerance, old_tolerance, "--gap-tolerance", "--tolerance")
    if analytic:
        ignored = [str(x) for x in (morphology, genome) if x is not None]
        if ignored or experiment is not None:
            typer.echo(
                f"warning: --analytic runs the closed-form cases; it does not use "
                f"{', '.join(ignored) or 'the experiment'}",
                err=True,
            )
        if not _analytic(engine_id, dt, as_json):
            raise typer.Exit(EXIT_GAP)
        return
    if morphology is None:
        raise UserError("Missing argument 'MORPHOLOGY' (or --analytic for the closed-form cases).")
    robot = load(morphology, experiment_number(experiment))
    params = read_genome(genome, robot)
    replay = replay_settings(genome, robot, engine, dt, trial_time, crosscheck_step)
    settings = replay.trial
    steps = given(crosscheck_step=replay.crosscheck_step, tolerance=tolerance)
    check = run_crosscheck(robot, params, settings, **steps)
    spread = perturbation_spread(robot, params, settings)
    if as_json:
        typer.echo(json.dumps(check.summary() | {"perturbed": spread.fitness}))
    else:
        typer.echo("\n".join(crosscheck_lines(check, spread)))
    if "fitness_gap" in check.flags:
        raise typer.Exit(EXIT_GAP)
