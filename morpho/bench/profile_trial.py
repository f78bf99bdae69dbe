"""What a trial's time is spent on: 10 experiment-3 trials of 100 s, one `run_scene` each.

pyinstrument -r text benchmarks/profile_trial.py box2d3     # or: reference
(benchmarks/results/profile_trial_box2d3.txt)
"""

import sys

import numpy as np

import morpho
from morpho.genome import GenomeLayout
from morpho.scene import build_scene
from morpho.trial import TrialSettings, run_scene

robot = morpho.apply_experiment(morpho.load("quadruped"), 3)
layout = GenomeLayout.of(robot)
genomes = np.random.default_rng(0).uniform(layout.low, layout.high, (10, layout.size))
settings = TrialSettings() if sys.argv[1] == "box2d3" else TrialSettings(engine="reference")
print(settings.numerics)
for g in genomes:
    run_scene(build_scene(robot, layout.decode(g)), 100.0, settings)
