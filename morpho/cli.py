"""The `morpho` command line: thin typer commands over the library API.

Bad input (a missing or invalid file, an impossible option) prints one line per problem to
stderr and exits with status 2; no command shows a traceback for it.
"""

from __future__ import annotations

import json
import sys
import time
from datetime import datetime
from pathlib import Path
from typing import Annotated

import typer

from . import __version__, bundled
from .engines import ENGINES, Numerics
from .evaluate import default_workers
from .evolution import EvolutionSettings, GenerationRecord
from .evolution import evolve as run_evolution
from .experiments import EXPERIMENTS, apply_experiment
from .ga import GASettings
from .morphology import Morphology, MorphologyError
from .morphology import schema as morphology_schema
from .trial import TrialSettings, run_trial

app = typer.Typer(
    help="Evolve the behaviour of 2-D spring-mass robots in Box2D.\n\n"
    "Example: morpho evolve morphologies/quadruped.json --experiment 3",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

EXIT_BAD_INPUT = 2


class UserError(Exception):
    """A problem with what the user asked for; printed as one line, exit status 2."""


def _fail(lines: list[str]) -> None:
    for line in lines:
        typer.echo(f"error: {line}", err=True)
    raise typer.Exit(EXIT_BAD_INPUT)


def _load(name: str, experiment: int | None = None) -> Morphology:
    morphology = bundled.load(name)
    if experiment is not None:
        morphology = apply_experiment(morphology, experiment)
    return morphology


def _guard(fn):
    """Turn MorphologyError / UserError / bad settings into one-line errors, exit 2."""
    import functools

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except MorphologyError as e:
            _fail(str(e).splitlines())
        except (UserError, ValueError) as e:
            _fail([str(e)])

    return wrapper


ExperimentOpt = Annotated[
    int | None,
    typer.Option(
        "--experiment",
        "-e",
        min=1,
        max=4,
        help="Paper experiment preset 1-4 (genes and fitness of Tables 2-4); "
        "default: the morphology file's own genes and fitness.",
    ),
]
TrialTimeOpt = Annotated[
    float | None, typer.Option(min=1e-9, help="Trial time [s]; default: the file's.")
]
EngineOpt = Annotated[str, typer.Option(help=f"Physics engine: {', '.join(ENGINES)}.")]
DtOpt = Annotated[float, typer.Option(min=1e-9, help="Time step [s].")]


def _trial_settings(engine: str, dt: float, trial_time: float | None, **kw) -> TrialSettings:
    if engine not in ENGINES:
        raise UserError(f"--engine: unknown engine {engine!r}; choose one of {', '.join(ENGINES)}")
    return TrialSettings(engine=engine, numerics=Numerics(dt=dt), trial_time=trial_time, **kw)


def _prepare_out(out: Path) -> None:
    """Create the run folder; refuse one that holds something other than a morpho run."""
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not (out / "run.json").exists():
        raise UserError(f"--out {out}: folder is not empty and holds no morpho run; choose another")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".morpho-write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise UserError(f"--out {out}: cannot write there ({e.strerror})") from None


@app.command()
@_guard
def evolve(
    morphology: Annotated[str, typer.Argument(help="Morphology file, or a bundled name.")],
    experiment: ExperimentOpt = None,
    generations: Annotated[
        int | None, typer.Option(min=1, help="Generations (default 100, Table 3).")
    ] = None,
    population: Annotated[
        int | None, typer.Option(min=2, help="Population size (default 100, Table 3).")
    ] = None,
    trial_time: TrialTimeOpt = None,
    seed: Annotated[int, typer.Option(min=0, help="Random seed.")] = 0,
    workers: Annotated[
        int | None, typer.Option(min=1, help="Worker processes (default: all cores).")
    ] = None,
    elite: Annotated[int, typer.Option(min=0, help="Elites copied unchanged.")] = 2,
    engine: EngineOpt = "box2d",
    dt: DtOpt = 1.0 / 60.0,
    out: Annotated[
        Path | None, typer.Option(help="Run folder (default: runs/NAME-YYYYmmdd-HHMMSS).")
    ] = None,
    quiet: Annotated[bool, typer.Option(help="No progress display.")] = False,
) -> None:
    """Evolve a morphology's behaviour with the paper's real-coded GA.

    Writes OUT/history.csv, OUT/best.json, OUT/fitness.png and OUT/run.json.

    Example: morpho evolve quadruped.json --experiment 3 --generations 5 --population 20
    --seed 1 --out runs/try
    """
    robot = _load(morphology, experiment)
    preset = EXPERIMENTS[experiment] if experiment else None
    settings = EvolutionSettings(
        generations=generations or (preset.generations if preset else 100),
        ga=GASettings(population=population or (preset.population if preset else 100), elite=elite),
        trial=_trial_settings(engine, dt, trial_time),
        seed=seed,
        workers=workers or default_workers(),
    )
    out = out or Path("runs") / f"{robot.name}-{datetime.now():%Y%m%d-%H%M%S}"
    _prepare_out(out)
    started = datetime.now().isoformat(timespec="seconds")
    t0 = time.perf_counter()
    result = _run_with_progress(robot, settings, quiet)
    from .report import write_run

    write_run(
        result,
        out,
        {
            "command": sys.argv,
            "morphology_source": str(bundled.resolve(morphology)),
            "experiment": experiment,
            "started": started,
            "total_wall_time_s": time.perf_counter() - t0,
        },
    )
    last = result.history[-1]
    typer.echo(
        f"best fitness {result.best.fitness:.4f} (generation {result.best_generation}); "
        f"final mean {last.mean:.4f}; {result.wall_time:.1f} s; wrote {out}/"
    )


def _run_with_progress(robot: Morphology, settings: EvolutionSettings, quiet: bool):
    if quiet:
        return run_evolution(robot, settings)
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    columns = (
        TextColumn("generation"),
        MofNCompleteColumn(),
        BarColumn(),
        TextColumn("best {task.fields[best]}  mean {task.fields[mean]}"),
        TimeElapsedColumn(),
        TextColumn("left"),
        TimeRemainingColumn(),
    )
    with Progress(*columns, transient=False) as progress:
        task = progress.add_task("evolve", total=settings.generations, best="-", mean="-")

        def update(record: GenerationRecord) -> None:
            progress.update(task, advance=1, best=f"{record.best:.3f}", mean=f"{record.mean:.3f}")

        return run_evolution(robot, settings, on_generation=update)


@app.command()
@_guard
def simulate(
    morphology: Annotated[str, typer.Argument(help="Morphology file, or a bundled name.")],
    genome: Annotated[
        Path | None, typer.Option(help="A best.json from a run; default: the file's parameters.")
    ] = None,
    experiment: ExperimentOpt = None,
    trial_time: TrialTimeOpt = None,
    engine: EngineOpt = "box2d",
    dt: DtOpt = 1.0 / 60.0,
    as_json: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
) -> None:
    """Run one trial and print its fitness terms.

    Example: morpho simulate quadruped.json --genome runs/try/best.json
    """
    from . import fitness
    from .report import parameters_from_best

    robot = _load(morphology, experiment)
    params = None
    if genome is not None:
        try:
            data = json.loads(genome.read_text())
            params = parameters_from_best(data, robot)
        except OSError as e:
            raise UserError(f"{genome}: cannot read ({e.strerror})") from None
        except (ValueError, KeyError, TypeError) as e:
            raise UserError(f"{genome}: not a morpho best.json ({e})") from None
    result = run_trial(robot, params, _trial_settings(engine, dt, trial_time))
    values = fitness.terms(result, robot.environment.fitness)
    total = fitness.fitness(values)
    if as_json:
        typer.echo(json.dumps({"fitness": total, "terms": values, "trial": result.summary()}))
        return
    typer.echo(f"fitness {total:.6f} = " + " × ".join(f"{k} {v:.6f}" for k, v in values.items()))
    goal = f"reached at {result.goal_time:.2f} s" if result.reached_goal else "not reached"
    typer.echo(
        f"goal {goal}; simulated {result.duration:.2f} s in {result.steps} steps; "
        f"centre of mass ({result.start_com[0]:.3f}, {result.start_com[1]:.3f}) -> "
        f"({result.final_com[0]:.3f}, {result.final_com[1]:.3f}) m"
    )
    if result.flags:
        typer.echo("flags: " + ", ".join(result.flags))


@app.command()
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
        typer.echo(
            f"{name}: ok ({len(robot.masses)} masses, {len(robot.springs)} springs, "
            f"{len(robot.muscles)} muscles)"
        )
    if bad:
        raise typer.Exit(EXIT_BAD_INPUT)


@app.command()
def schema() -> None:
    """Print the JSON Schema of morphology files (for editor validation and completion).

    Example: morpho schema > morphology.schema.json
    """
    typer.echo(json.dumps(morphology_schema(), indent=2))


@app.command(name="list")
def list_() -> None:
    """List the bundled morphologies (usable by name anywhere a file is expected).

    Example: morpho list
    """
    for name, path in bundled.bundled_morphologies().items():
        robot = bundled.load(path)
        typer.echo(f"{name:12s} {len(robot.masses):3d} masses  {robot.description.split('. ')[0]}")


@app.callback(invoke_without_command=True)
def _root(
    version: Annotated[bool, typer.Option("--version", help="Print the version.")] = False,
) -> None:
    if version:
        typer.echo(f"morpho {__version__}")
        raise typer.Exit()


#: Modules that add commands of their own: each defines `register(app: typer.Typer)`.
COMMAND_MODULES: tuple[str, ...] = ()


def _register_commands() -> None:
    import importlib

    for name in COMMAND_MODULES:
        importlib.import_module(name).register(app)


_register_commands()


def main() -> None:
    app()
