"""The life cycle that `morpho evolve`'s and `morpho explore`'s runs share in their run folders.

`begin` is the run a command asks for: a fresh one (`start`: every check that can refuse it,
then the folder claimed) or one reopened from its checkpoint (`resume`: the folder locked, the
checkpoint read under the lock, every option given checked against it, the run's count of
generations or iterations extended, never shortened). What differs between the two commands is
declared once per command in a `RunKind` (`evolve_run.KIND`, `explore_run.KIND`): its settings
from the options, its checks, its checkpoint and the options it was made with. The folder's
own lifecycle (marker, lock, `--force`, no stub left behind) is `runfolder.RunFolder`'s
(docs/runs.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Generic, Protocol, TypeVar

from .. import bundled
from ..checkpoint import fingerprint
from ..errors import OptionError
from ..evaluate import default_workers
from ..experiments import load, source_name
from ..morphology import Morphology
from ..report import read_run_info
from ..runfolder import (
    RunFolder,
    check_resume_options,
    checkpoint_fingerprint,
    default_folder,
    run_header,
)

__all__ = ["FolderRun", "RunKind", "begin", "resume", "start"]


class _Settings(Protocol):
    """What the life cycle reads of a run's settings (`EvolutionSettings`, `ExploreSettings`)."""

    def determining(self) -> dict[str, Any]: ...


S = TypeVar("S", bound=_Settings)
State = TypeVar("State")
Run = TypeVar("Run", bound="FolderRun[Any, Any]")


@dataclass
class FolderRun(Generic[S, State]):
    """A run claimed in its folder and ready to go: `state` None for a fresh run, else the
    checkpoint's; `info` run.json's header (command, morphology_source, experiment, started);
    `finished` a resumed run that already holds its whole count and its files (its folder is
    released: there is nothing to do)."""

    robot: Morphology
    settings: S
    state: State | None
    folder: RunFolder
    info: dict[str, Any]
    finished: bool = False

    @property
    def out(self) -> Path:
        return self.folder.path

    @property
    def experiment(self) -> int | None:
        experiment: int | None = self.info["experiment"]
        return experiment


def _nothing(*_: Any) -> None:
    """A check that has nothing to refuse."""


@dataclass(frozen=True)
class RunKind(Generic[S, State, Run]):
    """What one command's runs are, for the shared life cycle.

    command: the command and its folders' kind ("evolve"); noun: a run in messages ("run",
    "exploration"); count: the settings field, and the option, that a resume may extend
    ("generations"); done: how much of the count a checkpoint's state holds; evolved: what the
    run has done with it, in messages ("evolved", "run"); suffix: of the default folder's name;
    run: the `FolderRun` class made.
    settings_of(experiment, options, count, workers, scheduler): a fresh run's settings;
    check_work(robot, settings, source, field): refuse a run that cannot work, `field` naming
    the genes in `source`; read_checkpoint(out): (state, robot, settings); stored(robot,
    settings): the settings by the name of the option that sets each; check_given(options,
    made): refuse options that do not go together (`made`: the checkpoint's settings on a
    resume, else None); before_writing(): what must work before anything is written.
    """

    command: str
    noun: str
    count: str
    evolved: str
    suffix: str
    run: Callable[..., Run]
    done: Callable[[State], int]
    settings_of: Callable[[int | None, dict[str, Any], int | None, int | None, str | None], S]
    check_work: Callable[[Morphology, S, str, str], None]
    read_checkpoint: Callable[[Path], tuple[State, Morphology, S]]
    stored: Callable[[Morphology, S], dict[str, Any]]
    check_given: Callable[[dict[str, Any], S | None], None] = _nothing
    before_writing: Callable[[], None] = _nothing


def begin(
    kind: RunKind[S, State, Run],
    morphology: str | None,
    experiment: int | None,
    options: dict[str, Any],
    count: int | None,
    workers: int | None,
    scheduler: str | None,
    out: Path | None,
    resume_from: Path | None,
    force: bool,
    command: list[str],
) -> Run:
    """The run of `morpho evolve` or `morpho explore` (`kind`): the one in folder
    `resume_from` reopened (`resume`; the MORPHOLOGY, when given, must be its checkpoint's) or a
    fresh one of `morphology` (a file or bundled name) with `experiment`'s preset, claimed in
    `out` (`start`). `options` by the option's name, None for one not given; `count` the
    generations or iterations given. OptionError for options that do not go together."""
    kind.check_given(options, None)
    if resume_from is not None:
        check_resume_options(morphology, experiment, out, resume_from, force)
        expected = None if morphology is None else (lambda: load(morphology, experiment))
        return resume(
            kind, resume_from, command, expected, options, experiment, count, workers, scheduler
        )
    if morphology is None:
        raise OptionError("give a MORPHOLOGY file (or --resume RUN_FOLDER)")
    robot = load(morphology, experiment)
    settings = kind.settings_of(experiment, options, count, workers, scheduler)
    source, named = str(bundled.resolve(morphology)), source_name(morphology, experiment)
    return start(kind, robot, settings, command, source, experiment, named, out, force)


def start(
    kind: RunKind[S, State, Run],
    robot: Morphology,
    settings: S,
    command: list[str],
    source: str,
    experiment: int | None,
    named: str,
    out: Path | None = None,
    force: bool = False,
) -> Run:
    """A fresh run of `robot` (from file `source`, named in messages as `named`) claimed in
    `out` (default: runs/NAME{suffix}-DATE), after every check (`kind.check_work`, then
    `kind.before_writing`)."""
    kind.check_work(robot, settings, named, "$.genes")
    out = out or default_folder(robot.name, kind.suffix)
    stored = fingerprint(robot.model_dump(mode="json"), settings.determining())
    kind.before_writing()  # after the checks (a refusal never waits for it), before any write
    folder = RunFolder.claim(out, kind.command, stored, force)
    return kind.run(robot, settings, None, folder, run_header(command, source, experiment))


def resume(
    kind: RunKind[S, State, Run],
    out: Path,
    command: list[str],
    expected: Callable[[], Morphology] | None,
    options: dict[str, Any],
    experiment: int | None = None,
    count: int | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
) -> Run:
    """The run in folder `out`, reopened (locked) with its checkpoint read under the lock.
    `expected` loads the morphology the user named (None: none), which must be the
    checkpoint's; every option in `options` (by `kind.stored`'s names, as given) must agree
    with the checkpoint; `experiment` is the one given, kept when run.json does not say;
    `count` may extend the run, never shorten it; `workers` (default: all cores) and
    `scheduler` are this session's. OptionError naming the option otherwise."""
    folder = RunFolder.reopen(out, kind.command)
    with folder.held():  # the checkpoint is read under the lock: no writer is saving it
        state, robot, settings = kind.read_checkpoint(out)
        if expected is not None and expected() != robot:
            raise OptionError(
                f"--resume {out}: the checkpoint is of another morphology or experiment"
            )
        kind.check_given(options, settings)
        _check_agrees(out, kind.stored(robot, settings), options)
        done = kind.done(state)
        settings = replace(  # type: ignore[type-var]  # S is a dataclass
            settings,
            workers=workers or default_workers(),
            scheduler=scheduler,
            **{kind.count: _extended(kind, out, done, count, getattr(settings, kind.count))},
        )
        kind.check_work(robot, settings, f"{out}/checkpoint.json", "$.morphology.genes")
        kind.before_writing()
        folder.mark(
            fingerprint(robot.model_dump(mode="json"), settings.determining()),
            resumed=checkpoint_fingerprint(out),
        )
        previous = read_run_info(out)
        finished = bool(previous.get("complete")) and done >= getattr(settings, kind.count)
        if finished:
            folder.release()
    info = run_header(
        command, previous.get("morphology_source", ""), previous.get("experiment", experiment)
    )
    return kind.run(robot, settings, state, folder, info, finished)


def _check_agrees(out: Path, stored: dict[str, Any], options: dict[str, Any]) -> None:
    """OptionError for the first option given (not None) that is not the stored value."""
    for name, value in options.items():
        if value is not None and value != stored[name]:
            flag = name.replace("_", "-")
            if isinstance(value, bool):  # a flag pair: --periodic / --no-periodic
                made, given = (f"--{'' if v else 'no-'}{flag}" for v in (stored[name], value))
            else:
                made, given = f"--{flag} {_shown(stored[name])}", _shown(value)
            raise OptionError(f"--resume {out}: the run was made with {made}, not {given}")


def _shown(value: Any) -> str:
    """An option's value as typed (a list of names comma-separated: `--descriptors a,b`)."""
    return ",".join(map(str, value)) if isinstance(value, tuple | list) else str(value)


def _extended(
    kind: RunKind[Any, Any, Any], out: Path, done: int, count: int | None, made: int
) -> int:
    """The run's count: `count` given (None: the `made` one), which must not be less than the
    `done` generations or iterations the run holds."""
    if count is None:
        return made
    if count < done:
        raise OptionError(
            f"--resume {out}: --{kind.count} {count} is fewer than the {done} {kind.count} "
            f"the {kind.noun} has {kind.evolved} (0 to {done - 1}); give --{kind.count} "
            f"{done + 1} or more to extend it"
        )
    return count
