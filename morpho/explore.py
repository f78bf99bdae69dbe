"""A quality-diversity search: MAP-Elites over a morphology's genes with pyribs (docs/explore.md).

The archive is a `ribs.archives.GridArchive` over two behaviour descriptors of
`morpho.behaviour` (`MEASURES`: default mean duty factor x centre-of-mass height ratio); its
objective is the morphology's fitness (its `environment.fitness` terms, as `morpho evolve`
scores them). Each iteration a `ribs.schedulers.Scheduler` asks an `IsoLineEmitter` and a
`GaussianEmitter` for `batch` genomes each, an `evaluate.Evaluator` runs them (serially, on a
process pool or on Dask), and the scheduler tells the archive the fitness and descriptors.
Solutions live in the unit cube: gene = low + x (high - low).

Reproducibility and resume by construction: iteration i builds its archive afresh from the
elites after iteration i - 1 (sorted by cell), and seeds the archive's and the emitters' random
streams with `SeedSequence([seed, i])`, so an iteration is a pure function of (elites, seed, i)
and a resumed run gives exactly the archive of an uninterrupted one, whatever the number of
workers. Genomes with fitness 0 (blow-ups, robots that never moved towards the goal) never
enter the archive (`threshold_min` 0).

Every `crosscheck_every` iterations and at the end the elites not yet checked are re-run on
the reference engine (`crosscheck.crosscheck_many`), as tasks on the workers
(`Evaluator.map`, `evaluate.CHUNKS_PER_WORKER` per worker, each a reference batch). `ExploreState`
is what a checkpoint stores (`to_json` / `read_checkpoint`).
"""

from __future__ import annotations

import functools
import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, BeforeValidator, Field

from ._files import atomic_write, csv_text
from ._settings import NUMPY, NonNegative, Settings, settings
from .behaviour import classify, describe
from .checkpoint import (
    STRICT,
    CheckRecord,
    Count,
    Finite,
    Fitness,
    Key,
    digest,
    fingerprint,
    open_envelope,
    read_data,
)
from .crosscheck import DEFAULT_TOLERANCE, Mapper, crosscheck_many
from .engines import check_engine
from .errors import CheckpointError, DependencyMissing, SettingsError
from .evaluate import DASK_CONNECT_TIMEOUT, Evaluation, Evaluator, chunked
from .evolution import champion_check, genome_key
from .ga import MAX_POPULATION
from .genome import GenomeLayout, Parameters
from .morphology import Morphology
from .trial import TrialSettings

__all__ = [
    "CHECKPOINT",
    "MEASURES",
    "ExploreResult",
    "ExploreSettings",
    "ExploreState",
    "IterationRecord",
    "Measure",
    "explore",
    "read_checkpoint",
    "require_ribs",
    "write_checkpoint",
    "write_tables",
]

#: File name of the checkpoint in an explore folder, and its format tag.
CHECKPOINT = "checkpoint.json"
FORMAT = "morpho-explore-checkpoint-1"
INSTALL = "morpho explore needs pyribs: pip install 'morpho[explore]'"
#: Bounds on an exploration's size (the options' and a checkpoint's): iterations as evolve's
#: generations; a batch of two emitters as evolve's population (`ga.MAX_POPULATION`); cells
#: per axis so that the grid has at most 10^6 cells (archive.html draws every one).
MAX_ITERATIONS = 1_000_000
MAX_BATCH = MAX_POPULATION // 2
MAX_CELLS = 1000


@dataclass(frozen=True)
class Measure:
    """A behaviour descriptor used as an archive axis: `key` of `Descriptors.as_dict`, the
    range [low, high] divided into cells (values outside go to the edge cells), a label."""

    key: str
    low: float
    high: float
    label: str


#: The descriptors an archive axis can be (docs/explore.md says why these ranges).
MEASURES = {
    m.key: m
    for m in (
        Measure("mean_duty_factor", 0.0, 1.0, "mean duty factor of the feet"),
        Measure("com_height_ratio", 0.0, 1.5, "mean COM height / start height"),
        Measure("stride_frequency", 0.0, 1.0, "stride frequency [Hz]"),
        Measure("airborne_fraction", 0.0, 0.2, "airborne fraction"),
        Measure("body_contact_fraction", 0.0, 1.0, "body contact fraction"),
        Measure("pitch_mean", -math.pi, math.pi, "mean pitch [rad]"),
        Measure("phase_lag", -math.pi, math.pi, "front - rear phase lag [rad]"),
    )
}
DEFAULT_MEASURES = ("mean_duty_factor", "com_height_ratio")


def require_ribs() -> Any:
    """The ribs package; DependencyMissing (with the install command) when it is absent."""
    try:
        import ribs.archives
        import ribs.emitters
        import ribs.schedulers
    except ImportError:
        raise DependencyMissing(INSTALL) from None
    return ribs


def _as_tuple(value: Any) -> Any:
    return tuple(value) if isinstance(value, list) else value


@settings
class ExploreSettings(Settings):
    """Everything that determines an archive besides the morphology.

    iterations: scheduler rounds; batch: genomes per emitter per round (two emitters);
    cells: cells per descriptor axis; measures: two keys of `MEASURES`; iso_sigma, line_sigma:
    the iso-line emitter's isotropic and line spreads, sigma: the Gaussian emitter's spread
    (all in the unit cube of the genes); crosscheck_every, gap_tolerance: as in
    `EvolutionSettings`. `workers`, `scheduler` and `scheduler_timeout` choose where trials
    run and do not change the result.
    """

    iterations: Annotated[int, Field(ge=1, le=MAX_ITERATIONS), NUMPY] = 60
    batch: Annotated[int, Field(ge=1, le=MAX_BATCH), NUMPY] = 25
    cells: Annotated[int, Field(ge=1, le=MAX_CELLS), NUMPY] = 20
    measures: Annotated[tuple[str, ...], BeforeValidator(_as_tuple)] = DEFAULT_MEASURES
    iso_sigma: NonNegative = 0.01
    line_sigma: NonNegative = 0.2
    sigma: NonNegative = 0.1
    trial: TrialSettings = field(default_factory=TrialSettings)
    seed: Annotated[int, Field(ge=0), NUMPY] = 0
    crosscheck_every: Annotated[int, Field(ge=0), NUMPY] = 10
    gap_tolerance: NonNegative = DEFAULT_TOLERANCE
    workers: Annotated[int, Field(ge=1), NUMPY] = 1
    scheduler: str | None = None
    scheduler_timeout: NonNegative = DASK_CONNECT_TIMEOUT

    def __post_init__(self) -> None:
        measures = self.measures
        if len(measures) != 2 or len(set(measures)) != 2 or not set(measures) <= set(MEASURES):
            raise SettingsError(
                f"ExploreSettings.measures: expected two different names of {', '.join(MEASURES)}"
                f", got {list(measures)}"
            )

    @property
    def axes(self) -> tuple[Measure, Measure]:
        return MEASURES[self.measures[0]], MEASURES[self.measures[1]]

    @property
    def crosschecking(self) -> bool:
        return self.crosscheck_every > 0 and self.trial.engine != check_engine()

    def determining(self) -> dict[str, Any]:
        """The settings that determine the archive, as a JSON object (what a checkpoint
        stores): everything but iterations, workers and scheduler."""
        out = {k: v for k, v in self.to_json().items() if k not in _NOT_DETERMINING}
        return {**out, "trial": self.trial.to_json()}

    @classmethod
    def from_determining(cls, data: Any, **kw: Any) -> ExploreSettings:
        """Inverse of `determining` (`kw`: the other fields); SettingsError if malformed."""
        if not isinstance(data, dict):
            raise SettingsError("settings: expected an object")
        return cls.from_json({**data, **kw})


_NOT_DETERMINING = {"iterations", "workers", "scheduler", "scheduler_timeout"}


@dataclass(frozen=True)
class IterationRecord:
    """The archive after one iteration. coverage: occupied share of the cells; qd_score: sum of
    the elites' fitness (ribs' QD score, offset 0); best/mean: over the elites; new: elites
    that entered an empty cell this iteration, improved: that replaced one; blowups: of this
    iteration's trials; elapsed: wall time since the run began [s] (not in the CSV)."""

    iteration: int
    evaluations: int
    elites: int
    coverage: float
    qd_score: float
    best: float
    mean: float
    new: int
    improved: int
    blowups: int
    elapsed: float

    def row(self) -> dict[str, float | int]:
        return {k: v for k, v in asdict(self).items() if k != "elapsed"}


@dataclass(frozen=True)
class ExploreState:
    """Where an exploration stands after `len(history)` iterations.

    Elites sorted by cell `index` (row-major over the two axes): `solutions` (n, genes) in the
    unit cube, `fitness` (n,), `measures` (n, 2). `info` maps `genome_key(solution)` to the
    elite's fitness terms, behaviour class and descriptors; `checks` to its cross-check
    (`evolution.champion_check` record), for the elites checked so far.
    """

    history: tuple[IterationRecord, ...]
    index: np.ndarray
    solutions: np.ndarray
    fitness: np.ndarray
    measures: np.ndarray
    info: dict[str, dict[str, Any]]
    checks: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def iterations_done(self) -> int:
        return len(self.history)

    def keys(self) -> list[str]:
        return [genome_key(s) for s in self.solutions]

    def unchecked(self) -> list[int]:
        """Positions of the elites without a cross-check."""
        return [i for i, k in enumerate(self.keys()) if k not in self.checks]

    def to_json(self) -> dict[str, Any]:
        return {
            "history": [asdict(r) for r in self.history],
            "index": self.index.tolist(),
            "solutions": self.solutions.tolist(),
            "fitness": self.fitness.tolist(),
            "measures": self.measures.tolist(),
            "info": self.info,
            "checks": self.checks,
        }

    @classmethod
    def from_json(cls, data: dict[str, Any], genes: int) -> ExploreState:
        """The state of `to_json`'s object (validated by `read_checkpoint`'s `_state`)."""
        return cls(
            history=tuple(IterationRecord(**r) for r in data["history"]),
            index=np.array(data["index"], dtype=np.int64).reshape(-1),
            solutions=np.array(data["solutions"], dtype=float).reshape(-1, genes),
            fitness=np.array(data["fitness"], dtype=float).reshape(-1),
            measures=np.array(data["measures"], dtype=float).reshape(-1, 2),
            info=dict(data["info"]),
            checks=dict(data["checks"]),
        )


@dataclass(frozen=True)
class ExploreResult:
    morphology: Morphology
    layout: GenomeLayout
    settings: ExploreSettings
    state: ExploreState
    wall_time: float
    complete: bool  # False when stopped early; resume to finish

    def genome(self, i: int) -> np.ndarray:
        """Gene vector of elite `i`."""
        return _genes(self.layout, self.state.solutions[i])

    def rows(self) -> list[dict[str, Any]]:
        """archive.csv: one row per elite (cell, descriptors, fitness, terms, class,
        cross-check, genes by name)."""
        s, ax = self.state, self.settings.axes
        rows = []
        for i, key in enumerate(s.keys()):
            cell = np.unravel_index(int(s.index[i]), (self.settings.cells,) * 2)
            info, check = s.info[key], s.checks.get(key)
            row: dict[str, Any] = {"cell_0": int(cell[0]), "cell_1": int(cell[1])}
            row.update({ax[j].key: float(s.measures[i, j]) for j in range(2)})
            row["fitness"] = float(s.fitness[i])
            row.update(info["terms"])
            row["class"] = info["class"]
            row["reference_fitness"] = check["reference_fitness"] if check else math.nan
            row["fitness_gap"] = check["fitness_gap"] if check else math.nan
            row["gap_flagged"] = int("fitness_gap" in check["flags"]) if check else 0
            row.update(zip(self.layout.names, self.genome(i).tolist(), strict=True))
            rows.append(row)
        return rows


def _genes(layout: GenomeLayout, x: np.ndarray) -> np.ndarray:
    return layout.low + np.asarray(x, dtype=float) * (layout.high - layout.low)


def _seeds(seed: int, iteration: int) -> list[int]:
    """Seeds of the archive, the two emitters and the start sample of one iteration."""
    return [int(s) for s in np.random.SeedSequence([seed, iteration]).generate_state(4)]


def _scheduler(settings: ExploreSettings, genes: int, state: ExploreState | None, it: int):
    """The ribs archive (filled with `state`'s elites) and scheduler of iteration `it`."""
    ribs = require_ribs()
    seeds = _seeds(settings.seed, it)
    archive = ribs.archives.GridArchive(
        solution_dim=genes,
        dims=(settings.cells, settings.cells),
        ranges=[(m.low, m.high) for m in settings.axes],
        learning_rate=1.0,
        threshold_min=0.0,
        seed=seeds[0],
    )
    if state is not None and len(state.index):
        archive.add(state.solutions, state.fitness, state.measures)
    bounds = [(0.0, 1.0)] * genes
    start = np.random.default_rng(seeds[3]).random((2, settings.batch, genes))
    emitters = [
        ribs.emitters.IsoLineEmitter(
            archive,
            iso_sigma=settings.iso_sigma,
            line_sigma=settings.line_sigma,
            initial_solutions=start[0],
            bounds=bounds,
            batch_size=settings.batch,
            seed=seeds[1],
        ),
        ribs.emitters.GaussianEmitter(
            archive,
            sigma=settings.sigma,
            initial_solutions=start[1],
            bounds=bounds,
            batch_size=settings.batch,
            seed=seeds[2],
        ),
    ]
    return archive, ribs.schedulers.Scheduler(archive, emitters)


def _describe(
    morphology: Morphology, settings: ExploreSettings, e: Evaluation
) -> tuple[np.ndarray, dict[str, Any]]:
    """Archive measures (2,) and {"terms", "class", "descriptors"} of one evaluation; a trial
    that cannot be described (blown up at once) gets the axes' low ends (its fitness is 0)."""
    low = np.array([m.low for m in settings.axes])
    try:
        if e.trial is None or e.fitness <= 0:
            raise ValueError("nothing to describe")
        d = describe(morphology, e.trial)
    except ValueError:
        return low, {"terms": dict(e.terms), "class": "blowup", "descriptors": {}}
    values = d.as_dict()
    measures = np.array([float(values[k]) for k in settings.measures])
    measures = np.where(np.isfinite(measures), measures, low)
    return measures, {"terms": dict(e.terms), "class": classify(d), "descriptors": values}


def _elites(archive: Any, info: dict[str, dict[str, Any]], history: tuple, checks: dict):
    """The state of a ribs archive: elites sorted by cell, their info and checks."""
    data = archive.data()
    order = np.argsort(data["index"], kind="stable")
    solutions = np.asarray(data["solution"], dtype=float)[order]
    keys = {genome_key(s) for s in solutions}
    return ExploreState(
        history=history,
        index=np.asarray(data["index"], dtype=np.int64)[order],
        solutions=solutions,
        fitness=np.asarray(data["objective"], dtype=float)[order],
        measures=np.asarray(data["measures"], dtype=float)[order],
        info={k: v for k, v in info.items() if k in keys},
        checks={k: v for k, v in checks.items() if k in keys},
    )


def explore(
    morphology: Morphology,
    settings: ExploreSettings | None = None,
    on_iteration: Callable[[IterationRecord, ExploreState], None] | None = None,
    resume: ExploreState | None = None,
    should_stop: Callable[[], bool] | None = None,
    on_stage: Callable[[str], None] | None = None,
) -> ExploreResult:
    """Fill a MAP-Elites archive of `morphology`'s genes (its fitness and trial time).

    on_iteration(record, state): after each iteration (progress, checkpoints); resume: continue
    from a state (`read_checkpoint`); should_stop(): polled after each iteration, True ends the
    run early (`complete=False`); on_stage(text): one line before the elites' cross-check.
    DependencyMissing without pyribs.
    """
    settings = settings or ExploreSettings()
    require_ribs()
    layout = GenomeLayout.of(morphology)
    if layout.size == 0:
        raise SettingsError("genes: the morphology's genes section leaves nothing to evolve")
    terms = tuple(morphology.environment.fitness)
    state = resume
    offset = state.history[-1].elapsed if state else 0.0
    t0 = time.perf_counter()
    recorded = replace(settings.trial, record=True)
    cells = settings.cells**2
    with Evaluator(
        morphology, recorded, terms, settings.workers, settings.scheduler,
        settings.scheduler_timeout,
    ) as evaluator:  # fmt: skip
        while (state.iterations_done if state else 0) < settings.iterations:
            if state is not None and should_stop is not None and should_stop():
                break
            it = state.iterations_done if state else 0
            archive, scheduler = _scheduler(settings, layout.size, state, it)
            x = scheduler.ask()
            evaluations = evaluator(_genes(layout, x))
            described = [_describe(morphology, settings, e) for e in evaluations]
            measures = np.array([m for m, _ in described])
            objective = np.array([e.fitness for e in evaluations], dtype=float)
            before = set(state.index.tolist()) if state else set()
            scheduler.tell(objective, measures)
            info = {**(state.info if state else {})}
            info.update({genome_key(s): d for s, (_, d) in zip(x, described, strict=True)})
            new = _elites(archive, info, (), state.checks if state else {})
            old = dict(zip(state.keys(), state.index.tolist(), strict=True)) if state else {}
            replaced = sum(
                1 for k, i in zip(new.keys(), new.index.tolist(), strict=True)
                if i in before and k not in old
            )  # fmt: skip
            fitness = new.fitness
            record = IterationRecord(
                iteration=it,
                evaluations=(state.history[-1].evaluations if state else 0) + len(x),
                elites=len(fitness),
                coverage=len(fitness) / cells,
                qd_score=float(fitness.sum()),
                best=float(fitness.max()) if len(fitness) else 0.0,
                mean=float(fitness.mean()) if len(fitness) else 0.0,
                new=len(set(new.index.tolist()) - before),
                improved=replaced,
                blowups=sum(1 for e in evaluations if e.error or (e.trial and e.trial.blowup)),
                elapsed=offset + time.perf_counter() - t0,
            )
            state = replace(new, history=(*(state.history if state else ()), record))
            last = it + 1 >= settings.iterations
            due = last or (it + 1) % max(settings.crosscheck_every, 1) == 0
            if settings.crosschecking and (due or (should_stop is not None and should_stop())):
                unchecked = len(state.unchecked())
                if on_stage is not None and unchecked:
                    on_stage(
                        f"iteration {it}: cross-checking {unchecked} new elites on the reference"
                    )
                state = _crosscheck_elites(morphology, layout, settings, state, evaluator.map)
            if on_iteration:
                on_iteration(record, state)
    assert state is not None, "a fresh run evaluates at least one iteration"
    return ExploreResult(
        morphology=morphology,
        layout=layout,
        settings=settings,
        state=state,
        wall_time=offset + time.perf_counter() - t0,
        complete=state.iterations_done >= settings.iterations,
    )


def _crosscheck_elites(
    morphology: Morphology,
    layout: GenomeLayout,
    settings: ExploreSettings,
    state: ExploreState,
    mapper: Mapper,
) -> ExploreState:
    """Cross-check every elite not yet checked: `evaluate.chunked` tasks of `mapper`, each one
    reference batch."""
    todo = state.unchecked()
    if not todo:
        return state
    params = [layout.decode(_genes(layout, state.solutions[i])) for i in todo]
    parts = chunked(np.arange(len(params)), settings.workers)
    task = functools.partial(_crosscheck_part, morphology, settings)
    done = mapper(task, [[params[j] for j in part] for part in parts])
    checks = [check for part in done for check in part]
    keys = state.keys()
    new = {keys[i]: c for i, c in zip(todo, checks, strict=True)}
    return replace(state, checks={**state.checks, **new})


def _crosscheck_part(
    morphology: Morphology, settings: ExploreSettings, params: list[Parameters]
) -> list[dict[str, Any]]:
    """The `champion_check` records of some elites, their reference trials as one batch."""
    checks = crosscheck_many(
        morphology, params, replace(settings.trial, record=True), tolerance=settings.gap_tolerance
    )
    return [champion_check(c) for c in checks]


# Checkpoint and tables --------------------------------------------------------------------------


def to_json(state: ExploreState, morphology: Morphology, settings: ExploreSettings) -> dict:
    """The checkpoint of `state` as a JSON object (fingerprint as `checkpoint.fingerprint`)."""
    stored_morphology = morphology.model_dump(mode="json")
    stored_settings = settings.determining()
    content = {
        "format": FORMAT,
        "fingerprint": fingerprint(stored_morphology, stored_settings),
        "morphology": stored_morphology,
        "settings": stored_settings,
        "iterations": settings.iterations,
        "state": state.to_json(),
    }
    return {**content, "digest": digest(content)}


def write_checkpoint(
    out: Path, state: ExploreState, morphology: Morphology, settings: ExploreSettings
) -> None:
    """Write the exploration's state after an iteration (atomically)."""
    atomic_write(Path(out) / CHECKPOINT, json.dumps(to_json(state, morphology, settings)))


def read_checkpoint(out: Path) -> tuple[ExploreState, Morphology, ExploreSettings]:
    """State, morphology and settings of explore folder `out`; CheckpointError (one line per
    problem, naming the file and the field) when it is missing, corrupt, tampered with, not an
    explore checkpoint or not consistent (the envelope and limits of `checkpoint.open_envelope`,
    evolve's own)."""
    path = Path(out) / CHECKPOINT
    return from_json(read_data(path, "explore "), str(path))


def from_json(data: Any, source: str = "") -> tuple[ExploreState, Morphology, ExploreSettings]:
    """The state, morphology and settings of an explore checkpoint object (see
    `read_checkpoint`)."""
    stored, morphology, settings = open_envelope(
        data,
        source,
        {FORMAT: _ExploreCheckpoint},
        lambda c: ExploreSettings.from_determining(c.settings, iterations=c.iterations),
    )
    try:
        state = _state(data["state"], GenomeLayout.of(morphology).size, settings)
    except ValueError as e:
        raise CheckpointError(f"{source or 'checkpoint'}: {e}") from None
    return state, morphology, settings


def _state(data: dict[str, Any], genes: int, settings: ExploreSettings) -> ExploreState:
    """The state of a validated checkpoint's `state`, checked against the genes and the
    settings; ValueError `$.state.path: message` otherwise."""
    for i, record in enumerate(data["history"]):
        if record["iteration"] != i:
            raise ValueError(f"$.state.history[{i}].iteration: {record['iteration']}, expected {i}")
    if len(data["history"]) > settings.iterations:
        raise ValueError(
            f"$.state.history: {len(data['history'])} iterations, more than the "
            f"{settings.iterations} asked for"
        )
    n = len(data["index"])
    for name, width in (("solutions", genes), ("fitness", None), ("measures", 2)):
        value = data[name]
        if len(value) != n:
            raise ValueError(f"$.state.{name}: {len(value)} elites, expected {n} (the index's)")
        if width is not None and any(len(row) != width for row in value):
            raise ValueError(f"$.state.{name}: rows of {width} values expected")
    index = data["index"]
    if any(b <= a for a, b in zip(index, index[1:], strict=False)):
        raise ValueError("$.state.index: cells not in increasing order")
    if index and index[-1] >= settings.cells**2:
        raise ValueError(
            f"$.state.index: cell {index[-1]} outside the {settings.cells}x{settings.cells} grid"
        )
    state = ExploreState.from_json(data, genes)
    if set(state.keys()) != set(state.info):
        raise ValueError("$.state.info: the elites and their info disagree")
    if not set(state.checks) <= set(state.info):
        raise ValueError("$.state.checks: a cross-check of a genome that is not an elite")
    return state


# The strict model of an explore checkpoint (no coercion: JSON types as `to_json` writes them).
Unit = Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)]


class _Iteration(BaseModel):
    model_config = STRICT
    iteration: Count
    evaluations: Count
    elites: Count
    coverage: Unit
    qd_score: Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
    best: Fitness
    mean: Fitness
    new: Count
    improved: Count
    blowups: Count
    elapsed: Annotated[float, Field(ge=0.0, allow_inf_nan=False)]


class _EliteInfo(BaseModel):
    model_config = STRICT
    terms: dict[str, Fitness]
    class_: Annotated[str, Field(alias="class")]
    descriptors: dict[str, float | int | str | None]


class _State(BaseModel):
    model_config = STRICT
    history: Annotated[list[_Iteration], Field(min_length=1, max_length=MAX_ITERATIONS)]
    index: list[Annotated[int, Field(ge=0, lt=MAX_CELLS**2)]]
    solutions: list[list[Unit]]
    fitness: list[Fitness]
    measures: list[list[Finite]]
    info: dict[Key, _EliteInfo]
    checks: dict[Key, CheckRecord]


class _ExploreCheckpoint(BaseModel):
    model_config = STRICT
    format: Literal["morpho-explore-checkpoint-1"]
    fingerprint: Annotated[str, Field(pattern=r"^[0-9a-f]{64}$")]
    digest: Annotated[str, Field(pattern=r"^[0-9a-f]{64}$")]
    morphology: dict[str, Any]
    settings: dict[str, Any]
    iterations: Annotated[int, Field(ge=1, le=MAX_ITERATIONS)]
    state: _State


def write_tables(result: ExploreResult, out: Path) -> None:
    """archive.csv (one row per elite) and progress.csv (one row per iteration) in `out`."""
    out = Path(out)
    rows = result.rows()
    if rows:
        atomic_write(out / "archive.csv", csv_text(rows))
    else:
        atomic_write(out / "archive.csv", "")
    atomic_write(out / "progress.csv", csv_text([r.row() for r in result.state.history]))
