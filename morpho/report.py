"""Run outputs: history.csv, best.json, fitness.png, run.json. Every file is written atomically
(to a temporary file in the same folder, then renamed), so a reader never sees half a file.

matplotlib is imported only when a plot is drawn.
"""

from __future__ import annotations

import csv
import io
import json
import os
import platform
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .evolution import CheckpointError, EvolutionResult, EvolutionSettings, EvolutionState
from .genome import Parameters, apply
from .morphology import Morphology

__all__ = [
    "CHECKPOINT",
    "pyplot",
    "save_figure",
    "atomic_write",
    "read_checkpoint",
    "write_checkpoint",
    "best_record",
    "history_csv",
    "parameters_from_best",
    "plot_fitness",
    "versions",
    "write_run",
]


def atomic_write(path: Path, data: str | bytes) -> None:
    """Write `data` to `path` so that `path` is either the old file or the complete new one."""
    path = Path(path)
    raw = data.encode() if isinstance(data, str) else data
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual file mode
        with os.fdopen(fd, "wb") as f:
            f.write(raw)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def versions(engine: str) -> dict[str, str]:
    """Versions of what a run depends on, including the engine it ran on."""
    import Box2D
    import pydantic

    from .engines import get_engine

    return {
        "morpho": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "pydantic": pydantic.__version__,
        "Box2D": Box2D.__version__,
        "engine": f"{engine} {get_engine(engine).version}",
    }


def history_csv(result: EvolutionResult) -> str:
    rows = [r.row(result.check_of(r.best_genome)) for r in result.history]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: repr(v) if isinstance(v, float) else v for k, v in row.items()})
    return buf.getvalue()


def _parameters_json(p: Parameters) -> dict[str, Any]:
    return {
        "phi": p.phase.tolist(),
        "R": p.amplitude.tolist(),
        "k": p.k,
        "T": p.T,
        "A": p.A,
    }


def parameters_from_best(data: dict[str, Any], morphology: Morphology) -> Parameters:
    """The parameters stored in a best.json record, checked against `morphology`."""
    p = data["parameters"]
    n = len(morphology.muscles)
    if len(p["phi"]) != n or len(p["R"]) != n:
        raise ValueError(f"the genome has {len(p['phi'])} muscles, the morphology {n}")
    return Parameters(
        phase=np.array(p["phi"], dtype=float),
        amplitude=np.array(p["R"], dtype=float),
        k=float(p["k"]),
        T=float(p["T"]),
        A=float(p["A"]),
    )


def best_record(result: EvolutionResult) -> dict[str, Any]:
    params = result.best_parameters
    trial = result.best.trial
    return {
        "fitness": result.best.fitness,
        "terms": result.best.terms,
        "generation": result.best_generation,
        "genome": dict(zip(result.layout.names, result.best_genome.tolist(), strict=True)),
        "parameters": _parameters_json(params),
        "trial": trial.summary() if trial else None,
        "flags": list(result.best.flags),
        "crosscheck": result.check_of(result.best_genome),
        "perturbation": vars(result.spread) if result.spread else None,
        "behaviour": result.behaviour_of(result.best_genome),
        "morphology": apply(result.morphology, params).model_dump(mode="json"),
    }


def pyplot():
    """matplotlib.pyplot with the file-only Agg backend (imported on first use)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: Path) -> None:
    """Save a figure as PNG atomically and close it."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    pyplot().close(fig)
    atomic_write(Path(path), buf.getvalue())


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


CHECKPOINT = "checkpoint.json"


def write_checkpoint(
    out: Path, state: EvolutionState, morphology: Morphology, settings: EvolutionSettings
) -> None:
    """Write the run's state after a generation (atomically: a crash leaves the previous one)."""
    atomic_write(Path(out) / CHECKPOINT, json.dumps(state.to_json(morphology, settings)))


def read_checkpoint(out: Path) -> tuple[EvolutionState, Morphology, EvolutionSettings]:
    """The state, morphology and settings saved in run folder `out`; `CheckpointError` (a
    ValueError with a one-line message) if it is missing, corrupt or inconsistent."""
    path = Path(out) / CHECKPOINT
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise CheckpointError(f"{path}: no checkpoint (not a morpho run folder?)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise CheckpointError(f"{path}: unreadable checkpoint ({e})") from None
    if not isinstance(data, dict):
        raise CheckpointError(f"{path}: not a morpho checkpoint")
    try:
        state, morphology, determining = EvolutionState.from_json(data)
        settings = EvolutionSettings.from_determining(
            determining, generations=int(data["generations"])
        )
    except (CheckpointError, KeyError, TypeError, ValueError) as e:
        raise CheckpointError(f"{path}: {e}") from None
    return state, morphology, settings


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
        "ga": vars(s.ga),
        "trial": {
            "engine": s.trial.engine,
            "numerics": vars(s.trial.numerics),
            "trial_time": s.trial.time_for(result.morphology),
            "sample_interval": s.trial.sample_interval,
            "stretch_limit": s.trial.stretch_limit,
        },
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
