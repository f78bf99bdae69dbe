"""Evaluation of genomes: one trial each, serially, over a local process pool, or on a Dask
distributed cluster.

An evaluation is a pure function of (morphology, trial settings, fitness terms, genome), so the
result does not depend on the number of workers, on the cluster, or on the order in which
tasks finish. Genomes are sent in `CHUNKS_PER_WORKER` batches per worker, so that the per-task
overhead (~1 ms for Dask, far less for the local pool) is small next to a trial (tens of ms),
and each batch is simulated in one world of the engine (`trial.run_batch`): a robot in a batch
follows bit for bit its trajectory alone (tests/test_contract.py), so batching changes the
cost, never a fitness. With a cross-check step, the same batch is also integrated on the
reference engine and each evaluation carries its reference fitness (docs/reference.md,
"Cross-check of every individual").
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
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import resource_tracker
from typing import Any

import numpy as np

from .engines import ENGINES, get_engine
from .errors import DependencyMissing, MorphoError, SettingsError
from .fitness import score
from .genome import GenomeLayout
from .morphology import Morphology
from .scene import Scene, build_scene
from .trial import TrialResult, TrialSettings, run_batch

__all__ = [
    "CHUNKS_PER_WORKER",
    "DASK_CONNECT_TIMEOUT",
    "Evaluation",
    "Evaluator",
    "chunked",
    "chunks_per_worker",
    "evaluate_batch",
    "evaluate_genome",
    "stop_signals_blocked",
    "worker_pool",
]

#: Seconds to wait for a Dask scheduler before giving up.
DASK_CONNECT_TIMEOUT = 10.0
#: Chunks (one world and one reference batch each) per worker and generation: more balance
#: uneven trials (early goal, blow-ups) better, fewer are larger batches, which cost less per
#: trial. Measured on paper experiment 3 (`morpho/bench/chunk_size.py`: box2d3 default, every
#: individual cross-checked, idle 2-core machine): 116 CPU ms per trial in batches of 48, 121
#: in 12, 134 in 6; a 2-worker run of 10 generations (about 45 new genomes per bred
#: generation, so batches of about 11 at 2 chunks per worker, 6 at 4) kept its workers busy
#: 55-56 CPU-s at 2 against 59-60 at 4, with the same idle tail (1.5 s); at 1 chunk per worker
#: one run's tail grew to 4.5 s (README, "Speed").
CHUNKS_PER_WORKER = 2


def chunks_per_worker(engine: str) -> int:
    """Batches per worker and generation for `engine`: `CHUNKS_PER_WORKER`, or 1 for a compiled
    engine, whose kernel runs a batch's robots in SIMD lanes and costs less per trial the larger
    the batch (docs/speed.md, "Workers and clusters")."""
    return 1 if ENGINES[engine].compiled else CHUNKS_PER_WORKER


@dataclass(frozen=True)
class Evaluation:
    """Fitness of one genome, its terms, and the trial summary it came from; `reference_fitness`
    is its fitness on the reference engine when the evaluation was cross-checked (else NaN)."""

    fitness: float
    terms: dict[str, float]
    trial: TrialResult | None
    error: str | None = None
    reference_fitness: float = math.nan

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
    """Run one trial of `genome` and score it (`evaluate_batch` of one genome)."""
    return evaluate_batch(morphology, layout, np.asarray([genome], dtype=float), settings, terms)[0]


def evaluate_batch(
    morphology: Morphology,
    layout: GenomeLayout,
    genomes: np.ndarray,
    settings: TrialSettings,
    terms: tuple[str, ...],
    reference: TrialSettings | None = None,
) -> list[Evaluation]:
    """Score `genomes` (shape (B, genes)), simulated as one batch in one world of
    `settings.engine` and, when `reference` is given (the reference engine's trial settings),
    also as one reference batch: each evaluation then carries its `reference_fitness`.

    What the simulation does never raises (a genome that cannot be built, or whose trial the
    engine aborted, scores 0 with its error); what the caller asked for does (a missing engine,
    bad settings). A world that raised is re-run one robot per world, so that one genome's
    engine error never scores the others of its batch."""
    trial_time = settings.time_for(morphology)
    scenes: dict[int, Scene] = {}
    failed: dict[int, Evaluation] = {}
    for b, genome in enumerate(genomes):
        try:
            scenes[b] = build_scene(morphology, layout.decode(genome))
        except MorphoError:
            raise
        except Exception as e:  # noqa: BLE001 - nothing a genome does may stop the GA
            failed[b] = _failure(terms, None, f"{type(e).__name__}: {e}")
    built = list(scenes.values())
    results = _run(built, trial_time, settings) if built else []
    ref_fitness = [math.nan] * len(built)
    if reference is not None and built:
        ref_fitness = [score(r, terms)[0] for r in _run(built, trial_time, reference)]
    out = dict(failed)
    for b, result, f_ref in zip(scenes, results, ref_fitness, strict=True):
        f, values = score(result, terms)
        if not math.isfinite(f):  # defensive: the terms are bounded, so this means a bug
            out[b] = _failure(terms, result, "non-finite fitness")
        else:
            out[b] = Evaluation(f, values, result, reference_fitness=f_ref)
    return [out[b] for b in range(len(genomes))]


def _failure(terms: tuple[str, ...], trial: TrialResult | None, error: str) -> Evaluation:
    return Evaluation(0.0, {t: 0.0 for t in terms}, trial, error)


def _run(scenes: list[Scene], trial_time: float, settings: TrialSettings) -> list[TrialResult]:
    """`run_batch`, re-run one robot per world when a trial of the batch went non-finite or the
    engine raised: an engine error ends every trial of its world, and on Box2D 2.3 a robot whose
    state is infinite corrupts the others of its world (measured with k = 1e39, beyond float32;
    docs/engines.md). Alone, each robot gets the result it has alone."""
    results = run_batch(scenes, trial_time, settings)
    if len(scenes) > 1 and any(r.blowup in _CONTAGIOUS for r in results):
        results = [run_batch([scene], trial_time, settings)[0] for scene in scenes]
    return results


#: Blow-ups after which the other trials of a world are not trusted (see `_run`).
_CONTAGIOUS = ("non_finite", "engine_error")


_Job = tuple[TrialSettings, tuple[str, ...], TrialSettings | None]
_WORKER_STATE: tuple[Morphology, GenomeLayout, _Job] | None = None


def _init_worker(parent: int, morphology_json: str, job: _Job) -> None:
    global _WORKER_STATE
    _ignore_stop_signals()
    _die_with_parent(parent)
    # A blown-up trial's arithmetic warns (overflow, 0/0); the result flags the blow-up.
    warnings.filterwarnings("ignore", category=RuntimeWarning, module=r"morpho(\.|$)")
    _WORKER_STATE = (*_parsed(morphology_json), job)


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


#: The signals a run stops on: Ctrl-C and SIGTERM reach the whole process group (a terminal,
#: `kill -- -PGID`, systemd, Slurm, `timeout --foreground`); the parent decides how to stop
#: (`cli._common.StopRequest`), its workers carry on with their batch.
STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}


def _ignore_stop_signals() -> None:
    """Ignore SIGINT and SIGTERM in a worker. They were blocked from the worker's first
    instruction (it inherits the mask the parent held while starting it, `stop_signals_blocked`);
    ignoring them discards one already pending. An abandoned pool's workers are killed with
    SIGKILL (`Evaluator.close`), a worker whose parent dies by PR_SET_PDEATHSIG."""
    for sig in STOP_SIGNALS:
        signal.signal(sig, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)


def _init_plain_worker(parent: int) -> None:
    """The initializer of `worker_pool`'s workers: SIGINT and SIGTERM ignored, dying with the
    parent."""
    _ignore_stop_signals()
    _die_with_parent(parent)
    warnings.filterwarnings("ignore", category=RuntimeWarning, module=r"morpho(\.|$)")


def worker_pool(workers: int) -> ProcessPoolExecutor:
    """A spawn-context process pool whose workers ignore SIGINT and SIGTERM (the parent decides
    how to stop) and die with this process; submit to it inside `stop_signals_blocked()`, which
    is when its workers start."""
    with stop_signals_blocked():
        return ProcessPoolExecutor(
            workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_init_plain_worker,
            initargs=(os.getpid(),),
        )


def kill_workers(pool: ProcessPoolExecutor) -> None:
    """Kill `pool`'s worker processes (SIGKILL: they ignore SIGINT and SIGTERM), abandoning the
    tasks they run; shut the pool down after."""
    # ProcessPoolExecutor has no public way to stop running tasks.
    for process in list((getattr(pool, "_processes", None) or {}).values()):
        process.kill()


@contextlib.contextmanager
def stop_signals_blocked() -> Iterator[None]:
    """SIGINT and SIGTERM held back in this thread (and in every process it starts: the mask is
    inherited) while the pool starts workers; a signal meanwhile is delivered when the block
    ends.

    multiprocessing's resource tracker is started first: CPython starts it (at a pool's first
    lock) with SIGINT blocked and then *unblocks* SIGINT in the calling thread, whatever the
    mask was, which inside this block would let the workers started after it inherit SIGINT
    unblocked (a Ctrl-C during their start-up would be their traceback)."""
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, set())  # the mask to restore
    resource_tracker.ensure_running()
    signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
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
    morphology, layout, job = _WORKER_STATE
    return evaluate_batch(morphology, layout, genomes, *job)


def _evaluate_chunk_dask(genomes: np.ndarray, job: tuple[str, _Job]) -> list[Evaluation]:
    morphology_json, trial_job = job
    morphology, layout = _parsed(morphology_json)
    return evaluate_batch(morphology, layout, genomes, *trial_job)


def chunked(
    items: np.ndarray, workers: int, per_worker: int = CHUNKS_PER_WORKER
) -> list[np.ndarray]:
    """`items` (at least one) split in order into `per_worker` batches per worker, or one per
    item when there are fewer."""
    return np.array_split(items, min(len(items), per_worker * workers))


def default_workers() -> int:
    """Number of usable cores."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


class Evaluator:
    """Evaluates batches of genomes with `workers` local processes (1 = in this process), or on
    the Dask cluster at `scheduler` (e.g. "tcp://10.0.0.5:8786"; needs the `dask` extra), giving
    up on reaching it after `connect_timeout` seconds. With `reference` (the reference engine's
    trial settings), every genome is also scored on the reference, in the same batches.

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
        reference: TrialSettings | None = None,
    ):
        if workers < 1:
            raise SettingsError(f"workers: must be >= 1, got {workers}")
        get_engine(settings.engine)  # a missing engine fails here, not in every trial
        self.morphology = morphology
        self.layout = GenomeLayout.of(morphology)
        self.settings = settings
        self.terms = terms
        self.reference = reference
        self._trial_job: _Job = (settings, terms, reference)
        self.workers = workers
        self.chunks_per_worker = chunks_per_worker(settings.engine)
        self.connect_timeout = connect_timeout
        self._pool: ProcessPoolExecutor | None = None
        self._client: Any = None  # a distributed.Client when evaluating on a cluster
        if scheduler is not None:
            self._connect(scheduler)
        elif workers > 1:
            with stop_signals_blocked():
                self._pool = ProcessPoolExecutor(
                    max_workers=workers,
                    mp_context=multiprocessing.get_context("spawn"),
                    initializer=_init_worker,
                    initargs=(os.getpid(), morphology.model_dump_json(), self._trial_job),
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
        job = (self.morphology.model_dump_json(), self._trial_job)
        self._job = self._client.scatter(job, broadcast=True, hash=False)

    def _call_dask(self, genomes: np.ndarray) -> list[Evaluation]:
        workers = max(1, sum(self._client.nthreads().values()))
        batches = chunked(genomes, workers, self.chunks_per_worker)
        parts = self._on_cluster(_evaluate_chunk_dask, batches, job=self._job)
        return [e for part in parts for e in part]

    def __call__(self, genomes: np.ndarray) -> list[Evaluation]:
        genomes = np.asarray(genomes, dtype=float)
        if len(genomes) == 0:
            return []
        if self._client is not None:
            return self._call_dask(genomes)
        if self._pool is None:
            return evaluate_batch(self.morphology, self.layout, genomes, *self._trial_job)
        parts = self._on_pool(
            _evaluate_chunk, chunked(genomes, self.workers, self.chunks_per_worker)
        )
        return [e for part in parts for e in part]

    def map(self, task: Callable[[Any], Any], items: Sequence[Any]) -> list[Any]:
        """[task(x) for x in items], in order, on the workers or the cluster when there are
        any (a `crosscheck.Mapper`): the champions' cross-checks and chaos tests run there
        instead of keeping the workers idle while this process runs them one by one. `task`
        must pickle (a module-level function, or a functools.partial of one); one item runs
        here."""
        items = list(items)
        if len(items) < 2 or (self._pool is None and self._client is None):
            return [task(x) for x in items]
        if self._client is not None:
            return self._on_cluster(task, items)
        return self._on_pool(task, items)

    def _on_pool(self, task: Callable[[Any], Any], items: Sequence[Any]) -> list[Any]:
        assert self._pool is not None
        with stop_signals_blocked():  # workers are started (lazily) while the tasks are submitted
            results = self._pool.map(task, items)
        return list(results)  # waited for with SIGINT deliverable

    def _on_cluster(self, task: Callable[..., Any], items: Sequence[Any], **kw: Any) -> list[Any]:
        """task(x, **kw) on the cluster (`kw` may hold scattered futures)."""
        # retries: a task whose worker died is run again elsewhere (same input, same result).
        futures = self._client.map(task, items, retries=3, pure=False, **kw)
        return list(self._client.gather(futures))

    def close(self, abandon: bool = False) -> None:
        """Shut the pool or client down; with `abandon`, the workers are killed first instead
        of finishing their tasks (Ctrl-C twice: stop at once)."""
        if self._pool is not None:
            if abandon:
                kill_workers(self._pool)
            self._pool.shutdown(cancel_futures=True)
            self._pool = None
        if self._client is not None:
            self._client.close()
            self._client = None

    def __enter__(self) -> Evaluator:
        return self

    def __exit__(self, kind: type[BaseException] | None, *exc: object) -> None:
        self.close(abandon=kind is not None and not issubclass(kind, Exception))
