"""The paper's four experiments as presets (Tables 3 and 4, section 3.4).

| exp | genes | fitness |
|---|---|---|
| 1 | phi1..8, R1..8, k, T, A (19) | distance |
| 2 | 19 | distance x altitude |
| 3 | 16; k = 125 N/m, T = 6 s, A = 0.3 fixed | distance x altitude |
| 4 | 16, as exp. 3 | distance x altitude x time |

All four share Table 3: 100 generations, population 100, trial time 100 s, crossover rate 0.5,
tournament win probability 0.75, BLX alpha 0.5.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pydantic import ValidationError

from . import bundled
from ._files import model_lines
from .errors import OptionError
from .morphology import Morphology

__all__ = ["EXPERIMENTS", "Experiment", "apply_experiment", "load", "source_name"]

TABLE_4 = {"k": 125.0, "T": 6.0, "A": 0.3}


@dataclass(frozen=True)
class Experiment:
    number: int
    fitness: tuple[str, ...]
    fixed: dict[str, float] = field(default_factory=dict)
    generations: int = 100
    population: int = 100
    trial_time: float = 100.0


EXPERIMENTS = {
    1: Experiment(1, ("distance",)),
    2: Experiment(2, ("distance", "altitude")),
    3: Experiment(3, ("distance", "altitude"), TABLE_4),
    4: Experiment(4, ("distance", "altitude", "time"), TABLE_4),
}


def apply_experiment(morphology: Morphology, number: int) -> Morphology:
    """The morphology set up for experiment `number`: Table 2 gene ranges, the experiment's
    fixed values written in and removed from the genes, its fitness and trial time."""
    exp = EXPERIMENTS[number]
    data = morphology.model_dump()
    data["genes"] = {}  # Table 2 defaults
    if exp.fixed:
        data["spring_constant"] = exp.fixed["k"]
        data["oscillator"] = {"period": exp.fixed["T"], "amplitude": exp.fixed["A"]}
        for name in exp.fixed:
            data["genes"][name] = None
    data["environment"]["fitness"] = list(exp.fitness)
    data["environment"]["trial_time"] = exp.trial_time
    return Morphology.model_validate(data)


def source_name(name: str, experiment: int | str | None = None) -> str:
    """How messages name a morphology as given: `robot.json (--experiment 3)`."""
    return name if experiment is None else f"{name} (--experiment {experiment})"


def load(name: str, experiment: int | str | None = None) -> Morphology:
    """A morphology file or bundled name, with a paper experiment's preset applied; a file valid
    alone but invalid with the experiment's values is an OptionError naming both."""
    morphology = bundled.load(name)
    if experiment is None:
        return morphology
    try:
        return apply_experiment(morphology, int(experiment))
    except ValidationError as e:
        raise OptionError("\n".join(model_lines(source_name(name, experiment), e))) from None
