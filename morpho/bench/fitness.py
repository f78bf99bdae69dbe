"""`morpho bench fitness`: work-precision of the fitness itself, on the real task.

Genome sets (JSON under `benchmarks/data/fitness/sets/`): genomes drawn uniformly over the
whole gene box of the bundled quadruped's experiments 1-4 and of the caterpillar, and the
champions (one per generation, distinct) and final populations of evolved runs, and
`quadruped-exp3-contact-floors`, the experiment-3 genomes on which box2d3 and the reference were
each converged yet differed by more than 0.05 (morpho/bench/contact_floors.py; a set of its own,
kept out of the pooled statistics: `PICKED_KINDS`). Each genome is scored as `morpho evolve`
scores it (one trial of the morphology's trial time, fitness terms of the experiment, state
sampled every 0.1 s).

Ground truth: the reference engine (RK4, float64) at internal steps h = `TRUTH_STEPS` (1/480,
1/1920, 1/7680 s; outer step 1/120 s). A genome's truth is its fitness at 1/7680 s when that
agrees with the fitness at 1/1920 s within `AGREE` (1e-3); otherwise the genome is *chaotic*:
counted and reported apart, never silently dropped (those whose 1/480 and 1/1920 s values
agree while the finest pair does not are counted too, `n_chaotic_coarse_only`). Truth is cached
as CSV (`truth/<set>.csv`, with a `chaotic` column and each genome's fingerprint) and recomputed
only on request.

Settings swept (`settings`): Box2D 2.3 step x velocity/position iterations, Box2D 3.1 step x
substeps, Chipmunk step, reference internal step. For every set and setting, over the
non-chaotic genomes: median, 90th percentile and largest |gap| (gap = fitness - truth), the
share of |gap| above 0.01 and above 0.1, the mean signed gap (bias), and the CPU seconds of the
worker process per trial (process time, not wall time), plus the same pooled over all sets
(set "all"), over the random sets ("random") and over the evolved sets ("evolved").
"""

from __future__ import annotations

import functools
import hashlib
import io
import json
import math
import multiprocessing
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from .. import bundled
from .._files import read_json, read_text
from ..engines import (
    DEFAULT_ENGINE,
    ENGINES,
    Box2D3Numerics,
    Box2DNumerics,
    Numerics,
    PymunkNumerics,
    ReferenceNumerics,
    available,
    check_engine,
    get_engine,
    numerics_class,
)
from ..errors import InputError, SettingsError
from ..evaluate import evaluate_genome
from ..experiments import apply_experiment
from ..fitness import score
from ..genome import GenomeLayout
from ..morphology import Morphology
from ..scene import build_scene
from ..trial import TrialSettings, run_batch
from .common import BENCHMARKS, Progress, load_average, pyplot, save_figure, write_csv
from .scenes import Config, fraction

__all__ = [
    "AGREE",
    "DATA",
    "GOAL",
    "TRUTH_STEPS",
    "GenomeSet",
    "choose_default",
    "classify",
    "coarse_only",
    "evolved_sets",
    "load_set",
    "load_sets",
    "make_sets",
    "random_set",
    "run",
    "settings",
    "summarise",
    "truth",
    "write_set",
]

#: Where the genome sets (`sets/`) and the cached truth (`truth/`) live: the checkout's.
DATA = BENCHMARKS / "data" / "fitness"
#: Internal steps [s] of the reference runs that define the truth, coarse to fine (each 1/4).
TRUTH_STEPS = (1 / 480, 1 / 1920, 1 / 7680)
#: Largest fitness difference between h and h/4 for the reference to count as converged.
AGREE = 1e-3
#: Outer step [s] of the reference runs (the internal step h divides it).
REFERENCE_DT = 1 / 120
#: Issue 11's goal for the default, on non-chaotic genomes: median |gap|, p90 |gap|, share > 0.1.
GOAL = {"median": 0.005, "p90": 0.02, "share_gt_0.1": 0.01}
#: Where the per-set scores of the sweep are kept (by code fingerprint), from the working folder.
CACHE = Path("runs/bench-fitness-cache")
#: Genomes per task of the worker pool (a batch for the reference, one by one for the others).
CHUNK = 10
#: Kinds of hand-picked sets, reported on their own and kept out of the pools ("all", "evolved"),
#: whose statistics stand for the genomes a run meets: "floor", the genomes on which box2d3 and
#: the reference were each converged yet differed (morpho/bench/contact_floors.py, issue 21).
PICKED_KINDS = ("floor",)


@dataclass(frozen=True)
class GenomeSet:
    """Genomes of one morphology set-up: `morphology` a bundled name, `experiment` a paper
    preset (None: the file's own genes and fitness), `kind` "random", "champions", "final" or
    "floor" (`PICKED_KINDS`),
    `genomes` shape (n, genes) in the order of `gene_names`, `source` how they were made."""

    name: str
    morphology: str
    experiment: int | None
    kind: str
    gene_names: tuple[str, ...]
    genomes: np.ndarray
    source: dict[str, Any]

    def robot(self) -> Morphology:
        """The morphology the genomes are scored on."""
        robot = bundled.load(self.morphology)
        return apply_experiment(robot, self.experiment) if self.experiment else robot

    @property
    def fingerprint(self) -> str:
        """12 hex digits of SHA-256 over what determines the truth: morphology, experiment, gene
        names and the genomes' float64 bytes."""
        h = hashlib.sha256(json.dumps([self.morphology, self.experiment, self.gene_names]).encode())
        h.update(np.ascontiguousarray(self.genomes, dtype=float).tobytes())
        return h.hexdigest()[:12]

    def genome_fingerprint(self, i: int) -> str:
        """12 hex digits of SHA-256 over what determines genome i's truth (as `fingerprint`)."""
        h = hashlib.sha256(json.dumps([self.morphology, self.experiment, self.gene_names]).encode())
        h.update(np.ascontiguousarray(self.genomes[i], dtype=float).tobytes())
        return h.hexdigest()[:12]

    def head(self, n: int | None) -> GenomeSet:
        """The set cut to its first `n` genomes (None: all)."""
        return self if n is None else replace(self, genomes=self.genomes[:n])

    def to_json(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "morphology": self.morphology,
            "experiment": self.experiment,
            "kind": self.kind,
            "source": self.source,
            "gene_names": list(self.gene_names),
            "genomes": self.genomes.tolist(),
        }


def _set_name(morphology: str, experiment: int | None) -> str:
    return f"{morphology}-exp{experiment}" if experiment else morphology


def random_set(morphology: str, experiment: int | None, n: int, seed: int) -> GenomeSet:
    """`n` genomes drawn uniformly over the whole gene box (`numpy.random.default_rng(seed)`)."""
    robot = bundled.load(morphology)
    robot = apply_experiment(robot, experiment) if experiment else robot
    layout = GenomeLayout.of(robot)
    genomes = np.random.default_rng(seed).uniform(layout.low, layout.high, (n, layout.size))
    return GenomeSet(
        f"{_set_name(morphology, experiment)}-random",
        morphology,
        experiment,
        "random",
        layout.names,
        genomes,
        {"drawn": "uniform over the gene box", "seed": seed, "n": n},
    )


def evolved_sets(run_folder: Path) -> list[GenomeSet]:
    """The champions (distinct, in order of first appearance) and the final population of a
    finished `morpho evolve` run folder (its run.json and checkpoint.json)."""
    try:
        run = read_json(run_folder / "run.json")
        state = read_json(run_folder / "checkpoint.json")
    except (OSError, ValueError) as e:
        raise InputError(f"{run_folder}: not a finished run folder ({e})") from None
    settings = state["settings"]
    morphology = Path(str(run["morphology_source"])).stem
    experiment = run.get("experiment")
    seed = settings["seed"]
    champions: dict[bytes, list[float]] = {}
    for record in state["history"]:
        g = record["best_genome"]
        champions.setdefault(np.asarray(g, float).tobytes(), g)
    names = tuple(GenomeLayout.of(_robot(morphology, experiment)).names)
    source = {
        "run": str(run_folder),
        "seed": seed,
        "generations": len(state["history"]),
        "population": len(state["evaluated"]),
        "engine": settings["trial"]["engine"],
        "numerics": settings["trial"]["numerics"],
        "command": " ".join(["morpho", *run.get("command", [])[1:]]),
    }
    size = f"g{source['generations']}p{source['population']}"
    base = f"{_set_name(morphology, experiment)}-s{seed}-{size}"
    return [
        GenomeSet(
            f"{base}-champions",
            morphology,
            experiment,
            "champions",
            names,
            np.array(list(champions.values()), float),
            source,
        ),
        GenomeSet(
            f"{base}-final",
            morphology,
            experiment,
            "final",
            names,
            np.array(state["evaluated"], float),
            source,
        ),
    ]


def _robot(morphology: str, experiment: int | None) -> Morphology:
    robot = bundled.load(morphology)
    return apply_experiment(robot, experiment) if experiment else robot


def write_set(folder: Path, gset: GenomeSet) -> Path:
    """Write `gset` to folder/<name>.json; returns the path."""
    from .._files import atomic_write

    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{gset.name}.json"
    atomic_write(path, json.dumps(gset.to_json(), indent=1) + "\n")
    return path


#: The random sets: (bundled morphology, experiment, seed of its draw).
RANDOM_SETS = (
    ("quadruped", 1, 101),
    ("quadruped", 2, 102),
    ("quadruped", 3, 103),
    ("quadruped", 4, 104),
    ("caterpillar", None, 105),
)


def make_sets(data: Path, runs: Sequence[Path] = (), n_random: int = 100) -> list[Path]:
    """Write the random sets (`RANDOM_SETS`, `n_random` genomes each) and the evolved sets of
    the finished run folders `runs` into data/sets; returns the paths written."""
    sets = [random_set(m, e, n_random, seed) for m, e, seed in RANDOM_SETS]
    for folder in runs:
        sets += evolved_sets(Path(folder))
    return [write_set(data / "sets", s) for s in sets]


def load_set(path: Path) -> GenomeSet:
    """A genome set file; InputError naming the file and the JSON path of the first problem."""
    try:
        data = read_json(path)
    except (OSError, ValueError) as e:
        raise InputError(f"{path}: cannot read a genome set ({e})") from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: $: expected an object")
    for key, kind in (("name", str), ("morphology", str), ("kind", str), ("gene_names", list)):
        if not isinstance(data.get(key), kind):
            raise InputError(f"{path}: $.{key}: expected a {kind.__name__}")
    experiment = data.get("experiment")
    if experiment not in (None, 1, 2, 3, 4):
        raise InputError(f"{path}: $.experiment: expected null or 1-4, got {experiment!r}")
    try:
        robot = _robot(data["morphology"], experiment)
    except Exception as e:  # noqa: BLE001 - any failure to load is bad input here
        raise InputError(f"{path}: $.morphology: {e}") from None
    names = tuple(GenomeLayout.of(robot).names)
    if tuple(data["gene_names"]) != names:
        raise InputError(f"{path}: $.gene_names: expected {list(names)}")
    try:
        genomes = np.array(data.get("genomes"), dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{path}: $.genomes: expected a list of lists of numbers") from None
    if genomes.ndim != 2 or genomes.shape[1] != len(names) or not np.isfinite(genomes).all():
        raise InputError(f"{path}: $.genomes: expected n lists of {len(names)} finite numbers")
    return GenomeSet(
        data["name"],
        data["morphology"],
        experiment,
        data["kind"],
        names,
        genomes,
        dict(data.get("source") or {}),
    )


def load_sets(data: Path = DATA, names: Sequence[str] | None = None) -> list[GenomeSet]:
    """The genome sets in data/sets (those named, in that order, or all by name)."""
    folder = data / "sets"
    if names:
        paths = [folder / f"{n}.json" for n in names]
        for p in paths:
            if not p.is_file():
                raise InputError(f"--sets: no genome set {p.stem!r} in {folder}")
    else:
        paths = sorted(folder.glob("*.json"))
        if not paths:
            raise InputError(f"{folder}: no genome sets (*.json)")
    return [load_set(p) for p in paths]


# --- trials in worker processes ------------------------------------------------------------


@functools.lru_cache(maxsize=8)
def _parsed(morphology: str, experiment: int | None) -> tuple[Morphology, GenomeLayout]:
    robot = _robot(morphology, experiment)
    return robot, GenomeLayout.of(robot)


def _score_chunk(task: tuple) -> tuple[int, list[float], list[float], list[str]]:
    """Score genomes[start:] of one set on one setting: (start, fitness, CPU s per trial,
    blow-up reasons). A compiled engine (the reference, euler) runs the chunk as one batch (its
    CPU time shared evenly); the other engines one trial at a time."""
    morphology, experiment, trial_time, engine, numerics, start, genomes = task
    robot, layout = _parsed(morphology, experiment)
    settings = TrialSettings(engine=engine, numerics=numerics, trial_time=trial_time)
    terms = tuple(robot.environment.fitness)
    if ENGINES[engine].compiled:
        _warm(robot, settings)
        t0 = time.process_time()
        scenes = [build_scene(robot, layout.decode(g)) for g in genomes]
        results = run_batch(scenes, settings.time_for(robot), settings)
        cpu = (time.process_time() - t0) / len(genomes)
        return (
            start,
            [score(r, terms)[0] for r in results],
            [cpu] * len(genomes),
            [r.blowup or "" for r in results],
        )
    fitness, cpus, blowups = [], [], []
    for g in genomes:
        t0 = time.process_time()
        e = evaluate_genome(robot, layout, g, settings, terms)
        cpus.append(time.process_time() - t0)
        fitness.append(e.fitness)
        blowups.append(e.error or (e.trial.blowup if e.trial else "") or "")
    return start, fitness, cpus, blowups


_WARM: set[str] = set()


def _warm(robot: Morphology, settings: TrialSettings) -> None:
    """Compile (or load from numba's cache) a compiled engine's kernel in this process before
    the first timed batch: a 0.1 s trial, untimed."""
    if settings.engine not in _WARM:
        run_batch([build_scene(robot)], 0.1, replace(settings, trial_time=None))
        _WARM.add(settings.engine)


def _tasks(gset: GenomeSet, config: Config, trial_time: float | None) -> Iterator[tuple]:
    for start in range(0, len(gset.genomes), CHUNK):
        yield (
            gset.morphology,
            gset.experiment,
            trial_time,
            config.engine,
            config.numerics,
            start,
            gset.genomes[start : start + CHUNK],
        )


def _score_all(
    jobs: list[tuple[GenomeSet, Config]],
    trial_time: float | None,
    workers: int,
    progress: Progress,
    what: str,
) -> dict[tuple[str, str], dict[str, np.ndarray]]:
    """Score every (set, setting) job over `workers` processes (1: in this process): per job,
    arrays "fitness", "cpu" [s per trial] and "blowup" in genome order."""
    out = {
        (s.name, c.label): {
            "fitness": np.full(len(s.genomes), np.nan),
            "cpu": np.full(len(s.genomes), np.nan),
            "blowup": np.full(len(s.genomes), "", dtype=object),
        }
        for s, c in jobs
    }
    tasks = [(s.name, c.label, t) for s, c in jobs for t in _tasks(s, c, trial_time)]
    total = len(tasks)

    def collect(key: tuple[str, str], part: tuple) -> None:
        start, fitness, cpu, blowups = part
        n = len(fitness)
        out[key]["fitness"][start : start + n] = fitness
        out[key]["cpu"][start : start + n] = cpu
        out[key]["blowup"][start : start + n] = blowups

    if not tasks:
        return out
    if workers <= 1:
        for done, (name, label, t) in enumerate(tasks):
            if progress:
                progress(done, total, f"{what}: {name} {label}")
            collect((name, label), _score_chunk(t))
        return out
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(workers) as pool:
        # Each task carries its own index: results arrive in any order.
        indexed = [(i, t) for i, (_, _, t) in enumerate(tasks)]
        for done, (i, part) in enumerate(pool.imap_unordered(_indexed_chunk, indexed)):
            name, label, _ = tasks[i]
            if progress:
                progress(done + 1, total, f"{what}: {name} {label}")
            collect((name, label), part)
    return out


def _indexed_chunk(item: tuple[int, tuple]) -> tuple[int, tuple]:
    i, task = item
    return i, _score_chunk(task)


# --- truth ---------------------------------------------------------------------------------


def reference_config(h: float) -> Config:
    """The reference engine at internal step h [s] (outer step `REFERENCE_DT`, or h if larger)."""
    return Config(
        f"{check_engine()} h={fraction(h)}",
        check_engine(),
        ReferenceNumerics(dt=max(REFERENCE_DT, h), max_step=h),
    )


def classify(values: Sequence[float], steps: Sequence[float] = TRUTH_STEPS) -> tuple[float, float]:
    """(truth, its step [s]) from the fitness at `steps` (coarse to fine, each a quarter of the
    last): the value at the finest step when it agrees with the value at 4x that step within
    `AGREE`; (NaN, NaN) otherwise (chaotic). A coarser pair that agrees does not make a truth
    when the finest pair disagrees: measured, such genomes differ by up to 1.0 between 1/1920
    and 1/7680 s (`coarse_only` counts them)."""
    if abs(values[-2] - values[-1]) <= AGREE:
        return float(values[-1]), float(steps[-1])
    return math.nan, math.nan


def coarse_only(values: Sequence[float]) -> bool:
    """Whether some coarser pair of `values` agrees within `AGREE` while the finest does not."""
    pairs = [abs(a - b) <= AGREE for a, b in zip(values[:-1], values[1:], strict=False)]
    return not pairs[-1] and any(pairs[:-1])


def _truth_columns(h: float) -> tuple[str, str]:
    return f"fitness_h{round(1 / h)}", f"cpu_s_h{round(1 / h)}"


def truth_path(data: Path, gset: GenomeSet) -> Path:
    return data / "truth" / f"{gset.name}.csv"


def _read_truth(path: Path, gset: GenomeSet) -> tuple[list[dict], list[dict]]:
    """The cached truth rows of `gset`'s genomes from the first on, as long as each row is of
    the genome at its index (the truth rule applied anew), and the cached rows beyond the
    set's genomes, as they are (([], []) if there is no cache)."""
    import csv

    if not path.is_file():
        return [], []
    rows = [_typed(r) for r in csv.DictReader(io.StringIO(read_text(path), newline=""))]
    n = len(gset.genomes)
    out: list[dict] = []
    for i, row in enumerate(rows[:n]):
        if row.get("genome_fingerprint") != gset.genome_fingerprint(i):
            return out, []  # a cache of other genomes from here on
        row.update(_classified([row[_truth_columns(h)[0]] for h in TRUTH_STEPS]))
        out.append(row)
    return out, rows[n:]


def _classified(values: Sequence[float], steps: Sequence[float] = TRUTH_STEPS) -> dict[str, Any]:
    value, step = classify(values, steps)
    return {
        "truth": value,
        "truth_step": step,
        "chaotic": not math.isfinite(value),
        "coarse_only": coarse_only(values),
    }


def _typed(row: dict[str, str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in row.items():
        if k in ("set", "genome_fingerprint", "blowup"):
            out[k] = v
        elif k in ("index",):
            out[k] = int(v)
        elif k in ("chaotic", "coarse_only"):
            out[k] = v == "True"
        else:
            out[k] = float(v) if v != "" else math.nan
    return out


def truth(
    sets: list[GenomeSet],
    data: Path | None,
    recompute: bool = False,
    trial_time: float | None = None,
    workers: int = 2,
    progress: Progress = None,
    steps: Sequence[float] = TRUTH_STEPS,
) -> dict[str, list[dict]]:
    """Per set, one row per genome: the fitness and CPU time at every truth step, `truth`,
    `truth_step`, `chaotic` and `coarse_only`. Read from data/truth/<set>.csv for the genomes
    it holds (each row checked against its genome's fingerprint) unless `recompute`; the others
    are computed and added there (`data` None: never cached; a cache never loses rows)."""
    out: dict[str, list[dict]] = {}
    cached: dict[str, list[dict]] = {}
    todo: list[tuple[GenomeSet, int]] = []  # (set, index of its first genome to compute)
    for gset in sets:
        rows, beyond = ([], []) if data is None else _read_truth(truth_path(data, gset), gset)
        cached[gset.name] = beyond if len(rows) == len(gset.genomes) else []
        start = 0 if recompute else len(rows)
        if start < len(gset.genomes):
            todo.append((gset, start))
        out[gset.name] = rows
    configs = [reference_config(h) for h in steps]
    missing = [replace(s, genomes=s.genomes[start:]) for s, start in todo]
    scored = _score_all(
        [(s, c) for s in missing for c in configs], trial_time, workers, progress, "truth"
    )
    for (gset, start), part in zip(todo, missing, strict=True):
        rows = []
        for j in range(len(part.genomes)):
            values = [float(scored[(gset.name, c.label)]["fitness"][j]) for c in configs]
            row: dict[str, Any] = {"set": gset.name, "index": start + j}
            for h, c, v in zip(steps, configs, values, strict=True):
                f_col, cpu_col = _truth_columns(h)
                row[f_col] = v
                row[cpu_col] = float(scored[(gset.name, c.label)]["cpu"][j])
            row.update(
                **_classified(values, steps),
                blowup=scored[(gset.name, configs[-1].label)]["blowup"][j],
                genome_fingerprint=gset.genome_fingerprint(start + j),
            )
            rows.append(row)
        out[gset.name] = out[gset.name][:start] + rows
        if data is not None:  # rows cached beyond the set's genomes are kept
            kept = out[gset.name] + cached[gset.name]
            write_csv(truth_path(data, gset), [_truth_row(r) for r in kept])
    return out


def _truth_row(row: dict[str, Any]) -> dict[str, Any]:
    """A truth row in the cache's column order."""
    keys = ["set", "index"]
    for h in TRUTH_STEPS:
        keys += _truth_columns(h)
    keys += ["truth", "truth_step", "chaotic", "coarse_only", "blowup", "genome_fingerprint"]
    return {k: row[k] for k in keys}


# --- the sweep -----------------------------------------------------------------------------


#: Box2D 3.1's (step [s], substeps) swept: up to 8 substeps at 1/60 and 1/120 s, 4 at 1/240 s,
#: 2 at 1/480 s (the costlier ones are beyond 4x today's default, issue 11's search range).
BOX2D3_GRID = (
    *((1 / 60, n) for n in (1, 2, 4, 8)),
    *((1 / 120, n) for n in (1, 2, 4, 8)),
    *((1 / 240, n) for n in (1, 2, 4)),
    *((1 / 480, n) for n in (1, 2)),
)


#: Engines whose settings are the measured grid below; every other registered engine is
#: swept over its own `knobs` at `KNOB_DT`.
GRID_ENGINES = ("box2d", "box2d3", "pymunk", "reference")
KNOB_DT = 1 / 120


def settings(quick: bool = False, only: Sequence[str] = ()) -> list[Config]:
    """The settings swept, labelled "ENGINE KNOB @ 1/N" ("reference h=1/N" for the reference);
    engines whose binding is missing are left out, and with `only` every setting whose label
    starts with none of its prefixes. The truth steps' reference rows come from the truth
    itself (`truth`), so they are not listed here."""
    out: list[Config] = []

    def add(engine: str, knob: str, numerics: Numerics) -> None:
        if available(engine):
            out.append(Config(f"{engine} {knob} @ {fraction(numerics.dt)}", engine, numerics))

    for name in ENGINES:
        if name not in GRID_ENGINES and available(name):
            knobs = get_engine(name).knobs(KNOB_DT)
            for knob in list(knobs)[: 1 if quick else None]:
                add(name, knob, knobs[knob])
    _grid(quick, add, out)
    return [c for c in out if not only or c.label.startswith(tuple(only))]


def _grid(quick: bool, add, out: list[Config]) -> None:  # noqa: ANN001
    """Append the measured grid of the Box2D engines, Chipmunk and the reference to `out`
    (`settings`'s `add` appends to it too)."""
    if quick:
        for dt in (1 / 60, 1 / 120, 1 / 240):
            add("box2d3", "2 sub", Box2D3Numerics(dt=dt, substeps=2))
        add("box2d3", "4 sub", Box2D3Numerics(dt=1 / 120, substeps=4))  # the default
        add("box2d", "8/3", Box2DNumerics(dt=1 / 120))
        out.append(reference_config(1 / 120))
        return
    for dt in (1 / 60, 1 / 120, 1 / 240, 1 / 480):
        add("box2d", "8/3", Box2DNumerics(dt=dt, velocity_iterations=8, position_iterations=3))
    for dt in (1 / 120, 1 / 240):
        add("box2d", "4/2", Box2DNumerics(dt=dt, velocity_iterations=4, position_iterations=2))
    for dt, substeps in BOX2D3_GRID:
        add("box2d3", f"{substeps} sub", Box2D3Numerics(dt=dt, substeps=substeps))
    for dt in (1 / 60, 1 / 120, 1 / 240):
        add("pymunk", "10 it", PymunkNumerics(dt=dt, iterations=10))
    out += [reference_config(h) for h in (1 / 120, 1 / 240)]


def default_label(engine: str = DEFAULT_ENGINE) -> str:
    """The label of `engine`'s default setting (its settings class's defaults; the default
    engine's unless named): the label of its knob with those settings."""
    n = numerics_class(engine)()
    if isinstance(n, ReferenceNumerics):
        return reference_config(n.max_step).label
    knobs = get_engine(engine).knobs(n.dt) if available(engine) else {}
    knob = next((k for k, v in knobs.items() if v == n), "")
    return f"{engine} {knob} @ {fraction(n.dt)}"


def gap_statistics(gaps: np.ndarray) -> dict[str, float]:
    """The statistics of fitness gaps (engine - truth, shape (n,)): median, p90 and max of
    |gap|, the shares of |gap| above 0.01 and 0.1, the signed mean; NaN for no gap."""
    gaps = np.asarray(gaps, dtype=float)
    a = np.abs(gaps)
    has = len(a) > 0
    return {
        "median_abs_gap": float(np.median(a)) if has else math.nan,
        "p90_abs_gap": float(np.percentile(a, 90)) if has else math.nan,
        "max_abs_gap": float(a.max()) if has else math.nan,
        "share_gt_0.01": float(np.mean(a > 0.01)) if has else math.nan,
        "share_gt_0.1": float(np.mean(a > 0.1)) if has else math.nan,
        "mean_signed_gap": float(np.mean(gaps)) if has else math.nan,
    }


def summarise(gaps: np.ndarray, cpu: np.ndarray, n_chaotic: int) -> dict[str, Any]:
    """The table's statistics of one (set, setting): `gaps` fitness - truth of the non-chaotic
    genomes (`gap_statistics`), `cpu` [s] per trial of every genome."""
    return {
        "n_genomes": len(cpu),
        "n_chaotic": n_chaotic,
        "n_scored": len(gaps),
        **gap_statistics(gaps),
        "cpu_s_per_trial": float(np.mean(cpu)) if len(cpu) else math.nan,
    }


def _meets(row: dict[str, Any]) -> bool:
    return bool(
        row["n_scored"] > 0
        and row["median_abs_gap"] <= GOAL["median"]
        and row["p90_abs_gap"] <= GOAL["p90"]
        and row["share_gt_0.1"] <= GOAL["share_gt_0.1"]
    )


def table(
    sets: list[GenomeSet],
    truths: dict[str, list[dict]],
    scored: dict[tuple[str, str], dict[str, np.ndarray]],
    configs: list[Config],
    steps: Sequence[float] = TRUTH_STEPS,
) -> tuple[list[dict], list[dict]]:
    """(summary rows per set and pool x setting, per-genome rows). The truth steps' reference
    settings are read from `truths`."""
    labels = [(c.label, c.engine, c.numerics) for c in configs] + [
        (reference_config(h).label, check_engine(), reference_config(h).numerics) for h in steps
    ]
    per_genome: list[dict] = []
    for gset in sets:
        rows = truths[gset.name]
        truth_values = np.array([r["truth"] for r in rows])
        for label, engine, _ in labels:
            if (gset.name, label) in scored:
                got = scored[(gset.name, label)]
                fitness, cpu, blowup = got["fitness"], got["cpu"], got["blowup"]
            else:
                h = next(h for h in steps if reference_config(h).label == label)
                f_col, cpu_col = _truth_columns(h)
                fitness = np.array([r[f_col] for r in rows])
                cpu = np.array([r[cpu_col] for r in rows])
                blowup = np.full(len(rows), "", dtype=object)
            for i in range(len(rows)):
                per_genome.append(
                    {
                        "set": gset.name,
                        "kind": gset.kind,
                        "index": i,
                        "setting": label,
                        "engine": engine,
                        "fitness": float(fitness[i]),
                        "truth": float(truth_values[i]),
                        "truth_step": rows[i]["truth_step"],
                        "gap": float(fitness[i] - truth_values[i]),
                        "chaotic": bool(rows[i]["chaotic"]),
                        "coarse_only": bool(rows[i].get("coarse_only", False)),
                        "cpu_s": float(cpu[i]),
                        "blowup": blowup[i],
                    }
                )
    pools: dict[str, list[str]] = {gset.name: [gset.name] for gset in sets}
    pools["random"] = [s.name for s in sets if s.kind == "random"]
    pools["evolved"] = [s.name for s in sets if s.kind in ("champions", "final")]
    # only picked sets asked for: "all" is them (the default's rule needs a pool)
    pools["all"] = [s.name for s in sets if s.kind not in PICKED_KINDS] or [s.name for s in sets]
    kinds = {s.name: s.kind for s in sets}
    load = round(load_average(), 2)
    default = default_label()
    summary = []
    for pool, members in pools.items():
        if not members or (pool in ("random", "evolved") and members == pools["all"]):
            continue
        for label, engine, numerics in labels:
            mine = [r for r in per_genome if r["setting"] == label and r["set"] in members]
            gaps = np.array([r["gap"] for r in mine if not r["chaotic"]])
            cpu = np.array([r["cpu_s"] for r in mine])
            row: dict[str, Any] = {
                "set": pool,
                "kind": kinds.get(pool, pool),
                "setting": label,
                "engine": engine,
                "dt": numerics.dt,
                "knob": label.split(" @ ")[0],
                **summarise(gaps, cpu, sum(r["chaotic"] for r in mine)),
                "n_chaotic_coarse_only": sum(r["coarse_only"] for r in mine),
                "blowups": sum(1 for r in mine if r["blowup"]),
            }
            row["is_default"] = label == default
            row["meets_goal"] = _meets(row)
            row["load_1min"] = load
            summary.append(row)
    for pool in pools:
        base = next(
            (r["cpu_s_per_trial"] for r in summary if r["set"] == pool and r["is_default"]),
            math.nan,
        )
        for r in summary:
            if r["set"] == pool:
                r["cost_vs_default"] = r["cpu_s_per_trial"] / base if base > 0 else math.nan
    return summary, per_genome


#: Engines to evolve with (issue 11, item 6 chooses the default among them).
BOX2D_ENGINES = ("box2d", "box2d3")


def choose_default(summary: list[dict], pool: str = "all") -> dict[str, Any]:
    """Issue 11 item 6's rule on `pool`'s rows: the cheapest Box2D setting meeting `GOAL`
    within 4x today's default CPU cost; if none, the one with the smallest p90 |gap| (then
    median) within 2x. Returns the rule applied, the setting and its figures (setting "none"
    when no Box2D row is there), with the cheapest reference setting meeting the goal beside."""
    rows = [r for r in summary if r["set"] == pool and np.isfinite(r["median_abs_gap"])]
    box2d = [r for r in rows if r["engine"] in BOX2D_ENGINES]
    meeting = [r for r in box2d if r["meets_goal"] and r["cost_vs_default"] <= 4]
    best: dict | None
    if meeting:
        best, rule = min(meeting, key=lambda r: r["cpu_s_per_trial"]), "cheapest meeting the goal"
    else:
        within = [r for r in box2d if r["cost_vs_default"] <= 2]
        best = min(within, key=lambda r: (r["p90_abs_gap"], r["median_abs_gap"]), default=None)
        rule = "none meets the goal within 4x: smallest p90 within 2x"
    reference = min(
        (r for r in rows if r["engine"] == check_engine() and r["meets_goal"]),
        key=lambda r: r["cpu_s_per_trial"],
        default=None,
    )
    out: dict[str, Any] = {
        "set": pool,
        "rule": rule,
        "setting": best["setting"] if best else "none",
    }
    keys = ("median_abs_gap", "p90_abs_gap", "share_gt_0.1", "cpu_s_per_trial", "cost_vs_default")
    out.update({k: best[k] if best else math.nan for k in keys})
    out["reference_meeting_goal"] = reference["setting"] if reference else "none"
    out["reference_cost_vs_default"] = reference["cost_vs_default"] if reference else math.nan
    return out


def plot(summary: list[dict], path: Path, pool: str = "all", label: str = "") -> Path:
    """Log-log |gap| (median and p90 of `pool`'s non-chaotic genomes) against CPU seconds per
    trial: a marker series per engine, the goal as dashed lines, today's default circled."""
    plt = pyplot()
    rows = [r for r in summary if r["set"] == pool and np.isfinite(r["median_abs_gap"])]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8), layout="constrained")
    markers = {"box2d": "o", "box2d3": "s", "pymunk": "^", "reference": "D", "euler": "v"}
    engines = list(dict.fromkeys(r["engine"] for r in rows))
    for ax, (metric, goal, title) in zip(
        axes,
        (("median_abs_gap", GOAL["median"], "median"), ("p90_abs_gap", GOAL["p90"], "90th pct")),
        strict=True,
    ):
        for i, engine in enumerate(engines):
            mine = [r for r in rows if r["engine"] == engine]
            # A floor for a gap of exactly 0 (the reference at the truth step) on a log axis.
            ys = [max(r[metric], 1e-6) for r in mine]
            ax.scatter(
                [r["cpu_s_per_trial"] for r in mine],
                ys,
                marker=markers.get(engine, "x"),
                color=plt.cm.tab10(i),
                label=engine,
                s=28,
            )
            for knob in dict.fromkeys(r["knob"] for r in mine):
                line = sorted(
                    (r["cpu_s_per_trial"], y)
                    for r, y in zip(mine, ys, strict=True)
                    if r["knob"] == knob
                )
                ax.plot(*zip(*line, strict=True), "-", color=plt.cm.tab10(i), lw=0.6, alpha=0.5)
            for r, y in zip(mine, ys, strict=True):
                ax.annotate(
                    r["setting"].split(" ", 1)[1],
                    (r["cpu_s_per_trial"], y),
                    fontsize=5,
                    xytext=(3, 2),
                    textcoords="offset points",
                )
        for r in rows:
            if r["is_default"]:
                ax.scatter(
                    [r["cpu_s_per_trial"]],
                    [max(r[metric], 1e-6)],
                    s=160,
                    facecolors="none",
                    edgecolors="k",
                    label="today's default",
                )
        ax.axhline(goal, color="grey", ls="--", lw=1, label=f"goal {goal:g}")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(plt.NullFormatter())
        ax.set_xlabel("CPU seconds per trial (process time; lines: one knob, the step varied)")
        ax.set_ylabel(f"{title} |fitness - truth| (non-chaotic)")
        ax.grid(True, which="both", alpha=0.2)
    axes[0].legend(fontsize=7)
    n = next((r for r in rows), {"n_genomes": 0, "n_chaotic": 0})
    fig.suptitle(
        f"fitness work-precision{' (' + label + ')' if label else ''}, set {pool!r}: "
        f"{n['n_genomes']} genomes, "
        f"{n['n_chaotic']} chaotic (left out); load {rows[0]['load_1min'] if rows else ''}"
    )
    return save_figure(fig, path)


def _write_gzip_csv(path: Path, rows: list[dict]) -> Path:
    """`write_csv`, gzip-compressed (no time stamp, so the same rows give the same bytes)."""
    import gzip

    from .._files import atomic_write, csv_text

    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, gzip.compress(csv_text(rows).encode(), mtime=0))
    return path


def code_fingerprint() -> str:
    """12 hex digits of SHA-256 over the sources that determine a trial's fitness (engines,
    scene, oscillator, trial, fitness, evaluation) and the engines' binding versions."""
    from importlib import metadata

    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for path in sorted(
        [*(root / "engines").glob("*.py")]
        + [root / f"{m}.py" for m in ("scene", "oscillator", "trial", "fitness", "evaluate")]
    ):
        h.update(path.read_bytes())
    for dist in ("Box2D", "pyb2d3", "pymunk", "numba", "numpy"):
        try:
            h.update(f"{dist}={metadata.version(dist)}".encode())
        except metadata.PackageNotFoundError:
            h.update(f"{dist}=none".encode())
    return h.hexdigest()[:12]


def _scores_of_set(
    gset: GenomeSet,
    configs: list[Config],
    trial_time: float | None,
    workers: int,
    progress: Progress,
    cache_folder: Path,
) -> dict[tuple[str, str], dict[str, np.ndarray]]:
    """Scores of one set on every setting. Kept in cache_folder/<set>.json, so that a run
    that was stopped continues where it stopped when re-run; a cache of other genomes, trial
    time or code (`code_fingerprint`) is ignored."""
    from .._files import atomic_write

    key = {"set": gset.fingerprint, "trial_time": trial_time, "code": code_fingerprint()}
    path = cache_folder / f"{gset.name}.json"
    cached: dict[str, Any] = {}
    try:
        data = read_json(path)
        if data.get("key") == key:
            cached = data["scores"]
    except (OSError, ValueError, KeyError, TypeError):
        pass
    todo = [c for c in configs if c.label not in cached]
    fresh = _score_all([(gset, c) for c in todo], trial_time, workers, progress, "sweep")
    scores = {
        **cached,
        **{label: {k: v.tolist() for k, v in got.items()} for (_, label), got in fresh.items()},
    }
    cache_folder.mkdir(parents=True, exist_ok=True)
    atomic_write(path, json.dumps({"key": key, "scores": scores}))
    return {
        (gset.name, c.label): {
            "fitness": np.array(scores[c.label]["fitness"], float),
            "cpu": np.array(scores[c.label]["cpu"], float),
            "blowup": np.array(scores[c.label]["blowup"], dtype=object),
        }
        for c in configs
    }


QUICK_SETS = ("quadruped-exp3-random", "caterpillar-random")
QUICK_GENOMES = 4
QUICK_TRIAL_TIME = 10.0


def run(
    out: Path,
    data: Path = DATA,
    quick: bool = False,
    sets: Sequence[str] | None = None,
    limit: int | None = None,
    recompute_truth: bool = False,
    workers: int = 2,
    label: str = "",
    cache: Path = CACHE,
    progress: Progress = None,
    only: Sequence[str] = (),
) -> list[Path]:
    """Run the benchmark on the sets of data/sets; write fitness<label>.csv (the table),
    fitness<label>_default.csv (`choose_default` on the pools "all", "random", "evolved"),
    fitness<label>_genomes.csv.gz (every genome x setting) and fitness<label>.png into `out`;
    per-set scores are kept in cache/<code fingerprint>/ (a stopped run continues from them).
    `quick`: the first `QUICK_GENOMES` genomes of `QUICK_SETS`, `QUICK_TRIAL_TIME` s trials,
    four settings, truth computed afresh (never cached).

    data: Folder of the genome sets (sets/) and cached truth (truth/).
    sets: Genome sets by name, one or more (repeatable); None: all.
    limit: Only the first N genomes of each set.
    recompute_truth: Recompute the reference truth even where it is cached.
    workers: Worker processes (1-2).
    label: Suffix of the file names: fitness_LABEL.csv (e.g. before).
    cache: Folder of per-set scores: a stopped run continues from them.
    only: Only the settings whose label starts with one of these, one or more (repeatable),
        e.g. 'euler' or 'box2d3 4 sub @ 1/120'; none: all."""
    if not 1 <= workers <= 2:
        raise SettingsError(f"--workers: 1 or 2 (the machine's cores), got {workers}")
    chosen = load_sets(data, list(sets) if sets else (QUICK_SETS if quick else None))
    trial_time = None
    if quick:
        chosen = [s.head(QUICK_GENOMES) for s in chosen]
        trial_time = QUICK_TRIAL_TIME
    elif limit:
        chosen = [s.head(limit) for s in chosen]
    truths = truth(
        chosen,
        None if quick else data,
        recompute_truth,
        trial_time,
        workers,
        progress,
    )
    configs = settings(quick, only)
    stem = f"fitness{('_' + label) if label else ''}"
    scored: dict[tuple[str, str], dict[str, np.ndarray]] = {}
    for gset in chosen:
        scored.update(
            _scores_of_set(gset, configs, trial_time, workers, progress, cache / code_fingerprint())
        )
    summary, per_genome = table(chosen, truths, scored, configs)
    pools = [p for p in ("all", "random", "evolved") if any(r["set"] == p for r in summary)]
    return [
        write_csv(out / f"{stem}.csv", summary),
        write_csv(out / f"{stem}_default.csv", [choose_default(summary, p) for p in pools]),
        _write_gzip_csv(out / f"{stem}_genomes.csv.gz", per_genome),
        plot(summary, out / f"{stem}.png", label=label),
    ]
