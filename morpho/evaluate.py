"""Evaluation of genomes: one trial each, serially, over a local process pool, or on a Dask
distributed cluster.

An evaluation is a pure function of (morphology, trial settings, fitness terms, genome), so the
result does not depend on the number of workers, on the cluster, or on the order in which
tasks finish. Genomes are sent in a few batches per worker, so that the per-task overhead
(~1 ms for Dask, far less for the local pool) is small next to a trial (tens of ms).
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import math
import multiprocessing
import os
import signal
import threading
import time
import warnings
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from .engines import get_engine
from .errors import DependencyMissing, MorphoError, SettingsError
from .fitness import score
from .genome import GenomeLayout
from .morphology import Morphology
from .scene import build_scene
from .trial import TrialResult, TrialSettings, run_scene

__all__ = ["DASK_CONNECT_TIMEOUT", "Evaluation", "Evaluator", "evaluate_genome"]

#: Seconds to wait for a Dask scheduler before giving up.
DASK_CONNECT_TIMEOUT = 10.0


@dataclass(frozen=True)
class Evaluation:
    """Fitness of one genome, its terms, and the trial summary it came from."""

    fitness: float
    terms: dict[str, float]
    trial: TrialResult | None
    error: str | None = None

    @property
    def flags(self) -> tuple[str, ...]:
        if self.error:
            return ("error",)
        return self.trial.flags if self.trial else ()


def evaluate_genome(
    morphology: Morphology,
    layout: GenomeLayout,
    genome: np.ndarray,
    settings: TrialSettings,
    terms: tuple[str, ...],
) -> Evaluation:
    """Run one trial of `genome` and score it. What the simulation does never raises (an engine
    failure scores 0); what the caller asked for does (a missing engine, bad settings)."""
    try:
        params = layout.decode(genome)
        trial_time = settings.time_for(morphology)
        result = run_scene(build_scene(morphology, params), trial_time, settings)
        f, values = score(result, terms)
        if not math.isfinite(f):  # defensive: the terms are bounded, so this means a bug
            return Evaluation(0.0, {t: 0.0 for t in terms}, result, "non-finite fitness")
        return Evaluation(f, values, result)
    except MorphoError:
        raise
    except Exception as e:  # noqa: BLE001 - nothing the physics does may stop the GA
        return Evaluation(0.0, {t: 0.0 for t in terms}, None, f"{type(e).__name__}: {e}")


_WORKER_STATE: tuple[Morphology, GenomeLayout, TrialSettings, tuple[str, ...]] | None = None


def _init_worker(
    parent: int, morphology_json: str, settings: TrialSettings, terms: tuple[str, ...]
) -> None:
    global _WORKER_STATE
    # Ctrl-C reaches the whole process group; the parent decides how to stop, workers carry on.
    # SIGINT was blocked from the worker's first instruction (it inherits the mask the parent
    # held while starting it, `_sigint_blocked`); ignoring it discards one already pending.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    _die_with_parent(parent)
    # A blown-up trial's arithmetic warns (overflow, 0/0); the result flags the blow-up.
    warnings.filterwarnings("ignore", category=RuntimeWarning, module=r"morpho(\.|$)")
    _WORKER_STATE = (*_parsed(morphology_json), settings, terms)


#: prctl option: the signal this process gets when its parent dies (Linux).
PR_SET_PDEATHSIG = 1


def _die_with_parent(parent: int) -> None:
    """Make this worker end when process `parent` does, even if it is killed (kill -9): Linux's
    PR_SET_PDEATHSIG, else a thread that watches the parent id."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        armed = libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
    except (OSError, AttributeError):  # not Linux
        armed = False
    if not armed:
        threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(1)


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(1.0)
    os._exit(1)


@contextlib.contextmanager
def _sigint_blocked() -> Iterator[None]:
    """SIGINT held back in this thread (and in every process it starts: the mask is inherited)
    while the pool starts workers; a Ctrl-C meanwhile is delivered when the block ends."""
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


@functools.lru_cache(maxsize=4)
def _parsed(morphology_json: str) -> tuple[Morphology, GenomeLayout]:
    morphology = Morphology.model_validate_json(morphology_json)
    return morphology, GenomeLayout.of(morphology)


def _evaluate_chunk(genomes: np.ndarray) -> list[Evaluation]:
    assert _WORKER_STATE is not None, "the pool's initializer sets the worker state"
    morphology, layout, settings, terms = _WORKER_STATE
    return [evaluate_genome(morphology, layout, g, settings, terms) for g in genomes]


def _evaluate_chunk_dask(genomes: np.ndarray, job: tuple) -> list[Evaluation]:
    morphology_json, settings, terms = job
    morphology, layout = _parsed(morphology_json)
    return [evaluate_genome(morphology, layout, g, settings, terms) for g in genomes]


def default_workers() -> int:
    """Number of usable cores."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


class Evaluator:
    """Evaluates batches of genomes with `workers` local processes (1 = in this process), or on
    the Dask cluster at `scheduler` (e.g. "tcp://10.0.0.5:8786"; needs the `dask` extra), giving
    up on reaching it after `connect_timeout` seconds.

    Use as a context manager so the pool or client is shut down.
    """

    def __init__(
        self,
        morphology: Morphology,
        settings: TrialSettings,
        terms: tuple[str, ...],
        workers: int = 1,
        scheduler: str | None = None,
        connect_timeout: float = DASK_CONNECT_TIMEOUT,
    ):
        if workers < 1:
            raise SettingsError(f"workers: must be >= 1, got {workers}")
        get_engine(settings.engine)  # a missing engine fails here, not in every trial
        self.morphology = morphology
        self.layout = GenomeLayout.of(morphology)
        self.settings = settings
        self.terms = terms
        self.workers = workers
        self.connect_timeout = connect_timeout
        self._pool: ProcessPoolExecutor | None = None
        self._client: Any = None  # a distributed.Client when evaluating on a cluster
        if scheduler is not None:
            self._connect(scheduler)
        elif workers > 1:
            with _sigint_blocked():
                self._pool = ProcessPoolExecutor(
                    max_workers=workers,
                    mp_context=multiprocessing.get_context("spawn"),
                    initializer=_init_worker,
                    initargs=(os.getpid(), morphology.model_dump_json(), settings, terms),
                )

    def _connect(self, scheduler: str) -> None:
        try:
            from distributed import Client
        except ImportError:
            raise DependencyMissing(
                "a Dask scheduler needs Dask: pip install 'morpho[dask]'"
            ) from None
        try:
            self._client = Client(scheduler, timeout=f"{self.connect_timeout}s")
        except (OSError, TimeoutError) as e:
            raise SettingsError(
                f"scheduler: cannot reach the Dask scheduler at {scheduler} ({e})"
            ) from None
        except ValueError as e:  # a malformed address
            raise SettingsError(f"scheduler: not a Dask scheduler address ({e})") from None
        job = (self.morphology.model_dump_json(), self.settings, self.terms)
        self._job = self._client.scatter(job, broadcast=True, hash=False)

    def _call_dask(self, genomes: np.ndarray) -> list[Evaluation]:
        workers = max(1, sum(self._client.nthreads().values()))
        chunks = np.array_split(genomes, min(len(genomes), 4 * workers))
        # retries: a task whose worker died is run again elsewhere (same input, same result).
        futures = self._client.map(
            _evaluate_chunk_dask, chunks, job=self._job, retries=3, pure=False
        )
        return [e for part in self._client.gather(futures) for e in part]

    def __call__(self, genomes: np.ndarray) -> list[Evaluation]:
        genomes = np.asarray(genomes, dtype=float)
        if len(genomes) == 0:
            return []
        if self._client is not None:
            return self._call_dask(genomes)
        if self._pool is None:
            return [
                evaluate_genome(self.morphology, self.layout, g, self.settings, self.terms)
                for g in genomes
            ]
        # A few chunks per worker balances uneven trial lengths (early goal, blow-ups) while
        # keeping the per-task overhead small next to a trial.
        chunks = np.array_split(genomes, min(len(genomes), 4 * self.workers))
        with _sigint_blocked():  # workers are started (lazily) while the tasks are submitted
            parts = self._pool.map(_evaluate_chunk, chunks)
        out: list[Evaluation] = []
        for part in parts:
            out.extend(part)
        return out

    def close(self, abandon: bool = False) -> None:
        """Shut the pool or client down; with `abandon`, the workers are killed first instead
        of finishing their tasks (Ctrl-C twice: stop at once)."""
        if self._pool is not None:
            if abandon:
                # ProcessPoolExecutor has no public way to stop running tasks.
                for process in list(getattr(self._pool, "_processes", {}).values()):
                    process.kill()
            self._pool.shutdown(cancel_futures=True)
            self._pool = None
        if self._client is not None:
            self._client.close()
            self._client = None

    def __enter__(self) -> Evaluator:
        return self

    def __exit__(self, kind: type[BaseException] | None, *exc: object) -> None:
        self.close(abandon=kind is not None and not issubclass(kind, Exception))
