"""The `crosscheck` command (added to `morpho.cli`): one result on two engines, or the
closed-form cases. Exit status 1 when a gap exceeds its tolerance, 2 for bad input."""

from __future__ import annotations

import json
from typing import Annotated

import typer

from .cli import DEFAULT_DT, DtOpt, ExperimentOpt, GenomeOpt, UserError, _guard, _load, read_genome
from .engines import DEFAULT_ENGINE, ENGINES, Numerics

__all__ = ["ANALYTIC_TOLERANCE", "register"]

#: Largest relative error of the reference on a closed-form case (issue 3).
ANALYTIC_TOLERANCE = 1e-9
EXIT_GAP = 1


def _analytic(engine: str, dt: float, as_json: bool) -> bool:
    from .analytic import cases, run_case

    numerics = Numerics(dt=dt)
    rows = []
    for case in cases():
        ref = run_case(case, "reference", numerics).error
        other = run_case(case, engine, numerics).error
        rows.append((case.name, case.description, ref, other, ref <= ANALYTIC_TOLERANCE))
    ok = all(r[-1] for r in rows)
    if as_json:
        keys = ("case", "description", "reference_error", f"{engine}_error", "ok")
        typer.echo(json.dumps([dict(zip(keys, r, strict=True)) for r in rows]))
        return ok
    typer.echo(f"relative error max_t |x - x_exact| / scale, dt {dt:.6g} s")
    typer.echo(f"{'case':16s} {'reference':>11s} {engine:>11s}  description")
    for name, text, ref, other, passed in rows:
        mark = "" if passed else f"  FAIL (> {ANALYTIC_TOLERANCE:g})"
        typer.echo(f"{name:16s} {ref:11.3e} {other:11.3e}  {text}{mark}")
    return ok


def crosscheck(
    morphology: Annotated[str, typer.Argument(help="Morphology file, or a bundled name.")],
    genome: GenomeOpt = None,
    experiment: ExperimentOpt = None,
    engine: Annotated[
        str, typer.Option(help="Engine checked against the reference.")
    ] = DEFAULT_ENGINE,
    trial_time: Annotated[
        float | None,
        typer.Option(
            "--trial-time", "--time", min=1e-9, help="Trial time [s]; default: the file's."
        ),
    ] = None,
    dt: DtOpt = DEFAULT_DT,
    tolerance: Annotated[
        float | None, typer.Option(min=0.0, help="Largest fitness gap accepted (default 0.1).")
    ] = None,
    analytic: Annotated[
        bool, typer.Option("--analytic", help="Run the closed-form cases instead.")
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
) -> None:
    """Re-run a result on the reference engine and print both engines' fitness side by side,
    the trajectory gap, and the engine's fitness with dt, k and friction nudged.

    Exits 1 when the fitness gap exceeds the tolerance (or, with --analytic, when the
    reference misses a closed-form solution by more than 1e-9).

    Example: morpho crosscheck quadruped --experiment 3 --genome runs/try/best.json
    """
    from .crosscheck import DEFAULT_TOLERANCE, perturbation_spread
    from .crosscheck import crosscheck as run_crosscheck
    from .trial import TrialSettings

    if engine not in ENGINES:
        raise UserError(f"--engine: unknown engine {engine!r}; choose one of {', '.join(ENGINES)}")
    robot = _load(morphology, experiment)
    if analytic:
        if not _analytic(engine, dt, as_json):
            raise typer.Exit(EXIT_GAP)
        return
    params = read_genome(genome, robot)
    settings = TrialSettings(engine=engine, numerics=Numerics(dt=dt), trial_time=trial_time)
    tol = DEFAULT_TOLERANCE if tolerance is None else tolerance
    check = run_crosscheck(robot, params, settings, tolerance=tol)
    spread = perturbation_spread(robot, params, settings)
    if as_json:
        typer.echo(json.dumps(check.summary() | {"perturbed": spread.fitness}))
    else:
        typer.echo(f"{'':10s} {engine:>12s} {check.reference:>12s}")
        typer.echo(f"{'fitness':10s} {check.fitness:12.6f} {check.reference_fitness:12.6f}")
        for name, value in check.terms.items():
            typer.echo(f"{name:10s} {value:12.6f} {check.reference_terms[name]:12.6f}")
        wall = check.wall_time
        typer.echo(f"{'wall [s]':10s} {wall[engine]:12.3f} {wall[check.reference]:12.3f}")
        typer.echo(
            f"fitness gap {check.fitness_gap:.6f} (tolerance {tol:g}); RMS trajectory gap "
            f"{check.rms_gap:.4f} m over {check.horizon:.1f} s"
        )
        typer.echo(
            f"{engine} fitness under perturbations (spread {spread.spread:.4f}): "
            + ", ".join(f"{k} {v:.4f}" for k, v in spread.fitness.items())
        )
        typer.echo("flags: " + (", ".join(check.flags) if check.flags else "none"))
    if "fitness_gap" in check.flags:
        raise typer.Exit(EXIT_GAP)


def register(app: typer.Typer) -> None:
    """Add the command to the `morpho` app."""
    app.command()(_guard(crosscheck))
