"""`morpho bench accuracy|speed|stability|fitness|experiment`: the benchmarks of `morpho.bench`
as commands, each writing its CSV and PNG files into a new folder (never over the committed
results unless `--out benchmarks/results` says so); help quotes the benchmarks' own defaults."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer

from ..bench import accuracy as accuracy_bench
from ..bench import experiment as experiment_bench
from ..bench import fitness as fitness_bench
from ..bench import out_folder
from ..bench import speed as speed_bench
from ..bench import stability as stability_bench
from ..engines import DEFAULT_ENGINE
from . import options as opt
from ._common import UserError, engine_name, given, guard, progress_bar, seconds_parser

__all__ = ["app"]

app = typer.Typer(
    help="Benchmarks: run time against error, speed, numerical stability (CSV + PNG).",
    no_args_is_help=True,
)

_OUT = "Folder for the CSV and PNG files (the committed ones: benchmarks/results)."
OutOpt = Annotated[Path | None, opt.out_option(_OUT, "runs/bench-NAME-YYYYmmdd-HHMMSS")]
QuickOpt = Annotated[bool, typer.Option(help="A small, fast smoke version.")]


def _run(job: Callable[..., list[Path]], out: Path | None, quiet: bool, **kw: Any) -> None:
    """Run a benchmark with a progress bar and list the files it wrote."""
    out = out_folder(job.__module__.rsplit(".", 1)[-1], out)
    if quiet:
        paths = job(out, progress=None, **kw)
    elif not sys.stderr.isatty():  # piped or logged: one plain line per finished cell

        def line(done: int, total: int, what: str) -> None:
            print(f"[{done}/{total}] {what}", file=sys.stderr, flush=True)

        paths = job(out, progress=line, **kw)
    else:
        with progress_bar("{task.description:<48}", transient=True) as bar:
            task = bar.add_task("starting", total=None)

            def progress(done: int, total: int, what: str) -> None:
                bar.update(task, completed=done, total=total, description=what[:48])

            paths = job(out, progress=progress, **kw)
    for path in paths:
        typer.echo(f"wrote {path}")


@app.command()
@guard
def accuracy(
    out: OutOpt = None,
    quick: QuickOpt = False,
    repeats: Annotated[int | None, opt.keyword(accuracy_bench.run, "repeats", min=1)] = None,
    quiet: opt.Quiet = False,
) -> None:
    """Work-precision study: error against cost for every engine, knob and step.

    Writes accuracy.csv, accuracy.png (RMS position error) and accuracy_fitness.png.

    Example: morpho bench accuracy --quick
    """
    _run(accuracy_bench.run, out, quiet, quick=quick, **given(repeats=repeats))


@app.command()
@guard
def speed(
    out: OutOpt = None,
    quick: QuickOpt = False,
    exp3_generations: Annotated[
        int | None, opt.keyword(speed_bench.run, "exp3_generations", min=0)
    ] = None,
    engine: Annotated[opt.EngineChoice | None, opt.keyword(speed_bench.run, "engine")] = None,
    quiet: opt.Quiet = False,
) -> None:
    """Speed: us per step, Python overhead, trials/s, GA generation, experiment 3, savings.

    Writes speed_steps.csv/.png, speed_parallel.csv, speed_generation.csv,
    speed_ablation.csv and speed_experiment_savings.csv.

    Example: morpho bench speed --exp3-generations 0
    """
    options = given(exp3_generations=exp3_generations, engine=engine_name(engine))
    _run(speed_bench.run, out, quiet, quick=quick, **options)


@app.command()
@guard
def stability(out: OutOpt = None, quick: QuickOpt = False, quiet: opt.Quiet = False) -> None:
    """Stability sweeps (k, step, R*A, T, mass ratio, Table 2 samples) per engine.

    Writes stability.csv, stability_summary.csv, stability_maps.png, stability_sweeps.png.

    Example: morpho bench stability --quick
    """
    _run(stability_bench.run, out, quiet, quick=quick)


@app.command()
@guard
def fitness(
    out: Annotated[Path | None, opt.out_option(_OUT, "runs/bench-fitness-YYYYmmdd")] = None,
    quick: QuickOpt = False,
    sets: Annotated[list[str] | None, opt.keyword(fitness_bench.run, "sets", "--set")] = None,
    limit: Annotated[int | None, opt.keyword(fitness_bench.run, "limit", min=1)] = None,
    recompute_truth: Annotated[bool, opt.keyword(fitness_bench.run, "recompute_truth")] = False,
    workers: Annotated[int | None, opt.keyword(fitness_bench.run, "workers", min=1, max=2)] = None,
    label: Annotated[str | None, opt.keyword(fitness_bench.run, "label")] = None,
    data: Annotated[Path | None, opt.keyword(fitness_bench.run, "data")] = None,
    cache: Annotated[Path | None, opt.keyword(fitness_bench.run, "cache")] = None,
    make_sets: Annotated[
        bool,
        typer.Option(
            help="(Re)write the random genome sets, and the evolved ones of every --run, then stop."
        ),
    ] = False,
    run: Annotated[
        list[Path] | None,
        typer.Option(help="A finished `morpho evolve` run folder for --make-sets (repeatable)."),
    ] = None,
    setting: Annotated[
        list[str] | None, opt.keyword(fitness_bench.run, "only", "--setting")
    ] = None,
    quiet: opt.Quiet = False,
) -> None:
    """Fitness work-precision on the real task: every engine setting against the converged
    reference, over random and evolved genomes (chaotic genomes counted apart).

    Writes fitness.csv (the table), fitness_default.csv (issue 11's rule for the default),
    fitness_genomes.csv.gz (every genome and setting) and fitness.png; truth is read from
    DATA/truth/ (computed and cached there when missing), per-set scores kept in --cache.

    Example: morpho bench fitness --quick --out /tmp/bench
    """
    if make_sets:
        for path in fitness_bench.make_sets(data or fitness_bench.DATA, run or []):
            typer.echo(f"wrote {path}")
        return
    chosen = given(sets=sets or None, limit=limit, workers=workers, label=label, data=data)
    chosen |= given(cache=cache, only=setting or None)
    _run(fitness_bench.run, out, quiet, quick=quick, recompute_truth=recompute_truth, **chosen)


@app.command()
@guard
def experiment(
    out: OutOpt = None,
    quick: QuickOpt = False,
    generations: Annotated[
        int | None, opt.keyword(experiment_bench.run, "generations", min=1)
    ] = None,
    population: Annotated[
        int | None, opt.keyword(experiment_bench.run, "population", min=2)
    ] = None,
    trial_time: Annotated[
        float | None,
        opt.keyword(
            experiment_bench.run,
            "trial_time",
            parser=seconds_parser(ge=0.01, le=1000.0),
            metavar="SECONDS",
        ),
    ] = None,
    repeats: Annotated[int | None, opt.keyword(experiment_bench.run, "repeats", min=1)] = None,
    engine: Annotated[
        list[opt.EngineChoice] | None,
        opt.keyword(experiment_bench.run, "engines", "--engine", shown=DEFAULT_ENGINE),
    ] = None,
    fitness: Annotated[Path | None, opt.keyword(experiment_bench.run, "fitness")] = None,
    previous: Annotated[
        bool, typer.Option(help="Also time v0.1 (the previous release), side by side.")
    ] = True,
    workers: Annotated[
        str | None,
        typer.Option(
            help="Comma-separated worker counts to time.  " + opt.default_text("1 and all cores")
        ),
    ] = None,
    reference_step: opt.ReferenceStep = None,
    also: Annotated[list[str] | None, opt.keyword(experiment_bench.run, "also")] = None,
    quiet: opt.Quiet = False,
) -> None:
    """Paper experiment 3 end to end on 1 worker and all cores (--workers), this code on each
    --engine beside v0.1 and any --also commit.

    Writes experiment.csv (wall and CPU seconds, trials/s, peak and growth of RSS per worker,
    first-use compile seconds apart, the SIMD level, the engine's fitness accuracy from
    --fitness; one row per run) and experiment_summary.csv (medians, parallel and CPU
    efficiency).

    Example: morpho bench experiment --quick
    """
    counts = None
    if workers is not None:
        try:
            counts = tuple(int(part) for part in workers.split(","))
        except ValueError:
            counts = ()
        if not counts or min(counts) < 1:
            raise UserError(f"--workers {workers!r}: expected worker counts like 1,2")
    engines = tuple(dict.fromkeys(n for n in (engine_name(e) for e in engine or []) if n))
    experiment_bench.check_commits(tuple(also or ()), engines, reference_step)  # before --out
    _run(
        experiment_bench.run,
        out,
        quiet,
        quick=quick,
        engines=engines,
        previous=experiment_bench.PREVIOUS_RELEASE if previous else None,
        workers=counts,
        reference_step=reference_step,
        also=tuple(also or ()),
        **given(generations=generations, population=population, trial_time=trial_time),
        **given(repeats=repeats, fitness=fitness),
    )
