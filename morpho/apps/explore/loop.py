"""The MAP-Elites loop (`explore`): iteration after iteration, a fresh ribs archive and
scheduler from the last elites, their trials on an `evaluate.Evaluator`, and the elites'
cross-check on the reference every `crosscheck_every` iterations (see the package's docstring)."""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from ...behaviour import classify, describe
from ...crosscheck import ChampionCheck, Mapper, crosscheck_many
from ...errors import SettingsError
from ...evaluate import Evaluation, Evaluator, chunked
from ...evolution import champion_check, genome_key
from ...genome import GenomeLayout, Parameters
from ...morphology import Morphology
from .settings import ExploreSettings, require_ribs
from .state import ExploreResult, ExploreState, IterationRecord, genes

__all__ = ["explore"]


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


def _elites(
    archive: Any,
    info: dict[str, dict[str, Any]],
    history: tuple,
    checks: dict[str, ChampionCheck],
) -> ExploreState:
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
            evaluations = evaluator(genes(layout, x))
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
    params = [layout.decode(genes(layout, state.solutions[i])) for i in todo]
    parts = chunked(np.arange(len(params)), settings.workers)
    task = functools.partial(_crosscheck_part, morphology, settings)
    done = mapper(task, [[params[j] for j in part] for part in parts])
    checks = [check for part in done for check in part]
    keys = state.keys()
    new = {keys[i]: c for i, c in zip(todo, checks, strict=True)}
    return replace(state, checks={**state.checks, **new})


def _crosscheck_part(
    morphology: Morphology, settings: ExploreSettings, params: list[Parameters]
) -> list[ChampionCheck]:
    """The `champion_check` records of some elites, their reference trials as one batch."""
    checks = crosscheck_many(
        morphology,
        params,
        replace(settings.trial, record=True),
        crosscheck_step=settings.crosscheck_step,
        tolerance=settings.gap_tolerance,
    )
    return [champion_check(c) for c in checks]
