"""Run folders: the one owner of what morpho writes into a folder of runs (docs/runs.md).

A run folder is of one kind (`KINDS`: evolve, explore, reproduce) and holds the marker
`.morpho-run`, a JSON object `{"morpho": "run", "kind": KIND, "fingerprint": HEX}` written
before anything else of the run (markers written before kinds existed have no "kind": their
kind is read from the checkpoint's format). `RUN_FILES` lists what each kind writes: what
`--force` replaces. A `RunFolder` is a folder claimed by this process: it exists, holds the
marker and is locked (flock) until the command ends, so that a second writer is refused.

Lifecycle: `RunFolder.claim` (a fresh run; `force` replaces a finished one) or
`RunFolder.reopen` (`--resume`), then `held` around the checks that read the folder, then
`running` around the run, calling `checkpoint_saved` after each checkpoint: until the first is
saved any failure removes what this process made, so no stub folder is left; a folder holding
only a marker (a run killed before its first checkpoint) is taken again by a fresh claim.
`StopRequest` is the signal handler around a run (the first signal stops it after the
generation, a second abandons it) and `stop_message` what a command says when a signal ends it
(`nothing_to_do` when a resumed run is complete; `resumed_text`, `evaluated_on` and
`duration_text` the parts evolve's and explore's start lines share);
`sigterm_interrupts` makes SIGTERM unwind like Ctrl-C for the commands that write many runs into
one folder (reproduce, study); `check_resume_options` refuses the options that do not go with
`--resume`; `default_folder` (of a robot's `slug`) is where a run goes without --out.
`check_kind` is what a command that reads a run folder (render, watch, compare) calls first: a
folder of another kind is one line saying what it is and what to run instead. `check_output` is
the rule for a single output file and `check_out_file` for its suffix and folder;
`prepare_out_folder` the rule for a folder of outputs that is not a run folder (reproduce,
study, compare, bench).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import sys
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

from ._files import atomic_write, lock_folder, read_json, remove_stale_temps
from .errors import MorphoError, OptionError, UnreadableFile

__all__ = [
    "CHAMPION_FILES",
    "ELITES_FOLDER",
    "KINDS",
    "RUN_FILES",
    "RUN_MARKER",
    "Marker",
    "RunFolder",
    "RunFolderError",
    "StopRequest",
    "Terminated",
    "check_kind",
    "check_out_file",
    "check_output",
    "run_header",
    "check_resume_options",
    "duration_text",
    "evaluated_on",
    "nothing_to_do",
    "resumed_text",
    "checkpoint_fingerprint",
    "default_folder",
    "folder_kind",
    "prepare_out_folder",
    "read_marker",
    "sigterm_interrupts",
    "slug",
    "stop_message",
]

#: The kinds of run folder, and the command that writes each.
KINDS = {"evolve": "morpho evolve", "explore": "morpho explore", "reproduce": "morpho reproduce"}
#: The marker of a run folder.
RUN_MARKER = ".morpho-run"
#: The champion files `render.render_run` writes into an evolve folder, by format.
CHAMPION_FILES = {
    "gif": "champion.gif",
    "mp4": "champion.mp4",
    "html": "champion.html",
    "strip": "champion_strip.png",
    "gait": "champion_gait.png",
}
#: What each kind of command writes into its run folder (and `--force` replaces), the marker
#: aside. explore also writes the folder `elites/` of players (`ELITES_FOLDER`).
RUN_FILES: dict[str, tuple[str, ...]] = {
    "evolve": (
        "checkpoint.json",
        "history.csv",
        "best.json",
        "fitness.png",
        "run.json",
        *CHAMPION_FILES.values(),
    ),
    "explore": (
        "checkpoint.json",
        "archive.csv",
        "archive.png",
        "progress.csv",
        "progress.png",
        "archive.html",
        "run.json",
    ),
    "reproduce": ("report.md", "summary.json", "behaviours.png"),
}
ELITES_FOLDER = "elites"
_ELITE_PLAYER = re.compile(r"^cell_\d+_\d+\.html$")
#: Checkpoint format tags by kind (for folders whose marker predates kinds).
_CHECKPOINT_FORMATS = {
    "morpho-checkpoint-1": "evolve",
    "morpho-checkpoint-2": "evolve",
    "morpho-explore-checkpoint-1": "explore",
}


class RunFolderError(MorphoError):
    """A run folder that cannot be used as asked (one line, exit status 2)."""


@dataclass(frozen=True)
class Marker:
    """What a folder's marker says. `problem` is "" for a readable morpho marker, else why it
    is not one (a FIFO, a device, not JSON, not a marker); `kind` is None when the marker does
    not say (written before kinds existed) or there is no marker."""

    exists: bool
    kind: str | None = None
    fingerprint: str | None = None
    problem: str = ""


def read_marker(folder: Path) -> Marker:
    """The marker of `folder`, read through the bounded reader (a FIFO or a device is never
    read or waited on)."""
    path = Path(folder) / RUN_MARKER
    if not os.path.lexists(path):
        return Marker(exists=False)
    try:
        data = read_json(path, limit=64 * 1024, max_depth=4)
    except UnreadableFile as e:
        return Marker(exists=True, problem=e.reason)
    if not (isinstance(data, dict) and data.get("morpho") == "run"):
        return Marker(exists=True, problem='not a morpho marker (no "morpho": "run")')
    kind, fingerprint = data.get("kind"), data.get("fingerprint")
    if kind is not None and (not isinstance(kind, str) or kind not in KINDS):
        return Marker(exists=True, problem=f"unknown kind {kind!r}")
    if not isinstance(fingerprint, str):
        return Marker(exists=True, problem="no fingerprint")
    return Marker(exists=True, kind=kind, fingerprint=fingerprint)


def _checkpoint_kind(folder: Path) -> str | None:
    """The kind of the checkpoint in `folder` by its format tag (None: none or unreadable)."""
    try:
        data = read_json(Path(folder) / "checkpoint.json")
    except UnreadableFile:
        return None
    return _CHECKPOINT_FORMATS.get(str(data.get("format"))) if isinstance(data, dict) else None


def folder_kind(folder: Path) -> str | None:
    """The kind of run folder `folder` is: its marker's, else its checkpoint's (a marker or a
    folder written before kinds), else what its files say (a reproduction's summary or runs,
    explore's archive, evolve's history); None when it is none of them."""
    folder = Path(folder)
    marker = read_marker(folder)
    if marker.kind is not None:
        return marker.kind
    kind = _checkpoint_kind(folder)
    if kind is not None:
        return kind
    if (folder / "summary.json").is_file() or any(folder.glob("*/exp*/seed*/result.json")):
        return "reproduce"
    if (folder / "archive.csv").is_file() or (folder / "progress.csv").is_file():
        return "explore"
    if (folder / "history.csv").is_file() or (folder / "best.json").is_file():
        return "evolve"
    if marker.exists and not marker.problem:
        return "evolve"  # a marker written before kinds, and nothing else yet
    return None


#: What to do with a folder of each kind, for `check_kind`'s message.
_INSTEAD = {
    "evolve": "open {path}/best.json, or morpho render {path}",
    "explore": "open {path}/archive.html (its elites play there)",
    "reproduce": "open {path}/report.md, or give one of its runs ({path}/ENGINE/expN/seedS)",
}


def check_kind(folder: Path, kind: str, command: str) -> None:
    """Refuse (RunFolderError, one line) run folder `folder` if it is a run folder of another
    kind than `kind`, for `command` (e.g. "morpho render"): what it is and what to run."""
    found = folder_kind(folder)
    if found is None or found == kind:
        return
    instead = _INSTEAD[found].format(path=folder)
    raise RunFolderError(
        f"{folder}: is {_a(found)} folder ({KINDS[found]}), not {_a(kind)} run folder: "
        f"{command} cannot use it; {instead}"
    )


def _a(kind: str) -> str:
    """'an evolve', 'an explore', 'a reproduce'."""
    return f"{'an' if kind[0] in 'aeiou' else 'a'} {kind}"


def check_output(path: Path, force: bool, option: str = "--out") -> None:
    """The rule for an output file: an existing file, or any file inside a morpho run folder
    it is not the command's own output of, is replaced only with `force` (RunFolderError,
    one line naming the path, otherwise)."""
    path = Path(path)
    if force:
        return
    if path.exists():
        raise RunFolderError(f"{option} {path}: exists; add --force to replace it")
    parent = path.parent
    if read_marker(parent).exists or folder_kind(parent) is not None:
        raise RunFolderError(
            f"{option} {path}: is inside the run folder {parent}/; add --force to write there"
        )


#: Signals recorded while `interrupts_deferred` holds them back (None: it does not).
_held: list[int] | None = None


@contextlib.contextmanager
def interrupts_deferred() -> Iterator[None]:
    """Within, morpho's handlers that would raise (Ctrl-C's KeyboardInterrupt, a run's second
    signal, reproduce's and study's SIGTERM) record the signal instead (`deferred`); at the end
    its handler is called for each recorded one, in order, outside the block. For code in
    which Python must not raise asynchronously: a binding's native initialisation calling back
    into Python, where an exception aborts the process. Nested blocks are one."""
    global _held
    if _held is not None:
        yield
        return
    _held = []
    try:
        yield
    finally:
        held, _held = _held, None
        for signum in held:  # each one, in order (raised again, two would arrive as one)
            handler = signal.getsignal(signum)
            if callable(handler):
                handler(signum, None)
            elif handler == signal.SIG_DFL:
                signal.raise_signal(signum)


def deferred(signum: int) -> bool:
    """Record `signum` if `interrupts_deferred` holds signals back (the handler then returns at
    once); False otherwise."""
    if _held is None:
        return False
    _held.append(signum)
    return True


class StopRequest:
    """SIGINT/SIGTERM handler, in place from before the run until its last file is written:
    the first signal asks the run to stop after the current generation (or, once the final
    files are being written, to exit when they are), with a line on stderr; a second one
    abandons at once (KeyboardInterrupt). Called, it says whether a stop was asked for (the
    `stop` of `evolution.evolve` and `explore.explore`); `exit_code` is 130 for SIGINT, 143
    for SIGTERM."""

    EXIT: dict[int, int] = {signal.SIGINT: 130, signal.SIGTERM: 143}

    def __init__(self) -> None:
        self.signum: int | None = None
        self.writing = False  # the final files are being written
        self._previous: dict[int, Any] = {}

    def __call__(self) -> bool:
        return self.signum is not None

    def _handle(self, signum: int, frame: object) -> None:
        if deferred(signum):
            return
        if self.signum is not None:  # abandon; later signals, until __exit__, are ignored
            for sig in self.EXIT:
                signal.signal(sig, signal.SIG_IGN)
            raise KeyboardInterrupt
        self.signum = signum
        what = "the run's files are written" if self.writing else "this generation"
        line = f"\nstopping after {what} (signal again to abandon at once)"
        print(line, file=sys.stderr, flush=True)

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


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C's KeyboardInterrupt by `sigterm_interrupts` (exit 143)."""


@contextlib.contextmanager
def sigterm_interrupts() -> Iterator[None]:
    """SIGTERM raises `Terminated` here, as Ctrl-C raises KeyboardInterrupt, for the commands
    that stop by unwinding (reproduce, study: the runs finished so far are kept, the one in
    flight is abandoned); evolve and explore stop after a generation instead (`StopRequest`)."""

    def terminate(signum: int, frame: Any) -> None:
        if not deferred(signum):
            raise Terminated

    previous = signal.signal(signal.SIGTERM, terminate)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def check_resume_options(
    morphology: str | None, experiment: int | None, out: Path | None, resume: Path, force: bool
) -> None:
    """The options that do not go with --resume (evolve's and explore's), refused before the
    folder is touched (OptionError, one line)."""
    if out is not None and out != resume:
        raise OptionError("--out and --resume name different folders; give only --resume")
    if experiment is not None and morphology is None:
        raise OptionError("--experiment on --resume needs the MORPHOLOGY too (to check it)")
    if force:
        raise OptionError("--force starts a run over; it does not go with --resume")


def slug(name: str, limit: int = 64) -> str:
    """A folder name from a morphology name: letters, digits, `-` and `_` only (every other run
    of characters one `-`), at most `limit` characters, "robot" when nothing is left."""
    text = re.sub(r"-{2,}", "-", re.sub(r"[^A-Za-z0-9_-]+", "-", name)).strip("-")
    text = text[:limit].strip("-")
    return text or "robot"


def run_header(command: list[str], source: str, experiment: int | None) -> dict[str, Any]:
    """run.json's header: how the run was started (`command` as typed), from which morphology
    file (`source`), for which paper experiment, and when (local time, to the second)."""
    return {
        "command": command,
        "morphology_source": source,
        "experiment": experiment,
        "started": datetime.now().isoformat(timespec="seconds"),
    }


def default_folder(name: str, suffix: str = "") -> Path:
    """The default run folder of a run of the robot `name`: runs/NAME{suffix}-YYYYmmdd-HHMMSS
    (NAME its `slug`; `suffix` e.g. "-explore")."""
    return Path("runs") / f"{slug(name)}{suffix}-{datetime.now():%Y%m%d-%H%M%S}"


def prepare_out_folder(
    out: Path, kind: str = "", holds_ours: Callable[[Path], bool] | None = None
) -> None:
    """Create the output folder `out` and check it is writable. With `holds_ours`, a non-empty
    folder is accepted only if `holds_ours(out)` says it holds morpho's own `kind` of output."""
    try:
        if out.exists() and not out.is_dir():
            raise RunFolderError(f"--out {out}: exists and is not a folder")
        if holds_ours and out.is_dir() and any(out.iterdir()) and not holds_ours(out):
            raise RunFolderError(
                f"--out {out}: folder is not empty and holds no {kind}; choose another"
            )
        out.mkdir(parents=True, exist_ok=True)
        # The probe is created with O_EXCL | O_NOFOLLOW: a planted symlink is never followed.
        fd, probe = tempfile.mkstemp(dir=out, prefix=".morpho-write-test.", suffix=".tmp")
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise RunFolderError(f"--out {out}: cannot write there ({e.strerror})") from None


def check_out_file(out: Path, suffixes: tuple[str, ...]) -> None:
    """Refuse an output file with another suffix, a folder, or one in a missing folder."""
    if out.suffix.lower() not in suffixes:
        raise RunFolderError(f"--out {out}: expected a file ending in {' or '.join(suffixes)}")
    if out.is_dir():
        raise RunFolderError(f"--out {out}: is a folder")
    if not out.parent.is_dir():
        raise RunFolderError(f"--out {out}: folder {out.parent} does not exist")


def stop_message(kind: str, out: Path, saved: bool, writing: bool) -> str:
    """What a command says when a second signal abandons it (`saved`: a checkpoint is in
    `out`; `writing`: the final files were being written)."""
    unit = "generation" if kind == "evolve" else "iteration"
    if not saved:
        return f"abandoned before the first {unit} was saved"
    resume = f"{KINDS[kind]} --resume {out}"
    if writing:
        return (
            f"abandoned writing the run's files; the checkpoint in {out}/ is valid: {resume} "
            "writes them"
        )
    return f"abandoned the current {unit}; the checkpoint in {out}/ is valid. Resume with: {resume}"


def duration_text(seconds: float) -> str:
    """'40 s', '8 min', '2.5 h'."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def evaluated_on(scheduler: str | None, workers: int) -> str:
    """Where a run evaluates, for its start line: "on tcp://HEAD:8786", "1 worker", "2 workers"."""
    if scheduler:
        return f"on {scheduler}"
    return f"{workers} worker{'' if workers == 1 else 's'}"


def resumed_text(done: int, total: int, unit: str, files: str) -> str:
    """The start line's part for a resumed run of `total` `unit`s ("generation") with `done`
    of them done, counted from 0; `files` names what a finished one still writes."""
    if done < total:
        return f", {unit}s 0 to {done - 1} done, continuing from {unit} {done}"
    return f", all {done} done (writing {files})"


def nothing_to_do(out: Path, what: str, done: int, unit: str) -> str:
    """What a command says of a resumed `what` ("run") of `done` `unit`s ("generation") that is
    already complete."""
    return (
        f"nothing to do: {out} holds a complete {what} of {done} {unit}s (0 to {done - 1}) "
        f"and its files; give --{unit}s {done + 1} or more to extend it"
    )


@dataclass
class RunFolder:
    """A run folder of `kind` claimed by this process: it exists, holds morpho's marker and is
    locked (flock, until `running` ends or the process does) so that a second writer is
    refused.

    `created`: the folders this process made, the run folder last (`abandon` removes them
    again while no checkpoint was saved); `saved`: a checkpoint of the run is in the folder
    (a resumed one, or `checkpoint_saved` was called).
    """

    path: Path
    kind: str
    created: list[Path]
    lock: int = field(repr=False)
    saved: bool = False

    @classmethod
    def claim(cls, out: Path, kind: str, fingerprint: str, force: bool = False) -> RunFolder:
        """The folder for a new run of `kind` of the robot and settings `fingerprint`
        identifies. An existing folder is accepted if empty or if it holds only a marker (a
        run killed before its first checkpoint); with `force`, a run folder of the same kind
        or an evolve or explore folder (what morpho wrote there is replaced). RunFolderError
        (one line) otherwise."""
        try:
            if out.exists() and not out.is_dir():
                raise RunFolderError(f"--out {out}: exists and is not a folder")
            created = _make_folders(out)
        except OSError as e:
            raise RunFolderError(f"--out {out}: cannot write there ({e.strerror})") from None
        folder = cls(out, kind, created, _lock(out))
        try:
            remove_stale_temps(out)
            if not created and not _only_a_marker(out):
                if not force:
                    raise RunFolderError(f"--out {out}: {_refusal(out, kind, fingerprint)}")
                folder._clear()
            (out / RUN_MARKER).unlink(missing_ok=True)
            folder.mark(fingerprint)
        except (OSError, RunFolderError) as e:
            folder.abandon()  # a disk full at the start: no empty folder left behind
            folder.release()
            if isinstance(e, RunFolderError):
                raise
            raise RunFolderError(f"--out {out}: cannot write there ({e.strerror})") from None
        return folder

    @classmethod
    def reopen(cls, out: Path, kind: str) -> RunFolder:
        """A run folder of `kind` to resume: locked, and cleaned of what a killed writer left.
        Read its checkpoint after this (under the lock), inside `held`."""
        if not out.is_dir():
            raise RunFolderError(f"--resume {out}: no such folder")
        found = folder_kind(out)
        if found is not None and found != kind:
            what = "to continue it" if found != "reproduce" else "with the same --out"
            raise RunFolderError(
                f"--resume {out}: is {_a(found)} folder, not {_a(kind)} run; run {KINDS[found]} "
                f"{'--resume ' if found != 'reproduce' else '--out '}{out} {what}"
            )
        folder = cls(out, kind, [], _lock(out), saved=True)
        try:
            remove_stale_temps(out)
            marker = read_marker(out)
            if marker.problem:
                raise RunFolderError(
                    f"--resume {out}: its marker {RUN_MARKER} is {marker.problem}, not morpho's"
                )
            if _only_a_marker(out) and marker.exists:
                raise RunFolderError(
                    f"--resume {out}: the run was stopped before its first checkpoint, so "
                    f"there is nothing to resume; start it again with the same command "
                    f"without --resume (it takes this folder again)"
                )
        except OSError as e:
            folder.release()
            raise RunFolderError(f"--resume {out}: cannot write there ({e.strerror})") from None
        except RunFolderError:
            folder.release()
            raise
        return folder

    def _clear(self) -> None:
        """Remove what morpho wrote here (--force): every kind's files and explore's elite
        players; a reproduction is never replaced this way."""
        if folder_kind(self.path) == "reproduce" and self.kind != "reproduce":
            raise RunFolderError(
                f"--out {self.path}: holds a reproduction (morpho reproduce); --force does not "
                f"replace one: choose another --out"
            )
        for names in RUN_FILES.values():
            for name in names:
                if not (self.path / name).is_dir():
                    (self.path / name).unlink(missing_ok=True)
        elites = self.path / ELITES_FOLDER
        if elites.is_dir() and not elites.is_symlink():
            for entry in elites.iterdir():
                if _ELITE_PLAYER.match(entry.name) and not entry.is_dir():
                    entry.unlink()
            with contextlib.suppress(OSError):
                elites.rmdir()  # left when something else is in it

    @contextlib.contextmanager
    def held(self) -> Iterator[None]:
        """Around what follows `claim` or `reopen` before `running`: an exception there
        releases the lock (an in-process caller may run another command on the folder)."""
        try:
            yield
        except BaseException:
            self.release()
            raise

    def release(self) -> None:
        """Give up the folder's lock (once; a second call does nothing)."""
        if self.lock >= 0:
            os.close(self.lock)
            self.lock = -1

    def mark(self, fingerprint: str, resumed: str | None = None) -> None:
        """Write the marker of a run of `fingerprint` (refused if it marks another run). A
        resumed run passes its checkpoint's stored fingerprint as `resumed`: a marker (or a
        pre-marker folder's checkpoint) naming it is the same run, whose settings this morpho
        stores with more fields (so its fingerprint changes), and is re-marked."""
        marker = read_marker(self.path)
        if marker.problem:
            raise RunFolderError(f"{self.path / RUN_MARKER}: {marker.problem}; not morpho's marker")
        theirs = marker.fingerprint if marker.exists else checkpoint_fingerprint(self.path)
        if theirs not in (None, fingerprint, resumed):
            raise RunFolderError(
                f"{self.path / RUN_MARKER}: marks a run of another robot or settings"
            )
        if theirs != fingerprint or marker.kind != self.kind:
            record = {"morpho": "run", "kind": self.kind, "fingerprint": fingerprint}
            atomic_write(self.path / RUN_MARKER, json.dumps(record) + "\n")

    def checkpoint_saved(self, info: dict[str, Any]) -> None:
        """Call after each checkpoint is written: the first time, run.json (`info` marked
        `"complete": false`) is written too, so that a run killed before its end can be resumed
        with its information, and from then on the folder is kept whatever happens."""
        if not self.saved:
            record = {**info, "complete": False}
            atomic_write(self.path / "run.json", json.dumps(record, indent=2) + "\n")
            self.saved = True

    @contextlib.contextmanager
    def running(self) -> Iterator[None]:
        """Around a run: while nothing of it is saved (`saved`) any exception removes the folder
        again (no stub folder); an OSError becomes one line, which names the last checkpoint as
        valid once one was saved. The lock is released at the end."""
        try:
            yield
        except OSError as e:
            if not self.saved:
                self.abandon()
            hint = f"; the last checkpoint in {self.path}/ is valid" if self.saved else ""
            where = f"{e.filename}: " if e.filename else ""
            raise RunFolderError(f"{where}{e.strerror or e}{hint}") from None
        except BaseException:
            if not self.saved:
                self.abandon()  # a check that failed at the start, or Ctrl-C
            raise
        finally:
            self.release()  # the command is over (an in-process caller may run another)

    def abandon(self) -> None:
        """Remove the folder again if this process created it and it holds only the marker
        (nothing of the run was saved)."""
        if not self.created:
            return
        try:
            (self.path / RUN_MARKER).unlink(missing_ok=True)
            remove_stale_temps(self.path)
            for made in reversed(self.created):
                made.rmdir()
        except OSError:
            pass  # something else is in it now: leave it


def _only_a_marker(out: Path) -> bool:
    """`out` is empty, or holds nothing but a readable morpho marker (a run killed before its
    first checkpoint; a marker that is a FIFO or garbage does not count)."""
    names = [entry.name for entry in os.scandir(out)]
    if not names:
        return True
    return names == [RUN_MARKER] and not read_marker(out).problem


def _make_folders(out: Path) -> list[Path]:
    """Create folder `out` and its missing parents; the folders made, outermost first. If one
    cannot be made (a name too long, a read-only parent), those made are removed again."""
    missing = [p for p in (out, *out.parents) if not p.exists()][::-1]
    made: list[Path] = []
    try:
        for folder in missing:
            folder.mkdir()
            made.append(folder)
    except OSError:
        for folder in reversed(made):
            folder.rmdir()
        raise
    return made


@contextlib.contextmanager
def locked(out: Path) -> Iterator[None]:
    """Folder `out` locked (flock) for what follows, for the commands that write many runs into
    one folder (reproduce, study); a second command on it meanwhile is refused, one line."""
    fd = _lock(out)
    try:
        yield
    finally:
        os.close(fd)


def _lock(out: Path) -> int:
    try:
        return lock_folder(out)
    except BlockingIOError:
        raise RunFolderError(
            f"{out}: another morpho process is writing to this run folder; wait for it to end"
        ) from None


def checkpoint_fingerprint(out: Path) -> str | None:
    """The fingerprint stored in run folder `out`'s checkpoint (None: no readable one): what a
    resumed run passes to `RunFolder.mark` as `resumed`."""
    try:
        data = read_json(Path(out) / "checkpoint.json")
    except UnreadableFile:
        return None
    value = data.get("fingerprint") if isinstance(data, dict) else None
    return value if isinstance(value, str) else None


def _refusal(out: Path, kind: str, fingerprint: str) -> str:
    """Why a fresh run of `kind` does not take the non-empty folder `out` (without --force)."""
    marker = read_marker(out)
    if marker.problem:
        return (
            f"its marker {RUN_MARKER} is {marker.problem}, not morpho's; choose another --out "
            f"(or --force)"
        )
    found = folder_kind(out)
    if found is not None and found != kind:
        force = "" if found == "reproduce" else " (or --force to replace it)"
        return f"holds {_a(found)} folder ({KINDS[found]}); choose another --out{force}"
    theirs = marker.fingerprint if marker.exists else checkpoint_fingerprint(out)
    if found == kind and theirs == fingerprint:
        return (
            f"holds a morpho run of this robot and settings; continue it with "
            f"--resume {out}, or start it over with --force"
        )
    if found == kind:
        return "holds a morpho run of another robot or settings; choose another --out (or --force)"
    return "folder is not empty and is not a morpho run folder; choose another --out (or --force)"
