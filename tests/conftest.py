"""Shared fixtures. Every test uses real engines and real files; nothing is mocked."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import warnings
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import settings

import morpho
from morpho.engines import ENGINES, available

#: Hypothesis profiles: "dev" (the default) draws new examples each run; "ci" (.ci/run sets
#: HYPOTHESIS_PROFILE=ci) draws the same examples every run and keeps no example database, so
#: that CI never fails by chance. A failure found in dev is a real bug: fix it, then keep the
#: example with @example so that CI runs it too.
settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
settings.register_profile("dev", print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "dev"))


#: Every compiled kernel's first use of one engine (`sys.argv[1]`), in a fresh interpreter
#: (`pytest_sessionstart`): advance and whole trials, on one robot and on four (the serial
#: kernels: one thread by default); on the reference also the parallel kernel (`threads=2`, what
#: tests/test_reference_kernel.py's threads test runs; it compiled there, 45 s on one worker).
_COMPILE_KERNELS = """
import sys
import morpho
from morpho.engines import Numerics, get_engine
from morpho.engines.reference import ReferenceBatch
from morpho.scene import build_scene
from morpho.trial import TrialSettings, run_batch

engine = sys.argv[1]
robot = morpho.load("quadruped")
for scenes in ([build_scene(robot)], [build_scene(robot)] * 4):
    get_engine(engine).build(scenes, Numerics()).advance(1)
    run_batch(scenes, 0.05, TrialSettings(engine=engine))
if engine == "reference":
    ReferenceBatch([build_scene(robot)] * 4, Numerics(), threads=2).advance(1)
"""
#: The compiled engines, one process each (kernels of one engine share their callees).
_COMPILED = ("euler", "reference")


def pytest_sessionstart(session: pytest.Session) -> None:
    """Under pytest-xdist, compile the numba kernels once in the controller before the workers
    start (a fresh clone has no cache): they and every process a test starts load them from
    numba's cache, instead of two workers compiling the same kernels at once. One process per
    engine, at once (the two cores; each engine's kernels have their own cache files)."""
    config = session.config
    if hasattr(config, "workerinput") or not getattr(config.option, "numprocesses", None):
        return  # a worker, or no xdist: the first test to use a kernel compiles it
    compiles = [
        subprocess.Popen([sys.executable, "-c", _COMPILE_KERNELS, engine]) for engine in _COMPILED
    ]
    for engine, process in zip(_COMPILED, compiles, strict=True):
        if process.wait(timeout=1800) != 0:
            raise RuntimeError(f"compiling the {engine} kernels failed (exit {process.returncode})")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The files with more slow tests first, then those with more tests; a file's tests keep
    their order. Under `--dist loadfile` (with `--no-loadscope-reorder`: pyproject's addopts)
    a file runs on one worker and the workers take the files in this order: the long files
    start early and the two workers finish together (xdist's own order, by number of tests,
    started the benchmarks' files after 275 s of 600 and left the other worker idle for the
    last 50)."""

    def path(item: pytest.Item) -> str:
        return item.nodeid.split("::", 1)[0]

    slow, count = Counter[str](), Counter[str]()
    for item in items:
        count[path(item)] += 1
        slow[path(item)] += item.get_closest_marker("slow") is not None
    items.sort(key=lambda item: (-slow[path(item)], -count[path(item)], path(item)))


@pytest.fixture(params=list(ENGINES))
def any_engine(request) -> str:
    """Every registered engine (skipped when its binding is not installed)."""
    if not available(request.param):
        pytest.skip(f"engine {request.param!r} is not installed")
    return request.param


@pytest.fixture(params=[name for name, r in ENGINES.items() if r.role == "evolve"])
def engine(request) -> str:
    """Every registered engine to evolve with (registry role "evolve")."""
    if not available(request.param):
        pytest.skip(f"engine {request.param!r} is not installed")
    return request.param


@pytest.fixture(scope="session")
def quadruped() -> morpho.Morphology:
    return morpho.load("quadruped")


class Morpho:
    """The `morpho` command, run two ways (the `cli` fixture).

    `cli(*args)` runs it in this process through the command's own runner (`morpho.cli.main`,
    what the `morpho` entry point calls: the same one-line errors, exit statuses and
    `warning:` lines), with stdin, stdout and stderr swapped for pipes by typer's `CliRunner`
    and `sys.argv` as typed; the warning filters are a fresh interpreter's plus the one
    `morpho.__main__` adds, so that every invocation shows its warnings as a new process would.
    It returns a `subprocess.CompletedProcess` (status, stdout, stderr) like a real process.

    `cli.process(*args)` and `cli.start(*args)` run `python -m morpho` as a real process, for
    tests where the process itself is the property: signals and exit statuses, start-up and
    imports, the entry point, a hang bounded by a timeout.
    """

    def __call__(
        self,
        *args: object,
        cwd: Path | str | None = None,
        input: str | None = None,
        env: dict[str, str] | None = None,
        check: bool = False,
        timeout: float | None = None,
    ) -> subprocess.CompletedProcess:
        """`morpho ARGS` in this process; `timeout` [s]: a command still running then is a
        hang, and fails the test (SIGALRM interrupts even a blocking open or read)."""
        from typer.testing import CliRunner

        from morpho.cli import main

        argv = ["morpho", *map(str, args)]
        with contextlib.ExitStack() as stack:
            if cwd is not None:
                stack.enter_context(contextlib.chdir(cwd))
            out, err, _ = stack.enter_context(CliRunner().isolation(input=input, env=env))
            stack.enter_context(warnings.catch_warnings())
            _fresh_interpreter_warning_filters()
            if timeout is not None:
                stack.enter_context(_hang_after(timeout, argv))
            saved, sys.argv = sys.argv, argv
            try:
                status = main()
            except SystemExit as e:  # a command that exits itself: as the interpreter would
                status = 0 if e.code is None else e.code if isinstance(e.code, int) else 1
            finally:
                sys.argv = saved
            sys.stdout.flush()
            sys.stderr.flush()
            stdout, stderr = out.getvalue().decode(), err.getvalue().decode("utf-8", "replace")
        proc = subprocess.CompletedProcess(argv, status, stdout, stderr)
        if check:
            assert status == 0, stderr
        return proc

    @staticmethod
    def process(
        *args: object, timeout: float = 300, check: bool = False, **kw
    ) -> subprocess.CompletedProcess:
        """`python -m morpho ARGS` as a real process (`kw`: cwd, env, input ...)."""
        proc = subprocess.run(
            [sys.executable, "-m", "morpho", *map(str, args)],
            capture_output=True,
            text=True,
            timeout=timeout,
            **kw,
        )
        if check:
            assert proc.returncode == 0, proc.stderr
        return proc

    @staticmethod
    def start(*args: object, **kw) -> subprocess.Popen:
        """`python -m morpho ARGS` started as a real process, its output on pipes (`kw`:
        start_new_session, env, stderr ...)."""
        return subprocess.Popen(
            [sys.executable, "-m", "morpho", *map(str, args)],
            stdout=subprocess.PIPE,
            stderr=kw.pop("stderr", subprocess.PIPE),
            text=True,
            **kw,
        )


@contextlib.contextmanager
def _hang_after(seconds: float, argv: list[str]):
    """TimeoutError in this (the main) thread once `seconds` have passed."""

    def hang(signum: int, frame: object) -> None:
        raise TimeoutError(f"{' '.join(argv)} still ran after {seconds} s: a hang")

    previous = signal.signal(signal.SIGALRM, hang)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _fresh_interpreter_warning_filters() -> None:
    """The warning filters of `python -m morpho`: Python's defaults (no -W, no
    PYTHONWARNINGS), then what `morpho.__main__.main` adds."""
    warnings.resetwarnings()
    for category in (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning):
        warnings.simplefilter("ignore", category)
    warnings.filterwarnings("default", category=DeprecationWarning, module="__main__")
    warnings.filterwarnings("ignore", category=RuntimeWarning, module=r"morpho(\.|$)")


@pytest.fixture(scope="session")
def cli() -> Morpho:
    """The `morpho` command: in process (`cli(...)`), or as a real process (`cli.process`,
    `cli.start`)."""
    return Morpho()


@pytest.fixture
def dask_scheduler() -> Iterator[str]:
    """The address of a Dask LocalCluster of two worker processes (a thread each), for one test
    (skipped without distributed). Not shared: an idle cluster is not free (heartbeats, ticks,
    the workers' profilers: measured 0.1 CPU-s per second, 43 CPU-s over a suite when it lived
    from the first test that used it to the end), and three tests use one (about 2 CPU-s and
    1.5 s to start)."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        yield cluster.scheduler_address
