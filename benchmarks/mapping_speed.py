"""CPU seconds per 100 s trial of Box2D 3.1 at 1/120 s (8 random experiment-3 genomes), in the
morpho of this tree or of TREE=/path (another worktree, e.g. version 0.1's): run the two
alternately to compare them on the same machine load.

    for r in 1 2 3; do
        TREE=/old/tree python benchmarks/mapping_speed.py 2
        python benchmarks/mapping_speed.py 2; python benchmarks/mapping_speed.py 4
    done
"""

import os
import sys
import time

tree = os.environ.get("TREE")
if tree:
    sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in str(f)]
    sys.path.insert(0, tree)
import warnings  # noqa: E402

import numpy as np  # noqa: E402

import morpho  # noqa: E402

warnings.simplefilter("ignore")
from morpho.engines import Box2D3Numerics  # noqa: E402
from morpho.evaluate import evaluate_genome  # noqa: E402
from morpho.genome import GenomeLayout  # noqa: E402
from morpho.trial import TrialSettings  # noqa: E402

m = morpho.apply_experiment(morpho.load("quadruped"), 3)
lay = GenomeLayout.of(m)
G = np.random.default_rng(7).uniform(lay.low, lay.high, (8, lay.size))
sub = int(sys.argv[1])
st = TrialSettings(engine="box2d3", numerics=Box2D3Numerics(dt=1 / 120, substeps=sub))
t0 = time.process_time()
for g in G:
    evaluate_genome(m, lay, g, st, tuple(m.environment.fitness))
print((time.process_time() - t0) / len(G))
