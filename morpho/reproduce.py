"""Reproduce the paper's four experiments: repeated seeded runs, set beside the reported results.

`reproduce` runs every (experiment, seed) pair with `morpho.evolve` (one process per run, runs in
parallel), writes each run folder (`report.write_run`), classifies every individual of each final
population (`behaviour`), and writes OUT/report.md with figures:

- fitness_expN.png: the population's mean fitness per generation, mean over seeds with the
  min-max band across seeds (Figs 5, 6, 8, 10);
- behaviours.png: the behaviour classes of the final populations, pooled over seeds;
- typical_expN.png: a film strip of a typical individual: the fittest individual of the class
  most common among the top quarter (by fitness) of the pooled final populations.

The paper's claims checked (section 3.4): exp. 2 ends above exp. 1; exp. 3 ends near 0.97
(within `TOLERANCE_3`); exp. 4 stalls near 0.6 (within `TOLERANCE_4`); the typical behaviours
are jump, crawl, walk, run.
"""

from __future__ import annotations

import collections
import json
from collections.abc import Callable
from concurrent.futures import as_completed
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import behaviour, bundled
from ._files import atomic_write, pyplot, read_json, save_figure
from .errors import SettingsError, UnreadableFile
from .evaluate import sigint_blocked, worker_pool
from .evolution import EvolutionSettings, evolve
from .experiments import EXPERIMENTS, apply_experiment
from .genome import GenomeLayout
from .morphology import Morphology
from .render.pictures import film_strip
from .report import write_run
from .trial import TrialSettings, record_trial

__all__ = [
    "PAPER",
    "PAPER_SIZE",
    "ReproduceSettings",
    "fitness_figure",
    "reproduce",
    "size_warning",
]

#: What the paper reports for each experiment (section 3.4).
PAPER = {
    1: {"final_mean": "low, rising slowly (Fig. 5)", "behaviour": "jump"},
    2: {"final_mean": "above exp. 1 (Fig. 6)", "behaviour": "crawl"},
    3: {"final_mean": "about 0.97 (Fig. 8)", "behaviour": "walk"},
    4: {"final_mean": "stalls near 0.6 (Fig. 10)", "behaviour": "run"},
}
TOLERANCE_3 = 0.05  # |final mean - 0.97| allowed for "about 0.97"
TOLERANCE_4 = 0.10  # |final mean - 0.6| allowed for "near 0.6"
#: The paper's run size (Table 3): generations, population, trial time [s].
PAPER_SIZE = {"generations": 100, "population": 100, "trial_time": 100.0}


@dataclass(frozen=True)
class ReproduceSettings:
    """Which runs to make; None means the paper's value (Table 3)."""

    experiments: tuple[int, ...] = (1, 2, 3, 4)
    seeds: int = 5
    generations: int | None = None
    population: int | None = None
    trial_time: float | None = None
    workers: int = 1
    morphology: str = "quadruped"
    scheduler: str | None = None  # evaluate on this Dask cluster (runs go one after another)

    def __post_init__(self) -> None:
        bad = [e for e in self.experiments if e not in EXPERIMENTS]
        if bad or not self.experiments:
            raise SettingsError(
                f"experiments: must be among {sorted(EXPERIMENTS)}, got {bad or '[]'}"
            )
        if self.seeds < 1 or self.workers < 1:
            raise SettingsError("seeds and workers: must be >= 1")


def population_behaviour(
    robot: Morphology, genomes: np.ndarray, trial_time: float | None
) -> tuple[list[str], list[dict[str, Any]]]:
    """Behaviour class and descriptors of each genome, from trials recorded at 30 Hz on the
    default engine (the one the runs evolve on)."""
    layout = GenomeLayout.of(robot)
    classes, descriptors = [], []
    for genome in genomes:
        trial = record_trial(robot, layout.decode(genome), TrialSettings(trial_time=trial_time))
        d = behaviour.describe(robot, trial)
        classes.append(behaviour.classify(d))
        descriptors.append(d.as_dict())
    return classes, descriptors


def _run_one(exp: int, seed: int, s: ReproduceSettings, out: str) -> dict[str, Any]:
    """One evolution run, its run folder, and the behaviour of its final population. A run
    whose folder already holds the result of the same settings is not run again, so an
    interrupted reproduction continues where it stopped."""
    folder = Path(out) / f"exp{exp}" / f"seed{seed}"
    key = {
        "experiment": exp,
        "seed": seed,
        "morphology": s.morphology,
        "generations": s.generations,
        "population": s.population,
        "trial_time": s.trial_time,
    }
    try:  # a cached result of this very run, read through the bounded reader
        saved = read_json(folder / "result.json")
        if saved["key"] == key:
            return saved["result"]
    except (UnreadableFile, TypeError, KeyError):
        pass
    robot = apply_experiment(bundled.load(s.morphology), exp)
    settings = EvolutionSettings.of(
        exp,
        generations=s.generations,
        population=s.population,
        trial=TrialSettings(trial_time=s.trial_time),
        seed=seed,
        scheduler=s.scheduler,
    )
    result = evolve(robot, settings)
    folder.mkdir(parents=True, exist_ok=True)
    write_run(result, folder, {"experiment": exp, "morphology_source": s.morphology})
    classes, descriptors = population_behaviour(robot, result.final_population, s.trial_time)
    population = {
        "fitness": result.final_fitness.tolist(),
        "classes": classes,
        "genomes": result.final_population.tolist(),
        "descriptors": descriptors,
    }
    atomic_write(folder / "population.json", json.dumps(population) + "\n")
    summary = {
        "experiment": exp,
        "seed": seed,
        "mean": [r.mean for r in result.history],
        "best": [r.best for r in result.history],
        **population,
    }
    atomic_write(folder / "result.json", json.dumps({"key": key, "result": summary}) + "\n")
    return summary


def fitness_figure(exp: int, runs: list[dict]) -> Any:
    """The population's mean fitness per generation, mean over seeds with the min-max band."""
    plt = pyplot()
    mean = np.array([r["mean"] for r in runs])
    best = np.array([r["best"] for r in runs])
    g = np.arange(mean.shape[1])
    fig, ax = plt.subplots(figsize=(5.5, 3.6), dpi=110)
    ax.fill_between(g, mean.min(0), mean.max(0), color="C0", alpha=0.2, label="min-max over seeds")
    ax.plot(g, mean.mean(0), color="C0", lw=2, label="average fitness (mean over seeds)")
    ax.plot(g, best.mean(0), color="C3", lw=1, ls="--", label="best fitness (mean over seeds)")
    ax.set_xlabel("generation")
    ax.xaxis.get_major_locator().set_params(integer=True)  # no generation 0.5
    ax.set_ylabel(" × ".join(EXPERIMENTS[exp].fitness))
    ax.set_ylim(0, 1.02)
    ax.set_title(f"experiment {exp}: {len(runs)} seeds")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    return fig


def _plot_behaviours(dist: dict[int, collections.Counter], path: Path) -> None:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.2), dpi=110)
    exps = sorted(dist)
    bottom = np.zeros(len(exps))
    for k, name in enumerate(behaviour.CLASSES):
        share = np.array([dist[e][name] / max(sum(dist[e].values()), 1) for e in exps])
        ax.bar([f"exp {e}" for e in exps], share, bottom=bottom, color=f"C{k}", label=name)
        bottom += share
    ax.set_ylabel("share of final population")
    ax.set_ylim(0, 1)
    ax.legend(fontsize=7, bbox_to_anchor=(1.02, 1), loc="upper left")
    fig.tight_layout()
    save_figure(fig, path)


def _typical(runs: list[dict]) -> tuple[str, int, int]:
    """(class, run index, individual index) of the typical individual (module docstring)."""
    pool = [
        (f, c, i, j)
        for i, r in enumerate(runs)
        for j, (f, c) in enumerate(zip(r["fitness"], r["classes"], strict=True))
    ]
    pool.sort(key=lambda p: -p[0])
    top = pool[: max(1, len(pool) // 4)]
    label = collections.Counter(p[1] for p in top).most_common(1)[0][0]
    f, c, i, j = next(p for p in pool if p[1] == label)
    return label, i, j


def size_warning(settings: ReproduceSettings) -> str | None:
    """A warning when the runs are smaller than the paper's (Table 3) or there is one seed,
    naming what is smaller; None at the paper's size with several seeds."""
    small = [
        f"{name.replace('_', ' ')} {value:g} (paper {PAPER_SIZE[name]:g})"
        for name in PAPER_SIZE
        if (value := getattr(settings, name)) is not None and value < PAPER_SIZE[name]
    ]
    if settings.seeds < 2:
        small.append("1 seed (no spread across seeds)")
    if not small:
        return None
    return (
        "**Warning: far below the paper's size** — " + ", ".join(small) + ". The fitness "
        "figures and the agreement verdicts below show that the pipeline runs; they are no "
        "evidence for or against the paper."
    )


def _verdicts(final: dict[int, np.ndarray]) -> list[tuple[str, str, str, bool]]:
    """(claim, paper, morpho, agrees) for each final-fitness claim that can be checked."""
    out = []
    m = {e: float(v.mean()) for e, v in final.items()}
    if 1 in m and 2 in m:
        gap = m[2] - m[1]
        spread = float(np.hypot(final[1].std(), final[2].std()))
        note = " (smaller than the spread across seeds)" if abs(gap) < spread else ""
        out.append(("exp. 2 ends above exp. 1", "yes", f"{m[2]:.3f} vs {m[1]:.3f}{note}", gap > 0))
    if 3 in m:
        out.append(
            ("exp. 3 final average", "about 0.97", f"{m[3]:.3f}", abs(m[3] - 0.97) <= TOLERANCE_3)
        )
    if 4 in m:
        out.append(
            ("exp. 4 final average", "near 0.6", f"{m[4]:.3f}", abs(m[4] - 0.6) <= TOLERANCE_4)
        )
    return out


def reproduce(
    settings: ReproduceSettings,
    out: Path,
    on_run_done: Callable[[int, int], None] | None = None,
) -> Path:
    """Run the experiments, write run folders and OUT/report.md; return the report's path.

    on_run_done(done, total) is called as each (experiment, seed) run finishes.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tasks = [(e, seed) for e in settings.experiments for seed in range(settings.seeds)]
    finished: dict[tuple[int, int], dict[str, Any]] = {}

    def done(task: tuple[int, int], result: dict[str, Any]) -> None:
        finished[task] = result
        if on_run_done:
            on_run_done(len(finished), len(tasks))

    if settings.workers > 1 and settings.scheduler is None:
        with worker_pool(settings.workers) as pool:  # workers ignore Ctrl-C, die with us
            with sigint_blocked():  # the workers start as the tasks are submitted
                futures = {
                    pool.submit(_run_one, e, s, settings, str(out)): (e, s) for e, s in tasks
                }
            for future in as_completed(futures):
                done(futures[future], future.result())
    else:
        for task in tasks:
            done(task, _run_one(*task, settings, str(out)))
    results = [finished[task] for task in tasks]
    by_exp = {e: [r for r in results if r["experiment"] == e] for e in settings.experiments}

    final = {e: np.array([r["mean"][-1] for r in runs]) for e, runs in by_exp.items()}
    dist = {
        e: collections.Counter(c for r in runs for c in r["classes"]) for e, runs in by_exp.items()
    }
    robot = bundled.load(settings.morphology)
    lines = [
        "# morpho reproduction of Uehara, Yokoi & Kakazu, section 3.4",
        "",
        f"Morphology `{settings.morphology}`; {settings.seeds} seeds per experiment; "
        f"generations {settings.generations or 'Table 3 (100)'}, population "
        f"{settings.population or 'Table 3 (100)'}, trial time "
        f"{settings.trial_time or 'Table 3 (100 s)'}. Run folders: `expN/seedS/`.",
        "",
    ]
    warning = size_warning(settings)
    if warning:
        lines += [warning, ""]
    lines += [
        "## Average fitness (Figs 5, 6, 8, 10)",
        "",
    ]
    for e in settings.experiments:
        save_figure(fitness_figure(e, by_exp[e]), out / f"fitness_exp{e}.png")
        lines.append(f"![experiment {e}](fitness_exp{e}.png)")
    lines += ["", "| exp | final average fitness, mean ± sd over seeds | paper |", "|---|---|---|"]
    for e in settings.experiments:
        v = final[e]
        spread = f" ± {v.std():.3f}" if len(v) > 1 else " (one seed)"
        lines.append(f"| {e} | {v.mean():.3f}{spread} | {PAPER[e]['final_mean']} |")
    checks = _verdicts(final)
    lines += ["", "| claim | paper | morpho | agrees |", "|---|---|---|---|"]
    small = " (too small a run to tell)" if warning else ""
    lines += [f"| {c} | {p} | {m} | {'yes' if ok else '**no**'}{small} |" for c, p, m, ok in checks]

    _plot_behaviours(dist, out / "behaviours.png")
    lines += [
        "",
        "## Behaviour of the final populations (Figs 4, 7, 9, 11)",
        "",
        "Classes from `morpho.behaviour.classify` (docs/behaviour.md); *stand* and "
        "*tumble* are morpho's additions to the paper's jump, crawl, walk and run.",
        "",
        "![behaviour classes](behaviours.png)",
        "",
        "| exp | classes (share of all final individuals) | typical (top quarter) "
        "| paper's typical | agrees |",
        "|---|---|---|---|---|",
    ]
    typical_ok = {}
    for e in settings.experiments:
        total = sum(dist[e].values())
        shares = ", ".join(f"{c} {n / total:.0%}" for c, n in dist[e].most_common())
        label, i, j = _typical(by_exp[e])
        typical_ok[e] = label == PAPER[e]["behaviour"]
        run = by_exp[e][i]
        robot_e = apply_experiment(robot, e)
        params = GenomeLayout.of(robot_e).decode(np.array(run["genomes"][j]))
        film_strip(
            robot_e,
            params,
            out / f"typical_exp{e}.png",
            trial_time=settings.trial_time,
            title=f"experiment {e}, seed {run['seed']}: {label}, fitness {run['fitness'][j]:.3f}",
        )
        lines.append(
            f"| {e} | {shares} | {label} | {PAPER[e]['behaviour']} | "
            f"{'yes' if typical_ok[e] else '**no**'}{small} |"
        )
    lines.append("")
    lines += [
        f"![typical individual, experiment {e}](typical_exp{e}.png)" for e in settings.experiments
    ]

    disagree = [f"- {c}: the paper says {p}, morpho gets {m}." for c, p, m, ok in checks if not ok]
    disagree += [
        f"- experiment {e}: the paper's typical behaviour is {PAPER[e]['behaviour']}, "
        f"morpho's is {_typical(by_exp[e])[0]}."
        for e, ok in typical_ok.items()
        if not ok
    ]
    lines += ["", "## Where morpho disagrees with the paper", ""]
    lines += disagree or ["- nowhere, on the claims checked above."]
    lines.append("")
    summary = {
        "settings": asdict(settings),
        "final_mean": {e: v.tolist() for e, v in final.items()},
        "classes": {e: dict(c) for e, c in dist.items()},
        "checks": [{"claim": c, "paper": p, "morpho": m, "agrees": ok} for c, p, m, ok in checks],
        "typical_agrees": typical_ok,
    }
    atomic_write(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    atomic_write(out / "report.md", "\n".join(lines))
    return out / "report.md"
