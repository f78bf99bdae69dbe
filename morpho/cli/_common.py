"""What the command modules share: the error guard and usage errors, the parsing of values,
and the talking (progress bars, a line per generation, iteration or run); how options are
declared is `options`'s."""

from __future__ import annotations

import contextlib
import functools
import math
import operator
import re
import sys
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import typer

from .. import one_line_warnings, report
from .._settings import BOUND_SIGNS
from ..apps import folder_run
from ..apps.reproduce import OnRunDone, run_line
from ..engines import ENGINES
from ..errors import MorphoError, OptionError
from ..genome import Parameters, load_parameters
from ..morphology import Morphology
from ..report import ReplaySettings
from ..runfolder import StopRequest, Terminated, nothing_to_do, stop_message

EXIT_BAD_INPUT = 2

F = TypeVar("F", bound=Callable[..., Any])
R = TypeVar("R")
Run = TypeVar("Run", bound=folder_run.FolderRun[Any, Any])


#: A problem with the options as given (printed as one line, exit status 2): the library's
#: `OptionError`, which the run modules raise too.
UserError = OptionError


def fail(lines: Iterable[str]) -> None:
    """Print `error: ` lines to stderr and exit with status 2."""
    for line in lines:
        typer.echo(f"error: {line}", err=True)
    raise typer.Exit(EXIT_BAD_INPUT)


def guard(fn: F) -> F:
    """Turn every `MorphoError` (bad input: a file, a setting, a missing optional dependency)
    into its one-line messages and exit status 2, and every OSError (a read-only folder, a full
    disk, a name too long) into one line naming the file, exit status 2; Ctrl-C is one line and
    exit status 130. Anything else is a bug and keeps its traceback."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except MorphoError as e:
            fail(map(as_typed, str(e).splitlines()))
        except OSError as e:
            fail([os_message(e)])
        except Terminated:
            typer.echo("\nterminated", err=True)
            raise typer.Exit(143) from None
        except KeyboardInterrupt:
            typer.echo("\ninterrupted", err=True)
            raise typer.Exit(130) from None

    return wrapper  # type: ignore[return-value]


def os_message(e: OSError) -> str:
    """An OSError as one line: `file: what failed`."""
    where = f"{e.filename}: " if e.filename else ""
    return f"{where}{e.strerror or e}"


def _click_exceptions() -> Any:
    """The module of the click exceptions typer raises (the copy of click typer carries)."""
    return sys.modules[typer.BadParameter.__module__]


def run_app(app: Any) -> int:
    """Run the typer `app` on the command line; its exit status. A usage error (an unknown
    option, a value out of range) is one line `error: --workers: must be >= 1, got 0`, exit
    status 2; Ctrl-C is exit status 130 (one line from `guard`); never a traceback. Every
    warning is one `warning: ...` line, in this process and in its workers
    (`morpho.one_line_warnings`)."""
    with one_line_warnings():
        return _run(app)


def _run(app: Any) -> int:
    click = _click_exceptions()
    try:
        status = app(standalone_mode=False)
    except click.UsageError as e:
        message = usage_message(e)
        if message:  # empty: `morpho` alone, which printed its help
            typer.echo(f"error: {message}", err=True)
        return EXIT_BAD_INPUT
    except click.ClickException as e:
        typer.echo(f"error: {e.format_message()}", err=True)
        return int(e.exit_code)
    except typer.Abort:  # Ctrl-C while click parsed the command line (it printed a newline)
        typer.echo("interrupted", err=True)
        return 130
    return status if isinstance(status, int) else 0


#: Settings fields -> the option that sets them, for errors about an option to name it as typed
#: (`GASettings.elite: must be in [0, population)` -> `--elite: ...`). The one table: every
#: command's errors go through `as_typed`.
OPTION_OF_FIELD = {
    **{
        f"{cls}.{name}": f"--{name.replace('_', '-')}"
        for cls, names in {
            "GASettings": "population elite",
            "EvolutionSettings": "generations seed workers scheduler crosscheck crosscheck_every "
            "crosscheck_step gap_tolerance",
            "ExploreSettings": "iterations batch cells seed workers crosscheck_every gap_tolerance",
            "ReproduceSettings": "experiments seeds generations population trial_time",
            "TrialSettings": "engine trial_time",
        }.items()
        for name in names.split()
    },
    "ReproduceSettings.workers": "--parallel-runs",
    "ExploreSettings.measures": "--descriptors",
    "TrialSettings.numerics.dt": "--dt",
    "Numerics.dt": "--dt",
    **{f"{r.numerics.__name__}.dt": "--dt" for r in ENGINES.values()},
    "ReferenceNumerics.max_step": "--reference-step",
}
_FIELD = re.compile(r"[\w.]+(?=:)")


def as_typed(line: str) -> str:
    """An error line about a settings field (`GASettings.elite: ...`) naming the option as
    typed (`--elite: ...`); any other line unchanged."""
    field = _FIELD.match(line)
    if field is None or field[0] not in OPTION_OF_FIELD:
        return line
    return OPTION_OF_FIELD[field[0]] + line[field.end() :]


def usage_message(e: Any) -> str:
    """A usage error as one line, the parameter first: "--workers: must be >= 1, got 0"."""
    click = _click_exceptions()
    if (
        isinstance(e, click.MissingParameter)
        and getattr(e.param, "param_type_name", "") == "argument"
    ):
        name = getattr(e.param, "metavar", None) or getattr(e.param, "name", None) or "ARGUMENT"
        return f"Missing argument '{str(name).upper()}'."  # typer's own words
    if not isinstance(e, click.BadParameter) or e.param is None:
        return str(e.format_message())
    name = e.param.opts[0] if e.param.opts else e.param.human_readable_name
    message = _bound(e) or str(e.message).removeprefix("Value error, ")  # pydantic's prefix
    return f"{name}: {message}"


def _bound(e: BaseException) -> str | None:
    """ "must be >= 1, got 0" from the pydantic error behind a bound typer checked (typer >=
    0.29 checks min and max with pydantic), or None."""
    try:
        error = e.__cause__.errors()[0]  # type: ignore[union-attr]
        key = next(key for key in BOUND_SIGNS if key in error["ctx"])
    except (AttributeError, IndexError, KeyError, TypeError, StopIteration):
        return None
    bound = error["ctx"][key]
    shown = int(bound) if isinstance(bound, float) and bound.is_integer() else bound  # pydantic's
    return f"must be {BOUND_SIGNS[key]} {shown}, got {error['input']}"


def given(**options: Any) -> dict[str, Any]:
    """The options the user gave (not None)."""
    return {k: v for k, v in options.items() if v is not None}


def experiment_number(choice: Any) -> int | None:
    """The number of an --experiment choice (None stays None)."""
    return None if choice is None else int(choice.value)


def read_genome(path: Path | None, robot: Morphology) -> Parameters | None:
    """The parameters stored in a run's best.json (None: the file's own)."""
    return None if path is None else load_parameters(path, robot)


def engine_name(choice: Any) -> str | None:
    """The engine an --engine choice names (None stays None)."""
    return None if choice is None else str(choice.value)


def replay_settings(
    genome: Path | None,
    robot: Morphology,
    engine: Any = None,
    dt: float | None = None,
    trial_time: float | None = None,
    crosscheck_step: float | None = None,
) -> ReplaySettings:
    """`report.replay_settings` for the options as given (`engine` an --engine choice), its
    warnings printed one line each (`warning: --dt 0.01 overrides the run's 0.02 s`)."""
    engine_id = engine_name(engine)
    replay = report.replay_settings(genome, robot, engine_id, dt, trial_time, crosscheck_step)
    for line in replay.warnings:
        typer.echo(f"warning: {line}", err=True)
    return replay


#: `a/b` or a plain number: how steps and times are written (`1/240`, `0.02`, `2e-3`).
#: A number as typed: ASCII digits, a point, an exponent (no `1_000`, no fullwidth `１`).
_NUMBER = r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"
_SECONDS = re.compile(rf"\s*({_NUMBER})\s*(?:/\s*({_NUMBER})\s*)?")


def parse_seconds(text: str | float) -> float:
    """A duration [s] as typed: a number (`0.02`) or a fraction `a/b` (`1/240`); ValueError
    with a one-line message otherwise (typer prints it after the option's name). A number
    (an option's default) is itself."""
    if isinstance(text, float | int):
        return float(text)
    typed = _SECONDS.fullmatch(text)
    try:
        value = float(typed[1]) / float(typed[2] or 1) if typed else math.nan
    except ZeroDivisionError:
        value = math.nan
    if not math.isfinite(value):
        raise ValueError(f"expected a number of seconds such as 0.02 or 1/240, got {text!r}")
    return value


def _decimal(value: float) -> str:
    """A bound as a plain decimal (`0.00001`, `1000`), as the other range errors print it."""
    return f"{value:.12f}".rstrip("0").rstrip(".") if 1e-12 <= abs(value) < 1e15 else f"{value:g}"


def seconds_parser(**bounds: float) -> Callable[[str | float], float]:
    """`parse_seconds` refusing a value outside `bounds`, named as pydantic (and `operator`)
    name them (`ge=1e-5`: `must be >= 0.00001, got 1e-9`)."""

    def parse(text: str | float) -> float:
        value = parse_seconds(text)
        for key, bound in bounds.items():
            if not getattr(operator, key)(value, bound):
                raise ValueError(f"must be {BOUND_SIGNS[key]} {_decimal(bound)}, got {text}")
        return value

    return parse


def progress_bar(label: str, fields: str = "", transient: bool = False) -> Any:
    """A rich progress bar: label, n/total, bar, `fields` (a format of task fields) or the
    elapsed time, and the time left."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        ProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    # A short bar when there are fields, so that everything fits an 80-column terminal.
    columns: list[ProgressColumn] = [
        TextColumn(label),
        MofNCompleteColumn(),
        BarColumn(bar_width=12 if fields else 40),
    ]
    columns.append(TextColumn(fields) if fields else TimeElapsedColumn())
    columns += [TextColumn("left"), TimeRemainingColumn()]
    return Progress(*columns, transient=transient)


def run_talking(
    mode: str,
    run: Callable[[Callable[[Any, Any], None], Callable[[str], None] | None], R],
    checkpoint: Callable[[Any, Any], None],
    line: Callable[[Any, Any], str | None],
    bar: tuple[str, int, int, dict[str, str]],
    values: Callable[[Any, Any], dict[str, str]],
) -> R:
    """`run(on_record, on_stage)` (an evolution or an exploration) in `mode` "quiet" (no
    output), "lines" (`line(record, state)` after each record's `checkpoint`, when not None) or
    "bar": `bar` = (unit, total, done, {field: label}), `values(record, state)` the fields."""
    if mode == "quiet":
        return run(checkpoint, None)
    if mode == "lines":

        def log(record: Any, state: Any) -> None:
            checkpoint(record, state)
            if (text := line(record, state)) is not None:
                typer.echo(text)

        return run(log, typer.echo)
    unit, total, done, labels = bar
    fields = "  ".join(f"{label} {{task.fields[{name}]}}" for name, label in labels.items())
    with progress_bar(unit, fields) as progress:
        task = progress.add_task(unit, total=total, completed=done, **dict.fromkeys(labels, "-"))

        def update(record: Any, state: Any) -> None:
            checkpoint(record, state)
            progress.update(task, advance=1, **values(record, state))

        return run(update, progress.console.print)


def report_runs(total: int, quiet: bool) -> contextlib.AbstractContextManager[OnRunDone | None]:
    """The progress of reproduce's or study's `total` runs: a bar on a terminal, a line per
    finished run when piped (`run_line`), nothing with --quiet. A context manager yielding
    the on_done callback."""
    if quiet:
        return contextlib.nullcontext(None)
    if not sys.stdout.isatty():
        return contextlib.nullcontext(lambda *run: typer.echo(run_line(*run)))
    return _runs_bar(total)


@contextlib.contextmanager
def _runs_bar(total: int) -> Iterator[OnRunDone]:
    with progress_bar("runs") as progress:
        task = progress.add_task("runs", total=total)
        yield lambda cell, result, cached, done, total: progress.update(task, completed=done)


def renamed_option(value: Any, old: Any, name: str, old_name: str, where: str = "") -> Any:
    """Option `name`'s `value`, or that of its deprecated old spelling `old_name` (with a warning
    line naming both, `where` the command when the old name means something else elsewhere);
    UserError if both are given and disagree."""
    if old is None:
        return value
    typer.echo(f"warning: {where}{old_name} is deprecated; use {name}", err=True)
    if value is not None and value != old:
        raise UserError(f"{old_name} and {name} disagree; give only {name}")
    return old


def open_run(
    kind: folder_run.RunKind[Any, Any, Run],
    morphology: str | None,
    experiment: Any,
    options: dict[str, Any],
    count: int | None,
    workers: int | None,
    scheduler: str | None,
    out: Path | None,
    resume: Path | None,
    force: bool,
) -> Run | None:
    """The evolve or explore run (`kind`) of the options as given (`experiment` an
    --experiment choice), fresh or resumed (`folder_run.begin`); None, after saying so, when a
    resumed run already holds its whole count and its files."""
    where = (workers, scheduler, out, resume, force, sys.argv)
    run = folder_run.begin(kind, morphology, experiment_number(experiment), options, count, *where)
    if not run.finished:
        return run
    done = kind.done(run.state) if run.state is not None else 0
    typer.echo(nothing_to_do(run.out, kind.noun, done, kind.count.removesuffix("s")), err=True)
    return None


@contextlib.contextmanager
def running(kind: str, run: Any) -> Iterator[StopRequest]:
    """Around evolve's or explore's `run` in its folder: the signal handler (`StopRequest`)
    and the folder's lifecycle; a second signal abandons it with one line (exit 130/143)."""
    stop = StopRequest()
    with stop, run.folder.running():
        try:
            yield stop
        except KeyboardInterrupt:
            typer.echo(stop_message(kind, run.out, run.folder.saved, stop.writing), err=True)
            raise typer.Exit(stop.exit_code) from None
