"""What the command modules share: the error guard, the shared options, loading, output checks
and the progress bar.

Options default to None and only what the user gave is passed on (`given`), so that every
default is the library's; the help texts quote the library's values, always as click shows a
real default: `[default: ...]` at the end (`default_text`). Help is plain text (no rich markup),
so units such as `[s]` and extras such as `morpho[dask]` print as written. Engines, experiments
and formats are choices (`Enum`s), so that the help lists them and the shell completes them.
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import re
import signal
import sys
import tempfile
from collections.abc import Callable, Iterable, Iterator
from dataclasses import MISSING, dataclass, fields, replace
from enum import Enum
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer
from pydantic import ValidationError

from .. import bundled, one_line_warnings
from .._files import model_lines
from ..crosscheck import DEFAULT_TOLERANCE
from ..engines import DEFAULT_ENGINE, ENGINES, Numerics, check_engine, check_engine_name
from ..errors import MorphoError, SettingsError
from ..evolution import EvolutionSettings
from ..experiments import EXPERIMENTS, apply_experiment
from ..ga import GASettings
from ..genome import GenomeLayout, Parameters, load_parameters
from ..morphology import MAX_TRIAL_TIME, Morphology
from ..report import RunPhysics, run_physics
from ..trial import MIN_DT, TrialSettings, trial_steps

__all__ = [
    "EXIT_BAD_INPUT",
    "StopRequest",
    "UserError",
    "as_typed",
    "available_memory",
    "check_genes",
    "check_out_file",
    "check_work",
    "default_of",
    "default_text",
    "engine_name",
    "evaluated_on",
    "experiment_number",
    "gap_tolerance",
    "fail",
    "given",
    "guard",
    "load",
    "prepare_out_folder",
    "renamed_option",
    "resumed_text",
    "progress_bar",
    "parse_seconds",
    "read_genome",
    "replay_settings",
    "run_app",
    "seconds_parser",
    "slug",
    "source_name",
    "trial_settings",
]

EXIT_BAD_INPUT = 2

F = TypeVar("F", bound=Callable[..., Any])


class UserError(MorphoError):
    """A problem with the options as given (printed as one line, exit status 2)."""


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


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C's KeyboardInterrupt by `sigterm_interrupts` (exit 143)."""


@contextlib.contextmanager
def sigterm_interrupts() -> Iterator[None]:
    """SIGTERM raises `Terminated` here, as Ctrl-C raises KeyboardInterrupt, for the commands
    that stop by unwinding (reproduce, study: the runs finished so far are kept, the one in
    flight is abandoned); evolve and explore stop after a generation instead (`StopRequest`)."""

    def terminate(signum: int, frame: Any) -> None:
        raise Terminated

    previous = signal.signal(signal.SIGTERM, terminate)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def os_message(e: OSError) -> str:
    """An OSError as one line: `file: what failed`."""
    where = f"{e.filename}: " if e.filename else ""
    return f"{where}{e.strerror or e}"


def _click_exceptions() -> Any:
    """The module of the click exceptions typer raises (click's, or the copy of click that
    recent typers carry)."""
    return sys.modules[typer.BadParameter.__module__]


class StopRequest:
    """SIGINT/SIGTERM handler, in place from before the run until its last file is written:
    the first signal asks the run to stop after the current generation (or, once the final
    files are being written, to exit when they are); a second one abandons at once."""

    EXIT: dict[int, int] = {signal.SIGINT: 130, signal.SIGTERM: 143}

    def __init__(self) -> None:
        self.signum: int | None = None
        self.writing = False  # the final files are being written
        self._previous: dict[int, Any] = {}

    def __call__(self) -> bool:
        return self.signum is not None

    def _handle(self, signum: int, frame: object) -> None:
        if self.signum is not None:  # abandon; later signals, until __exit__, are ignored
            for sig in self.EXIT:
                signal.signal(sig, signal.SIG_IGN)
            raise KeyboardInterrupt
        self.signum = signum
        what = "the run's files are written" if self.writing else "this generation"
        typer.echo(f"\nstopping after {what} (signal again to abandon at once)", err=True)

    def __enter__(self) -> StopRequest:
        for sig in self.EXIT:
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)

    @property
    def exit_code(self) -> int:
        return self.EXIT.get(self.signum or signal.SIGINT, 130)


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
    "GASettings.population": "--population",
    "GASettings.elite": "--elite",
    "EvolutionSettings.generations": "--generations",
    "EvolutionSettings.seed": "--seed",
    "EvolutionSettings.workers": "--workers",
    "EvolutionSettings.scheduler": "--scheduler",
    "EvolutionSettings.crosscheck": "--crosscheck",
    "EvolutionSettings.crosscheck_every": "--crosscheck-every",
    "EvolutionSettings.crosscheck_step": "--reference-step",
    "EvolutionSettings.gap_tolerance": "--gap-tolerance",
    "ExploreSettings.iterations": "--iterations",
    "ExploreSettings.batch": "--batch",
    "ExploreSettings.cells": "--cells",
    "ExploreSettings.seed": "--seed",
    "ExploreSettings.workers": "--workers",
    "ExploreSettings.crosscheck_every": "--crosscheck-every",
    "ExploreSettings.gap_tolerance": "--gap-tolerance",
    "ReproduceSettings.experiments": "--experiments",
    "ReproduceSettings.seeds": "--seeds",
    "ReproduceSettings.generations": "--generations",
    "ReproduceSettings.population": "--population",
    "ReproduceSettings.trial_time": "--trial-time",
    "ReproduceSettings.workers": "--parallel-runs",
    "TrialSettings.engine": "--engine",
    "TrialSettings.trial_time": "--trial-time",
    "TrialSettings.numerics.dt": "--dt",
    "Numerics.dt": "--dt",
    "Numerics.reference_max_step": "--reference-step",
}
_FIELD = re.compile(r"^(" + "|".join(map(re.escape, OPTION_OF_FIELD)) + r")(?=:)")


def as_typed(line: str) -> str:
    """An error line about a settings field (`GASettings.elite: ...`) naming the option as
    typed (`--elite: ...`); any other line unchanged."""
    return _FIELD.sub(lambda m: OPTION_OF_FIELD[m[1]], line)


_BOUNDS = {
    "greater than or equal to": ">=",
    "less than or equal to": "<=",
    "greater than": ">",
    "less than": "<",
}
_BOUND = re.compile(r"Input should be (" + "|".join(_BOUNDS) + r") (\S+)")
_CLICK_RANGE = re.compile(r"(?P<value>.+) is not in the range (?P<range>.+)\.")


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
    message = str(e.message).removeprefix("Value error, ")  # pydantic's prefix
    bound, click_range = _BOUND.match(message), _CLICK_RANGE.fullmatch(message)
    if bound:
        value = _rejected_value(e)
        message = f"must be {_BOUNDS[bound[1]]} {bound[2]}" + (f", got {value}" if value else "")
    elif click_range:
        message = f"must be in the range {click_range['range']}, got {click_range['value']}"
    return f"{name}: {message}"


def _rejected_value(e: BaseException) -> str:
    """The value typer's pydantic check refused (the error's cause), or ""."""
    try:
        return str(e.__cause__.errors()[0]["input"])  # type: ignore[union-attr]
    except (AttributeError, IndexError, KeyError, TypeError):
        return ""


def given(**options: Any) -> dict[str, Any]:
    """The options the user gave (not None)."""
    return {k: v for k, v in options.items() if v is not None}


def default_of(cls: type, name: str) -> Any:
    """The default of dataclass field `name` of `cls` (for help texts)."""
    for f in fields(cls):
        if f.name == name:
            if f.default is not MISSING:
                return f.default
            if f.default_factory is not MISSING:
                return f.default_factory()
    raise KeyError(name)


def default_text(value: Any) -> str:
    """A default as click prints a real one, for the help of options that default to None."""
    return f"[default: {value}]"


def source_name(name: str, experiment: int | str | None = None) -> str:
    """How messages name a morphology as given: `robot.json (--experiment 3)`."""
    return name if experiment is None else f"{name} (--experiment {experiment})"


def load(name: str, experiment: int | str | None = None) -> Morphology:
    """A morphology file or bundled name, with a paper experiment's preset applied."""
    morphology = bundled.load(name)
    if experiment is None:
        return morphology
    try:
        return apply_experiment(morphology, int(experiment))
    except ValidationError as e:  # a file valid alone, invalid with the experiment's values
        raise UserError("\n".join(model_lines(source_name(name, experiment), e))) from None


def experiment_number(choice: Any) -> int | None:
    """The number of an --experiment choice (None stays None)."""
    return None if choice is None else int(choice.value)


def read_genome(path: Path | None, robot: Morphology) -> Parameters | None:
    """The parameters stored in a run's best.json (None: the file's own)."""
    return None if path is None else load_parameters(path, robot)


def engine_name(name: Any) -> str | None:
    """`name` (a string or an --engine choice) if it is a registered engine (or None); an
    --engine error otherwise."""
    if name is None:
        return None
    try:
        return check_engine_name(getattr(name, "value", name), "--engine")
    except SettingsError as e:
        raise UserError(str(e)) from None


def trial_settings(
    engine: Any,
    dt: float | None,
    trial_time: float | None,
    reference_step: float | None = None,
    **kw: Any,
) -> TrialSettings:
    """TrialSettings from the options given (the library's defaults for the others);
    `reference_step` is the reference engine's internal step [s] (used by --engine reference).
    A --trial-time shorter than one step is refused."""
    numerics = Numerics(**given(dt=dt, reference_max_step=reference_step))
    check_trial_time(trial_time, numerics.dt)
    return TrialSettings(
        numerics=numerics, **given(engine=engine_name(engine), trial_time=trial_time), **kw
    )


def check_trial_time(trial_time: float | None, dt: float) -> None:
    """UserError if --trial-time `trial_time` [s] is shorter than one step `dt` [s]."""
    if trial_time is not None and trial_time < dt:
        raise UserError(
            f"--trial-time {trial_time:g}: shorter than one time step ({dt:.6g} s); "
            "give at least one step"
        )


def check_step_fits(dt: float | None, trial_time: float) -> None:
    """UserError if --dt `dt` [s] is longer than the trial it steps (`trial_time` [s], the
    file's when no --trial-time is given)."""
    if dt is not None and dt > trial_time:
        raise UserError(
            f"--dt {dt:g}: longer than the trial ({trial_time:g} s); give a smaller step"
        )


@dataclass(frozen=True)
class ReplaySettings:
    """The physics to replay a genome with: its run's (`report.run_physics`) with the options
    given on top. trial: the trial settings; reference_step: the cross-check's reference step
    [s] (None: the library's default)."""

    trial: TrialSettings
    reference_step: float | None


def replay_settings(
    genome: Path | None,
    robot: Morphology,
    engine: Any = None,
    dt: float | None = None,
    trial_time: float | None = None,
    reference_step: float | None = None,
) -> ReplaySettings:
    """The settings to replay `genome` (a run's best.json) on `robot` with: the run's engine,
    numerics, trial time and reference step, each option given replacing its value with a
    warning naming both (`warning: --dt 0.01 overrides the run's 0.02 s`). Without a genome,
    the options given over the library's defaults. A robot whose environment is not the run's
    gets a warning too."""
    if genome is None:
        trial = trial_settings(engine, dt, trial_time, reference_step)
        check_step_fits(dt, trial.time_for(robot))
        return ReplaySettings(trial, reference_step)
    physics = run_physics(genome)
    base = physics.trial
    engine_id = engine_name(engine)
    settings = replace(
        base,
        engine=engine_id or base.engine,
        numerics=replace(base.numerics, dt=dt) if dt is not None else base.numerics,
        trial_time=trial_time or base.time_for(robot),
    )
    run_step = physics.reference_step
    if settings.engine == check_engine() and reference_step is not None:
        run_step = base.numerics.reference_max_step
        settings = replace(
            settings, numerics=replace(settings.numerics, reference_max_step=reference_step)
        )
    check_trial_time(trial_time, settings.numerics.dt)
    check_step_fits(dt, settings.time_for(robot))
    trial_steps(settings.time_for(robot), settings.numerics.dt)
    if physics.source:
        for option, mine, theirs, unit in (
            ("--engine", engine_id, base.engine, ""),
            ("--dt", dt, base.numerics.dt, " s"),
            ("--trial-time", trial_time, base.time_for(robot), " s"),
            ("--reference-step", reference_step, run_step, " s"),
        ):
            if mine is not None and theirs is not None and mine != theirs:
                typer.echo(
                    f"warning: {option} {_shown(mine)} overrides the run's {_shown(theirs)}{unit}"
                    f" ({physics.source})",
                    err=True,
                )
        _warn_other_environment(robot, physics)
    return ReplaySettings(settings, reference_step if reference_step is not None else run_step)


def _warn_other_environment(robot: Morphology, physics: RunPhysics) -> None:
    """A warning when `robot`'s environment (fitness terms, gravity, floor, ...; the trial time
    aside) is not the run's: the replay then scores the genome in another world or task."""
    if physics.environment is None:
        return
    mine = robot.environment.model_dump(mode="json")
    differ = [
        key
        for key, theirs in physics.environment.items()
        if key != "trial_time" and key in mine and mine[key] != theirs
    ]
    if differ:
        typer.echo(
            f"warning: {robot.name}'s environment differs from the run's in "
            f"{', '.join(differ)} ({physics.source}): did the run use an --experiment?",
            err=True,
        )


def _shown(value: object) -> str:
    """A setting's value in a message: floats to 6 significant digits."""
    return f"{value:.6g}" if isinstance(value, float) else str(value)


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


def seconds_parser(low: float, high: float = math.inf) -> Callable[[str | float], float]:
    """`parse_seconds` refusing a value outside [low, high] (`must be >= 0.00001, got 1e-9`)."""

    def parse(text: str | float) -> float:
        value = parse_seconds(text)
        if value < low:
            raise ValueError(f"must be >= {_decimal(low)}, got {text}")
        if value > high:
            raise ValueError(f"must be <= {_decimal(high)}, got {text}")
        return value

    return parse


def prepare_out_folder(
    out: Path, kind: str = "", holds_ours: Callable[[Path], bool] | None = None
) -> None:
    """Create the output folder `out` and check it is writable. With `holds_ours`, a non-empty
    folder is accepted only if `holds_ours(out)` says it holds morpho's own `kind` of output."""
    try:
        if out.exists() and not out.is_dir():
            raise UserError(f"--out {out}: exists and is not a folder")
        if holds_ours and out.is_dir() and any(out.iterdir()) and not holds_ours(out):
            raise UserError(f"--out {out}: folder is not empty and holds no {kind}; choose another")
        out.mkdir(parents=True, exist_ok=True)
        # The probe is created with O_EXCL | O_NOFOLLOW: a planted symlink is never followed.
        fd, probe = tempfile.mkstemp(dir=out, prefix=".morpho-write-test.", suffix=".tmp")
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise UserError(f"--out {out}: cannot write there ({e.strerror})") from None


def evaluated_on(scheduler: str | None, workers: int) -> str:
    """Where a run evaluates, for its start line: "on tcp://HEAD:8786", "1 worker", "2 workers"."""
    if scheduler:
        return f"on {scheduler}"
    return f"{workers} worker{'' if workers == 1 else 's'}"


def slug(name: str, limit: int = 64) -> str:
    """A folder name from a morphology name: letters, digits, `-` and `_` only (every other run
    of characters one `-`), at most `limit` characters, "robot" when nothing is left."""
    text = re.sub(r"-{2,}", "-", re.sub(r"[^A-Za-z0-9_-]+", "-", name)).strip("-")
    text = text[:limit].strip("-")
    return text or "robot"


def check_genes(robot: Morphology, source: str, field: str = "$.genes") -> GenomeLayout:
    """The robot's genome layout; UserError naming `source` (e.g. `robot.json (--experiment
    3)`) and the genes' `field` in it if it has no gene to evolve."""
    layout = GenomeLayout.of(robot)
    if layout.size == 0:
        why = "every gene is fixed, or the robot has no muscles for phi and R"
        raise UserError(f"{source}: {field}: leaves nothing to evolve ({why})")
    return layout


def check_work(
    robot: Morphology,
    settings: EvolutionSettings,
    available: int | None = None,
    source: str = "the morphology",
    field: str = "$.genes",
) -> None:
    """Refuse, before anything is written, a run that cannot work: no genes to evolve (named
    as in `source`, e.g. `robot.json (--experiment 3)`), a trial of too many steps, a
    population needing more than half the `available` memory [bytes] (default: what the
    system says is available). UserError/SettingsError."""
    layout = check_genes(robot, source, field)
    trial_steps(settings.trial.time_for(robot), settings.trial.numerics.dt)
    need = settings.ga.population * (BYTES_PER_INDIVIDUAL + 64 * layout.size)
    have = available_memory() if available is None else available
    if have is not None and need > have / 2:
        raise UserError(
            f"--population {settings.ga.population}: a generation needs about "
            f"{need / 1e9:.3g} GB of memory ({BYTES_PER_INDIVIDUAL // 1024} KiB per individual), "
            f"more than half of the {have / 1e9:.3g} GB available"
        )


#: Memory a generation holds per individual [bytes], besides 64 bytes per gene (its genome's
#: copies): its evaluation record and trial summary, measured at 1.4 KiB retained and 1.7 KiB
#: at the peak for the quadruped (CPython 3.11, tracemalloc), with room to spare.
BYTES_PER_INDIVIDUAL = 4 * 1024


def available_memory() -> int | None:
    """Bytes of memory available (Linux's MemAvailable), None if unknown."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def check_out_file(out: Path, suffixes: tuple[str, ...]) -> None:
    """Refuse an output file with another suffix, a folder, or one in a missing folder."""
    if out.suffix.lower() not in suffixes:
        raise UserError(f"--out {out}: expected a file ending in {' or '.join(suffixes)}")
    if out.is_dir():
        raise UserError(f"--out {out}: is a folder")
    if not out.parent.is_dir():
        raise UserError(f"--out {out}: folder {out.parent} does not exist")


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


# Options shared by several commands -----------------------------------------------------------
#: The choices of --engine (the registry's names) and --experiment (the paper's numbers).
EngineChoice = Enum("EngineChoice", {name: name for name in ENGINES}, type=str)  # type: ignore[misc]
ExperimentChoice = Enum(  # type: ignore[misc]
    "ExperimentChoice", {f"e{n}": str(n) for n in EXPERIMENTS}, type=str
)

MorphologyArg = Annotated[str, typer.Argument(help="Morphology file, or a bundled name.")]
ExperimentOpt = Annotated[
    ExperimentChoice | None,
    typer.Option(
        "--experiment",
        "-e",
        help="Paper experiment preset (genes and fitness of Tables 2-4).  "
        + default_text("the morphology file's own genes and fitness"),
    ),
]
TrialTimeOpt = Annotated[
    float | None,
    typer.Option(
        parser=seconds_parser(1e-9, MAX_TRIAL_TIME),
        metavar="SECONDS",
        help="Trial time [s].  " + default_text("the file's environment.trial_time"),
    ),
]
GenomeOpt = Annotated[
    Path | None,
    typer.Option(
        "--genome", "-g", help="A best.json from a run.  " + default_text("the file's parameters")
    ),
]
GenerationsOpt = Annotated[
    int | None,
    typer.Option(
        min=1,
        help="Generations.  "
        + default_text(
            f"the experiment's, else {default_of(EvolutionSettings, 'generations')} (Table 3)"
        ),
    ),
]
PopulationOpt = Annotated[
    int | None,
    typer.Option(
        min=2,
        help="Population size.  "
        + default_text(f"the experiment's, else {default_of(GASettings, 'population')} (Table 3)"),
    ),
]
EngineOpt = Annotated[
    EngineChoice | None,
    typer.Option(help="Physics engine.  " + default_text(DEFAULT_ENGINE)),
]
DtOpt = Annotated[
    float | None,
    typer.Option(
        parser=seconds_parser(MIN_DT),
        metavar="SECONDS",
        help="Time step [s].  " + default_text(f"{default_of(Numerics, 'dt'):.6g}"),
    ),
]
#: The reference integrator's largest internal step, wherever a command runs it.
ReferenceStepOpt = Annotated[
    float | None,
    typer.Option(
        "--reference-step",
        parser=seconds_parser(MIN_DT),
        metavar="SECONDS",
        help="Largest internal RK4 step [s] of the reference: of the engine itself with "
        "--engine reference (ceil(dt / step) per trial step dt), else of the cross-check.  "
        + default_text(
            f"1/{1 / default_of(Numerics, 'reference_max_step'):.0f} s with --engine reference, "
            f"1/{1 / default_of(EvolutionSettings, 'crosscheck_step'):.0f} s for the cross-check"
        ),
    ),
]
WorkersOpt = Annotated[
    int | None, typer.Option(min=1, help="Worker processes.  " + default_text("all cores"))
]
SchedulerOpt = Annotated[
    str | None,
    typer.Option(help="Evaluate on a Dask cluster, e.g. tcp://HOST:8786 (needs morpho[dask])."),
]
QuietOpt = Annotated[
    bool, typer.Option("--quiet", "-q", help="Print no progress, only the results.")
]
#: The fitness-gap tolerance of the reference cross-check, under one name everywhere.
GapToleranceOpt = Annotated[
    float | None,
    typer.Option(
        "--gap-tolerance",
        min=0.0,
        help="Largest fitness gap to the reference engine accepted; a larger one flags the "
        "result.  " + default_text(DEFAULT_TOLERANCE),
    ),
]
#: The old name of --gap-tolerance on `crosscheck` (hidden; warns).
OldToleranceOpt = Annotated[float | None, typer.Option("--tolerance", min=0.0, hidden=True)]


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


def gap_tolerance(value: float | None, old: float | None) -> float | None:
    """--gap-tolerance, or the deprecated --tolerance (with a warning on stderr)."""
    return renamed_option(value, old, "--gap-tolerance", "--tolerance")


def resumed_text(done: int, total: int, unit: str, files: str) -> str:
    """The start line's part for a resumed run of `total` `unit`s ("generation") with `done`
    of them done, counted from 0; `files` names what a finished one still writes."""
    if done < total:
        return f", {unit}s 0 to {done - 1} done, continuing from {unit} {done}"
    return f", all {done} done (writing {files})"
