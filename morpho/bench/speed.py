"""`morpho bench speed`: microseconds per step, Python overhead, trials per second, GA
generation and paper-experiment wall time, and what skipping unneeded work saves.

Figures (one CSV each, `speed_*.csv`); the engine settings are every registered engine's knobs
(`Engine.knobs`) at 1/60 s and morpho's default, measured through the `World` API only:
- steps: per engine setting, on the walking quadruped: the bare engine step (`World.step`,
  timed one by one with the timer's own cost subtracted, the muscle lengths set outside the
  timing with `World.set_rest_lengths`), `World.advance` (step loop with the muscle lengths
  set), and a whole `run_scene` trial; us per simulated step, median of `repeats` with min and
  max; overhead = trial / bare step (goal <= 1.2);
- parallel: trials/s of experiment-3 genomes (100 s trials) with 1 worker and all cores, and
  the parallel efficiency rate_all / (cores * rate_1);
- generation: one GA generation of population 100 (a cold one, process pool start-up
  included, and a warm one), and experiment 3 for `exp3_generations` generations with the
  time of all 100 extrapolated from the per-generation mean when fewer were run;
- ablation: each "skip what a scene does not need" case against the same scene without the
  skip, on every engine to evolve with; seconds per trial and whether the fitness is the same;
  then each idea for fewer Python calls in the trial loop against the loop without it (CPU
  seconds of the thread), with its decision (`trial_loop_ablation`);
- trial loop: where a trial's CPU time goes (bare steps, driven lengths, muscle table, state
  reads, monitors) and the whole loop's ratio to the bare engine steps (goal <= 1.1).
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ..engines import (
    ENGINES,
    Box2DNumerics,
    Numerics,
    ReferenceNumerics,
    available_engines,
    check_engine,
    get_engine,
)
from ..evaluate import Evaluator, default_workers
from ..evolution import EvolutionSettings, evolve
from ..fitness import score
from ..ga import GASettings
from ..genome import GenomeLayout
from ..scene import Scene, build_scene, muscle_table
from ..trial import TrialMonitor, TrialSettings, _BatchSampler, run_batch, run_scene, sampled_steps
from .common import Progress, load_average, median_spread, pyplot, save_figure, timed, write_csv
from .scenes import Config, configs, default_config, experiment3, quadruped_scene, walking_scene

__all__ = ["run", "step_configs"]

DT = 1.0 / 60.0


def step_configs() -> list[Config]:
    """Every available engine's knobs at 1/60 s, and morpho's default setting."""
    return [*configs(DT), default_config()]


def _timer_cost() -> float:
    """Median cost [s] of one `perf_counter` pair around nothing."""
    pc = time.perf_counter
    samples = []
    for _ in range(2000):
        t0 = pc()
        samples.append(pc() - t0)
    return float(np.median(samples))


def _bare_step_time(scene: Scene, config: Config, table, n_steps: int, timer: float) -> float:
    """Seconds spent inside the engine's bare steps over n_steps (lengths set outside)."""
    world = get_engine(config.engine).build([scene], config.numerics)
    step, set_rest_lengths = world.step, world.set_rest_lengths
    pc, total = time.perf_counter, 0.0
    for i in range(n_steps):
        if table is not None:
            set_rest_lengths(table[i])
        t0 = pc()
        step()
        total += pc() - t0 - timer
    return total


def step_costs(sim_time: float, repeats: int, progress: Progress = None) -> list[dict]:
    """us per simulated step of the walking quadruped for every `step_configs` entry."""
    scene = walking_scene()
    cfgs = step_configs()
    timer = _timer_cost()
    rows = []
    for done, config in enumerate(cfgs):
        if progress:
            progress(done, len(cfgs), f"steps: {config.label}")
        t_sim = sim_time
        n = round(t_sim / config.numerics.dt)
        table = muscle_table([scene], config.numerics.dt, n)
        rows_list = table.tolist() if table is not None else None
        settings = TrialSettings(engine=config.engine, numerics=config.numerics, stretch_limit=1e9)
        bare, advance, trial = [], [], []
        for _ in range(repeats):
            bare.append(_bare_step_time(scene, config, rows_list, n, timer))
            world = get_engine(config.engine).build([scene], config.numerics)
            t0 = time.perf_counter()
            world.advance(n, table)
            t1 = time.perf_counter()
            result = run_scene(scene, t_sim, settings)
            advance.append(t1 - t0)
            trial.append((time.perf_counter() - t1) * n / result.steps)  # it may stop early
        row: dict[str, Any] = {
            "config": config.label,
            "engine": config.engine,
            "dt": config.numerics.dt,
        }
        for name, values in (("bare_step", bare), ("advance", advance), ("trial", trial)):
            med, lo, hi = median_spread(values) if values else (math.nan,) * 3
            row[f"{name}_us"] = round(1e6 * med / n, 3)
            row[f"{name}_us_min"] = round(1e6 * lo / n, 3)
            row[f"{name}_us_max"] = round(1e6 * hi / n, 3)
        row["overhead_ratio"] = round(row["trial_us"] / row["bare_step_us"], 3)
        row["repeats"] = repeats
        row["sim_time_s"] = t_sim
        row["load_1min"] = round(load_average(), 2)
        rows.append(row)
    return rows


def _genomes(n: int, seed: int = 0) -> tuple[np.ndarray, GenomeLayout]:
    robot = experiment3()
    layout = GenomeLayout.of(robot)
    rng = np.random.default_rng(seed)
    return rng.uniform(layout.low, layout.high, size=(n, layout.size)), layout


def parallel(trials_per_worker: int, trial_time: float, config: Config) -> list[dict]:
    """Trials per second with 1 worker and with all cores (pool start-up excluded)."""
    robot = experiment3()
    terms = tuple(robot.environment.fitness)
    settings = TrialSettings(engine=config.engine, numerics=config.numerics, trial_time=trial_time)
    rows, rate_1 = [], None
    for workers in sorted({1, default_workers()}):
        genomes, _ = _genomes(trials_per_worker * workers, seed=workers)
        with Evaluator(robot, settings, terms, workers) as evaluator:
            evaluator(genomes[:workers])  # start the pool and import everything
            (seconds,), _ = timed(functools.partial(evaluator, genomes), 1)
        rate = len(genomes) / seconds
        rate_1 = rate_1 or rate
        rows.append(
            {
                "config": config.label,
                "workers": workers,
                "trials": len(genomes),
                "trial_time_s": trial_time,
                "seconds": round(seconds, 3),
                "trials_per_s": round(rate, 3),
                "trials_per_s_per_core": round(rate / workers, 3),
                "parallel_efficiency": round(rate / (workers * rate_1), 3),
                "load_1min": round(load_average(), 2),
            }
        )
    return rows


def generations(
    population: int, trial_time: float, exp3_generations: int, config: Config, workers: int
) -> list[dict]:
    """Wall time of one GA generation (cold: pool start-up included; warm: the second
    generation) and of experiment 3 for `exp3_generations` generations (0: skipped)."""
    robot = experiment3()
    trial = TrialSettings(engine=config.engine, numerics=config.numerics, trial_time=trial_time)

    def run(n: int):
        settings = EvolutionSettings(
            generations=n, ga=GASettings(population=population), trial=trial, workers=workers
        )
        t0 = time.perf_counter()
        result = evolve(robot, settings)
        return time.perf_counter() - t0, result

    rows = []
    cold, result = run(2)
    warm = result.history[1].elapsed - result.history[0].elapsed
    common = {
        "config": config.label,
        "population": population,
        "trial_time_s": trial_time,
        "workers": workers,
    }
    rows.append(
        {
            "what": "generation, cold (pool start-up)",
            **common,
            "generations": 1,
            "seconds": round(cold - warm, 3),
            "seconds_per_100_generations": "",
        }
    )
    rows.append(
        {
            "what": "generation, warm",
            **common,
            "generations": 1,
            "seconds": round(warm, 3),
            "seconds_per_100_generations": "",
        }
    )
    if exp3_generations > 0:
        # Fewer than 100 generations: the first one (pool start-up) plus 99 at the mean of the
        # others; an overestimate, as later generations reach the goal sooner.
        seconds, result = run(exp3_generations)
        elapsed = [r.elapsed for r in result.history]
        if exp3_generations >= 100:
            estimate = seconds
        else:
            per = (elapsed[-1] - elapsed[0]) / max(1, exp3_generations - 1)
            estimate = seconds - elapsed[-1] + elapsed[0] + 99 * per
        rows.append(
            {
                "what": "experiment 3",
                **common,
                "generations": exp3_generations,
                "seconds": round(seconds, 2),
                "seconds_per_100_generations": round(estimate, 1),
            }
        )
    for row in rows:
        row["load_1min"] = round(load_average(), 2)
    return rows


def _fitness(scene: Scene, trial_time: float, settings: TrialSettings) -> float:
    return score(run_scene(scene, trial_time, settings), ("distance", "altitude"))[0]


def ablation(engine: str, trial_time: float, repeats: int) -> list[dict]:
    """Seconds per trial with each skip against the same scene without it. (k = 0 building no
    joints at all is a skip inside the engines, with no unskipped variant left to time: it
    saved 52 % per trial on box2d3 when it was introduced, commit 71fc77c.)"""
    plain = TrialSettings(engine=engine, stretch_limit=1e9)
    floating = quadruped_scene(floor=False, gravity=False, lift=1.0)
    still = replace(walking_scene(), muscle_R=np.zeros(8), active=np.array([], dtype=np.int64))
    # Not skipping: every muscle updated every step with its constant rest length L0.
    still_updated = replace(still, active=np.arange(8))
    cases = [
        ("no floor -> no ground body", floating, plain, replace(floating, floor=True), plain, True),
        (
            "no gravity -> no gravity work",
            floating,
            plain,
            replace(floating, gravity=np.array([0.0, -1e-12])),
            plain,
            # a float64 engine (the compiled ones) feels 1e-12 m/s^2: measured, not promised
            "" if ENGINES[engine].compiled else True,
        ),
        # Whether re-setting an unchanged rest length changes the state is the engine's
        # business (Box2D 3.1 zeroes the joint's warm-start impulse): measured, not promised.
        ("R*A = 0 -> no per-step muscle update", still, plain, still_updated, plain, ""),
        (
            "no trajectory recording",
            walking_scene(),
            plain,
            walking_scene(),
            replace(plain, record=True),
            True,
        ),
    ]
    rows = []
    for name, skip_scene, skip_settings, full_scene, full_settings, same_expected in cases:
        t_skip, f_skip = timed(
            functools.partial(_fitness, skip_scene, trial_time, skip_settings), repeats
        )
        t_full, f_full = timed(
            functools.partial(_fitness, full_scene, trial_time, full_settings), repeats
        )
        rows.append(
            {
                "engine": engine,
                "skip": name,
                "trial_time_s": trial_time,
                "skipped_s": round(float(np.median(t_skip)), 5),
                "not_skipped_s": round(float(np.median(t_full)), 5),
                "saving_percent": round(100 * (1 - np.median(t_skip) / np.median(t_full)), 1),
                "fitness_skipped": f_skip,
                "fitness_not_skipped": f_full,
                "same_fitness": f_skip == f_full,
                "same_expected": same_expected,
                "load_1min": round(load_average(), 2),
                "decision": "kept (in place)",
            }
        )
    return rows


def _thread_seconds(fn: Any, repeats: int) -> tuple[float, Any]:
    """Median CPU seconds of this thread over `repeats` calls of fn (the shared machine's
    other jobs do not count, as they do in wall time), and the last call's value."""
    times, out = [], None
    for _ in range(repeats):
        t0 = time.thread_time()
        out = fn()
        times.append(time.thread_time() - t0)
    return float(np.median(times)), out


def _loop(scenes: list[Scene], trial_time: float, settings: TrialSettings, variant: str):
    """`trial.run_batch`'s loop with one idea undone (`variant`): "" none, "per-robot sampling"
    (each monitor computes its own box and centre of mass), "muscle table" (rows computed for
    a world that ignores them). Returns the fitness of every robot."""
    numerics, dt = settings.numerics, settings.numerics.dt
    n_steps, every = round(trial_time / dt), round(settings.sample_interval / dt)
    world = get_engine(settings.engine).build(scenes, numerics)
    if variant == "muscle table":
        world.rest_lengths_from_eq3 = False
    monitors = [TrialMonitor(s, trial_time, settings) for s in scenes]
    sampler = _BatchSampler(monitors)
    for step in sampled_steps(world, scenes, dt, n_steps, every):
        positions = world.positions()
        if variant == "per-robot sampling":
            for monitor, pos in zip(monitors, positions, strict=True):
                if monitor.running:
                    monitor.sample(step, pos)
            if not any(m.running for m in monitors):
                break
        elif not sampler(step, positions):
            break
    return [score(m.result(), ("distance", "altitude"))[0] for m in monitors]


def _joint_lengths_by_map(world: Any, rows: np.ndarray) -> None:
    """`BatchWorld.advance` with the driven lengths set by map() over the property's setter
    (one C-level loop per step instead of a Python loop)."""
    from collections import deque

    fset = type(world._driven[0]).length.__set__
    drain: Any = deque(maxlen=0).extend
    step, args, driven = world._step_call, world._step_args, world._driven
    for row in rows.tolist():
        drain(map(fset, driven, row))
        step(*args)


def trial_loop_ablation(repeats: int, quick: bool = False) -> list[dict]:
    """Ideas for fewer Python calls per simulated second, each against the loop without it:
    seconds (CPU of the thread) per batch and whether the fitness is the same; `decision`
    says what was done with it and why."""
    robot = experiment3()
    layout = GenomeLayout.of(robot)
    genomes = np.random.default_rng(0).uniform(layout.low, layout.high, (100, layout.size))
    batch = 10 if quick else 100
    scenes = [build_scene(robot, layout.decode(g)) for g in genomes[:batch]]
    reference = TrialSettings(engine=check_engine(), numerics=ReferenceNumerics(max_step=1 / 120))
    trial_time = 1.0 if quick else 10.0
    rows = []

    def row(engine, idea, t_with, t_without, f_with, f_without, same_expected, decision):
        rows.append(
            {
                "engine": engine,
                "skip": idea,
                "trial_time_s": trial_time,
                "skipped_s": "" if t_with is None else round(t_with, 5),
                "not_skipped_s": "" if t_without is None else round(t_without, 5),
                "saving_percent": ""
                if t_with is None
                else round(100 * (1 - t_with / t_without), 1),
                "fitness_skipped": "" if f_with is None else float(np.median(f_with)),
                "fitness_not_skipped": "" if f_without is None else float(np.median(f_without)),
                "same_fitness": "" if f_with is None else f_with == f_without,
                "same_expected": same_expected,
                "load_1min": round(load_average(), 2),
                "decision": decision,
            }
        )

    for idea, variant, decision in (
        (
            f"batch of {batch}: boxes and centres of mass in 3 numpy calls",
            "per-robot sampling",
            "kept: same bits, fewer calls",
        ),
        (
            f"batch of {batch}: no muscle table for a world that follows eq. 3",
            "muscle table",
            "kept: the reference ignored the rows",
        ),
    ):
        t_with, f_with = _thread_seconds(lambda: _loop(scenes, trial_time, reference, ""), repeats)
        t_without, f_without = _thread_seconds(
            lambda v=variant: _loop(scenes, trial_time, reference, v), repeats
        )
        row(check_engine(), idea, t_with, t_without, f_with, f_without, True, decision)
    # Box2D 3.1: the driven joints' lengths; pyb2d3 has no call that sets many joints at once.
    box = TrialSettings()
    scene = scenes[0]
    n = round(trial_time / box.numerics.dt)
    table = muscle_table([scene], box.numerics.dt, n)
    assert table is not None
    every = round(box.sample_interval / box.numerics.dt)

    def advance(by_map: bool) -> np.ndarray:
        world = get_engine(box.engine).build([scene], box.numerics)
        for k in range(0, n, every):
            rows_k = table[k : k + every]
            _joint_lengths_by_map(world, rows_k) if by_map else world.advance(len(rows_k), rows_k)
        return world.positions()

    t_map, x_map = _thread_seconds(lambda: advance(True), repeats)
    t_loop, x_loop = _thread_seconds(lambda: advance(False), repeats)
    row(
        box.engine,
        "joint lengths set by map() over the property setter",
        t_map,
        t_loop,
        None,
        None,
        True,
        "rejected: within the noise, and the binding has no call for many joints"
        if bool(np.array_equal(x_map, x_loop))
        else "rejected: different trajectory",
    )
    # Reading the state at every step instead of at the samples (0.1 s): what reading only at
    # the samples saves.
    every_step = replace(box, sample_interval=box.numerics.dt)
    t_samples, f_samples = _thread_seconds(lambda: _loop([scene], trial_time, box, ""), repeats)
    t_steps, f_steps = _thread_seconds(lambda: _loop([scene], trial_time, every_step, ""), repeats)
    row(
        box.engine,
        "state read only at the samples (every 0.1 s), not every step",
        t_samples,
        t_steps,
        f_samples,
        f_steps,
        "",
        "kept (in place): the fitness terms are sampled every 0.1 s by definition",
    )
    row(
        "any",
        "end a trial once its fitness can no longer change",
        None,
        None,
        None,
        None,
        "",
        "in place where provable (goal reached, blow-up; speed_experiment_savings.csv); "
        "otherwise rejected: the terms are running extrema of a driven motion, which can "
        "change until the last sample",
    )
    row(
        "any",
        "fewer, larger steps (more substeps) at equal error",
        None,
        None,
        None,
        None,
        "",
        "rejected: box2d3 at 1/60 s with 8 substeps (the default's 1/480 s substep, half the "
        "Python calls) costs 12 % less CPU per trial but misses more (p90 |gap| 0.0064 vs "
        "0.0047, 3.4 % vs 2.4 % above 0.1 on the 379 non-chaotic genomes of `morpho bench "
        "fitness`; benchmarks/results/fitness_fewer_calls.csv)",
    )
    return rows


def trial_loop_costs(repeats: int, quick: bool = False) -> list[dict]:
    """Where a trial's CPU time goes, against the bare engine steps of the same batch: the
    step loop with the driven lengths set, the muscle table, the state reads, the monitors,
    and the whole `run_batch` (its ratio to the bare steps is the trial loop's overhead)."""
    robot = experiment3()
    layout = GenomeLayout.of(robot)
    genomes = np.random.default_rng(0).uniform(layout.low, layout.high, (100, layout.size))
    cases = [
        ("box2d3", 1, TrialSettings(stretch_limit=1e9)),
        ("box2d3", 10, TrialSettings(stretch_limit=1e9)),
        (
            check_engine(),
            100,
            TrialSettings(
                engine=check_engine(),
                numerics=ReferenceNumerics(max_step=1 / 120),
                stretch_limit=1e9,
            ),
        ),
    ]
    rows = []
    trial_time = 1.0 if quick else 10.0
    for engine, batch, settings in cases:
        if quick:
            batch = min(batch, 10)
        scenes = [build_scene(robot, layout.decode(g)) for g in genomes[:batch]]
        numerics = settings.numerics
        dt = numerics.dt
        n, every = round(trial_time / dt), round(settings.sample_interval / dt)
        table = muscle_table(scenes, dt, n)
        assert table is not None
        eng = get_engine(engine)

        def bare(eng=eng, scenes=scenes, numerics=numerics, n=n, every=every):
            world = eng.build(scenes, numerics)
            for _ in range(n // every):
                world.advance(every, None)

        def driven(eng=eng, scenes=scenes, numerics=numerics, n=n, every=every, table=table):
            world = eng.build(scenes, numerics)
            for k in range(n // every):
                world.advance(every, table[k * every : (k + 1) * every])

        world = eng.build(scenes, numerics)
        monitors = [TrialMonitor(s, trial_time, settings) for s in scenes]
        sampler = _BatchSampler(monitors)
        positions = world.positions()
        parts = {
            "bare engine steps": bare,
            "steps + driven lengths": driven,
            "muscle table": lambda s=scenes, dt=dt, n=n: muscle_table(s, dt, n),
            "state reads": lambda w=world, k=n // every: [w.positions() for _ in range(k)],
            "monitors": lambda k=n // every, e=every, f=sampler, x=positions: [
                f(e * (i + 1), x) for i in range(k)
            ],
            "run_batch (the trial loop)": lambda s=scenes, c=settings: run_batch(s, trial_time, c),
        }
        seconds = {name: _thread_seconds(fn, repeats)[0] for name, fn in parts.items()}
        for name, t in seconds.items():
            rows.append(
                {
                    "engine": engine,
                    "batch": batch,
                    "trial_time_s": trial_time,
                    "part": name,
                    "cpu_s_median": round(t, 5),
                    "us_per_robot_step": round(1e6 * t / (batch * n), 3),
                    "times_bare_steps": round(t / seconds["bare engine steps"], 3),
                    "repeats": repeats,
                    "load_1min": round(load_average(), 2),
                }
            )
    return rows


def experiment_savings(
    config: Config, generations_run: int, population: int, trial_time: float, workers: int
) -> list[dict]:
    """In an experiment-3 run: the share of genomes not simulated again (elites, copies) and
    the share of simulated time saved by stopping at the goal or a blow-up."""
    robot = experiment3()
    seen: list[set[bytes]] = []

    def count(record, state) -> None:
        seen.append({row.tobytes() for row in state.evaluated})

    settings = EvolutionSettings(
        generations=generations_run,
        ga=GASettings(population=population),
        trial=TrialSettings(engine=config.engine, numerics=config.numerics, trial_time=trial_time),
        workers=workers,
    )
    result = evolve(robot, settings, count)
    reused = sum(len(now & before) for before, now in zip(seen, seen[1:], strict=False))
    total = population * (generations_run - 1)
    layout = GenomeLayout.of(robot)
    durations = []
    for genome in result.final_population:
        trial = run_scene(build_scene(robot, layout.decode(genome)), trial_time, settings.trial)
        durations.append(trial.duration)
    return [
        {
            "config": config.label,
            "skip": "elites and duplicates not simulated again",
            "measured_on": f"experiment 3, {generations_run} generations x {population}",
            "share_of_trials_saved_percent": round(100 * reused / max(total, 1), 1),
        },
        {
            "config": config.label,
            "skip": "trial stops at the goal or a blow-up",
            "measured_on": f"experiment 3, final population of {population}",
            "share_of_trials_saved_percent": round(
                100 * (1 - sum(durations) / (len(durations) * trial_time)), 1
            ),
        },
    ]


def figure(rows: list[dict]) -> Any:
    """Bar chart of us per step (bare step, advance, trial) per engine setting."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.4), layout="constrained")
    x = np.arange(len(rows))
    for i, key in enumerate(("bare_step_us", "advance_us", "trial_us")):
        values = [r[key] for r in rows]
        err = [[r[key] - r[f"{key}_min"] for r in rows], [r[f"{key}_max"] - r[key] for r in rows]]
        ax.bar(x + (i - 1) * 0.27, values, 0.27, yerr=err, label=key.removesuffix("_us"))
    ax.set_xticks(x, [r["config"] for r in rows], rotation=30, ha="right")
    ax.set_yscale("log")  # the reference engine costs ~100x a Box2D step
    ax.set_ylabel("µs per simulated step")  # short: a longer label ran off the figure
    ax.set_title(
        f"walking quadruped, one core (load {rows[0]['load_1min']}); "
        "steps of 1/60 s unless labelled",
        fontsize=10,
    )
    ax.legend()
    return fig


def plot(rows: list[dict], path: Path) -> Path:
    """`figure(rows)` saved as PNG."""
    return save_figure(figure(rows), path)


#: The GA figures are measured for morpho's default settings (the setting `morpho bench
#: accuracy` selected, `accuracy.choose_default`) and for the default before it.
PREVIOUS = Config(
    "previous default: box2d 8/3 @ 1/60",
    "box2d",
    Box2DNumerics(dt=DT, velocity_iterations=8, position_iterations=3),
)


def run(
    out: Path,
    quick: bool = False,
    exp3_generations: int = 10,
    engine: str | None = None,
    progress: Progress = None,
) -> list[Path]:
    """Run every speed benchmark, write the CSVs and the PNG into `out`; returns the paths.

    exp3_generations: Generations of paper experiment 3 to time (0: skip, 100: the full run,
        minutes); fewer are extrapolated to 100.
    engine: The GA figures' engine; None: morpho's default engine and settings, and the
        previous default, box2d 8/3 @ 1/60 (PREVIOUS)."""
    if engine is None:
        ga_configs = [default_config(), PREVIOUS]
    else:
        ga_configs = [Config(engine, engine, Numerics())]
    workers = default_workers()
    if quick:
        sim_time, repeats, per_worker, trial_time, population = 2.0, 1, 2, 5.0, 8
        exp3_generations = min(exp3_generations, 0)
        ga_configs = ga_configs[:1]
    else:
        sim_time, repeats, per_worker, trial_time, population = 100.0, 5, 8, 100.0, 100
    total = 2 + 3 * len(ga_configs)
    done = 0

    def tick(what: str) -> None:
        nonlocal done
        if progress:
            progress(done, total, what)
        done += 1

    tick("µs per step")
    steps = step_costs(sim_time, repeats)
    paths = [write_csv(out / "speed_steps.csv", steps), plot(steps, out / "speed_steps.png")]
    par, gen, savings = [], [], []
    for config in ga_configs:
        tick(f"parallel: {config.label}")
        par += parallel(per_worker, trial_time, config)
        tick(f"generation: {config.label}")
        gen += generations(population, trial_time, exp3_generations, config, workers)
        tick(f"experiment savings: {config.label}")
        savings += experiment_savings(config, 3 if quick else 10, population, trial_time, workers)
    paths.append(write_csv(out / "speed_parallel.csv", par))
    paths.append(write_csv(out / "speed_generation.csv", gen))
    paths.append(write_csv(out / "speed_experiment_savings.csv", savings))
    tick("ablation")
    ablations = [
        row for e in available_engines("evolve") for row in ablation(e, trial_time / 5, repeats)
    ]
    ablations += trial_loop_ablation(repeats, quick)
    paths.append(write_csv(out / "speed_ablation.csv", ablations))
    paths.append(write_csv(out / "speed_trial_loop.csv", trial_loop_costs(repeats, quick)))
    if progress:
        progress(total, total, "done")
    return paths
