"""Cross-check of one result: the same robot and parameters on two engines, side by side.

The GA's engine (Box2D) and the reference engine run the same trial with the same step and
sampling; the record holds both fitness values and terms, the fitness gap, and the RMS
distance [m] between the two sampled trajectories over the time both simulated. A gap above
the tolerance means the fitness is a property of the engine's numerics rather than of the
model (docs/reference.md).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from . import fitness as fitness_terms
from .genome import Parameters
from .morphology import Morphology
from .scene import build_scene
from .trial import TrialResult, TrialSettings, run_scene

__all__ = ["DEFAULT_TOLERANCE", "REFERENCE_MAX_STEP", "CrossCheck", "crosscheck", "trajectory_gap"]

#: Default largest fitness gap |f_reference - f_engine| accepted (fitness is in [0, 1]);
#: chosen from random experiment-3 genomes (docs/reference.md, "Fitness gap").
DEFAULT_TOLERANCE = 0.1
#: Internal step [s] of the reference in a cross-check: converged far below the gaps measured
#: between the engines at 1/60 s, at a quarter of the cost of the engine default.
REFERENCE_MAX_STEP = 1.0 / 120.0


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


def trajectory_gap(a: TrialResult, b: TrialResult) -> tuple[float, float]:
    """(RMS position difference [m], common horizon [s]) of two recorded trials sampled at the
    same times; the samples after either trial ended are left out."""
    if a.trajectory is None or b.trajectory is None:
        raise ValueError("both trials must be recorded (TrialSettings.record=True)")
    n = min(len(a.times), len(b.times))
    if not np.allclose(a.times[:n], b.times[:n], rtol=0, atol=1e-9):
        raise ValueError("the two trials were not sampled at the same times")
    diff = a.trajectory[:n] - b.trajectory[:n]
    with np.errstate(invalid="ignore", over="ignore"):
        rms = float(np.sqrt((diff**2).sum(-1).mean()))
    return rms, float(a.times[n - 1])


def crosscheck(
    morphology: Morphology,
    params: Parameters | None = None,
    settings: TrialSettings | None = None,
    reference: str = "reference",
    reference_max_step: float = REFERENCE_MAX_STEP,
    tolerance: float = DEFAULT_TOLERANCE,
) -> CrossCheck:
    """Run `morphology` with `params` on `settings.engine` and on `reference` (same step,
    trial time and sampling; the reference with internal step `reference_max_step` [s])."""
    settings = replace(settings or TrialSettings(), record=True)
    trial_time = settings.trial_time or morphology.environment.trial_time
    scene = build_scene(morphology, params)
    names = morphology.environment.fitness
    ref_numerics = replace(settings.numerics, reference_max_step=reference_max_step)
    runs: dict[str, tuple[TrialResult, float]] = {}
    for label, engine, numerics in (
        ("engine", settings.engine, settings.numerics),
        ("reference", reference, ref_numerics),
    ):
        t0 = time.perf_counter()
        result = run_scene(scene, trial_time, replace(settings, engine=engine, numerics=numerics))
        runs[label] = result, time.perf_counter() - t0
    (a, ta), (b, tb) = runs["engine"], runs["reference"]
    terms_a, terms_b = fitness_terms.terms(a, names), fitness_terms.terms(b, names)
    f_a, f_b = fitness_terms.fitness(terms_a), fitness_terms.fitness(terms_b)
    rms, horizon = trajectory_gap(a, b)
    gap = abs(f_b - f_a)
    flags = [f"{settings.engine}:{f}" for f in a.flags] + [f"{reference}:{f}" for f in b.flags]
    if not gap <= tolerance:
        flags.insert(0, "fitness_gap")
    return CrossCheck(
        engine=settings.engine,
        reference=reference,
        fitness=f_a,
        reference_fitness=f_b,
        terms=terms_a,
        reference_terms=terms_b,
        fitness_gap=gap,
        rms_gap=rms,
        horizon=horizon,
        tolerance=tolerance,
        wall_time={settings.engine: ta, reference: tb},
        flags=tuple(flags),
    )

