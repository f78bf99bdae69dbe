"""What a trial's time is spent on: 10 experiment-3 trials of 100 s, one `run_scene` each.

pyinstrument -r text -m morpho.bench.profile_trial box2d3     # or: reference
(benchmarks/results/profile_trial_box2d3.txt)
"""

from __future__ import annotations

import argparse

import numpy as np

import morpho
from morpho.genome import GenomeLayout
from morpho.scene import build_scene
from morpho.trial import TrialSettings, run_scene


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("engine", choices=["box2d3", "reference"])
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--trial-time", type=float, default=100.0, help="[s]")
    args = parser.parse_args()
    robot = morpho.apply_experiment(morpho.load("quadruped"), 3)
    layout = GenomeLayout.of(robot)
    genomes = np.random.default_rng(0).uniform(layout.low, layout.high, (args.trials, layout.size))
    settings = TrialSettings() if args.engine == "box2d3" else TrialSettings(engine="reference")
    print(settings.numerics)
    for g in genomes:
        run_scene(build_scene(robot, layout.decode(g)), args.trial_time, settings)


if __name__ == "__main__":
    main()
