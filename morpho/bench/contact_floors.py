"""Contact floors: genomes on which box2d3 and the reference are each converged yet disagree.

Issue 21 item 0b. For every genome of `morpho bench fitness`'s sets (and fresh random
experiment-3 / -4 sets), the fitness is computed

- on box2d3 (4 substeps) at dt = 1/240, 1/480, 1/960 s,
- on the reference (outer step 1/120 s) at internal steps h = 1/480, 1/960, 1/1920 s.

An engine is *stable* on a genome when its three values lie within `STABLE` of each other; a
genome is a *floor case* when both engines are stable and their finest values differ by more than
`GAP` (0.05): a difference step refinement does not remove, i.e. a difference of model.

Sub-commands:
  search    score every set on both engines (cached per set and setting, resumable), write
            benchmarks/results/contact_floors.csv (one row per genome) and
            benchmarks/results/contact_floors_summary.csv (per set: genomes, both stable, floor
            cases, gap distribution);
  write-set write the floor cases as the fitness benchmark's set `quadruped-exp3-contact-floors`
            (benchmarks/data/fitness/sets/);
  ablate    the floor cases under model switches, one at a time: box2d3 (contact hertz, damping
            ratio, push speed, shape radius, friction) and an experimental copy of the reference's
            contact (`variant_advance`), benchmarks/results/contact_ablation.csv.

  trace     the floor cases' trajectories on both box2d3 contacts and the reference,
            benchmarks/results/contact_trace.csv.gz;
  after     box2d3 re-run with this code on the before search's converged genomes with
            |gap| > NEAR, benchmarks/results/contact_floors_after.csv;
  default   box2d3 at the default step, both contacts, against bench fitness's truth,
            benchmarks/results/contact_default.csv.

Run from the repository root, one process (at most one core): the machine is shared. As run for
issue 21 (the search in two processes sharing the cache, at load 10-14 on 2 cores):
    python -m morpho.bench.contact_floors search --label before          # Box2D's 30 Hz contact
    python -m morpho.bench.contact_floors search --label before --backwards
    python -m morpho.bench.contact_floors write-set; ... ablate; ... after; ... trace; ... default
    python -m morpho.bench.contact_floors search --label after-search --sets quadruped-exp3-random \
        quadruped-exp3-s1-g100p100-champions quadruped-exp3-s1-g100p100-final \
        quadruped-exp3-s1-g40p40-champions                               # the stiff floor
The cache (runs/contact-floors-cache/) is keyed by the genome set's fingerprint, the setting and a
hash of the engine sources, so a changed contact model recomputes.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import math
import os
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from morpho.bench.common import RESULTS, load_average, write_csv
from morpho.bench.fitness import DATA, GenomeSet, _write_gzip_csv, load_sets, random_set, write_set
from morpho.engines import Box2D3Numerics, Numerics, ReferenceNumerics
from morpho.fitness import score
from morpho.genome import GenomeLayout
from morpho.scene import build_scene
from morpho.trial import TrialSettings, run_batch

CACHE = Path("runs/contact-floors-cache")
#: box2d3 steps [s] (4 substeps each) and reference internal steps [s] (outer step 1/120 s).
BOX2D3_STEPS = (1 / 240, 1 / 480, 1 / 960)
REFERENCE_STEPS = (1 / 480, 1 / 960, 1 / 1920)
SUBSTEPS = 4
#: The label of box2d3's finest step, run only on the genomes `_candidate` keeps.
FINEST = f"box2d3 dt=1/{round(1 / BOX2D3_STEPS[-1])}"
#: Largest spread of an engine's three fitness values for it to count as converged on a genome
#: (the issue's two cases spread 0.010 and 0.012 on box2d3, 0.0003 on the reference).
STABLE = 0.02
#: Smallest |gap| between the two engines' finest values that makes a floor case.
GAP = 0.05
#: Genomes per world (box2d3) or per batch (reference).
CHUNK = 10
#: The fresh random sets: (morphology, experiment, seed, n), seeds apart from bench fitness's.
FRESH = (("quadruped", 3, 203, 48), ("quadruped", 4, 204, 32))
#: The sets searched first (the quadruped's experiments 3 and 4), then the others.
FIRST = ("exp3", "exp4")
SOURCES = ("morpho/engines/box2d3.py", "morpho/engines/_reference_kernel.py", "morpho/trial.py")


def code_hash() -> str:
    """8 hex digits over the engine sources that determine a fitness."""
    h = hashlib.sha256()
    for p in SOURCES:
        h.update(Path(p).read_bytes())
    return h.hexdigest()[:8]


def settings() -> list[tuple[str, TrialSettings]]:
    """(label, trial settings) of the six runs per genome."""
    out = [
        (
            f"box2d3 dt=1/{round(1 / dt)}",
            TrialSettings("box2d3", Box2D3Numerics(dt=dt, substeps=SUBSTEPS)),
        )
        for dt in BOX2D3_STEPS
    ]
    out += [
        (
            f"reference h=1/{round(1 / h)}",
            TrialSettings("reference", ReferenceNumerics(dt=1 / 120, max_step=h)),
        )
        for h in REFERENCE_STEPS
    ]
    return out


def score_genomes(
    gset: GenomeSet, trial: TrialSettings, genomes: np.ndarray, lift: float = 0.0
) -> list[float]:
    """Fitness of `genomes` of `gset` under `trial`, CHUNK robots per world or batch; `lift` [m]
    raises every mass's start position (the robot dropped from that height)."""
    robot = gset.robot()
    layout = GenomeLayout.of(robot)
    terms = tuple(robot.environment.fitness)
    out: list[float] = []
    for start in range(0, len(genomes), CHUNK):
        scenes = [build_scene(robot, layout.decode(g)) for g in genomes[start : start + CHUNK]]
        if lift:
            scenes = [replace(sc, positions=sc.positions + [0.0, lift]) for sc in scenes]
        out += [score(r, terms)[0] for r in run_batch(scenes, trial.time_for(robot), trial)]
    return out


def cached_scores(
    gset: GenomeSet,
    label: str,
    trial: TrialSettings,
    tag: str,
    indices: Sequence[int] | None = None,
) -> list[float]:
    """`score_genomes` of the set's genomes `indices` (default all), NaN for the others; cached
    under CACHE by set fingerprint, setting and code tag (a list, null where not computed)."""
    key = f"{gset.name}__{label.replace(' ', '_').replace('/', '-')}__{gset.fingerprint}__{tag}"
    path = CACHE / f"{key}.json"
    values = [math.nan] * len(gset.genomes)
    if path.is_file():
        values = [math.nan if v is None else v for v in json.loads(path.read_text())]
    wanted = range(len(gset.genomes)) if indices is None else indices
    missing = [i for i in wanted if math.isnan(values[i])]
    if not missing:
        return values
    t0 = time.process_time()
    for i, f in zip(missing, score_genomes(gset, trial, gset.genomes[missing]), strict=True):
        values[i] = f
    CACHE.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps([None if math.isnan(v) else v for v in values]))
    cpu = time.process_time() - t0
    print(f"  {gset.name} {label}: {len(missing)} genomes, {cpu:.0f} CPU s", flush=True)
    return values


def search_sets() -> list[GenomeSet]:
    """Every bench fitness set, the quadruped's experiments 3 and 4 first, then the fresh sets."""
    sets = load_sets(DATA)
    first = [s for s in sets if any(f in s.name for f in FIRST)]
    fresh = [random_set(m, e, n, seed) for m, e, seed, n in FRESH]
    fresh = [replace(s, name=f"{s.name}-s{s.source['seed']}") for s in fresh]  # apart from bench's
    rest = [s for s in sets if s not in first]
    return first + fresh + rest


def _candidate(b2: Sequence[float], ref: Sequence[float]) -> bool:
    """Whether box2d3's two coarser values and the reference's three leave a floor case
    possible: both stable so far and |gap| > GAP - STABLE (box2d3's finest value may move by
    STABLE)."""
    return bool(
        np.ptp(b2) <= STABLE and np.ptp(ref) <= STABLE and abs(b2[-1] - ref[-1]) > GAP - STABLE
    )


def classify(b2: Sequence[float], ref: Sequence[float]) -> dict[str, object]:
    """The row's verdict from box2d3's and the reference's three values (coarse to fine; box2d3's
    finest NaN when `_candidate` screened the genome out: its verdict then rests on the two
    coarser values)."""
    screened = math.isnan(b2[-1])
    b2 = list(b2[:-1]) if screened else list(b2)
    b2_spread, ref_spread = float(np.ptp(b2)), float(np.ptp(ref))
    gap = float(b2[-1] - ref[-1])
    stable = b2_spread <= STABLE and ref_spread <= STABLE
    return {
        "screened_out": screened,
        "box2d3_spread": b2_spread,
        "reference_spread": ref_spread,
        "both_stable": stable,
        "gap": gap,
        "floor_case": stable and abs(gap) > GAP,
    }


def search(
    names: Sequence[str] | None, tag: str, label: str, backwards: bool = False
) -> list[dict]:
    """Score the sets (all, or those named) on the six settings; one row per genome. With
    `backwards`, the quadruped's experiment-3/-4 and fresh sets in reverse order (a second
    process then shares the cache from the other end)."""
    runs = settings()
    rows: list[dict] = []
    sets = search_sets()
    if backwards:
        n = sum(any(f in s.name for f in FIRST) for s in sets)  # the fresh sets too
        sets = sets[:n][::-1]
    for gset in sets:
        if names and gset.name not in names:
            continue
        print(f"{gset.name}: {len(gset.genomes)} genomes (load {load_average():.1f})", flush=True)
        # box2d3's finest step only where the coarser two and the reference leave a floor case
        # possible (its cost is half the search's)
        values = {
            label: cached_scores(gset, label, trial, tag)
            for label, trial in runs
            if label != FINEST
        }
        candidates = [
            i
            for i in range(len(gset.genomes))
            if _candidate(
                [values[label][i] for label, _ in runs[:2]],
                [values[label][i] for label, _ in runs[3:]],
            )
        ]
        finest = dict(runs)[FINEST]
        values[FINEST] = cached_scores(gset, FINEST, finest, tag, candidates)
        for i in range(len(gset.genomes)):
            b2 = [values[label][i] for label, _ in runs[:3]]
            ref = [values[label][i] for label, _ in runs[3:]]
            row: dict[str, object] = {
                "set": gset.name,
                "index": i,
                "genome_fingerprint": gset.genome_fingerprint(i),
            }
            row.update({label: values[label][i] for label, _ in runs})
            row.update(classify(b2, ref))
            rows.append(row)
        write_results(rows, label)
    return rows


def summarise(rows: list[dict]) -> list[dict]:
    """Per set (and "all"): genomes, both stable, floor cases, |gap| quantiles over the stable."""
    out = []
    for name in [*dict.fromkeys(r["set"] for r in rows), "all"]:
        part = [r for r in rows if name in ("all", r["set"])]
        stable = [abs(float(r["gap"])) for r in part if r["both_stable"]]
        q = np.quantile(stable, [0.5, 0.9, 1.0]) if stable else [np.nan] * 3
        out.append(
            {
                "set": name,
                "genomes": len(part),
                "both_stable": len(stable),
                "floor_cases": sum(bool(r["floor_case"]) for r in part),
                "median_abs_gap": q[0],
                "p90_abs_gap": q[1],
                "max_abs_gap": q[2],
            }
        )
    return out


def write_results(rows: list[dict], label: str) -> None:
    write_csv(RESULTS / f"contact_floors_{label}.csv", rows)
    write_csv(RESULTS / f"contact_floors_{label}_summary.csv", summarise(rows))


def search_rows(label: str) -> list[dict]:
    """The rows of the search CSVs of `label` (contact_floors_<label>*.csv: one per search
    process), one per genome (the first CSV's row where two hold the same genome)."""
    import csv

    rows: dict[tuple[str, str], dict] = {}
    for path in sorted(RESULTS.glob(f"contact_floors_{label}*.csv")):
        if path.stem.endswith("_summary"):
            continue
        with path.open(newline="") as f:
            for r in csv.DictReader(f):
                rows.setdefault((r["set"], r["index"]), r)
    return list(rows.values())


def floor_cases(label: str) -> tuple[GenomeSet, list[dict]]:
    """The floor cases of the search CSVs of `label` as one genome set (experiment 3's only: a
    set holds one experiment's genomes; any other is listed in the CSVs)."""
    rows = [r for r in search_rows(label) if r["floor_case"] == "True"]
    by_name = {s.name: s for s in search_sets()}
    picked = [r for r in rows if by_name[r["set"]].experiment == 3]
    genomes = np.array([by_name[r["set"]].genomes[int(r["index"])] for r in picked])
    base = by_name[picked[0]["set"]]
    gset = GenomeSet(
        "quadruped-exp3-contact-floors",
        base.morphology,
        3,
        "floor",
        base.gene_names,
        genomes,
        {
            "made by": "python -m morpho.bench.contact_floors search; write-set",
            "rule": f"both engines within {STABLE} under step refinement, |gap| > {GAP}",
            "from": [f"{r['set']}[{r['index']}]" for r in picked],
        },
    )
    return gset, picked


# --- ablation --------------------------------------------------------------------------------
#
# The experimental integrator: the model's forces (springs, muscles by eq. 3 at the step's
# midpoint, weight, drag) in float64, semi-implicit Euler (v += h a; contact; x += h v), and the
# floor as a velocity-level constraint per mass, as Box2D 3.1 solves it (one point per mass, no
# joint coupling within the step: the springs are explicit forces). Switches:
#   hertz, zeta  > 0: Box2D's soft contact while penetrating (bias rate, mass and impulse
#                scales of b2MakeSoft), capped push-out speed `push` [m/s]; 0: rigid (the
#                penetration, if any, removed in one step);
#   relax        1: a rigid relax pass after the position update (Box2D's: the soft push-out
#                moves the mass but leaves no velocity); 0: none;
#   margin       [m] speculative margin: the constraint acts while y - r < margin (Box2D 0.02).
# Its floor is thus Box2D's contact with everything else exact, float64 and explicit.


def _import_numba():
    from numba import njit

    return njit(error_model="numpy")


def _variant_kernel():
    """The compiled experimental step (built on first use)."""
    import math

    njit = _import_numba()

    @njit
    def advance(model, x, v, Fbuf, step0, n_steps, h, switches):
        hertz, zeta, push, relax, margin = switches
        ei, ej, ns = model.edge_i, model.edge_j, model.n_springs
        B, n = x.shape[0], x.shape[1]
        two_pi = 2.0 * math.pi
        # b2MakeSoft(hertz, zeta, h) of the floor contact (Box2D's static softness)
        bias_rate, mass_scale = 0.0, 1.0
        if hertz > 0.0:
            omega = two_pi * hertz
            a1 = 2.0 * zeta + h * omega
            a2 = h * omega * a1
            a3 = 1.0 / (1.0 + a2)
            bias_rate, mass_scale = omega / a1, a2 * a3
        for b in range(B):
            k, T = model.stiffness[b], model.period[b]
            for step in range(step0, step0 + n_steps):
                t = (step + 0.5) * h
                for i in range(n):
                    Fbuf[i, 0] = model.weight[0, i, b] - model.drag[b] * v[b, i, 0]
                    Fbuf[i, 1] = model.weight[1, i, b] - model.drag[b] * v[b, i, 1]
                for e in range(ei.shape[0]):
                    i, j = ei[e], ej[e]
                    L = model.rest_lengths[e, b]
                    if e >= ns and T > 0.0:
                        mm = e - ns
                        theta = two_pi * (np.fmod(t, T) / T)
                        L = L * (
                            1.0 + model.muscle_RA[mm, b] * math.sin(theta - model.muscle_phi[mm, b])
                        )
                    dx = x[b, j, 0] - x[b, i, 0]
                    dy = x[b, j, 1] - x[b, i, 1]
                    length = math.sqrt(dx * dx + dy * dy)
                    ux, uy = dx / length, dy / length
                    rate = (v[b, j, 0] - v[b, i, 0]) * ux + (v[b, j, 1] - v[b, i, 1]) * uy
                    tension = k * (length - L) + model.damping[e, b] * rate
                    Fbuf[i, 0] += tension * ux
                    Fbuf[i, 1] += tension * uy
                    Fbuf[j, 0] -= tension * ux
                    Fbuf[j, 1] -= tension * uy
                for i in range(n):
                    if model.fixed[i, b]:
                        continue
                    m = model.masses[i, b]
                    v[b, i, 0] += h * Fbuf[i, 0] / m
                    v[b, i, 1] += h * Fbuf[i, 1] / m
                    if not model.floor[b]:
                        continue
                    s = x[b, i, 1] - model.radii[i, b]
                    pn = 0.0  # normal velocity change (impulse / m)
                    if s < margin:
                        if s > 0.0:
                            target = -s / h  # speculative: do not cross the floor in this step
                            pn = max(target - v[b, i, 1], 0.0)
                        elif hertz > 0.0:
                            bias = max(bias_rate * s, -push)
                            pn = max(-mass_scale * (v[b, i, 1] + bias), 0.0)
                        else:
                            pn = max(-s / h - v[b, i, 1], 0.0)
                        v[b, i, 1] += pn
                        vx = v[b, i, 0]
                        dvx = min(abs(vx), model.friction[b] * pn)
                        v[b, i, 0] = vx - dvx if vx > 0.0 else vx + dvx
                    x[b, i, 0] += h * v[b, i, 0]
                    x[b, i, 1] += h * v[b, i, 1]
                    if relax > 0.0 and pn > 0.0 and s <= 0.0 and v[b, i, 1] > 0.0:
                        v[b, i, 1] = max(v[b, i, 1] - pn, 0.0)  # keep no push-out velocity

    return advance


class VariantBatch:
    """The experimental integrator as a `base.World` (positions, velocities float64)."""

    rest_lengths_from_eq3 = True

    def __init__(self, scenes, numerics: Numerics, switches: tuple, step: float):
        from morpho.engines.reference import ReferenceBatch

        ref = ReferenceBatch(scenes, ReferenceNumerics(dt=numerics.dt, max_step=step))
        self._model, self.h, self.n_sub = ref._model, ref.h, ref.n_sub
        self.x, self.v = ref.x.copy(), ref.v.copy()
        self._F = np.zeros((self.x.shape[1], 2))
        self._switches = tuple(float(a) for a in switches)
        self._advance = _variant_advance()
        self._steps = 0
        self.n_robots = len(scenes)

    def advance(self, n_steps: int, rest_lengths=None) -> None:
        total = n_steps * self.n_sub
        self._advance(
            self._model, self.x, self.v, self._F, self._steps, total, self.h, self._switches
        )
        self._steps += total

    def positions(self) -> np.ndarray:
        return self.x.copy()

    def velocities(self) -> np.ndarray:
        return self.v.copy()


_VARIANT: list = []


def _variant_advance():  # noqa: ANN202
    """The compiled experimental step, compiled once per process."""
    if not _VARIANT:
        _VARIANT.append(_variant_kernel())
    return _VARIANT[0]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "command", choices=("search", "write-set", "ablate", "trace", "default", "after")
    )
    parser.add_argument("--sets", nargs="*", help="only these sets (names)")
    parser.add_argument("--label", default="before", help="results file label (before, after)")
    parser.add_argument("--backwards", action="store_true", help="main sets in reverse order")
    parser.add_argument("--nice", type=int, default=10, help="niceness of this process")
    args = parser.parse_args(argv)
    os.nice(args.nice)
    tag = code_hash()
    if args.command == "search":
        rows = search(args.sets, tag, args.label, args.backwards)
        for r in summarise(rows):
            print(r)
        return 0
    if args.command == "write-set":
        gset, picked = floor_cases(args.label)
        print(write_set(DATA / "sets", gset), len(picked), "genomes")
        return 0
    if args.command == "after":
        rows = after(tag)
        write_csv(RESULTS / "contact_floors_after.csv", rows)
        for r in rows:
            print(r["set"], r["index"], round(r["gap_before"], 4), round(r["gap_after"], 4))
        return 0
    if args.command == "default":
        write_csv(RESULTS / "contact_default.csv", default_step())
        return 0
    if args.command == "trace":
        cases, _ = floor_cases(args.label)
        rows = []
        for i in range(len(cases.genomes)):
            summary, part = trace(cases, i)
            print(json.dumps(summary), flush=True)
            rows += part
        _write_gzip_csv(RESULTS / "contact_trace.csv.gz", rows)
        return 0
    return ablate_main(args.label)


class _VariantEngine:
    """The experimental integrator under one set of switches, as a registered engine."""

    name, version, order = "contact-variant", "0", 1

    def __init__(self, switches: tuple, step: float):
        self.switches, self.step = switches, step

    def knobs(self, dt: float) -> dict[str, Numerics]:
        return {"": Numerics(dt=dt)}

    def build(self, scenes, numerics: Numerics, velocities=None) -> VariantBatch:
        return VariantBatch(scenes, numerics, self.switches, self.step)


def _use_variant(engine: _VariantEngine) -> str:
    """Register `engine` as the engine "contact-variant" (this process only); its name."""
    import types

    from morpho.engines import ENGINES, Registration

    module = types.ModuleType("contact_floors_variant")
    module.ENGINE = engine  # type: ignore[attr-defined]
    sys.modules[module.__name__] = module
    ENGINES[engine.name] = Registration(module.__name__, "", Numerics, "peer")
    return engine.name


@contextlib.contextmanager
def box2d3_switch(tuning: tuple | None = None) -> Iterator[None]:
    """box2d3 with Box2D's contact tuning (hertz, damping ratio, push speed [m/s]) set on every
    world (None: morpho's own)."""
    from morpho.engines import box2d3

    init = box2d3.Box2D3World.__init__

    def tuned_init(self, *a, **kw):
        init(self, *a, **kw)
        if tuning is not None:
            self.world.set_contact_tuning(*tuning)

    box2d3.Box2D3World.__init__ = tuned_init  # type: ignore[method-assign]
    try:
        yield
    finally:
        box2d3.Box2D3World.__init__ = init  # type: ignore[method-assign]


#: Box2D 3.1's contact defaults (b2DefaultWorldDef): hertz, damping ratio, push speed [m/s].
BOX2D_TUNING = (30.0, 10.0, 3.0)
#: Box2D's speculative distance (4 b2_linearSlop) [m].
SPECULATIVE = 0.02
#: The ablation's runs: (label, engine, step [s], box2d3 switches or variant switches).
#: box2d3 at dt 1/480 s (4 substeps: substep 1/1920 s, contact hertz 240 as shipped); the
#: variant (`VariantBatch`, switches (hertz, zeta, push, relax, margin)) and the reference at
#: 1/1920 s.
_STIFF = 0.125 * 1920.0
ABLATION: tuple[tuple[str, str, float, dict], ...] = (
    ("box2d3 as shipped: contact hertz 1/(8h)", "box2d3", 1 / 480, {}),
    (
        "box2d3 Box2D's default contact: 30 Hz, zeta 10, push 3 m/s",
        "box2d3",
        1 / 480,
        {"tuning": BOX2D_TUNING},
    ),
    ("box2d3 30 Hz, zeta 1", "box2d3", 1 / 480, {"tuning": (30.0, 1.0, 3.0)}),
    ("box2d3 30 Hz, push 100 m/s", "box2d3", 1 / 480, {"tuning": (30.0, 10.0, 100.0)}),
    ("box2d3 30 Hz, started 0.2 mm up", "box2d3", 1 / 480, {"tuning": BOX2D_TUNING, "lift": 2e-4}),
    ("box2d3 120 Hz", "box2d3", 1 / 480, {"tuning": (120.0, 10.0, 3.0)}),
    ("box2d3 1/(8h), zeta 1", "box2d3", 1 / 480, {"tuning": (_STIFF, 1.0, 3.0)}),
    ("box2d3 1/(8h), push 100 m/s", "box2d3", 1 / 480, {"tuning": (_STIFF, 10.0, 100.0)}),
    ("box2d3 1/(8h), started 0.2 mm up", "box2d3", 1 / 480, {"lift": 2e-4}),
    ("box2d3 as shipped, dt 1/120 (the default)", "box2d3", 1 / 120, {}),
    ("box2d3 Box2D's default contact, dt 1/120", "box2d3", 1 / 120, {"tuning": BOX2D_TUNING}),
    ("reference as shipped", "reference", 1 / 1920, {}),
    ("reference started 0.2 mm up", "reference", 1 / 1920, {"lift": 2e-4}),
    ("variant rigid (margin 0.02 m)", "variant", 1 / 1920, {"switches": (0, 0, 0, 0, SPECULATIVE)}),
    ("variant rigid, h 1/3840", "variant", 1 / 3840, {"switches": (0, 0, 0, 0, SPECULATIVE)}),
    (
        "variant rigid, no margin (push-out leaves velocity)",
        "variant",
        1 / 1920,
        {"switches": (0, 0, 0, 0, 0.0)},
    ),
    *(
        (
            f"variant soft floor {hz} Hz, zeta 10",
            "variant",
            1 / 1920,
            {"switches": (hz, 10.0, 3.0, 0, SPECULATIVE)},
        )
        for hz in (60, 120, 240, 480, 960)
    ),
    (
        "variant soft floor 60 Hz, zeta 10, h 1/3840",
        "variant",
        1 / 3840,
        {"switches": (60, 10.0, 3.0, 0, SPECULATIVE)},
    ),
    (
        "variant soft floor 60 Hz, zeta 1",
        "variant",
        1 / 1920,
        {"switches": (60, 1.0, 3.0, 0, SPECULATIVE)},
    ),
    (
        "variant soft floor 60 Hz, zeta 10, relax",
        "variant",
        1 / 1920,
        {"switches": (60, 10.0, 3.0, 1, SPECULATIVE)},
    ),
)


def run_ablation(cases: GenomeSet, runs=ABLATION) -> list[dict]:
    """Every ablation run on the floor cases: one row per run and genome."""
    rows = []
    for label, engine, step, opts in runs:
        t0 = time.process_time()
        if engine == "box2d3":
            trial = TrialSettings("box2d3", Box2D3Numerics(dt=step, substeps=SUBSTEPS))
        elif engine == "reference":
            trial = TrialSettings("reference", ReferenceNumerics(dt=1 / 120, max_step=step))
        else:
            name = _use_variant(_VariantEngine(opts["switches"], step))
            trial = TrialSettings(name, Numerics(dt=1 / 120))
        with box2d3_switch(opts.get("tuning")):
            values = score_genomes(cases, trial, cases.genomes, opts.get("lift", 0.0))
        cpu = time.process_time() - t0
        print(f"{label}: {np.round(values, 3).tolist()} ({cpu:.0f} CPU s)", flush=True)
        rows += [
            {"run": label, "engine": engine, "step": step, "genome": i, "fitness": f}
            for i, f in enumerate(values)
        ]
    return rows


#: Trajectory comparison: (label, trial settings) of the two engines, sampled every TRACE_DT s.
TRACE_DT = 0.01
#: A mass counts as on the floor when its centre is within this of its radius [m].
ON_FLOOR = 1e-3


def trace(cases: GenomeSet, i: int) -> tuple[dict, list[dict]]:
    """Genome i of `cases` on box2d3 (dt 1/480 s) with morpho's contact and with Box2D's 30 Hz,
    and on the reference (h 1/1920 s), sampled every TRACE_DT: (summary, per-sample rows). The
    summary: when each box2d3 centre of mass first parts from the reference's by more than 0.01
    and 0.05 m, and per run the share of samples each mass is on the floor, its mean height
    above r [mm] while on it, and its mean |x velocity| on the floor [m/s] (from the samples)."""
    robot = cases.robot()
    scene = build_scene(robot, GenomeLayout.of(robot).decode(cases.genomes[i]))
    b2 = TrialSettings("box2d3", Box2D3Numerics(dt=1 / 480, substeps=SUBSTEPS))
    runs = {
        "reference": (
            TrialSettings("reference", ReferenceNumerics(dt=1 / 120, max_step=1 / 1920)),
            None,
        ),
        "box2d3": (b2, None),
        "box2d3_30Hz": (b2, BOX2D_TUNING),
    }
    traj = {}
    for name, (trial, tuning) in runs.items():
        trial = replace(trial, record=True, sample_interval=TRACE_DT)
        with box2d3_switch(tuning):
            r = run_batch([scene], trial.time_for(robot), trial)[0]
        traj[name] = r.recording(finite=True)[1]
    n = min(len(t) for t in traj.values())
    w = scene.weights
    com = {k: np.einsum("n,snd->sd", w, t[:n]) for k, t in traj.items()}
    summary: dict = {"genome": i}
    for k in ("box2d3", "box2d3_30Hz"):
        apart = np.linalg.norm(com[k] - com["reference"], axis=1)
        for d in (0.01, 0.05):
            hit = np.nonzero(apart > d)[0]
            summary[f"{k}_t_apart_{d}"] = float(hit[0] * TRACE_DT) if len(hit) else math.nan
    rows = []
    for k, t in traj.items():
        y = t[:n, :, 1] - scene.radii
        vx = np.gradient(t[:n, :, 0], TRACE_DT, axis=0)
        on = y < ON_FLOOR
        masses = range(y.shape[1])
        summary[f"{k}_on_floor_share"] = np.round(on.mean(axis=0), 3).tolist()
        summary[f"{k}_height_on_floor_mm"] = [
            round(1e3 * float(y[on[:, m], m].mean()), 4) if on[:, m].any() else None for m in masses
        ]
        summary[f"{k}_slip_on_floor"] = [
            round(float(np.abs(vx[on[:, m], m]).mean()), 4) if on[:, m].any() else None
            for m in masses
        ]
        for s_ in range(0, n, 10):
            rows.append(
                {"run": k, "genome": i, "t": s_ * TRACE_DT}
                | {"com_x": round(com[k][s_, 0], 5), "com_y": round(com[k][s_, 1], 5)}
                | {f"y{m + 1}": round(y[s_, m], 7) for m in masses}  # [m] above r
            )
    return summary, rows


#: Genomes per set in the default-step comparison (`default`).
DEFAULT_LIMIT = 20


def default_step(limit: int = DEFAULT_LIMIT) -> list[dict]:
    """box2d3 at the default (dt 1/120 s, 4 substeps) with Box2D's default contact tuning and with
    morpho's, against `bench fitness`'s cached truth, on the first `limit` genomes of every set:
    per set and contact, median and p90 |gap| and the share above 0.1 over the non-chaotic."""
    import csv

    from morpho.bench.fitness import truth_path

    rows = []
    trial = TrialSettings("box2d3", Box2D3Numerics(dt=1 / 120, substeps=SUBSTEPS))
    pooled: dict[str, list[float]] = {"morpho": [], "Box2D default": []}
    for gset in load_sets(DATA):
        gset = gset.head(limit)
        with truth_path(DATA, gset).open(newline="") as f:
            truth = [r for r in csv.DictReader(f)][: len(gset.genomes)]
        keep = [i for i, r in enumerate(truth) if r["chaotic"] == "False"]
        if not keep:
            continue
        part = replace(gset, genomes=gset.genomes[keep])
        for contact, tuning in (("morpho", None), ("Box2D default", BOX2D_TUNING)):
            with box2d3_switch(tuning):
                values = score_genomes(part, trial, part.genomes)
            gaps = [abs(v - float(truth[i]["truth"])) for v, i in zip(values, keep, strict=True)]
            pooled[contact] += gaps
            rows.append(_gap_row(gset.name, contact, gaps))
        print(rows[-2], rows[-1], sep="\n", flush=True)
    rows += [_gap_row("all", contact, gaps) for contact, gaps in pooled.items()]
    return rows


def _gap_row(name: str, contact: str, gaps: Sequence[float]) -> dict:
    a = np.abs(gaps)
    return {
        "set": name,
        "contact": contact,
        "genomes": len(a),
        "median_abs_gap": float(np.median(a)),
        "p90_abs_gap": float(np.quantile(a, 0.9)),
        "share_gt_0.1": float((a > 0.1).mean()),
        "max_abs_gap": float(a.max()),
    }


#: Smallest |gap| of a both-stable genome of the before search that the after run re-scores.
NEAR = 0.02


def after(tag: str) -> list[dict]:
    """box2d3's three steps, with this code's contact, on the genomes the before search found
    both-stable with |gap| > NEAR (the floor cases among them); the reference's values are the
    before search's (its kernel is unchanged). One row per genome, before and after side by
    side."""
    runs = settings()[:3]
    picked = [
        r
        for r in search_rows("before")
        if r["both_stable"] == "True" and abs(float(r["gap"])) > NEAR
    ]
    by_name = {s.name: s for s in search_sets()}
    rows = []
    for name in dict.fromkeys(r["set"] for r in picked):
        mine = [r for r in picked if r["set"] == name]
        indices = [int(r["index"]) for r in mine]
        values = {
            label: cached_scores(by_name[name], label, trial, tag, indices) for label, trial in runs
        }
        for r in mine:
            i = int(r["index"])
            b2 = [values[label][i] for label, _ in runs]
            ref = [float(r[label]) for label, _ in settings()[3:]]
            verdict = classify(b2, ref)
            rows.append(
                {
                    "set": name,
                    "index": i,
                    "floor_case_before": r["floor_case"] == "True",
                    "gap_before": float(r["gap"]),
                    "gap_after": verdict["gap"],
                    "box2d3_spread_after": verdict["box2d3_spread"],
                    "floor_case_after": verdict["floor_case"],
                    **{f"{label} before": float(r[label]) for label, _ in runs},
                    **{f"{label} after": values[label][i] for label, _ in runs},
                    **{label: float(r[label]) for label, _ in settings()[3:]},
                }
            )
    return rows


def ablate_main(label: str) -> int:
    cases, picked = floor_cases(label)
    rows = run_ablation(cases)
    write_csv(RESULTS / "contact_ablation.csv", rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
