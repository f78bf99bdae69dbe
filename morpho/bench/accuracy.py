"""`morpho bench accuracy`: a work-precision study (error against cost) of every engine.

Settings: each registered engine's knobs (`Engine.knobs`: Box2D 2.3 velocity/position
iterations, Box2D 3.1 substeps, Chipmunk's 10 iterations, the reference RK4 with its internal
step equal to the step) at every step of `DTS`. Scenes:
- robots: the walking quadruped on the floor (fixed genome), the driven quadruped in zero
  gravity without a floor (contact-free), the caterpillar crawling; error against the
  reference engine run converged (RK4 at an internal step of `CONVERGED_STEP`), whose own error
  is estimated as its distance from the same run at twice that step (`reference_self_error`);
- closed-form cases (`morpho.analytic`): error against the exact solution, relative to the
  size of the motion.
Errors: RMS over samples (every 0.1 s; 0.05 s for closed-form cases) and masses of the position
error [m]; final centre-of-mass error [m]; fitness (distance x altitude over the horizon) error,
absolute and relative. Cost: wall time per simulated second [ms/s], median of `repeats` runs
with min and max. A setting is on the Pareto front of a scene when no other setting is both
cheaper and more accurate (by RMS position error).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import numpy as np

from .. import analytic
from ..engines import ENGINES, ReferenceNumerics, available_engines, check_engine, get_engine
from ..fitness import score
from ..scene import Scene
from ..trial import TrialResult, TrialSettings, run_scene
from .common import Progress, load_average, median_spread, pyplot, save_figure, timed, write_csv
from .scenes import Config, caterpillar_scene, fraction, quadruped_scene, walking_scene

__all__ = ["DTS", "choose_default", "configs", "run"]

DTS = (1 / 30, 1 / 60, 1 / 120, 1 / 240, 1 / 480, 1 / 960)
#: Internal RK4 step [s] of the converged reference run.
CONVERGED_STEP = 1 / 7680
T = TypeVar("T")

#: Fitness error below which a setting is accurate enough to evolve with (relative).
FITNESS_TOLERANCE = 0.01


def configs(dts: tuple[float, ...] = DTS, quick: bool = False) -> list[Config]:
    """Every (engine knob, step) pair, labelled "ENGINE KNOB @ 1/N"; `quick`: one knob per
    engine."""
    out = []
    for engine in available_engines():
        knobs = get_engine(engine).knobs
        for knob in list(knobs(dts[0]))[: 1 if quick else None]:
            out += [
                Config(f"{engine} {knob} @ {fraction(dt)}", engine, knobs(dt)[knob]) for dt in dts
            ]
    return out


def _robot_scenes(horizon: float) -> dict[str, tuple[Scene, float]]:
    return {
        "quadruped walking": (walking_scene(), horizon),
        "quadruped floating": (quadruped_scene(floor=False, gravity=False), horizon),
        "caterpillar": (caterpillar_scene(), horizon),
    }


def _trial(scene: Scene, horizon: float, config: Config) -> TrialResult:
    settings = TrialSettings(engine=config.engine, numerics=config.numerics, record=True)
    return run_scene(scene, horizon, settings)


def _fitness(result: TrialResult) -> float:
    return score(result, ("distance", "altitude"))[0]


def _com(trajectory: np.ndarray, scene: Scene) -> np.ndarray:
    return scene.weights @ trajectory[-1]


def _cost(run: Callable[[], T], sim_time: float, repeats: int) -> tuple[float, float, float, T]:
    """(median, min, max) wall ms per simulated second over `repeats` calls, and a result."""
    times, out = timed(run, repeats)
    med, lo, hi = median_spread([1e3 * t / sim_time for t in times])
    return med, lo, hi, out


def _robot_rows(
    horizon: float,
    cfgs: list[Config],
    repeats: int,
    converged_step: float,
    progress: Progress,
    done: int,
    total: int,
) -> tuple[list[dict], int]:
    rows = []
    for scene_name, (scene, t_end) in _robot_scenes(horizon).items():
        ref_cfg = Config(
            "reference converged",
            check_engine(),
            ReferenceNumerics(dt=1 / 60, max_step=converged_step),
        )
        check_cfg = Config(
            "reference converged x2",
            check_engine(),
            ReferenceNumerics(dt=1 / 60, max_step=2 * converged_step),
        )
        ref = _trial(scene, t_end, ref_cfg)
        check = _trial(scene, t_end, check_cfg)
        # First-order convergence (contacts): the gap to the run at twice the step bounds the
        # converged run's own error.
        ref_trajectory = ref.recording()[1]
        gap = check.recording()[1] - ref_trajectory
        self_error = float(np.sqrt(np.mean(np.sum(gap**2, -1))))
        f_ref = _fitness(ref)
        for config in cfgs:
            if progress:
                progress(done, total, f"{scene_name}: {config.label}")
            done += 1
            med, lo, hi, result = _cost(
                functools.partial(_trial, scene, t_end, config), t_end, repeats
            )
            row = {
                "scene": scene_name,
                "kind": "robot",
                "config": config.label,
                "knob": config.knob,
                "engine": config.engine,
                "dt": config.numerics.dt,
                "horizon_s": t_end,
                "cost_ms_per_s": round(med, 4),
                "cost_min": round(lo, 4),
                "cost_max": round(hi, 4),
                "repeats": repeats,
                "blowup": result.blowup or "",
            }
            trajectory = result.recording()[1]
            if result.blowup or trajectory.shape != ref_trajectory.shape:
                row.update(
                    rms_position_error=math.nan,
                    final_com_error=math.nan,
                    fitness_error=math.nan,
                    fitness_rel_error=math.nan,
                )
            else:
                gap = trajectory - ref_trajectory
                f = _fitness(result)
                row.update(
                    rms_position_error=float(np.sqrt(np.mean(np.sum(gap**2, -1)))),
                    final_com_error=float(np.linalg.norm(_com(gap, scene))),
                    fitness_error=abs(f - f_ref),
                    # No fitness to speak of (the floating robot stays put): no relative error.
                    fitness_rel_error=abs(f - f_ref) / f_ref if f_ref > 1e-6 else math.nan,
                )
            row.update(
                reference_fitness=f_ref,
                reference_self_error=self_error,
                load_1min=round(load_average(), 2),
            )
            rows.append(row)
    return rows, done


def _case_rows(
    cfgs: list[Config], repeats: int, progress: Progress, done: int, total: int
) -> tuple[list[dict], int]:
    rows = []
    for case in analytic.cases():
        weights = case.scene.weights
        for config in cfgs:
            if progress:
                progress(done, total, f"{case.name}: {config.label}")
            done += 1
            med, lo, hi, result = _cost(
                functools.partial(analytic.run_case, case, config.engine, config.numerics),
                case.duration,
                repeats,
            )
            gap = result.positions - case.exact(result.times)
            rms = float(np.sqrt(np.mean(np.sum(gap**2, -1)))) / case.scale
            rows.append(
                {
                    "scene": case.name,
                    "kind": "closed form",
                    "config": config.label,
                    "knob": config.knob,
                    "engine": config.engine,
                    "dt": config.numerics.dt,
                    "horizon_s": case.duration,
                    "cost_ms_per_s": round(med, 4),
                    "cost_min": round(lo, 4),
                    "cost_max": round(hi, 4),
                    "repeats": repeats,
                    "blowup": "" if np.isfinite(gap).all() else "non_finite",
                    "rms_position_error": rms if np.isfinite(rms) else math.nan,
                    "final_com_error": float(np.linalg.norm(weights @ gap[-1])) / case.scale,
                    "fitness_error": math.nan,
                    "fitness_rel_error": math.nan,
                    "reference_fitness": math.nan,
                    "reference_self_error": 0.0,
                    "load_1min": round(load_average(), 2),
                }
            )
    return rows, done


def mark_pareto(rows: list[dict]) -> None:
    """Set `pareto` on each row: no row of the same scene is cheaper and more accurate."""
    for row in rows:
        e, c = row["rms_position_error"], row["cost_ms_per_s"]
        row["pareto"] = bool(np.isfinite(e)) and not any(
            o["scene"] == row["scene"]
            and np.isfinite(o["rms_position_error"])
            and o["cost_ms_per_s"] <= c
            and o["rms_position_error"] <= e
            and o is not row
            and (o["cost_ms_per_s"] < c or o["rms_position_error"] < e)
            for o in rows
        )


def choose_default(rows: list[dict], tolerance: float = FITNESS_TOLERANCE) -> dict | None:
    """The cheapest setting of the engines to evolve with (registry role "evolve": box2d,
    box2d3) whose fitness error on the caterpillar is below `tolerance`; None if none qualifies.

    The caterpillar is the robot scene whose fitness is well conditioned (its error falls with
    the step); the walking quadruped's gait bifurcates within 10 s, so its fitness error is
    large and erratic for every Box2D setting under 10 ms per simulated second.
    """
    ok = [
        r
        for r in rows
        if r["scene"] == "caterpillar"
        and ENGINES[r["engine"]].role == "evolve"
        and np.isfinite(r["fitness_rel_error"])
        and r["fitness_rel_error"] < tolerance
    ]
    return min(ok, key=lambda r: r["cost_ms_per_s"], default=None)


def plot(rows: list[dict], path: Path, metric: str = "rms_position_error") -> Path:
    """Log-log error against cost: a panel per scene, a line per engine knob (points: steps),
    the Pareto front in black, the converged reference's own error dashed."""
    plt = pyplot()
    scenes = list(dict.fromkeys(r["scene"] for r in rows))
    if metric != "rms_position_error":
        scenes = [s for s in scenes if any(np.isfinite(r[metric]) for r in rows if r["scene"] == s)]
    cols = min(3, len(scenes))
    nrows = math.ceil(len(scenes) / cols)
    fig, axes = plt.subplots(
        nrows, cols, figsize=(5 * cols, 4 * nrows), squeeze=False, layout="constrained"
    )
    knobs = list(dict.fromkeys(r["knob"] for r in rows))
    colours = {k: plt.cm.tab10(i % 10) for i, k in enumerate(knobs)}
    for ax, scene in zip(axes.flat, scenes, strict=False):
        mine = [r for r in rows if r["scene"] == scene and np.isfinite(r[metric]) and r[metric] > 0]
        for knob in knobs:
            pts = sorted((r["cost_ms_per_s"], r[metric]) for r in mine if r["knob"] == knob)
            if pts:
                ax.plot(*zip(*pts, strict=True), "o-", ms=3, color=colours[knob], label=knob)
        front = sorted((r["cost_ms_per_s"], r[metric]) for r in mine if r["pareto"])
        if front and metric == "rms_position_error":
            ax.step(*zip(*front, strict=True), "k-", where="post", lw=1, alpha=0.6)
            ax.plot(*zip(*front, strict=True), "ko", mfc="none", ms=8, label="Pareto front")
        self_error = max((r["reference_self_error"] for r in mine), default=0.0)
        if self_error > 0 and metric == "rms_position_error":
            ax.axhline(self_error, color="grey", ls="--", lw=1, label="reference self-error")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(scene)
        ax.set_xlabel("cost [ms wall per simulated s]")
        unit = "relative" if mine and mine[0]["kind"] == "closed form" else "m"
        ax.set_ylabel(f"{metric.replace('_', ' ')} [{unit if 'position' in metric else '-'}]")
        ax.grid(True, which="both", alpha=0.2)
    for ax in list(axes.flat)[len(scenes) :]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=7)
    load = rows[0]["load_1min"] if rows else ""
    fig.suptitle(f"work-precision: error against cost (1-minute load {load} on 2 cores)")
    return save_figure(fig, path)


def run(out: Path, quick: bool = False, repeats: int = 5, progress: Progress = None) -> list[Path]:
    """Run the study; write accuracy.csv, accuracy.png (RMS position error) and
    accuracy_fitness.png (fitness error) into `out`.

    repeats: Timing repeats of each cell (their median is kept)."""
    if quick:
        cfgs, horizon, repeats, step = configs((1 / 30, 1 / 60), quick=True), 1.0, 1, 1 / 960
    else:
        cfgs, horizon, step = configs(), 10.0, CONVERGED_STEP
    total = len(cfgs) * (3 + len(analytic.cases()))
    rows, done = _robot_rows(horizon, cfgs, repeats, step, progress, 0, total)
    case_rows, done = _case_rows(cfgs, repeats, progress, done, total)
    rows += case_rows
    mark_pareto(rows)
    if progress:
        progress(total, total, "plots")
    best = choose_default(rows)
    choice = {
        "rule": f"cheapest setting of an engine to evolve with, caterpillar fitness error < "
        f"{FITNESS_TOLERANCE:.0%}",
        "config": best["config"] if best else "none",
    }
    if best:
        choice.update(
            {
                k: best[k]
                for k in (
                    "engine",
                    "dt",
                    "cost_ms_per_s",
                    "fitness_rel_error",
                    "rms_position_error",
                )
            }
        )
    return [
        write_csv(out / "accuracy.csv", rows),
        write_csv(out / "accuracy_default.csv", [choice]),
        plot(rows, out / "accuracy.png"),
        plot(rows, out / "accuracy_fitness.png", metric="fitness_rel_error"),
    ]
