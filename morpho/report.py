"""Run outputs: history.csv, best.json, fitness.png, run.json (the checkpoint is `checkpoint`'s).
Every file is written atomically (`_files.atomic_write`), so a reader never sees half a file.

matplotlib is imported only when a plot is drawn.
"""

from __future__ import annotations

import json
import platform
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from . import __version__
from ._files import atomic_write, csv_text, model_lines, pyplot, read_json, save_figure
from .engines import check_engine
from .errors import InputError
from .evolution import EvolutionResult, is_crosscheck
from .genome import apply, parameters_record

__all__ = [
    "best_record",
    "choice",
    "history_csv",
    "plot_fitness",
    "read_run_info",
    "versions",
    "write_run",
]


def versions(engine: str) -> dict[str, str]:
    """Versions of what a run depends on, including the engine it ran on."""
    import pydantic

    from .engines import get_engine

    return {
        "morpho": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "pydantic": pydantic.__version__,
        "Box2D": get_engine("box2d").version,
        "engine": f"{engine} {get_engine(engine).version}",
    }


def history_csv(result: EvolutionResult) -> str:
    rows = [r.row(result.check_of(r.best_genome)) for r in result.history]
    return csv_text(
        [{k: repr(v) if isinstance(v, float) else v for k, v in r.items()} for r in rows]
    )


def best_record(result: EvolutionResult) -> dict[str, Any]:
    """best.json: the result the run holds up (`evolution.held_up`: the fittest champion the
    cross-check did not flag), with its cross-check, chaos test and perturbations, and what was
    passed over for it."""
    params = result.chosen_parameters
    trial = result.chosen.trial
    genome = result.chosen_genome
    return {
        "fitness": result.chosen.fitness,
        "terms": result.chosen.terms,
        "generation": result.chosen_generation,
        "genome": dict(zip(result.layout.names, genome.tolist(), strict=True)),
        "parameters": parameters_record(params, result.morphology),
        "trial": trial.summary() if trial else None,
        "flags": list(result.chosen.flags),
        "choice": choice(result),
        "chaotic": result.is_chaotic(genome),
        "crosscheck": result.check_of(genome),
        "perturbation": vars(result.spread) if result.spread else None,
        "behaviour": result.behaviour_of(genome),
        "morphology": apply(result.morphology, params).model_dump(mode="json"),
    }


def choice(result: EvolutionResult) -> str:
    """One sentence: why the held-up champion is the result (and what was passed over)."""
    g, best = result.chosen_generation, result.best_generation
    if not any(map(is_crosscheck, result.checks.values())):
        return f"the fittest champion (generation {g}); no champion was cross-checked"
    if result.is_flagged(result.chosen_genome):
        return (
            f"every champion was flagged by the cross-check: generation {g}'s, the fittest, "
            f"has no fitness the reference confirms"
        )
    if g == best:
        return f"the fittest champion (generation {g}), confirmed by the cross-check"
    return (
        f"the fittest champion the cross-check did not flag (generation {g}); the fittest of "
        f"all (generation {best}, fitness {result.best.fitness:.4f}) was flagged"
    )


def plot_fitness(result: EvolutionResult, path: Path) -> None:
    """Best and mean fitness per generation with the population's spread (Figs 5, 6, 8, 10)."""
    plt = pyplot()
    g = [r.generation for r in result.history]
    best = np.array([r.best for r in result.history])
    mean = np.array([r.mean for r in result.history])
    std = np.array([r.std for r in result.history])
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    band = np.clip(mean - std, 0, 1), np.clip(mean + std, 0, 1)
    ax.fill_between(g, *band, alpha=0.2, color="C0", label="mean ± std")
    ax.plot(g, mean, color="C0", label="mean")
    ax.plot(g, best, color="C3", label="best")
    ax.set_xlabel("generation")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.set_ylabel("fitness (" + " × ".join(result.morphology.environment.fitness) + ")")
    ax.set_ylim(0, 1.02)
    # A name is plain text: `$...$` in it is not mathtext.
    ax.set_title(f"{result.morphology.name}, seed {result.settings.seed}", parse_math=False)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    save_figure(fig, path)


def write_run(result: EvolutionResult, out: Path, run_info: dict[str, Any]) -> None:
    """Write the four run files into `out` (which must exist)."""
    out = Path(out)
    atomic_write(out / "history.csv", history_csv(result))
    atomic_write(out / "best.json", json.dumps(best_record(result), indent=2) + "\n")
    plot_fitness(result, out / "fitness.png")
    s = result.settings
    info = {
        **run_info,
        "complete": result.complete,
        "generations_done": len(result.history),
        "seed": s.seed,
        "generations": s.generations,
        "ga": s.ga.to_json(),
        "trial": {**s.trial.to_json(), "trial_time": s.trial.time_for(result.morphology)},
        "workers": s.workers,
        "scheduler": s.scheduler,
        "crosscheck": {
            "level": s.crosscheck if s.trial.engine != check_engine() else "off",
            "every": s.crosscheck_every if s.crosschecking else 0,
            "chaos_every": s.crosscheck_every if s.chaos_testing else 0,
            "reference_step": s.crosscheck_step,
            "gap_tolerance": s.gap_tolerance,
            "champions_checked": sum(map(is_crosscheck, result.checks.values())),
            "champions_chaos_tested": sum("chaos" in c for c in result.checks.values()),
            "flagged_generations": [r.generation for r in result.flagged()],
            "chaotic_generations": [r.generation for r in result.chaotic()],
            "result_generation": result.chosen_generation,
            "result": choice(result),
        },
        "genes": list(result.layout.names),
        "fitness_terms": list(result.morphology.environment.fitness),
        "wall_time_s": result.wall_time,
        "versions": versions(s.trial.engine),
        "morphology": result.morphology.model_dump(mode="json"),
    }
    atomic_write(out / "run.json", json.dumps(info, indent=2) + "\n")


class RunInfo(BaseModel):
    """What is read back from a run.json (strictly typed; its other fields are not read)."""

    model_config = ConfigDict(strict=True, extra="allow", frozen=True)
    morphology_source: Annotated[str, Field(max_length=4096)] = ""
    experiment: Annotated[int, Field(ge=1, le=4)] | None = None
    complete: bool = False
    morphology: dict[str, Any] | None = None
    trial: dict[str, Any] | None = None


def read_run_info(out: Path, required: bool = False) -> dict[str, Any]:
    """The run.json of run folder `out` as validated by `RunInfo` ({} if there is none and it
    is not `required`); InputError (`run.json: $.path: message` lines) if it is malformed."""
    path = Path(out) / "run.json"
    if not required and not path.exists():
        return {}  # the first session never saved a generation (e.g. it was killed)
    data = read_json(path)
    try:
        RunInfo.model_validate(data)
    except ValidationError as e:
        raise InputError("\n".join(model_lines(str(path), e))) from None
    return data
