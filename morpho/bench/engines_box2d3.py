"""Box2D 2.3 vs Box2D 3.1: speed, accuracy and stability of morpho's two Box2D engines.

A benchmark, not a test: it prints tables and writes CSV files to benchmarks/results/ (--out).

    python -m morpho.bench.engines_box2d3 speed      # us per simulated 1/60 s, driven quadruped
    python -m morpho.bench.engines_box2d3 accuracy   # error at the default step vs converged runs
    python -m morpho.bench.engines_box2d3 stability  # k and mass-ratio sweep at dt = 1/60 s
    python -m morpho.bench.engines_box2d3 all

Configurations: Box2D 2.3 with 8/3 and 4/2 velocity/position iterations (and 8/3 at dt/2, dt/4
for cost at equal error), Box2D 3.1 with 1, 2, 4 and 8 substeps. Speed is given in us per
simulated 1/60 s ("frame"), so a smaller step costs proportionally more. Each measurement is
short (well under a minute in all) so that it can run on a shared machine; speed figures are
the median of `--repeats` runs (one core, no threads).
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from pathlib import Path

import numpy as np

from morpho.bench.common import RESULTS, write_csv
from morpho.bench.scenes import (
    chain_morphology,
    hanging_morphology,
    light_feet_quadruped,
    max_omega_h,
    quadruped_scene,
)
from morpho.engines import (
    Box2D3Numerics,
    Box2DNumerics,
    Numerics,
    ReferenceNumerics,
    available,
    get_engine,
)
from morpho.scene import Scene, build_scene, muscle_table
from morpho.trial import TrialSettings, run_scene

DT = 1.0 / 60.0
G = 9.81

#: (label, engine, numerics): dt = 1/60 s unless the label says otherwise (stated explicitly:
#: morpho's default step is 1/120 s since the benchmarks chose it, after these were measured)
CONFIGS: list[tuple[str, str, Numerics]] = [
    ("box2d 8/3", "box2d", Box2DNumerics(dt=DT, velocity_iterations=8, position_iterations=3)),
    ("box2d 4/2", "box2d", Box2DNumerics(dt=DT, velocity_iterations=4, position_iterations=2)),
    ("box2d 8/3 dt/2", "box2d", Numerics(dt=DT / 2)),
    ("box2d 8/3 dt/4", "box2d", Numerics(dt=DT / 4)),
    ("box2d3 1 sub", "box2d3", Box2D3Numerics(dt=DT, substeps=1)),
    ("box2d3 2 sub", "box2d3", Box2D3Numerics(dt=DT, substeps=2)),
    ("box2d3 4 sub", "box2d3", Box2D3Numerics(dt=DT, substeps=4)),
    ("box2d3 8 sub", "box2d3", Box2D3Numerics(dt=DT, substeps=8)),
]
#: Converged run of each engine: an effective step of dt/128 (Box2D 2.3 at dt/128; Box2D 3.1 at
#: dt/32 with 4 substeps), and the reference engine's RK4 at an internal step of dt/32.
CONVERGED: dict[str, Numerics] = {
    "box2d": Numerics(dt=DT / 128),
    "box2d3": Box2D3Numerics(dt=DT / 32, substeps=4),
    "reference": ReferenceNumerics(dt=DT, max_step=DT / 32),
}


# Scenes (shared with `morpho bench`: morpho/bench/scenes.py) ----------------------------------
# Speed ------------------------------------------------------------------------------------------
def speed(repeats: int, sim_time: float) -> list[dict]:
    """us per simulated 1/60 s of the world's own step loop (muscle lengths precomputed, as in a
    trial), and of a whole `run_scene` trial (sampling every 0.1 s, blow-up checks, world
    building) on the same scene: the driven quadruped on the floor."""
    scene = quadruped_scene()
    rows = []
    for label, engine, numerics in CONFIGS:
        steps = round(sim_time / numerics.dt)
        table = muscle_table([scene], numerics.dt, steps)
        per_frame = 1e6 * DT / sim_time  # seconds per run -> us per simulated 1/60 s
        step_us, trial_us = [], []
        for _ in range(repeats):
            world = get_engine(engine).build([scene], numerics)
            t0 = time.perf_counter()
            world.advance(steps, table)
            step_us.append((time.perf_counter() - t0) * per_frame)
            settings = TrialSettings(engine=engine, numerics=numerics)
            t0 = time.perf_counter()
            result = run_scene(scene, sim_time, settings)
            trial_us.append((time.perf_counter() - t0) * per_frame)
            assert result.blowup is None, (label, result.blowup)
        rows.append(
            {
                "config": label,
                "us_per_frame_median": round(statistics.median(step_us), 2),
                "us_per_frame_min": round(min(step_us), 2),
                "trial_us_per_frame_median": round(statistics.median(trial_us), 2),
                "repeats": repeats,
                "sim_time_s": sim_time,
            }
        )
    return rows


# Accuracy ---------------------------------------------------------------------------------------
def _trajectory(scene: Scene, engine: str, numerics: Numerics, trial_time: float) -> np.ndarray:
    """Positions sampled every 0.1 s, shape (n_samples, n_masses, 2) [m]."""
    settings = TrialSettings(
        engine=engine, numerics=numerics, record=True, sample_interval=0.1, stretch_limit=1e9
    )
    result = run_scene(scene, trial_time, settings)
    assert result.blowup is None, (engine, numerics, result.blowup)
    assert result.trajectory is not None  # record=True
    return result.trajectory


def hanging_exact(t: np.ndarray, k: float, m: float, zeta: float) -> np.ndarray:
    """y(t) [m] of the hanging mass released at rest at its rest length (underdamped)."""
    w0 = math.sqrt(k / m)
    wd = w0 * math.sqrt(1 - zeta * zeta)
    s = m * G / k
    decay = np.exp(-zeta * w0 * t) * (np.cos(wd * t) + zeta * w0 / wd * np.sin(wd * t))
    return 1.5 - s * (1 - decay)


def accuracy() -> list[dict]:
    """Max position error [m] at dt = 1/60 s over the run for
    - the contact-free driven quadruped (gravity 0, floor off), 6 s = one muscle period, against
      the same engine's converged run and, if registered, the reference engine (`CONVERGED`);
    - the hanging spring (m = 0.1 kg, k = 125 N/m, zeta = 0.1: omega h = 0.59), 2 s, against
      the closed form, as a fraction of the static extension s = m g / k."""
    rows = []

    def row(scene: str, config: str, metric: str, value: float) -> None:
        rows.append({"scene": scene, "config": config, "metric": metric, "value": f"{value:.3g}"})

    quad = quadruped_scene(floor=False, gravity=False)
    engines = ["box2d", "box2d3"] + (["reference"] if available("reference") else [])
    converged = {e: _trajectory(quad, e, CONVERGED[e], 6.0) for e in engines}
    for label, engine, numerics in CONFIGS:
        coarse = _trajectory(quad, engine, numerics, 6.0)
        for against in (engine, "reference"):
            if against in converged:
                err = np.linalg.norm(coarse - converged[against], axis=-1).max()
                row("quadruped, no contact", label, f"max |x - x_converged({against})| [m]", err)
    for a, b in [("box2d", "box2d3"), ("box2d", "reference"), ("box2d3", "reference")]:
        if b in converged:
            err = np.linalg.norm(converged[a] - converged[b], axis=-1).max()
            row("quadruped, no contact", f"converged {a} vs {b}", "max |x_a - x_b| [m]", err)

    k, m, zeta = 125.0, 0.1, 0.1
    hanging = build_scene(hanging_morphology(k, m, zeta))
    exact = hanging_exact(np.arange(21) * 0.1, k, m, zeta)
    metric = "max |y - y_exact| / (m g / k)"
    for label, engine, numerics in CONFIGS:
        y = _trajectory(hanging, engine, numerics, 2.0)[:, 1, 1]
        row("hanging spring", label, metric, np.abs(y - exact).max() / (m * G / k))
    for engine in engines:
        y = _trajectory(hanging, engine, CONVERGED[engine], 2.0)[:, 1, 1]
        row("hanging spring", f"converged {engine}", metric, np.abs(y - exact).max() / (m * G / k))
    return rows


# Stability --------------------------------------------------------------------------------------
K_SWEEP = [125.0, 1250.0, 12500.0]
RATIO_SWEEP = [1.0, 10.0, 100.0, 1000.0]


def _run(scene: Scene, engine: str, numerics: Numerics, trial_time: float):
    settings = TrialSettings(engine=engine, numerics=numerics, record=True, sample_interval=0.1)
    return run_scene(scene, trial_time, settings)


def stability() -> list[dict]:
    """dt = 1/60 s, 10 s, for k in K_SWEEP and mass ratios in RATIO_SWEEP:
    - chain: anchor - light mass - heavy mass. Its slow mode is barely damped physically
      (zeta ~ 0.007 at ratio 100), so "error" is the mean of the heavy mass's drop over the
      last 2 s against the static drop (2 M + m) g / k; stable = no blow-up flag, error < 5 %
      and the oscillation about the equilibrium not larger in the last 2 s than in the first 2 s;
    - quadruped with light feet, muscles still, on the floor: "error" is the largest speed
      [m/s] at the end; stable = no blow-up flag and every mass slower than 0.01 m/s (at rest,
      no jitter)."""
    rows = []
    for label, engine, numerics in CONFIGS:
        if numerics.dt != DT:
            continue
        for k in K_SWEEP:
            for ratio in RATIO_SWEEP:
                chain = build_scene(chain_morphology(k, ratio))
                result = _run(chain, engine, numerics, 10.0)
                drop = (2.0 + 1.0 / ratio) * G / k
                err, stable = math.inf, False
                if result.blowup is None:
                    deviation = (1.0 - result.trajectory[:, 2, 1]) - drop  # 101 samples
                    err = abs(deviation[-20:].mean()) / drop
                    growing = np.abs(deviation[-20:]).max() > np.abs(deviation[:20]).max()
                    stable = err < 0.05 and not growing
                rows.append(
                    {
                        "config": label,
                        "scene": "chain",
                        "k": k,
                        "mass_ratio": ratio,
                        "omega_h": round(max_omega_h(chain, numerics.dt), 3),
                        "blowup": result.blowup or "",
                        "error": float(f"{err:.3g}"),
                        "stable": stable,
                    }
                )
                quad = light_feet_quadruped(k, ratio)
                result = _run(quad, engine, numerics, 10.0)
                top_speed = math.inf
                if result.blowup is None:
                    last = result.trajectory[-2:]
                    top_speed = float(np.linalg.norm(last[1] - last[0], axis=-1).max() / 0.1)
                rows.append(
                    {
                        "config": label,
                        "scene": "quadruped, light feet",
                        "k": k,
                        "mass_ratio": ratio,
                        "omega_h": round(max_omega_h(quad, numerics.dt), 3),
                        "blowup": result.blowup or "",
                        "error": float(f"{top_speed:.3g}"),
                        "stable": result.blowup is None and top_speed < 0.01,
                    }
                )
    return rows


def stability_summary(rows: list[dict]) -> list[dict]:
    """Per configuration and scene: the largest omega h below which every case was stable, the
    largest stable omega h, and the count of stable cases."""
    out = []
    for label in dict.fromkeys(r["config"] for r in rows):
        for scene in ("chain", "quadruped, light feet"):
            cases = sorted(
                (r["omega_h"], r["stable"])
                for r in rows
                if r["config"] == label and r["scene"] == scene
            )
            first_bad = next((w for w, ok in cases if not ok), math.inf)
            below = [w for w, ok in cases if ok and w < first_bad]
            out.append(
                {
                    "config": label,
                    "scene": scene,
                    "all_stable_up_to_omega_h": max(below, default=0.0),
                    "first_unstable_omega_h": first_bad,
                    "largest_stable_omega_h": max((w for w, ok in cases if ok), default=0.0),
                    "stable_cases": f"{sum(ok for _, ok in cases)}/{len(cases)}",
                }
            )
    return out


# Output -----------------------------------------------------------------------------------------
def write(out: Path, name: str, rows: list[dict]) -> Path:
    return write_csv(out / f"engines_box2d3_{name}.csv", rows)


def show(rows: list[dict]) -> None:
    keys = list(rows[0])
    widths = [max(len(str(k)), *(len(str(r[k])) for r in rows)) for k in keys]
    print("  ".join(str(k).ljust(w) for k, w in zip(keys, widths, strict=True)))
    for r in rows:
        print("  ".join(str(r[k]).ljust(w) for k, w in zip(keys, widths, strict=True)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=["speed", "accuracy", "stability", "all"])
    parser.add_argument("--repeats", type=int, default=7, help="speed: repeats (median)")
    parser.add_argument(
        "--sim-time", type=float, default=50.0, help="speed: simulated seconds per repeat"
    )
    parser.add_argument("--out", type=Path, default=RESULTS, help="folder of the CSV files")
    args = parser.parse_args()
    jobs = {
        "speed": lambda: speed(args.repeats, args.sim_time),
        "accuracy": accuracy,
        "stability": stability,
    }
    for name, job in jobs.items():
        if args.what in (name, "all"):
            rows = job()
            print(f"\n# {name} -> {write(args.out, name, rows)}")
            show(rows)
            if name == "stability":
                summary = stability_summary(rows)
                path = write(args.out, "stability_summary", summary)
                print(f"\n# stability summary -> {path}")
                show(summary)


if __name__ == "__main__":
    main()
