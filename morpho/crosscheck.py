"""Cross-check of one result: the same robot and parameters on two engines, side by side.

The GA's engine (Box2D) and the reference engine run the same trial with the same step and
sampling; the record holds both fitness values and terms, the fitness gap, and the RMS
distance [m] between the two sampled trajectories over the time both simulated. A gap above
the tolerance means the fitness is a property of the engine's numerics rather than of the
model (docs/reference.md).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ._settings import Fitness, Record, record
from .engines import Numerics, ReferenceNumerics, check_engine
from .engines.numerics import KernelNumerics
from .fitness import score
from .genome import Parameters
from .morphology import Morphology
from .scene import build_scene
from .trial import TrialResult, TrialSettings, run_batch, run_scene

__all__ = [
    "CHAOS_SHIFT",
    "CHAOS_TOLERANCE",
    "ChampionCheck",
    "ChaosTest",
    "CROSSCHECK_STEP",
    "DEFAULT_TOLERANCE",
    "Mapper",
    "PERTURBATIONS",
    "CrossCheck",
    "Spread",
    "average_ranks",
    "chaos_test",
    "crosscheck_lines",
    "crosscheck",
    "crosscheck_many",
    "perturbation_spread",
    "population_gaps",
    "serial_map",
    "trajectory_gap",
]

#: Default largest fitness gap |f_reference - f_engine| accepted (fitness is in [0, 1]);
#: chosen from random experiment-3 genomes (docs/reference.md, "Fitness gap").
DEFAULT_TOLERANCE = 0.1
#: The cross-check's step: the default internal step [s] of the reference when it checks another
#: engine's result (`crosscheck`, `crosscheck_many`, `EvolutionSettings.crosscheck_step`): the
#: cost/convergence trade-off of docs/reference.md, "Cross-check of every individual". The
#: reference as a run's own engine has its own step, `ReferenceNumerics.max_step` (1/480 s).
CROSSCHECK_STEP = 1.0 / 120.0
#: Start-position shift [m] of the chaos test: every mass moved horizontally by +-CHAOS_SHIFT.
CHAOS_SHIFT = 1e-6
#: Fitness change beyond which the chaos test calls a result chaotic.
CHAOS_TOLERANCE = 0.05


@dataclass(frozen=True)
class CrossCheck:
    """Both engines' view of one (morphology, parameters).

    fitness_gap = |reference_fitness - fitness|; rms_gap [m]: RMS over the common samples and
    all masses of the position difference; horizon [s]: the time both trials simulated;
    wall_time [s]: of each engine's trial; flags: "fitness_gap" when over `tolerance`, and
    each trial's own flags prefixed with its engine's name.
    """

    engine: str
    reference: str
    fitness: float
    reference_fitness: float
    terms: dict[str, float]
    reference_terms: dict[str, float]
    fitness_gap: float
    rms_gap: float
    horizon: float
    tolerance: float
    wall_time: dict[str, float]
    flags: tuple[str, ...]

    @property
    def ok(self) -> bool:
        """True when the gap is within the tolerance and neither trial blew up."""
        return not self.flags

    def summary(self) -> dict:
        """JSON-ready fields."""
        return {
            "engine": self.engine,
            "reference": self.reference,
            "fitness": self.fitness,
            "reference_fitness": self.reference_fitness,
            "terms": dict(self.terms),
            "reference_terms": dict(self.reference_terms),
            "fitness_gap": self.fitness_gap,
            "rms_gap": self.rms_gap,
            "horizon": self.horizon,
            "tolerance": self.tolerance,
            "wall_time": dict(self.wall_time),
            "flags": list(self.flags),
        }


@record
class ChaosTest(Record):
    """A result's `chaos_test`: its fitness, with the start positions shifted and at half the
    step; `change` the larger move, `chaotic` when it exceeds CHAOS_TOLERANCE."""

    fitness: Fitness
    shifted_fitness: Fitness
    half_step_fitness: Fitness
    change: float
    chaotic: bool


@record
class ChampionCheck(Record):
    """What a run keeps of a champion's (or an elite's) checks: the deterministic part of its
    `CrossCheck` (no wall times) and its `ChaosTest`, the one declaration of the record that
    history.csv, best.json and the checkpoints (evolve's and explore's) store and read back.

    A champion of a run on the reference engine has no cross-check: only `fitness`, `terms`,
    no flags and its chaos test (`is_crosscheck` False). Records of morpho 0.1 have no chaos
    test.
    """

    fitness: Fitness
    reference_fitness: Fitness | None = None
    terms: dict[str, Fitness]
    reference_terms: dict[str, Fitness] | None = None
    fitness_gap: float | None = None
    rms_gap: float | None = None
    horizon: float | None = None
    tolerance: float | None = None
    flags: tuple[str, ...] = ()
    chaos: ChaosTest | None = None

    def __post_init__(self) -> None:
        crosscheck = (
            self.reference_fitness,
            self.reference_terms,
            self.fitness_gap,
            self.rms_gap,
            self.horizon,
            self.tolerance,
        )
        if any(v is None for v in crosscheck) and any(v is not None for v in crosscheck):
            raise ValueError("a cross-check has every reference field or none")
        if not self.is_crosscheck and self.flags:
            raise ValueError("flags without a cross-check")

    @property
    def is_crosscheck(self) -> bool:
        """The record holds a cross-check against the reference (not only a chaos test)."""
        return self.reference_fitness is not None

    @property
    def flagged(self) -> bool:
        """The cross-check's fitness gap exceeded its tolerance."""
        return "fitness_gap" in self.flags

    @property
    def chaotic(self) -> bool | None:
        """The chaos test found the result chaotic (None: not tested)."""
        return None if self.chaos is None else self.chaos.chaotic


def trajectory_gap(a: TrialResult, b: TrialResult) -> tuple[float, float]:
    """(RMS position difference [m], common horizon [s]) of two recorded trials sampled at the
    same times; the samples after either trial ended are left out."""
    (times_a, traj_a), (times_b, traj_b) = a.recording(), b.recording()
    n = min(len(times_a), len(times_b))
    if not np.allclose(times_a[:n], times_b[:n], rtol=0, atol=1e-9):
        raise ValueError("the two trials were not sampled at the same times")
    diff = traj_a[:n] - traj_b[:n]
    with np.errstate(invalid="ignore", over="ignore"):
        rms = float(np.sqrt((diff**2).sum(-1).mean()))
    return rms, float(times_a[n - 1])


def _record(
    a: TrialResult,
    b: TrialResult,
    engines: tuple[str, str],
    names: tuple[str, ...],
    tolerance: float,
    wall_time: tuple[float, float],
) -> CrossCheck:
    (f_a, terms_a), (f_b, terms_b) = score(a, names), score(b, names)
    rms, horizon = trajectory_gap(a, b)
    gap = abs(f_b - f_a)
    flags = [f"{engines[0]}:{f}" for f in a.flags] + [f"{engines[1]}:{f}" for f in b.flags]
    if not gap <= tolerance:
        flags.insert(0, "fitness_gap")
    return CrossCheck(
        engine=engines[0],
        reference=engines[1],
        fitness=f_a,
        reference_fitness=f_b,
        terms=terms_a,
        reference_terms=terms_b,
        fitness_gap=gap,
        rms_gap=rms,
        horizon=horizon,
        tolerance=tolerance,
        wall_time=dict(zip(engines, wall_time, strict=True)),
        flags=tuple(flags),
    )


def crosscheck(
    morphology: Morphology,
    params: Parameters | None = None,
    settings: TrialSettings | None = None,
    reference: str | None = None,
    crosscheck_step: float = CROSSCHECK_STEP,
    tolerance: float = DEFAULT_TOLERANCE,
) -> CrossCheck:
    """Run `morphology` with `params` on `settings.engine` and on `reference` (None: the
    registry's engine of role "check"; same step, trial time and sampling; the reference with
    internal step `crosscheck_step` [s]).

    tolerance: The largest fitness gap to the reference engine accepted; a larger one flags
        the result."""
    reference = reference or check_engine()
    settings = replace(settings or TrialSettings(), record=True)
    trial_time = settings.time_for(morphology)
    scene = build_scene(morphology, params)
    ref_numerics = reference_numerics(settings.numerics, crosscheck_step)
    runs = []
    for engine, numerics in ((settings.engine, settings.numerics), (reference, ref_numerics)):
        t0 = time.perf_counter()
        result = run_scene(scene, trial_time, replace(settings, engine=engine, numerics=numerics))
        runs.append((result, time.perf_counter() - t0))
    (a, ta), (b, tb) = runs
    names = morphology.environment.fitness
    return _record(a, b, (settings.engine, reference), names, tolerance, (ta, tb))


def reference_numerics(numerics: Numerics, crosscheck_step: float) -> ReferenceNumerics:
    """The reference's settings for cross-checking a trial of `numerics`: its step dt, the
    internal step `crosscheck_step` [s]."""
    return ReferenceNumerics(dt=numerics.dt, max_step=crosscheck_step)


def crosscheck_many(
    morphology: Morphology,
    params: Sequence[Parameters],
    settings: TrialSettings | None = None,
    crosscheck_step: float = CROSSCHECK_STEP,
    tolerance: float = DEFAULT_TOLERANCE,
) -> list[CrossCheck]:
    """`crosscheck` of many parameter sets of one morphology, the reference trials integrated
    as one batch (`trial.run_batch`: about 35x cheaper per trial than one at a time for 100
    genomes). Same records as `crosscheck`; wall_time holds each one's share of the batch. The
    engine's trials still run one per world (whether a batched Box2D world is bit-identical to
    single ones is not settled; see docs/engines.md)."""
    settings = replace(settings or TrialSettings(), record=True)
    trial_time = settings.time_for(morphology)
    scenes = [build_scene(morphology, p) for p in params]
    t0 = time.perf_counter()
    engine_runs = [run_scene(s, trial_time, settings) for s in scenes]
    t_engine = (time.perf_counter() - t0) / max(len(scenes), 1)
    t0 = time.perf_counter()
    ref_numerics = reference_numerics(settings.numerics, crosscheck_step)
    ref_settings = replace(settings, engine=check_engine(), numerics=ref_numerics)
    ref_runs = run_batch(scenes, trial_time, ref_settings)
    t_ref = (time.perf_counter() - t0) / max(len(scenes), 1)
    names = morphology.environment.fitness
    return [
        _record(a, b, (settings.engine, check_engine()), names, tolerance, (t_engine, t_ref))
        for a, b in zip(engine_runs, ref_runs, strict=True)
    ]


#: Perturbations of `perturbation_spread`: (name, what is scaled, factor).
PERTURBATIONS: tuple[tuple[str, str, float], ...] = (
    ("dt x0.8", "dt", 0.8),
    ("dt x1.25", "dt", 1.25),
    ("k -5%", "k", 0.95),
    ("k +5%", "k", 1.05),
    ("friction -10%", "friction", 0.9),
    ("friction +10%", "friction", 1.1),
)


@dataclass(frozen=True)
class Spread:
    """Fitness of one result under small perturbations: `fitness[name]` for each of
    PERTURBATIONS, `base` unperturbed, spread = max |fitness - base|."""

    base: float
    fitness: dict[str, float]
    spread: float


def crosscheck_lines(check: CrossCheck, spread: Spread) -> list[str]:
    """A cross-check and the engine's perturbation `spread` as a table: both engines' fitness,
    terms and wall time side by side, the gaps, the perturbed fitness and the flags."""
    engine, reference, wall = check.engine, check.reference, check.wall_time
    return [
        f"{'':10s} {engine:>12s} {reference:>12s}",
        f"{'fitness':10s} {check.fitness:12.6f} {check.reference_fitness:12.6f}",
        *(
            f"{name:10s} {value:12.6f} {check.reference_terms[name]:12.6f}"
            for name, value in check.terms.items()
        ),
        f"{'wall [s]':10s} {wall[engine]:12.3f} {wall[reference]:12.3f}",
        f"fitness gap {check.fitness_gap:.6f} (tolerance {check.tolerance:g}); RMS "
        f"trajectory gap {check.rms_gap:.4f} m over {check.horizon:.1f} s",
        f"{engine} fitness under perturbations (spread {spread.spread:.4f}): "
        + ", ".join(f"{k} {v:.4f}" for k, v in spread.fitness.items()),
        "flags: " + (", ".join(check.flags) if check.flags else "none"),
    ]


#: How a caller runs independent tasks: mapper(task, items) == [task(x) for x in items], in
#: order (`evaluate.Evaluator.map` runs them on its workers; tasks are picklable).
Mapper = Callable[[Callable[[Any], Any], Sequence[Any]], list[Any]]


def serial_map(task: Callable[[Any], Any], items: Sequence[Any]) -> list[Any]:
    """The `Mapper` that runs every task here, one after another."""
    return [task(x) for x in items]


def perturbation_spread(
    morphology: Morphology,
    params: Parameters | None = None,
    settings: TrialSettings | None = None,
    mapper: Mapper = serial_map,
) -> Spread:
    """Re-score `params` on `settings.engine` with the time step, k and floor friction each
    nudged (PERTURBATIONS): a robust gait barely moves, a numerical artefact collapses. The
    seven trials are independent tasks of `mapper`."""
    settings = replace(settings or TrialSettings(), record=False)
    params = params or Parameters.of(morphology)
    cases = []
    for _, what, factor in PERTURBATIONS:
        robot, p, s = morphology, params, settings
        if what == "dt":
            n = s.numerics  # a kernel's internal step with it, as the chaos test's half step
            inner = {"max_step": n.max_step * factor} if isinstance(n, KernelNumerics) else {}
            s = replace(s, numerics=replace(n, dt=n.dt * factor, **inner))
        elif what == "k":
            p = replace(p, k=p.k * factor)
        else:
            data = morphology.model_dump()
            data["environment"]["floor"]["friction"] *= factor
            robot = Morphology.model_validate(data)
        cases.append((robot, p, s))
    *nudged, base = mapper(_fitness_of, [*cases, (morphology, params, settings)])
    out = {name: f for (name, _, _), f in zip(PERTURBATIONS, nudged, strict=True)}
    return Spread(base, out, max(abs(f - base) for f in out.values()))


def _fitness_of(case: tuple[Morphology, Parameters, TrialSettings]) -> float:
    """The fitness of one (morphology, parameters, trial settings) trial."""
    robot, p, s = case
    trial = run_scene(build_scene(robot, p), s.time_for(robot), s)
    return score(trial, robot.environment.fitness)[0]


def average_ranks(x: np.ndarray) -> np.ndarray:
    """Ranks 1..n of the values `x` (shape (n,)), tied values sharing the mean of their ranks."""
    x = np.asarray(x, dtype=float)
    order = np.argsort(x, kind="stable")
    ranks = np.empty(len(x))
    ranks[order] = np.arange(1, len(x) + 1)
    _, group, count = np.unique(x, return_inverse=True, return_counts=True)
    return (np.bincount(group, weights=ranks) / count)[group]


def population_gaps(
    fitness: np.ndarray, reference_fitness: np.ndarray, tolerance: float
) -> dict[str, float]:
    """Population-level cross-check of one generation (fitness on the engine and on the
    reference, shape (n,) each): median and 90th percentile (linear interpolation) of
    |gap| = |f_ref - f|, the share of individuals with |gap| > `tolerance`, and Spearman's rank
    correlation between the two (Pearson's of the average ranks; NaN when either side is
    constant). Formulas: docs/reference.md, "Cross-check of every individual"."""
    f, ref = np.asarray(fitness, dtype=float), np.asarray(reference_fitness, dtype=float)
    gap = np.abs(ref - f)
    ra, rb = average_ranks(f) - (len(f) + 1) / 2, average_ranks(ref) - (len(f) + 1) / 2
    norm = math.sqrt(float(ra @ ra) * float(rb @ rb))
    return {
        "gap_median": float(np.median(gap)),
        "gap_p90": float(np.percentile(gap, 90)),
        "gap_over": float(np.mean(gap > tolerance)),
        "spearman": float(ra @ rb) / norm if norm > 0 else math.nan,
    }


def chaos_test(
    morphology: Morphology,
    params: Parameters | None,
    settings: TrialSettings,
    fitness: float | None = None,
) -> ChaosTest:
    """Re-score `params` (None: the file's) on `settings.engine` with every mass's start
    position moved horizontally by +-CHAOS_SHIFT (signs from a fixed seeded stream), and at half
    the step (and half the reference's internal step):
    `chaotic` when either fitness moves from the unperturbed one (`fitness`, if already known)
    by more than CHAOS_TOLERANCE (such a gait's fitness is not a property of the model to three
    digits)."""
    settings = replace(settings, record=False)
    names = morphology.environment.fitness
    trial_time = settings.time_for(morphology)
    scene = build_scene(morphology, params)
    signs = np.random.default_rng(0).choice([-1.0, 1.0], size=scene.n_masses)
    shifted = replace(scene, positions=scene.positions + np.outer(signs, [CHAOS_SHIFT, 0.0]))
    n = settings.numerics  # half the step, and a kernel's internal step with it
    inner = {"max_step": n.max_step / 2} if isinstance(n, KernelNumerics) else {}
    half = replace(settings, numerics=replace(n, dt=n.dt / 2, **inner))
    f = score(run_scene(scene, trial_time, settings), names)[0] if fitness is None else fitness
    f_shift = score(run_scene(shifted, trial_time, settings), names)[0]
    f_half = score(run_scene(scene, trial_time, half), names)[0]
    change = max(abs(f_shift - f), abs(f_half - f))
    return ChaosTest(
        fitness=f,
        shifted_fitness=f_shift,
        half_step_fitness=f_half,
        change=change,
        chaotic=bool(change > CHAOS_TOLERANCE),
    )
