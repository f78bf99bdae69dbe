"""The compiled reference kernel against version 0.1's numpy reference, eq. 3 and itself.

tests/data/reference_golden.npz holds trajectories the numpy `ReferenceBatch` of v0.1 computed
(tests/data/make_reference_golden.py, run with the v0.1 install): the closed-form cases, random
genomes of the quadruped's experiments 1 and 3 and of the caterpillar on the floor, a batch mixing
every experiment's genomes with the gene box's corners (one of which, k = 0, blows up: a mass
falls onto another), bouncing, sliding and sticking point masses and hanging chains.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import morpho
from morpho.engines import Numerics, ReferenceNumerics
from morpho.engines.reference import ReferenceBatch
from morpho.genome import GenomeLayout
from morpho.morphology import Box
from morpho.oscillator import rest_lengths
from morpho.scene import Scene, build_scene

GOLDEN = np.load(Path(__file__).parent / "data" / "reference_golden.npz")
CASES = sorted({k.split(".")[0] for k in GOLDEN.files if "." in k})
_BOX = Box(x_min=-10, x_max=10, y_min=-10, y_max=10)  # field and goal: unused by the engine

#: Largest gap allowed between the kernel and v0.1, relative to the size of the case's motion
#: (issue 11). Measured: the point masses, chains, caterpillar and closed forms agree to the
#: last bit; the quadruped cases differ from the first sample on, by 1 ulp-sized roundings (the
#: kernel sums each mass's edge forces in edge order; v0.1's BLAS product of the incidence matrix
#: groups the 22 terms differently), which the walker's contacts amplify: at most 3.2e-12 m over
#: the 10 s. The horizon is the whole 10 s because it is still meaningful there: moving the start
#: positions of eight random experiment-3 walkers by 1e-15 m moved them by at most 1.4e-13 m
#: after 10 s, 3e-12 after 20 s and 2.7e-9 after 30 s (exponential growth, ~10x per 5 s), so past
#: ~30 s rounding alone exceeds 1e-9 and a comparison would test the chaos, not the kernel.
RELATIVE_TOLERANCE = 1e-9


def golden_scenes(name: str) -> list[Scene]:
    """The scenes of a golden case, rebuilt from the arrays v0.1's engine read."""
    g = {f: GOLDEN[f"{name}.{f}"] for f in ("masses", "T", "stiffness", "muscle_R", "A")}
    out = []
    for b in range(len(g["masses"])):
        T, k = float(g["T"][b]), float(g["stiffness"][b])
        R, A = g["muscle_R"][b], float(g["A"][b])
        active = np.flatnonzero(R * A != 0.0) if T > 0 and k > 0 else np.array([], np.int64)

        def field(f: str, b: int = b) -> np.ndarray:
            return GOLDEN[f"{name}.{f}"][b]

        out.append(
            Scene(
                positions=field("positions"),
                masses=field("masses"),
                fixed=field("fixed"),
                radii=field("radii"),
                edges=GOLDEN[f"{name}.edges"],
                rest_lengths=field("rest_lengths"),
                stiffness=k,
                damping=field("damping"),
                n_springs=int(GOLDEN[f"{name}.n_springs"]),
                muscle_R=R,
                muscle_phi=field("muscle_phi"),
                A=A,
                T=T,
                active=active,
                gravity=field("gravity"),
                drag=float(field("drag")),
                floor=bool(field("floor")),
                friction=float(field("friction")),
                restitution=float(field("restitution")),
                field=_BOX,
                goal=_BOX,
            )
        )
    return out


def replay(name: str, threads: int = 1):
    """The kernel on a golden case: positions, velocities, contact, slide at every sample."""
    numerics = ReferenceNumerics(
        dt=float(GOLDEN[f"{name}.dt"]), max_step=float(GOLDEN[f"{name}.reference_max_step"])
    )
    world = ReferenceBatch(
        golden_scenes(name), numerics, GOLDEN[f"{name}.start_velocities"], threads=threads
    )
    every, frames = int(GOLDEN[f"{name}.every"]), []
    for i in range(len(GOLDEN[f"{name}.x"])):
        if i:
            world.advance(every)
        frames.append(
            (world.positions(), world.velocities(), world.contact.copy(), world.slide.copy())
        )
    return [np.stack(f) for f in zip(*frames, strict=True)]


@pytest.mark.parametrize("name", CASES)
def test_matches_the_numpy_reference_of_v01(name):
    x, v, contact, slide = replay(name)
    gx, gv = GOLDEN[f"{name}.x"], GOLDEN[f"{name}.v"]
    # A blown-up robot (NaN) must blow up at the same sample, and be compared until then.
    np.testing.assert_array_equal(np.isnan(x), np.isnan(gx))
    scale = max(float(np.nanmax(np.abs(gx - gx[:1]))), 1e-3)  # the motion's size [m]
    np.testing.assert_allclose(x, gx, rtol=0, atol=RELATIVE_TOLERANCE * scale)
    np.testing.assert_allclose(v, gv, rtol=0, atol=RELATIVE_TOLERANCE * np.nanmax(np.abs(gv)))
    np.testing.assert_array_equal(contact, GOLDEN[f"{name}.contact"])
    np.testing.assert_array_equal(slide, GOLDEN[f"{name}.slide"])


def test_rest_lengths_follow_eq3_as_the_oscillator_computes_it():
    """The kernels' eq. 3 from an anchored wave (`anchor` then `muscle_lengths`) against
    `morpho.oscillator.rest_lengths` over 0 .. 1000 s (fmod matters late), genomes from the
    whole experiment-1 box (T down to 0): within 1e-12 m (measured: equal to the last bit; the
    recurrence between anchors is tests/test_euler.py's)."""
    from morpho.engines._reference_kernel import anchor, muscle_lengths

    robot = morpho.apply_experiment(morpho.load("quadruped"), 1)
    layout = GenomeLayout.of(robot)
    rng = np.random.default_rng(11)
    times = np.concatenate([rng.uniform(0, 1000, 200), [0.0, 1e-3, 999.99]])
    for genome in rng.uniform(layout.low, layout.high, (20, layout.size)):
        s = build_scene(robot, layout.decode(genome))
        ns = s.n_springs
        expected = rest_lengths(s.rest_lengths[ns:], s.muscle_R, s.muscle_phi, s.A, s.T, times)
        # one robot (the last axis); the springs' part is never written
        L0 = s.rest_lengths[:, None]
        out = L0.copy()
        RA, phi, T = (s.muscle_R * s.A)[:, None], s.muscle_phi[:, None], np.array([s.T])
        wave = np.zeros((2, len(phi), 1))
        for t, row in zip(times, expected, strict=True):
            anchor(phi, T, t, np.uint64(0), np.uint64(1), wave)
            muscle_lengths(L0, RA, ns, np.uint64(0), np.uint64(1), wave, out)
            np.testing.assert_allclose(out[ns:, 0], row, rtol=0, atol=1e-12)
            np.testing.assert_array_equal(out[:ns, 0], s.rest_lengths[:ns])


def quadruped_batch(n: int, seed: int = 3) -> list[Scene]:
    robot = morpho.apply_experiment(morpho.load("quadruped"), 3)
    layout = GenomeLayout.of(robot)
    genomes = np.random.default_rng(seed).uniform(layout.low, layout.high, (n, layout.size))
    return [build_scene(robot, layout.decode(g)) for g in genomes]


def test_threads_and_lanes_change_nothing():
    """The robots are independent: the serial and the parallel kernel, and any grouping of the
    robots into lanes (one group, groups of 2 and a last group of 1, one robot each, a robot
    alone) give the same bits."""
    scenes = quadruped_batch(5)
    runs = []
    for threads, lanes in ((1, None), (2, None), (2, 2), (1, 1), (1, 3)):
        world = ReferenceBatch(scenes, Numerics(dt=1 / 120), threads=threads, lanes=lanes)
        world.advance(120)
        runs.append((world.positions(), world.contact.copy(), world.slide.copy()))
    alone = ReferenceBatch(scenes[3:4], Numerics(dt=1 / 120))
    alone.advance(120)
    np.testing.assert_array_equal(alone.positions()[0], runs[0][0][3])
    for run in runs[1:]:
        for a, b in zip(runs[0], run, strict=True):
            np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="threads"):
        ReferenceBatch(scenes, Numerics(), threads=0)
    with pytest.raises(ValueError, match="lanes"):
        ReferenceBatch(scenes, Numerics(), lanes=0)


def test_batches_on_concurrent_python_threads_do_not_interfere():
    """The kernel releases the GIL (a threaded Dask worker may run two batches at once): two
    batches integrated on two Python threads give what they give one after the other."""
    from concurrent.futures import ThreadPoolExecutor

    def run(seed: int) -> np.ndarray:
        world = ReferenceBatch(quadruped_batch(3, seed), Numerics(dt=1 / 120))
        world.advance(240)
        return world.positions()

    alone = [run(seed) for seed in (5, 6)]
    with ThreadPoolExecutor(2) as pool:
        together = list(pool.map(run, (5, 6)))
    for a, b in zip(alone, together, strict=True):
        np.testing.assert_array_equal(a, b)


def test_one_call_equals_many():
    """advance(n) in one call and in n calls of one step integrate the same steps."""
    scenes = quadruped_batch(2)
    a, b = (ReferenceBatch(scenes, Numerics(dt=1 / 60)) for _ in range(2))
    a.advance(30)
    for _ in range(30):
        b.advance(1)
    np.testing.assert_array_equal(a.positions(), b.positions())
    assert a.time == b.time == pytest.approx(0.5)


_SCRIPT = """
import json, sys, numpy as np
sys.path.insert(0, {tests!r})
from test_reference_kernel import quadruped_batch
from morpho.engines import ReferenceNumerics
from morpho.engines.reference import ReferenceBatch
world = ReferenceBatch(quadruped_batch(2), ReferenceNumerics(dt=1 / 120, max_step=1 / 120))
world.advance(12)
print(json.dumps(world.positions().tolist()))
"""


@pytest.mark.parametrize("disable_jit", ["1", "0"])
def test_runs_as_plain_python_under_numba_disable_jit(disable_jit):
    """NUMBA_DISABLE_JIT=1 runs the same source uncompiled (for debugging): 0.1 s of two
    walkers gives the compiled result (measured: the same bits; tolerance 1e-12 m)."""
    env = {**os.environ, "NUMBA_DISABLE_JIT": disable_jit}
    script = _SCRIPT.format(tests=str(Path(__file__).parent))
    out = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True
    )
    positions = np.array(json.loads(out.stdout))
    world = ReferenceBatch(quadruped_batch(2), ReferenceNumerics(dt=1 / 120, max_step=1 / 120))
    world.advance(12)
    np.testing.assert_allclose(positions, world.positions(), rtol=0, atol=1e-12)


def test_importing_morpho_compiles_nothing():
    """numba is imported, and the kernel compiled or loaded, only when a batch is built."""
    code = "import sys, morpho; print('numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
