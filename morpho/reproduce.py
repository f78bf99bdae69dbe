"""Reproduce the paper's four experiments: repeated seeded runs, set beside the reported results.

`reproduce` runs every (experiment, seed) pair on one engine with `morpho.evolve` (one process
per run, runs in parallel) into OUT/ENGINE/expN/seedS/ (`report.write_run`), classifies every
individual of each final population on that engine (`behaviour`), and writes OUT/report.md from
*every* finished run of the same size in OUT, whatever engine it ran on: reproductions on two
engines into one folder are set side by side, claim by claim. Figures:

- fitness_expN.png: the population's mean fitness per generation, mean over seeds with the
  min-max band across seeds, one colour per engine (Figs 5, 6, 8, 10);
- behaviours.png: the behaviour classes of the final populations, pooled over seeds;
- typical_expN_ENGINE.png: a film strip of a typical individual: the fittest individual of the
  class most common among the top quarter (by fitness) of the pooled final populations.

The paper's claims checked (section 3.4): exp. 2 ends above exp. 1; exp. 3 ends near 0.97
(within `TOLERANCE_3`); exp. 4 stalls near 0.6 (within `TOLERANCE_4`); the typical behaviours
are jump, crawl, walk, run. Each is judged per engine; the report says whether it holds on
every engine, some or none. Beside them, each run's champions: the result it holds up, whether
the cross-check flagged it, and how many of its distinct champions were flagged or chaotic.
"""

from __future__ import annotations

import collections
import json
from collections.abc import Callable, Iterable
from concurrent.futures import as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import behaviour, bundled
from ._files import atomic_write, pyplot, read_json, save_figure
from .crosscheck import CHAOS_SHIFT, CHAOS_TOLERANCE
from .engines import DEFAULT_ENGINE, check_engine_name
from .errors import SettingsError, UnreadableFile
from .evaluate import sigint_blocked, worker_pool
from .evolution import EvolutionResult, EvolutionSettings, evolve, genome_key, is_crosscheck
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
    "run_folder",
    "size_warning",
    "write_report",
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
    """Which runs to make; None means the paper's value (Table 3). `engine`: what the runs
    evolve on (with its default step and, but on the reference itself, the default
    cross-check of every individual)."""

    experiments: tuple[int, ...] = (1, 2, 3, 4)
    seeds: int = 5
    generations: int | None = None
    population: int | None = None
    trial_time: float | None = None
    workers: int = 1
    morphology: str = "quadruped"
    scheduler: str | None = None  # evaluate on this Dask cluster (runs go one after another)
    engine: str = DEFAULT_ENGINE

    def __post_init__(self) -> None:
        bad = [e for e in self.experiments if e not in EXPERIMENTS]
        if bad or not self.experiments:
            raise SettingsError(
                f"experiments: must be among {sorted(EXPERIMENTS)}, got {bad or '[]'}"
            )
        if self.seeds < 1 or self.workers < 1:
            raise SettingsError("seeds and workers: must be >= 1")
        check_engine_name(self.engine, "engine")

    def size(self) -> dict[str, Any]:
        """What makes runs comparable in one report: the robot and the run size."""
        return {
            "morphology": self.morphology,
            "generations": self.generations,
            "population": self.population,
            "trial_time": self.trial_time,
        }


def run_folder(out: Path, engine: str, exp: int, seed: int) -> Path:
    """The run folder of one (engine, experiment, seed) of a reproduction in `out`."""
    return Path(out) / engine / f"exp{exp}" / f"seed{seed}"


def population_behaviour(
    robot: Morphology, genomes: np.ndarray, trial: TrialSettings
) -> tuple[list[str], list[dict[str, Any]]]:
    """Behaviour class and descriptors of each genome, from trials recorded at 30 Hz with
    `trial`'s settings (the engine the runs evolved on)."""
    layout = GenomeLayout.of(robot)
    classes, descriptors = [], []
    for genome in genomes:
        recorded = record_trial(robot, layout.decode(genome), trial)
        d = behaviour.describe(robot, recorded)
        classes.append(behaviour.classify(d))
        descriptors.append(d.as_dict())
    return classes, descriptors


def champions(result: EvolutionResult) -> dict[str, Any]:
    """The run's held-up result and what its cross-check and chaos tests said of its
    champions (distinct genomes): checked against the reference, flagged, chaos-tested,
    chaotic; with the last generation's population cross-check (None where not run)."""
    genome = result.chosen_genome
    check = result.check_of(genome)
    distinct = {genome_key(r.best_genome) for r in result.history}
    records = [result.checks[k] for k in distinct if k in result.checks]
    last = result.history[-1]
    population = None
    if np.isfinite(last.gap_median):
        population = {
            "gap_median": last.gap_median,
            "gap_p90": last.gap_p90,
            "gap_over_tolerance": last.gap_over,
            "rank_correlation": last.rank_correlation,
        }
    return {
        "result": {
            "fitness": result.chosen.fitness,
            "generation": result.chosen_generation,
            "reference_fitness": check["reference_fitness"] if is_crosscheck(check) else None,
            "flagged": result.is_flagged(genome),
            "chaotic": result.is_chaotic(genome),
            "class": result.behaviour_of(genome)["class"],
        },
        "distinct": len(distinct),
        "crosschecked": sum(map(is_crosscheck, records)),
        "flagged": sum("fitness_gap" in c["flags"] for c in records),
        "chaos_tested": sum("chaos" in c for c in records),
        "chaotic": sum(bool(c.get("chaos", {}).get("chaotic")) for c in records),
        "population_gap": population,
    }


def _key(exp: int, seed: int, s: ReproduceSettings) -> dict[str, Any]:
    return {"experiment": exp, "seed": seed, "engine": s.engine, **s.size()}


def _read_result(folder: Path) -> tuple[dict[str, Any], dict[str, Any]] | None:
    """(key, result summary) of the finished run in `folder`, read through the bounded reader;
    None where there is none (or it is not one of morpho's)."""
    try:
        saved = read_json(folder / "result.json")
        key, result = saved["key"], saved["result"]
    except (UnreadableFile, TypeError, KeyError):
        return None
    return (key, result) if isinstance(key, dict) else None


def _run_one(exp: int, seed: int, s: ReproduceSettings, out: str) -> dict[str, Any]:
    """One evolution run, its run folder, and the behaviour of its final population. A run
    whose folder already holds the result of the same settings is not run again, so an
    interrupted reproduction continues where it stopped."""
    folder = run_folder(Path(out), s.engine, exp, seed)
    key = _key(exp, seed, s)
    cached = _read_result(folder)
    if cached is not None and cached[0] == key:  # a result of this very run
        return cached[1]
    robot = apply_experiment(bundled.load(s.morphology), exp)
    trial = TrialSettings(engine=s.engine, trial_time=s.trial_time)
    settings = EvolutionSettings.of(
        exp,
        generations=s.generations,
        population=s.population,
        trial=trial,
        seed=seed,
        scheduler=s.scheduler,
    )
    result = evolve(robot, settings)
    folder.mkdir(parents=True, exist_ok=True)
    write_run(result, folder, {"experiment": exp, "morphology_source": s.morphology})
    classes, descriptors = population_behaviour(robot, result.final_population, trial)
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
        "engine": s.engine,
        "mean": [r.mean for r in result.history],
        "best": [r.best for r in result.history],
        "champions": champions(result),
        "wall_time_s": result.wall_time,
        **population,
    }
    atomic_write(folder / "result.json", json.dumps({"key": key, "result": summary}) + "\n")
    return summary


#: Colours of the engines in the figures, in report order.
_ENGINE_COLOURS = ("C0", "C1", "C2", "C4")


def fitness_figure(exp: int, by_engine: dict[str, list[dict]]) -> Any:
    """The population's mean fitness per generation, mean over seeds with the min-max band,
    one colour per engine (`by_engine`: engine -> its runs of experiment `exp`)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.6), dpi=110)
    for colour, (engine, runs) in zip(_ENGINE_COLOURS, by_engine.items(), strict=False):
        mean = np.array([r["mean"] for r in runs])
        best = np.array([r["best"] for r in runs])
        g = np.arange(mean.shape[1])
        label = f"{engine}, {len(runs)} seeds"
        ax.fill_between(g, mean.min(0), mean.max(0), color=colour, alpha=0.2)
        ax.plot(g, mean.mean(0), color=colour, lw=2, label=f"{label}: average (band: min-max)")
        ax.plot(g, best.mean(0), color=colour, lw=1, ls="--", label=f"{label}: best")
    ax.set_xlabel("generation")
    ax.xaxis.get_major_locator().set_params(integer=True)  # no generation 0.5
    ax.set_ylabel(" × ".join(EXPERIMENTS[exp].fitness))
    ax.set_ylim(0, 1.02)
    ax.set_title(f"experiment {exp}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6, loc="lower right")
    fig.tight_layout()
    return fig


def _plot_behaviours(
    dist: dict[tuple[str, int], collections.Counter], engines: list[str], path: Path
) -> None:
    plt = pyplot()
    cells = sorted(dist, key=lambda c: (c[1], engines.index(c[0])))
    fig, ax = plt.subplots(figsize=(max(5.5, 1.0 * len(cells) + 2.5), 3.4), dpi=110)
    bottom = np.zeros(len(cells))
    labels = [f"exp {e}\n{engine}" for engine, e in cells]
    for name in behaviour.CLASSES:
        share = np.array([dist[c][name] / max(sum(dist[c].values()), 1) for c in cells])
        ax.bar(labels, share, bottom=bottom, color=behaviour.CLASS_COLOURS[name], label=name)
        bottom += share
    ax.set_ylabel("share of final population")
    ax.tick_params(axis="x", labelsize=7)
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


def size_warning(settings: ReproduceSettings, seeds: int | None = None) -> str | None:
    """A warning when the runs are smaller than the paper's (Table 3) or there is one seed
    (`seeds`: the fewest of any experiment, default `settings.seeds`), naming what is smaller;
    None at the paper's size with several seeds."""
    small = [
        f"{name.replace('_', ' ')} {value:g} (paper {PAPER_SIZE[name]:g})"
        for name in PAPER_SIZE
        if (value := getattr(settings, name)) is not None and value < PAPER_SIZE[name]
    ]
    if (settings.seeds if seeds is None else seeds) < 2:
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
    """Run the experiments on `settings.engine`, write their run folders, and OUT/report.md
    from every finished run of the same size in OUT (`write_report`); return the report's path.

    on_run_done(done, total) is called as each (experiment, seed) run finishes.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tasks = [(e, seed) for e in settings.experiments for seed in range(settings.seeds)]
    finished = 0

    def done() -> None:
        nonlocal finished
        finished += 1
        if on_run_done:
            on_run_done(finished, len(tasks))

    if settings.workers > 1 and settings.scheduler is None:
        with worker_pool(settings.workers) as pool:  # workers ignore Ctrl-C, die with us
            with sigint_blocked():  # the workers start as the tasks are submitted
                futures = [pool.submit(_run_one, e, s, settings, str(out)) for e, s in tasks]
            for future in as_completed(futures):
                future.result()
                done()
    else:
        for task in tasks:
            _run_one(*task, settings, str(out))
            done()
    return write_report(settings, out)


def _finished_runs(settings: ReproduceSettings, out: Path) -> dict[str, dict[int, list[dict]]]:
    """engine -> experiment -> the finished runs (result summaries, by seed) in `out` of the
    same size as `settings`; the default engine first, then the others by name."""
    found: dict[str, dict[int, list[dict]]] = {}
    for engine_dir in sorted(p for p in out.iterdir() if p.is_dir()):
        for e in EXPERIMENTS:
            runs = []
            for seed_dir in sorted(
                (engine_dir / f"exp{e}").glob("seed*"), key=lambda p: p.name.zfill(12)
            ):
                cached = _read_result(seed_dir)
                if cached is None:
                    continue  # not a finished run (or not one of morpho's)
                key, result = cached
                if seed_dir.name != f"seed{key.get('seed')}":
                    continue  # a copy (seed0-backup), not the run of its folder
                if key.get("engine") != engine_dir.name or key.get("experiment") != e:
                    continue
                if {k: key.get(k) for k in settings.size()} == settings.size():
                    runs.append(result)
            if runs:
                found.setdefault(engine_dir.name, {})[e] = runs
    return {name: found[name] for name in _engine_order(found)}


def _engine_order(names: Iterable[str]) -> list[str]:
    """The default engine first, then the others by name."""
    return sorted(names, key=lambda name: (name != DEFAULT_ENGINE, name))


def _holds(verdicts: dict[str, bool], engines: list[str]) -> str:
    """Where a claim holds, of the `engines` of the report (`verdicts`: engine -> holds, for
    the engines it was judged on): 'yes'/'no' with one engine; 'on both', 'on box2d3 only',
    'on neither' ...; an engine that did not run the claim's experiments is named as such."""
    holding = [g for g in engines if verdicts.get(g)]
    failing = [g for g in engines if g in verdicts and not verdicts[g]]
    missing = [g for g in engines if g not in verdicts]
    if len(engines) == 1:
        return "yes" if holding else "**no**"
    if not missing:
        if not failing:
            return "on both" if len(engines) == 2 else "on every engine"
        if not holding:
            return "**on neither**" if len(engines) == 2 else "**on none**"
        return "on " + ", ".join(holding) + " only"
    parts = [f"on {', '.join(holding)}"] if holding else []
    parts += [f"**not on {', '.join(failing)}**"] if failing else []
    return "; ".join(parts) + f" ({', '.join(missing)}: not run)"


def _old_layout(out: Path) -> list[Path]:
    """Run folders of morpho <= 0.2's layout (OUT/expN/seedS), which the report does not read:
    they ran on the Box2D mappings before issue 11's fixes."""
    return sorted(p.parent for p in out.glob("exp*/seed*/result.json"))


def _nanmean(values: list[float], fmt: str) -> str:
    """The mean of the finite values, formatted; '—' if there is none."""
    v = np.asarray(values, dtype=float)
    return f"{v[np.isfinite(v)].mean():{fmt}}" if np.isfinite(v).any() else "—"


def _mean_sd(values: list[float] | np.ndarray) -> str:
    v = np.asarray(values, dtype=float)
    return f"{v.mean():.3f} ± {v.std():.3f}" if len(v) > 1 else f"{v.mean():.3f} (one seed)"


def write_report(settings: ReproduceSettings, out: Path) -> Path:
    """OUT/report.md, its figures and OUT/summary.json from every finished run of the same size
    as `settings` in OUT (`_finished_runs`), engines side by side; return the report's path."""
    out = Path(out)
    runs = _finished_runs(settings, out)
    if not runs:
        raise SettingsError(f"{out}: no finished run of this size ({settings.size()}) to report")
    engines = list(runs)
    exps = sorted({e for by_exp in runs.values() for e in by_exp})
    # Each engine's own warning (its fewest seeds): one small cell does not mark the others.
    warnings = {
        g: size_warning(settings, min(len(r) for r in by_exp.values()))
        for g, by_exp in runs.items()
    }
    final = {
        engine: {e: np.array([r["mean"][-1] for r in rs]) for e, rs in by_exp.items()}
        for engine, by_exp in runs.items()
    }
    dist = {
        (engine, e): collections.Counter(c for r in rs for c in r["classes"])
        for engine, by_exp in runs.items()
        for e, rs in by_exp.items()
    }
    size = settings.size()
    cells = ", ".join(
        f"{engine}: " + ", ".join(f"exp. {e} × {len(rs)}" for e, rs in by_exp.items())
        for engine, by_exp in runs.items()
    )
    lines = [
        "# morpho reproduction of Uehara, Yokoi & Kakazu, section 3.4",
        "",
        f"Morphology `{size['morphology']}`; generations {size['generations'] or 'Table 3 (100)'}"
        f", population {size['population'] or 'Table 3 (100)'}, trial time "
        f"{size['trial_time'] or 'Table 3 (100 s)'}. Seeds per experiment and engine: {cells}. "
        "Each engine at its default step; on every engine but the reference itself every "
        "individual is also scored on the reference (`--crosscheck all`). Run folders: "
        "`ENGINE/expN/seedS/`.",
        "",
    ]
    for g, warning in warnings.items():
        if warning:
            lines += [f"{g}: {warning}" if len(engines) > 1 else warning, ""]
    old = _old_layout(out)
    if old:
        lines += [
            f"Not read: {len(old)} run folder(s) of morpho <= 0.2's layout (`expN/seedS/`), "
            "made with the Box2D mappings before issue 11's fixes.",
            "",
        ]
    head = " | ".join(engines)
    lines += ["## Average fitness (Figs 5, 6, 8, 10)", ""]
    for e in exps:
        by_engine = {engine: runs[engine][e] for engine in engines if e in runs[engine]}
        save_figure(fitness_figure(e, by_engine), out / f"fitness_exp{e}.png")
        lines.append(f"![experiment {e}](fitness_exp{e}.png)")
    lines += [
        "",
        "Final average fitness, mean ± sd over seeds (runs not made: —):",
        "",
        f"| exp | paper | {head} |",
        "|---|---|" + "---|" * len(engines),
    ]
    for e in exps:
        values = [_mean_sd(final[g][e]) if e in final[g] else "—" for g in engines]
        lines.append(f"| {e} | {PAPER[e]['final_mean']} | " + " | ".join(values) + " |")

    verdicts = {engine: _verdicts(final[engine]) for engine in engines}
    claims: dict[str, dict[str, Any]] = {}
    for engine, checks in verdicts.items():
        for claim, paper, morpho, ok in checks:
            entry = claims.setdefault(claim, {"paper": paper, "morpho": {}, "agrees": {}})
            entry["morpho"][engine] = morpho
            entry["agrees"][engine] = ok

    def small(judged: Iterable[str]) -> str:
        return " (too small a run to tell)" if any(warnings[g] for g in judged) else ""

    lines += [
        "",
        "## The paper's claims",
        "",
        f"| claim | paper | {head} | holds |",
        "|---|---|" + "---|" * len(engines) + "---|",
    ]
    for claim, c in claims.items():
        values = [
            (c["morpho"][g] + ("" if c["agrees"][g] else " (no)")) if g in c["morpho"] else "—"
            for g in engines
        ]
        lines.append(
            f"| {claim} | {c['paper']} | "
            + " | ".join(values)
            + f" | {_holds(c['agrees'], engines)}{small(c['agrees'])} |"
        )

    _plot_behaviours(dist, engines, out / "behaviours.png")
    lines += [
        "",
        "## Behaviour of the final populations (Figs 4, 7, 9, 11)",
        "",
        "Classes from `morpho.behaviour.classify` (docs/behaviour.md), each population "
        "classified on the engine it evolved on; *stand* and *tumble* are morpho's additions "
        "to the paper's jump, crawl, walk and run.",
        "",
        "![behaviour classes](behaviours.png)",
        "",
        "| exp | engine | classes (share of all final individuals) | typical (top quarter) "
        "| paper's typical | agrees |",
        "|---|---|---|---|---|---|",
    ]
    typical: dict[int, dict[str, bool]] = {}
    pictures = []
    robot = bundled.load(settings.morphology)
    for e in exps:
        robot_e = apply_experiment(robot, e)
        layout = GenomeLayout.of(robot_e)
        for engine in engines:
            if e not in runs[engine]:
                continue
            total = sum(dist[engine, e].values())
            shares = ", ".join(f"{c} {n / total:.0%}" for c, n in dist[engine, e].most_common())
            label, i, j = _typical(runs[engine][e])
            ok = label == PAPER[e]["behaviour"]
            typical.setdefault(e, {})[engine] = ok
            run = runs[engine][e][i]
            params = layout.decode(np.array(run["genomes"][j]))
            trial = record_trial(
                robot_e, params, TrialSettings(engine=engine, trial_time=settings.trial_time)
            )
            name = f"typical_exp{e}_{engine}.png"
            film_strip(
                robot_e,
                params,
                out / name,
                trial=trial,
                title=f"experiment {e} on {engine}, seed {run['seed']}: {label}, "
                f"fitness {run['fitness'][j]:.3f}",
            )
            pictures.append(f"![typical individual, experiment {e}, {engine}]({name})")
            lines.append(
                f"| {e} | {engine} | {shares} | {label} | {PAPER[e]['behaviour']} | "
                f"{'yes' if ok else '**no**'}{small([engine])} |"
            )
    lines += ["", *pictures]
    lines += [
        "",
        "| exp | typical behaviour is the paper's |",
        "|---|---|",
        *[f"| {e} | {_holds(typical[e], engines)}{small(typical[e])} |" for e in exps],
    ]

    lines += [
        "",
        "## Champions: cross-check and chaos",
        "",
        "Per run, the result it holds up (the fittest champion the cross-check did not flag) "
        "and its distinct champions (one per generation's best genome): cross-checked "
        "against the reference (every engine but the reference; flagged: fitness gap above "
        "the tolerance) and chaos-tested (fitness moves by more than "
        f"{CHAOS_TOLERANCE} with the start moved by {CHAOS_SHIFT:g} m or at half the step; "
        "every engine). Population: the last generation's cross-check, median and 90th "
        "percentile |gap|, share above the tolerance, Spearman rank correlation, mean over "
        "seeds (— where undefined, e.g. a population of equal fitness has no rank "
        "correlation).",
        "",
        "| exp | engine | result fitness | on the reference | results flagged / chaotic "
        "| champions flagged | champions chaotic | population gap (median, p90, > tol, ρ) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    champion_summary: dict[str, dict[int, Any]] = {}
    for e in exps:
        for engine in engines:
            if e not in runs[engine]:
                continue
            ch = [r["champions"] for r in runs[engine][e]]
            res = [c["result"] for c in ch]
            ref = [r["reference_fitness"] for r in res if r["reference_fitness"] is not None]
            gaps = [c["population_gap"] for c in ch if c["population_gap"]]
            pop = "—"
            if gaps:
                pop = ", ".join(
                    _nanmean([g[k] for g in gaps], fmt)
                    for k, fmt in (
                        ("gap_median", ".4f"),
                        ("gap_p90", ".3f"),
                        ("gap_over_tolerance", ".0%"),
                        ("rank_correlation", ".2f"),
                    )
                )
            n = len(ch)
            row = {
                "result_fitness": [r["fitness"] for r in res],
                "reference_fitness": ref,
                "results_flagged": sum(bool(r["flagged"]) for r in res),
                "results_chaotic": sum(bool(r["chaotic"]) for r in res),
                "champions": sum(c["distinct"] for c in ch),
                "crosschecked": sum(c["crosschecked"] for c in ch),
                "flagged": sum(c["flagged"] for c in ch),
                "chaos_tested": sum(c["chaos_tested"] for c in ch),
                "chaotic": sum(c["chaotic"] for c in ch),
            }
            champion_summary.setdefault(engine, {})[e] = row
            flagged = f"{row['flagged']} of {row['crosschecked']}" if row["crosschecked"] else "—"
            lines.append(
                f"| {e} | {engine} | {_mean_sd(row['result_fitness'])} | "
                f"{_mean_sd(ref) if ref else '—'} | "
                f"{row['results_flagged']} / {row['results_chaotic']} of {n} | {flagged} | "
                f"{row['chaotic']} of {row['chaos_tested']} | {pop} |"
            )

    disagree = [
        f"- {claim}: the paper says {c['paper']}, morpho gets "
        + ", ".join(f"{c['morpho'][g]} on {g}" for g in engines if g in c["morpho"])
        + "."
        for claim, c in claims.items()
        if not all(c["agrees"].values())
    ]
    for e in exps:
        for engine, ok in typical.get(e, {}).items():
            if not ok:
                disagree.append(
                    f"- experiment {e} on {engine}: the paper's typical behaviour is "
                    f"{PAPER[e]['behaviour']}, morpho's is {_typical(runs[engine][e])[0]}."
                )
    lines += ["", "## Where morpho disagrees with the paper", ""]
    lines += disagree or ["- nowhere, on the claims checked above."]
    lines.append("")
    summary = {
        "size": settings.size(),
        "experiments": exps,
        "engines": engines,
        "seeds": {g: {e: len(rs) for e, rs in by_exp.items()} for g, by_exp in runs.items()},
        "final_mean": {g: {e: v.tolist() for e, v in f.items()} for g, f in final.items()},
        "classes": {g: {e: dict(dist[g, e]) for e in runs[g]} for g in engines},
        "checks": [
            {"claim": claim, "paper": c["paper"], "morpho": c["morpho"], "agrees": c["agrees"]}
            for claim, c in claims.items()
        ],
        "typical_agrees": typical,
        "champions": champion_summary,
    }
    atomic_write(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    atomic_write(out / "report.md", "\n".join(lines))
    return out / "report.md"
