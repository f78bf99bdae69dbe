"""morpho: evolve the behaviour of 2-D spring-mass robots (Uehara, Yokoi & Kakazu) in Box2D.

Library API (the CLI is a thin layer over it)::

    import morpho
    robot = morpho.load("quadruped.json")             # a path or a bundled name
    trial = morpho.run_trial(robot)                   # one trial with the file's parameters
    run = morpho.evolve(morpho.apply_experiment(robot, 3), morpho.EvolutionSettings(generations=5))
    print(run.best.fitness, run.best.terms)
"""

__version__ = "0.1.0"

from .bundled import bundled_morphologies, load  # noqa: E402
from .engines import Numerics  # noqa: E402
from .evolution import EvolutionResult, EvolutionSettings, evolve  # noqa: E402
from .experiments import EXPERIMENTS, apply_experiment  # noqa: E402
from .ga import GASettings  # noqa: E402
from .genome import GenomeLayout, Parameters  # noqa: E402
from .morphology import Morphology, MorphologyError  # noqa: E402
from .trial import TrialResult, TrialSettings, run_trial  # noqa: E402

__all__ = [
    "EXPERIMENTS",
    "EvolutionResult",
    "EvolutionSettings",
    "GASettings",
    "GenomeLayout",
    "Morphology",
    "MorphologyError",
    "Numerics",
    "Parameters",
    "TrialResult",
    "TrialSettings",
    "apply_experiment",
    "bundled_morphologies",
    "evolve",
    "load",
    "run_trial",
]
