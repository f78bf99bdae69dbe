"""What the command modules share: the error guard, the shared options, loading, output checks
and the progress bar.

Options default to None and only what the user gave is passed on (`given`), so that every
default is the library's; the help texts quote the library's values, always as click shows a
real default: `[default: ...]` at the end (`default_text`). Help is plain text (no rich markup),
so units such as `[s]` and extras such as `morpho[dask]` print as written. Engines, experiments
and formats are choices (`Enum`s), so that the help lists them and the shell completes them.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable
from dataclasses import MISSING, fields
from enum import Enum
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

from .. import bundled
from ..crosscheck import DEFAULT_TOLERANCE
from ..engines import DEFAULT_ENGINE, ENGINES, Numerics, check_engine_name
from ..errors import MorphoError, SettingsError
from ..evolution import EvolutionSettings
from ..experiments import EXPERIMENTS, apply_experiment
from ..ga import GASettings
from ..genome import Parameters, load_parameters
from ..morphology import MAX_TRIAL_TIME, Morphology
from ..trial import TrialSettings

__all__ = [
    "EXIT_BAD_INPUT",
    "UserError",
    "check_out_file",
    "default_of",
    "default_text",
    "engine_name",
    "experiment_number",
    "gap_tolerance",
    "fail",
    "given",
    "guard",
    "load",
    "prepare_out_folder",
    "progress_bar",
    "read_genome",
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
    into its one-line messages and exit status 2. Anything else is a bug and keeps its
    traceback."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except MorphoError as e:
            fail(str(e).splitlines())

    return wrapper  # type: ignore[return-value]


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


def load(name: str, experiment: int | str | None = None) -> Morphology:
    """A morphology file or bundled name, with a paper experiment's preset applied."""
    morphology = bundled.load(name)
    return morphology if experiment is None else apply_experiment(morphology, int(experiment))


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
    engine: Any, dt: float | None, trial_time: float | None, **kw: Any
) -> TrialSettings:
    """TrialSettings from the options given (the library's defaults for the others)."""
    numerics = Numerics(**given(dt=dt))
    return TrialSettings(
        numerics=numerics, **given(engine=engine_name(engine), trial_time=trial_time), **kw
    )


def prepare_out_folder(
    out: Path, kind: str = "", holds_ours: Callable[[Path], bool] | None = None
) -> None:
    """Create the output folder `out` and check it is writable. With `holds_ours`, a non-empty
    folder is accepted only if `holds_ours(out)` says it holds morpho's own `kind` of output."""
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a folder")
    if holds_ours and out.is_dir() and any(out.iterdir()) and not holds_ours(out):
        raise UserError(f"--out {out}: folder is not empty and holds no {kind}; choose another")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".morpho-write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise UserError(f"--out {out}: cannot write there ({e.strerror})") from None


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
        min=1e-9,
        max=MAX_TRIAL_TIME,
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
        min=1e-9, help="Time step [s].  " + default_text(f"{default_of(Numerics, 'dt'):.6g}")
    ),
]
WorkersOpt = Annotated[
    int | None, typer.Option(min=1, help="Worker processes.  " + default_text("all cores"))
]
SchedulerOpt = Annotated[
    str | None,
    typer.Option(help="Evaluate on a Dask cluster, e.g. tcp://HOST:8786 (needs morpho[dask])."),
]
QuietOpt = Annotated[bool, typer.Option("--quiet", "-q", help="No progress display.")]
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


def gap_tolerance(value: float | None, old: float | None) -> float | None:
    """--gap-tolerance, or the deprecated --tolerance (with a warning on stderr)."""
    if old is None:
        return value
    typer.echo("warning: --tolerance is deprecated; use --gap-tolerance", err=True)
    if value is not None and value != old:
        raise UserError("--tolerance and --gap-tolerance disagree; give only --gap-tolerance")
    return old
