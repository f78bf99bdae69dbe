"""Run outputs: history.csv, best.json, fitness.png, run.json (the checkpoint is `checkpoint`'s).
Every file is written atomically (`_files.atomic_write`), so a reader never sees half a file.

matplotlib is imported only when a plot is drawn.
"""

from __future__ import annotations

import json
import platform
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from ._files import atomic_write, csv_text, pyplot, save_figure
from .evolution import EvolutionResult
from .genome import apply, parameters_record

__all__ = [
    "best_record",
    "history_csv",
    "plot_fitness",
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
    params = result.best_parameters
    trial = result.best.trial
    return {
        "fitness": result.best.fitness,
        "terms": result.best.terms,
        "generation": result.best_generation,
        "genome": dict(zip(result.layout.names, result.best_genome.tolist(), strict=True)),
        "parameters": parameters_record(params, result.morphology),
        "trial": trial.summary() if trial else None,
        "flags": list(result.best.flags),
        "crosscheck": result.check_of(result.best_genome),
        "perturbation": vars(result.spread) if result.spread else None,
        "behaviour": result.behaviour_of(result.best_genome),
        "morphology": apply(result.morphology, params).model_dump(mode="json"),
    }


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
    ax.set_title(f"{result.morphology.name}, seed {result.settings.seed}")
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
            "every": s.crosscheck_every if s.crosschecking else 0,
            "gap_tolerance": s.gap_tolerance,
            "champions_checked": len(result.checks),
            "flagged_generations": [r.generation for r in result.flagged()],
        },
        "genes": list(result.layout.names),
        "fitness_terms": list(result.morphology.environment.fitness),
        "wall_time_s": result.wall_time,
        "versions": versions(s.trial.engine),
        "morphology": result.morphology.model_dump(mode="json"),
    }
    atomic_write(out / "run.json", json.dumps(info, indent=2) + "\n")
