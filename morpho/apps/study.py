"""A declared study of the paper's unknowns: a grid of readings, each run as reproduce's cells.

A plan (TOML, `Plan`) names the experiments, the seeds, the run size, the engine and *axes*:
each axis a set of named variants, each variant a few overrides of the robot, its environment
or its fitness (`Variant`). The readings are every combination of one variant per axis
(`readings`), named by their variants joined with '.'. Every reading × experiment × seed is one
`morpho.apps.reproduce.Cell`, run (cached, resumable, never silently replaced) by
`morpho.apps.reproduce.run_cells` into OUT/READING/ENGINE/expN/seedS/; the cache key holds a digest
of the reading's robot, so a changed variant is a new run.

The report (OUT/report.md, `write_report`) has every reading of the plan, finished or not: per
reading the paper's four claims judged with their margins against the seeds' spread
(`morpho.apps.reproduce.verdicts`), the final average ± sd, the behaviour classes of the final
populations, a typical individual's film strip and the champions' robustness (the spread of
their fitness with the step, k and the floor friction nudged, `crosscheck.perturbation_spread`).
Variant formulas are in docs/study/README.md.
"""

from __future__ import annotations

import itertools
import json
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
)

from .. import bundled
from .._files import atomic_write, read_bytes, save_figure
from ..bench.fitness import AGREE, gap_statistics
from ..crosscheck import chaos_test, reference_numerics
from ..engines import DEFAULT_ENGINE, check_engine, check_engine_name
from ..errors import MorphoError, SettingsError, UnreadableFile
from ..evolution import EvolutionSettings
from ..experiments import EXPERIMENTS
from ..fitness import TERMS, score
from ..genome import GenomeLayout
from ..morphology import MAX_TRIAL_TIME, Morphology
from ..morphology import load as load_morphology
from ..morphology import loads as parse_morphology
from ..runfolder import prepare_out_folder
from ..scene import build_scene
from ..trial import run_batch, trial_steps
from .reproduce import (
    MAX_SEEDS,
    PAPER,
    Cell,
    OnRunDone,
    RunSize,
    Statistics,
    behaviour_figure,
    check_folders,
    fitness_figure,
    mean_sd,
    read_result,
    run_cells,
    run_folder,
    run_in_processes,
    size_warning,
    statistics,
    typical_strip,
)

__all__ = [
    "CLAIMS",
    "Confirm",
    "Plan",
    "PlanError",
    "Reading",
    "Size",
    "StudyPlan",
    "Variant",
    "check_study_folder",
    "claim_folder",
    "finished_runs",
    "holds_a_study",
    "load_plan",
    "population_accuracy",
    "read_accuracy",
    "plan_schema",
    "readings",
    "start_line",
    "study",
    "total_runs",
    "vary",
    "write_report",
]

#: A name of an axis, a variant or a plan: it becomes part of folder and file names.
Name = Annotated[str, Field(pattern=r"^[a-z0-9][a-z0-9_-]{0,31}$")]
#: The alternative readings of Altitude a variant may choose (`morpho.fitness.TERMS`).
ALTITUDE_TERMS = tuple(t for t in TERMS if t.startswith("altitude"))
AltitudeTerm = Literal[*ALTITUDE_TERMS]  # type: ignore[valid-type]
Positive = Annotated[float, Field(strict=True, gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(strict=True, ge=0, allow_inf_nan=False)]
MAX_GENERATIONS = 100_000
MAX_POPULATION = 100_000

_STRICT = ConfigDict(frozen=True, extra="forbid", strict=True)


def _registered(name: str) -> str:
    """An engine name of the registry (ValueError naming the registered ones otherwise)."""
    try:
        return check_engine_name(name)
    except SettingsError as e:
        raise ValueError(str(e).removeprefix("engine: ")) from None


#: An engine of the registry, by name.
EngineName = Annotated[str, AfterValidator(_registered)]


class Variant(BaseModel):
    """One variant of an axis: the overrides it makes (absent: unchanged). Two axes of a plan
    must not override the same field."""

    model_config = _STRICT
    robot: str | None = Field(
        None,
        description="Base robot: a bundled name, or a morphology file (a path relative to the "
        "plan's folder). Default: the bundled quadruped.",
    )
    positions_scale: Positive | None = Field(
        None, description="Scale of every mass position about the lowest mass [-]."
    )
    drag: NonNegative | None = Field(None, description="environment.drag c [N s/m].")
    friction: NonNegative | None = Field(None, description="environment.floor.friction μ [-].")
    goal_distance: Positive | None = Field(
        None,
        description="Distance [m] from the start centre of mass to the goal's left edge; the "
        "goal keeps its width and the field is widened to hold it.",
    )
    trial_time: Annotated[float, Field(gt=0, le=MAX_TRIAL_TIME)] | None = Field(
        None, description="Trial time [s] (default: the plan's size.trial_time)."
    )
    altitude: AltitudeTerm | None = Field(
        None, description="The fitness term that replaces `altitude` (an alternative reading)."
    )


class Size(BaseModel):
    """The run size of every cell (Table 3's by default)."""

    model_config = _STRICT
    generations: Annotated[int, Field(ge=1, le=MAX_GENERATIONS)] = 100
    population: Annotated[int, Field(ge=2, le=MAX_POPULATION)] = 100
    trial_time: Annotated[float, Field(gt=0, le=MAX_TRIAL_TIME)] = 100.0


class Confirm(BaseModel):
    """The confirmation (issue 22, items 3 and 4): once every reading of the grid has run, the
    one that reproduces the most of the paper's claims (ties: the fewest variants changed from
    each axis's first, then the grid's order) is run again on `engine`, `seeds` seeds, at the
    plan's size; its final populations' accuracy is measured individual by individual."""

    model_config = _STRICT
    engine: EngineName = Field(DEFAULT_ENGINE, description="The engine the chosen reading runs on.")
    seeds: Annotated[int, Field(ge=1, le=MAX_SEEDS)] = 5
    fine_step: Annotated[float, Field(strict=True, ge=1 / 7680, le=1 / 120)] = Field(
        1 / 1920,
        description="The reference's internal step [s] the populations' fitness is checked at; "
        "the gap is taken at a quarter of it where the two agree (1/1920 s: bench fitness's).",
    )


class Plan(BaseModel):
    """A study plan: experiments × seeds × the readings of its axes, at one size and engine,
    and optionally the confirmation of its best reading on another engine."""

    model_config = _STRICT
    name: Name
    description: str = Field("", max_length=10_000)
    engine: EngineName = Field(check_engine(), description="The engine every cell evolves on.")
    experiments: Annotated[list[Literal[1, 2, 3, 4]], Field(min_length=1, max_length=4)]
    seeds: Annotated[int, Field(ge=1, le=MAX_SEEDS)] = 5
    size: Size = Size()
    axes: dict[Name, Annotated[dict[Name, Variant], Field(min_length=1)]] = Field(
        default_factory=dict, description="Axis name -> variant name -> overrides."
    )
    confirm: Confirm | None = None

    @field_validator("confirm")
    @classmethod
    def _other_engine(cls, confirm: Confirm | None, info: ValidationInfo) -> Confirm | None:
        if confirm is not None and confirm.engine == info.data.get("engine"):
            raise ValueError(
                f"engine {confirm.engine!r} is the grid's own: the confirmation runs on another"
            )
        return confirm

    @field_validator("experiments")
    @classmethod
    def _distinct(cls, value: list[int]) -> list[int]:
        if len(set(value)) < len(value):
            raise ValueError("an experiment is named twice")
        return value


def plan_schema() -> dict[str, Any]:
    """The JSON Schema of a plan (the TOML's tables as JSON objects)."""
    return Plan.model_json_schema()


@dataclass(frozen=True)
class Reading:
    """One combination of variants: `variants` axis -> variant name, `robot` the base robot
    with its overrides made, `altitude` the Altitude term's name, `trial_time` [s]."""

    name: str
    variants: dict[str, str]
    robot: Morphology
    altitude: str
    trial_time: float

    def cells(self, plan: Plan, engine: str | None = None, seeds: int | None = None) -> list[Cell]:
        """Its cells: every experiment × seed of the plan (or `seeds` seeds), experiments in
        order, on the plan's engine (or `engine`)."""
        size = RunSize(plan.size.generations, plan.size.population, self.trial_time)
        return [
            Cell(
                self.robot,
                self.name,
                e,
                seed,
                engine or plan.engine,
                size,
                self._fitness(e),
                pinned=True,
            )
            for e in plan.experiments
            for seed in range(plan.seeds if seeds is None else seeds)
        ]

    def changes(self, plan: Plan) -> int:
        """How many of its variants are not their axis's first (today's choice)."""
        return sum(name != next(iter(plan.axes[a])) for a, name in self.variants.items())

    def _fitness(self, experiment: int) -> tuple[str, ...] | None:
        terms = EXPERIMENTS[experiment].fitness
        if self.altitude == "altitude" or "altitude" not in terms:
            return None
        return tuple(self.altitude if t == "altitude" else t for t in terms)


@dataclass(frozen=True)
class StudyPlan:
    """A validated plan file: its model, its path and its readings, in grid order."""

    plan: Plan
    path: Path
    readings: list[Reading]

    def jobs(self, out: Path) -> list[tuple[Cell, Path]]:
        """(cell, run folder) of every cell of every reading."""
        return [
            (c, run_folder(Path(out) / r.name, c.engine, c.experiment, c.seed))
            for r in self.readings
            for c in r.cells(self.plan)
        ]

    def confirmation_jobs(self, out: Path, reading: Reading) -> list[tuple[Cell, Path]]:
        """(cell, run folder) of the confirmation of `reading` (the plan has a `confirm`)."""
        assert self.plan.confirm is not None
        cells = reading.cells(self.plan, self.plan.confirm.engine, self.plan.confirm.seeds)
        return [
            (c, run_folder(Path(out) / reading.name, c.engine, c.experiment, c.seed)) for c in cells
        ]


class PlanError(MorphoError, ValueError):
    """A plan that cannot run: one line per problem, naming the file and the TOML path."""


def load_plan(path: str | Path) -> StudyPlan:
    """Read, validate and expand a plan file; PlanError (file: TOML path: problem) on any
    problem, before anything runs."""
    path = Path(path)
    try:
        raw = read_bytes(path)
    except UnreadableFile as e:
        raise PlanError(f"{path}: {e.reason}") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise PlanError(f"{path}: not UTF-8 text") from None
    except tomllib.TOMLDecodeError as e:
        raise PlanError(f"{path}: invalid TOML: {e}") from None
    try:
        plan = Plan.model_validate(data)
    except ValidationError as e:
        raise PlanError("\n".join(_plan_lines(path, e))) from None
    _check_size(path, plan)
    _check_overlaps(path, plan)
    return StudyPlan(plan, path, readings(plan, path))


def _plan_lines(path: Path, error: ValidationError) -> list[str]:
    lines = []
    for e in error.errors(include_url=False):
        where = ".".join(str(p) for p in e["loc"] if not str(p).startswith("function-"))
        message = "unknown key" if e["type"] == "extra_forbidden" else e["msg"]
        message = message.removeprefix("Value error, ")  # a validator's own words
        lines.append(f"{path}: {where or '(top level)'}: {message}")
    return lines[:20]


def _check_size(path: Path, plan: Plan) -> None:
    """An impossible size: settings the GA refuses, a trial of too many steps."""
    s = plan.size
    try:
        EvolutionSettings.of(
            plan.experiments[0], generations=s.generations, population=s.population
        )
    except SettingsError as e:
        raise PlanError(f"{path}: size: {e}") from None
    times: dict[tuple[str, ...], float] = {("size", "trial_time"): s.trial_time}
    for axis, variants in plan.axes.items():
        for name, v in variants.items():
            if v.trial_time is not None:
                times["axes", axis, name, "trial_time"] = v.trial_time
    for where, t in times.items():
        try:
            trial_steps(t, EvolutionSettings().trial.numerics.dt)
        except SettingsError as e:
            raise PlanError(f"{path}: {'.'.join(where)}: {e}") from None


def _check_overlaps(path: Path, plan: Plan) -> None:
    """Two axes overriding the same field: the second one is named."""
    owner: dict[str, str] = {}
    for axis, variants in plan.axes.items():
        fields = {f for v in variants.values() for f in v.model_fields_set}
        for f in sorted(fields):
            if f in owner:
                raise PlanError(
                    f"{path}: axes.{axis}: overrides {f}, which axis {owner[f]} already does"
                )
            owner[f] = axis


def readings(plan: Plan, path: Path) -> list[Reading]:
    """Every combination of one variant per axis, in the axes' order (the last one fastest);
    each robot built and validated (PlanError naming the variants that made it invalid)."""
    axes = list(plan.axes.items())
    out = []
    base_cache: dict[str, Morphology] = {}
    for combination in itertools.product(*(list(v.items()) for _, v in axes)):
        variants = {axis: name for (axis, _), (name, _) in zip(axes, combination, strict=True)}
        where = ", ".join(f"axes.{a}.{n}" for a, n in variants.items()) or "(no axes)"
        merged: dict[str, Any] = {}
        for _, v in combination:
            merged.update({f: getattr(v, f) for f in v.model_fields_set})
        robot_name = merged.pop("robot", None) or "quadruped"
        if robot_name not in base_cache:
            axis = next((a for a, n in variants.items() if plan.axes[a][n].robot), None)
            at = f"axes.{axis}.{variants[axis]}.robot" if axis else "(default robot)"
            base_cache[robot_name] = _base_robot(path, robot_name, at)
        altitude = merged.pop("altitude", None) or "altitude"
        trial_time = merged.pop("trial_time", None) or plan.size.trial_time
        try:
            robot = vary(base_cache[robot_name], **merged)
        except MorphoError as e:
            first = str(e).splitlines()[0]
            raise PlanError(f"{path}: {where}: makes an invalid robot: {first}") from None
        name = ".".join(variants.values()) or plan.name
        if "." in name and name.rsplit(".", 1)[-1] in OUTPUT_SUFFIXES:
            raise PlanError(
                f"{path}: {where}: the reading's folder {name!r} would look like one of the "
                f"study's own files (*.{name.rsplit('.', 1)[-1]}); rename the last axis's variant"
            )
        out.append(Reading(name, variants, robot, altitude, trial_time))
    return out


def _base_robot(plan_path: Path, name: str, where: str) -> Morphology:
    """A bundled robot by name, or a morphology file relative to the plan's folder."""
    try:
        if "/" in name or name.endswith(".json"):
            return load_morphology(plan_path.parent / name)
        return bundled.load(name)
    except MorphoError as e:
        first = str(e).splitlines()[0]
        raise PlanError(f"{plan_path}: {where}: {first}") from None


def vary(
    robot: Morphology,
    positions_scale: float | None = None,
    drag: float | None = None,
    friction: float | None = None,
    goal_distance: float | None = None,
) -> Morphology:
    """`robot` with the overrides made (docs/study/README.md, "Plan format"); MorphologyError if
    that makes an invalid robot."""
    data = robot.model_dump()
    env = data["environment"]
    if positions_scale is not None:
        y_low = min(m["position"][1] for m in data["masses"])
        for m in data["masses"]:
            x, y = m["position"]
            m["position"] = [x * positions_scale, y_low + (y - y_low) * positions_scale]
    if drag is not None:
        env["drag"] = drag
    if friction is not None:
        env["floor"]["friction"] = friction
    if goal_distance is not None:
        weights = np.array([m["mass"] for m in data["masses"]])
        xs = np.array([m["position"][0] for m in data["masses"]])
        start_x = float(weights @ xs / weights.sum())
        shift = start_x + goal_distance - env["goal"]["x_min"]
        env["goal"]["x_min"] += shift
        env["goal"]["x_max"] += shift
        env["field"]["x_max"] = max(env["field"]["x_max"], env["goal"]["x_max"])
    return parse_morphology(json.dumps(data), f"{robot.name} (varied)")


def study(
    sp: StudyPlan,
    out: Path,
    parallel_runs: int = 1,
    scheduler: str | None = None,
    on_done: OnRunDone | None = None,
    run: bool = True,
    on_stage: Callable[[str], None] | None = None,
) -> Path:
    """Run every cell of the plan not yet finished in `out` (`parallel_runs` at once, or one
    after another evaluating on the Dask `scheduler`); once every reading has run, the plan's
    confirmation if it has one (`Confirm`: the chosen reading's runs on its engine, then the
    accuracy of their final populations; `on_stage` is told of each in a line); then write
    OUT/report.md from every finished run (`write_report`). With `run` False, only the report.
    Return its path."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = sp.jobs(out)
    if scheduler:
        jobs = [(replace(c, scheduler=scheduler), f) for c, f in jobs]  # not in the key
    check_folders(jobs)
    atomic_write(out / "study.json", json.dumps({"morpho": "study", "plan": sp.plan.name}) + "\n")
    if run:
        workers = 1 if scheduler else parallel_runs
        run_cells(jobs, workers, on_done)
        chosen, _ = choose(_reading_runs(sp, out), sp.plan)
        confirm = sp.plan.confirm
        if chosen is not None and confirm is not None:
            tell = on_stage or (lambda line: None)
            confirmation = sp.confirmation_jobs(out, chosen.reading)
            if scheduler:
                confirmation = [(replace(c, scheduler=scheduler), f) for c, f in confirmation]
            tell(
                f"confirmation: {chosen.reading.name} on {confirm.engine}, {len(confirmation)} runs"
            )
            run_cells(confirmation, workers, on_done)
            tell(
                f"measuring every individual of their final populations (the chaos test on "
                f"{confirm.engine}, the reference at 1/{1 / confirm.fine_step:.0f} and "
                f"1/{4 / confirm.fine_step:.0f} s)"
            )
            items = [(c, str(f), confirm.fine_step) for c, f in confirmation]
            run_in_processes(_accuracy_job, items, parallel_runs, lambda item, result: None)
    return write_report(sp, out)


#: The claim that decides the confirmation first (docs/study/README.md, declared before the grid).
BEHAVIOUR_CLAIM = "typical behaviours jump, crawl, walk, run"


def choose(
    found: list[_ReadingRuns], plan: Plan
) -> tuple[_ReadingRuns | None, list[tuple[_ReadingRuns, bool, int, int]]]:
    """The confirmation's reading by the rule declared before the grid ran (docs/study/README.md,
    "What the outcomes would mean"): of the readings whose typical behaviours are the paper's
    (walking in experiment 3, running in 4), the simplest — the fewest variants that are not
    their axis's first —, then the grid's order; if none is, the issue's rule: the most of the
    paper's claims holding, ties broken the same way. None until every reading has all its
    runs. Also every reading's (runs, typical behaviours the paper's, claims holding, changes),
    in the rule's order."""

    rows = []
    for rr in found:
        claims = _claims(rr.stats, plan)
        behaves = any(c == BEHAVIOUR_CLAIM and h is True for c, _, h in claims)
        rows.append((rr, behaves, sum(h is True for _, _, h in claims), rr.reading.changes(plan)))
    # sorted() is stable: the grid's order breaks the remaining ties.
    ranked = sorted(
        rows, key=lambda t: (not t[1], t[3]) if any(r[1] for r in rows) else (-t[2], t[3])
    )
    complete = all(rr.done == rr.total for rr in found)
    return (ranked[0][0] if complete and ranked else None), ranked


#: The file in a confirmation run's folder that holds its final population's accuracy.
ACCURACY_FILE = "accuracy.json"


def population_accuracy(cell: Cell, folder: Path, fine_step: float) -> dict[str, Any]:
    """The accuracy of a finished run's final population, individual by individual (issue 22,
    item 4): the chaos test on the run's engine (`crosscheck.chaos_test`: the start nudged by
    1e-6 m, and half the step) and the fitness on the reference at internal steps `fine_step`
    and `fine_step` / 4 [s] (`bench fitness`'s truth: converged when the two agree within
    `AGREE`, and then the gap |f_ref - f| is taken against the finer). Cached in the folder's
    accuracy.json under the run's key and `fine_step`."""
    folder = Path(folder)
    held = read_accuracy(cell, folder, fine_step)
    if held is not None:
        return held
    result = read_result(folder)
    if result is None:
        raise SettingsError(f"{folder}: holds no finished run to measure")
    robot, trial = cell.prepared(), cell.trial()
    layout = GenomeLayout.of(robot)
    params = [layout.decode(np.array(g, dtype=float)) for g in result[1]["genomes"]]
    fitness = [float(f) for f in result[1]["fitness"]]
    chaos = [chaos_test(robot, p, trial, f) for p, f in zip(params, fitness, strict=True)]
    scenes = [build_scene(robot, p) for p in params]

    def on_reference(step: float) -> list[float]:
        settings = replace(
            trial,
            engine=check_engine(),
            numerics=reference_numerics(trial.numerics, step),
            periodic=False,
        )
        runs = run_batch(scenes, settings.time_for(robot), settings)
        return [score(r, robot.environment.fitness)[0] for r in runs]

    fine, truth = on_reference(fine_step), on_reference(fine_step / 4)
    individuals = [
        {
            "fitness": f,
            "reference_fitness": t,
            "reference_converged": abs(t - r) <= AGREE,
            "chaos_change": c.change,
            "chaotic": c.chaotic,
        }
        for f, r, t, c in zip(fitness, fine, truth, chaos, strict=True)
    ]
    record = {
        "key": _accuracy_key(cell, fine_step),
        "engine": cell.engine,
        "individuals": individuals,
    }
    atomic_write(folder / ACCURACY_FILE, json.dumps(record) + "\n")
    return record


def _accuracy_key(cell: Cell, fine_step: float) -> dict[str, Any]:
    """What accuracy.json is cached under: the run's key and the reference's two steps."""
    return {"run": cell.key(), "fine_step": fine_step, "truth_step": fine_step / 4}


def read_accuracy(cell: Cell, folder: Path, fine_step: float) -> dict[str, Any] | None:
    """The accuracy.json record in `folder` if it was measured for this run at `fine_step`."""
    path = Path(folder) / ACCURACY_FILE
    if not path.is_file():
        return None
    held = json.loads(read_bytes(path))
    return dict(held) if held.get("key") == _accuracy_key(cell, fine_step) else None


def _accuracy_job(cell: Cell, folder: str, fine_step: float) -> dict[str, Any]:
    return population_accuracy(cell, Path(folder), fine_step)


def gap_summary(individuals: list[dict[str, Any]]) -> dict[str, dict[str, float]]:
    """The fitness gap engine - reference of individuals (`bench.fitness.gap_statistics`, with
    n), for three groups: the reference converged and the individual not chaotic on the
    engine; converged and chaotic; the reference itself not converged (its gap against the
    finer step)."""
    groups = {
        "non_chaotic": lambda i: i["reference_converged"] and not i["chaotic"],
        "chaotic": lambda i: i["reference_converged"] and i["chaotic"],
        "unconverged": lambda i: not i["reference_converged"],
    }
    out = {}
    for name, member in groups.items():
        gaps = [i["fitness"] - i["reference_fitness"] for i in individuals if member(i)]
        out[name] = {"n": len(gaps), **gap_statistics(np.array(gaps))}
    return out


# The report -------------------------------------------------------------------------------


@dataclass(frozen=True)
class _ReadingRuns:
    reading: Reading
    done: int
    total: int
    stats: Statistics | None


def _reading_runs(sp: StudyPlan, out: Path) -> list[_ReadingRuns]:
    """Every reading with its finished runs (read from the cache, keys checked)."""
    found = []
    for r in sp.readings:
        runs: dict[int, list[dict]] = {}
        cells = r.cells(sp.plan)
        for c in cells:
            folder = run_folder(out / r.name, c.engine, c.experiment, c.seed)
            held = read_result(folder)
            if held is not None and c.ran_in(folder, held[0]):
                runs.setdefault(c.experiment, []).append(held[1])
        done = sum(map(len, runs.values()))
        stats = statistics({sp.plan.engine: runs}) if runs else None
        found.append(_ReadingRuns(r, done, len(cells), stats))
    return found


#: The paper's four claims (section 3.4): name, the `reproduce.verdicts` claim it is (None:
#: the typical behaviours), the experiments it needs.
CLAIMS = (
    ("exp. 2 ends above exp. 1", "exp. 2 ends above exp. 1", (1, 2)),
    ("exp. 3 final average about 0.97", "exp. 3 final average", (3,)),
    ("exp. 4 final average near 0.6", "exp. 4 final average", (4,)),
    (BEHAVIOUR_CLAIM, None, (1, 2, 3, 4)),
)


def _claims(
    stats: Statistics | None, plan: Plan, engine: str | None = None
) -> list[tuple[str, str, bool | None]]:
    """(claim, verdict text, holds; None where not judged) of the paper's four claims on one
    reading's runs on `engine` (default: the plan's). The typical behaviours are judged on the
    experiments the plan has."""
    engine = engine or plan.engine
    judged = {} if stats is None else {c: v[engine] for c, v in stats.claims.items() if engine in v}
    out: list[tuple[str, str, bool | None]] = []
    for name, verdict, needs in CLAIMS:
        if verdict in judged:
            v = judged[verdict]
            out.append((name, f"{v.morpho}: {v.judged()}", v.holds))
        elif not set(needs) & set(plan.experiments) or (
            verdict and not set(needs) <= set(plan.experiments)
        ):
            missing = " or ".join(str(e) for e in needs if e not in plan.experiments)
            out.append((name, f"not judged: the plan has no experiment {missing}", None))
        elif stats is None or verdict is not None:
            out.append((name, "not run yet", None))
        else:
            out.append((name, *_typical_claim(stats, engine)))
    return out


def _typical_claim(stats: Statistics, engine: str) -> tuple[str, bool]:
    """The typical behaviours of the experiments run against the paper's, with the share of
    the paper's class among the top quarter; holds if every one is the paper's."""
    parts, holds = [], True
    for e in (e for e in stats.experiments if (engine, e) in stats.typical):
        label, _, _ = stats.typical[engine, e]
        paper = PAPER[e]["behaviour"]
        share = _top_share(stats.runs[engine][e], paper)
        holds &= label == paper
        word = "as the paper's" if label == paper else f"not the paper's {paper}"
        parts.append(f"exp. {e}: {label}, {word} ({paper} {share:.0%} of the top quarter)")
    return ("holds: " if holds else "does not: ") + "; ".join(parts), holds


def _top_share(runs: list[dict], label: str) -> float:
    """The share of `label` among the top quarter (by fitness) of the pooled populations."""
    pool = sorted(
        ((f, c) for r in runs for f, c in zip(r["fitness"], r["classes"], strict=True)),
        key=lambda p: -p[0],
    )
    top = pool[: max(1, len(pool) // 4)]
    return sum(c == label for _, c in top) / len(top)


def _robustness(stats: Statistics, engine: str, e: int) -> str:
    row = stats.champions[engine, e]
    spread = row["result_spread"]
    chaotic = f"{row['results_chaotic']} of {len(row['result_fitness'])} chaotic"
    if not spread:
        return f"{mean_sd(row['result_fitness'])}; spread not measured; {chaotic}"
    return (
        f"{mean_sd(row['result_fitness'])}; spread {np.mean(spread):.3f} mean, "
        f"{np.max(spread):.3f} max; {chaotic}"
    )


def _reading_section(rr: _ReadingRuns, sp: StudyPlan, out: Path) -> list[str]:
    r, plan, engine = rr.reading, sp.plan, sp.plan.engine
    variants = ", ".join(f"{a} = {n}" for a, n in r.variants.items())
    lines = [
        f"## {r.name}",
        "",
        f"Variants: {variants or 'none'}. Altitude term: `{r.altitude}`; "
        f"trial time {r.trial_time:g} s. Runs finished: {rr.done} of {rr.total}.",
        "",
    ]
    if rr.stats is None:
        return [*lines, "**Not run yet.**", ""]
    stats = rr.stats
    warning = size_warning(
        RunSize(plan.size.generations, plan.size.population, r.trial_time),
        min(len(v) for v in stats.runs[engine].values()),
    )
    if warning:
        lines += [warning, ""]
    lines += ["| claim | judged |", "|---|---|"]
    lines += [f"| {c} | {v} |" for c, v, _ in _claims(rr.stats, plan)]
    lines += [
        "",
        "| exp | runs | final average ± sd | classes (share of final individuals) | typical "
        "| champions: result ± sd; perturbation spread; chaotic |",
        "|---|---|---|---|---|---|",
    ]
    pictures = []
    cells = {c.experiment: c for c in r.cells(plan)}
    for e in stats.experiments:
        runs = stats.runs[engine][e]
        counts = stats.classes[engine, e]
        total = sum(counts.values())
        shares = ", ".join(f"{c} {n / total:.0%}" for c, n in counts.most_common())
        label, i, j = stats.typical[engine, e]
        lines.append(
            f"| {e} | {len(runs)} | {mean_sd(stats.final[engine][e])} | {shares} | {label} | "
            f"{_robustness(stats, engine, e)} |"
        )
        save_figure(
            fitness_figure(e, {engine: runs}, f"{r.name}, experiment {e}"),
            out / f"fitness_{r.name}_exp{e}.png",
        )
        strip = f"typical_{r.name}_exp{e}.png"
        cell = cells[e]
        title = (
            f"{r.name}, exp. {e}, seed {runs[i]['seed']}: {label}, "
            f"fitness {runs[i]['fitness'][j]:.3f}"
        )
        typical_strip(cell.prepared(), runs[i], j, cell.trial(), out / strip, title)
        pictures += [
            f"![{r.name} experiment {e}](fitness_{r.name}_exp{e}.png)",
            f"![typical individual, {r.name}, experiment {e}]({strip})",
        ]
    dist = {(r.name, e): stats.classes[engine, e] for e in stats.experiments}
    behaviour_figure(dist, out / f"behaviours_{r.name}.png")
    return [*lines, "", *pictures, f"![behaviour classes](behaviours_{r.name}.png)", ""]


def _confirmed_runs(
    sp: StudyPlan, out: Path, reading: Reading
) -> tuple[dict[int, list[dict]], dict[int, list[dict]]]:
    """The confirmation's finished runs of `reading` (experiment -> result summaries) and their
    final populations' individuals (experiment -> accuracy.json records), keys checked."""
    assert sp.plan.confirm is not None
    runs: dict[int, list[dict]] = {}
    individuals: dict[int, list[dict]] = {}
    for c, f in sp.confirmation_jobs(out, reading):
        held = read_result(f)
        if held is None or not c.ran_in(f, held[0]):
            continue
        runs.setdefault(c.experiment, []).append(held[1])
        record = read_accuracy(c, f, sp.plan.confirm.fine_step)
        if record is not None:
            individuals.setdefault(c.experiment, []).extend(record["individuals"])
    return runs, individuals


def _gap_cells(summary: dict[str, float]) -> str:
    if not summary.get("n"):
        return "— | — | — | —"
    return (
        f"{summary['median_abs_gap']:.4f} | {summary['p90_abs_gap']:.4f} | "
        f"{summary['max_abs_gap']:.3f} | {summary['share_gt_0.1']:.1%}"
    )


def _confirmation_section(sp: StudyPlan, out: Path, found: list[_ReadingRuns]) -> list[str]:
    """The confirmation: the readings ranked by the rule, the chosen one on both engines side
    by side (claims, final averages, classes, champions) and its final populations'
    accuracy on the confirmation's engine."""
    plan, confirm = sp.plan, sp.plan.confirm
    if confirm is None:
        return []
    chosen, ranked = choose(found, plan)
    lines = [
        f"## Confirmation on {confirm.engine}",
        "",
        f"The rule, declared before the runs: of the readings whose typical behaviours are the "
        f"paper's on {plan.engine} (walking in experiment 3, running in 4), the simplest (the "
        "fewest variants changed from each axis's first, today's), then the grid's order; if "
        "none is, the reading with the most of the paper's claims holding, ties broken the same "
        f"way. It is run again on {confirm.engine} with "
        f"{confirm.seeds} seed(s) at the same size, every individual cross-checked as that "
        "engine's runs always are.",
        "",
        "| reading | runs | typical behaviours the paper's | claims holding | variants changed |",
        "|---|---|---|---|---|",
        *(
            f"| {rr.reading.name} | {rr.done} of {rr.total} | {'yes' if b else 'no'} | {h} | {c} |"
            for rr, b, h, c in ranked
        ),
        "",
    ]
    if chosen is None or chosen.stats is None:
        done, total = sum(rr.done for rr in found), sum(rr.total for rr in found)
        return [*lines, f"**Waits for the grid**: {done} of {total} runs finished.", ""]
    reading = chosen.reading
    runs, individuals = _confirmed_runs(sp, out, reading)
    if not any(b for _, b, _, _ in ranked):
        lines += [
            "No reading's typical behaviours are the paper's (walking in experiment 3, running "
            "in 4): by the amendment, the reading with the most claims holding is confirmed.",
            "",
        ]
    lines += [f"Chosen: **{reading.name}**.", ""]
    if not runs:
        return [*lines, f"**Not run yet on {confirm.engine}.**", ""]
    engines = [plan.engine, confirm.engine]
    stats = statistics({plan.engine: chosen.stats.runs[plan.engine], confirm.engine: runs})
    claims = {g: _claims(stats, plan, g) for g in engines}
    lines += [f"| claim | {' | '.join(engines)} |", "|---|---|---|"]
    for i, (name, _, _) in enumerate(claims[plan.engine]):
        lines.append(f"| {name} | " + " | ".join(claims[g][i][1] for g in engines) + " |")
    lines += [
        "",
        "| exp | engine | runs | final average ± sd | typical | champions: result ± sd; "
        "perturbation spread; chaotic |",
        "|---|---|---|---|---|---|",
    ]
    for e in stats.experiments:
        for g in (g for g in engines if e in stats.runs[g]):
            lines.append(
                f"| {e} | {g} | {len(stats.runs[g][e])} | {mean_sd(stats.final[g][e])} | "
                f"{stats.typical[g, e][0]} | {_robustness(stats, g, e)} |"
            )
        save_figure(
            fitness_figure(e, {g: stats.runs[g][e] for g in engines if e in stats.runs[g]}),
            out / f"fitness_confirm_exp{e}.png",
        )
        if e in runs:
            label, i, j = stats.typical[confirm.engine, e]
            cell = next(c for c, _ in sp.confirmation_jobs(out, reading) if c.experiment == e)
            title = (
                f"{reading.name} on {confirm.engine}, exp. {e}, seed {runs[e][i]['seed']}: "
                f"{label}, fitness {runs[e][i]['fitness'][j]:.3f}"
            )
            strip = out / f"typical_confirm_exp{e}.png"
            typical_strip(cell.prepared(), runs[e][i], j, cell.trial(), strip, title)
    lines += [
        "",
        f"The final populations' accuracy on {confirm.engine}, every individual of every seed: "
        f"the chaos test on {confirm.engine} (the start nudged by 1e-6 m, and half the step; "
        "chaotic if the fitness moves by more than 0.05), and the gap |f_ref - f| against the "
        f"reference at h = 1/{4 / confirm.fine_step:.0f} s where it agrees with h = "
        f"1/{1 / confirm.fine_step:.0f} s within {AGREE:g} (converged), else counted apart:",
        "",
        "| exp | individuals | reference unconverged | chaotic | non-chaotic: median | p90 | max "
        "| share > 0.1 | chaotic: median | p90 | max | share > 0.1 |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for e in stats.experiments:
        pool = individuals.get(e, [])
        if not pool:
            lines.append(f"| {e} | not measured yet |" + " |" * 10)
            continue
        gaps = gap_summary(pool)
        lines.append(
            f"| {e} | {len(pool)} | {gaps['unconverged']['n']} | {gaps['chaotic']['n']} | "
            f"{_gap_cells(gaps['non_chaotic'])} | {_gap_cells(gaps['chaotic'])} |"
        )
    pictures = [f"![experiment {e}](fitness_confirm_exp{e}.png)" for e in stats.experiments]
    pictures += [f"![typical, experiment {e}](typical_confirm_exp{e}.png)" for e in runs]
    return [*lines, "", *pictures, ""]


def _dependence_section(found: list[_ReadingRuns], plan: Plan) -> list[str]:
    """Which of the paper's claims depend on which reading: per claim, the finished readings
    (every run done) on which it holds, on which it does not, and how many are not judged."""
    complete = [rr for rr in found if rr.done == rr.total]
    lines = [
        "## Which claims depend on which reading",
        "",
        f"Of the {len(complete)} readings with every run finished (of {len(found)}):",
        "",
        "| claim | holds on | does not hold on |",
        "|---|---|---|",
    ]
    verdicts = [(rr.reading.name, _claims(rr.stats, plan)) for rr in complete]
    for i, (claim, _, _) in enumerate(_claims(None, plan)):
        held = [name for name, c in verdicts if c[i][2] is True]
        failed = [name for name, c in verdicts if c[i][2] is False]
        if not held and not failed:
            lines.append(f"| {claim} | not judged | not judged |")
            continue
        every = "every one" if not failed else ", ".join(held) or "none"
        lines.append(f"| {claim} | {every} | {', '.join(failed) or 'none'} |")
    return [*lines, ""]


def write_report(sp: StudyPlan, out: Path) -> Path:
    """OUT/report.md and OUT/summary.json: every reading of the plan, finished or not."""
    out = Path(out)
    plan = sp.plan
    found = _reading_runs(sp, out)
    lines = [
        f"# Study `{plan.name}`",
        "",
        plan.description.strip(),
        "",
        f"Plan: `{sp.path.name}`. Engine {plan.engine}; experiments "
        f"{', '.join(map(str, plan.experiments))}; {plan.seeds} seed(s) each; "
        f"{RunSize(plan.size.generations, plan.size.population, plan.size.trial_time).describe()}. "
        f"{len(found)} readings, {sum(f.total for f in found)} runs, "
        f"{sum(f.done for f in found)} finished. Run folders: `READING/ENGINE/expN/seedS/`.",
        "",
        "| reading | runs finished | "
        + " | ".join(f"exp. {e} final average" for e in plan.experiments)
        + " | claims holding |",
        "|---|---|" + "---|" * len(plan.experiments) + "---|",
    ]
    summary = []
    for rr in found:
        finals = []
        for e in plan.experiments:
            s = rr.stats
            has = s is not None and e in s.final[plan.engine]
            finals.append(mean_sd(s.final[plan.engine][e]) if has and s else "not run yet")
        claims = _claims(rr.stats, plan)
        holding = sum(h is True for _, _, h in claims)
        judged = sum(h is not None for _, _, h in claims)
        lines.append(
            f"| [{rr.reading.name}](#{rr.reading.name.replace('.', '')}) | "
            f"{rr.done} of {rr.total} | "
            + " | ".join(finals)
            + f" | {holding} of {judged} judged |"
        )
        summary.append(
            {
                "reading": rr.reading.name,
                "variants": rr.reading.variants,
                "runs": rr.done,
                "of": rr.total,
                "claims": {c: {"verdict": v, "holds": h} for c, v, h in claims},
                "final_mean": {}
                if rr.stats is None
                else {e: v.tolist() for e, v in rr.stats.final[plan.engine].items()},
            }
        )
    lines.append("")
    lines += _dependence_section(found, plan)
    lines += _confirmation_section(sp, out, found)
    for rr in found:
        lines += _reading_section(rr, sp, out)
    atomic_write(
        out / "summary.json", json.dumps({"plan": plan.name, "readings": summary}, indent=2) + "\n"
    )
    atomic_write(out / "report.md", "\n".join(lines))
    return out / "report.md"


#: The suffixes of the files a study writes into its folder: no reading's folder ends so.
OUTPUT_SUFFIXES = ("md", "json", "png", "csv", "html", "gif", "mp4")


def holds_a_study(out: Path) -> bool:
    """A folder written by `morpho study` (its study.json)."""
    return (Path(out) / "study.json").is_file()


def check_study_folder(out: Path, plan: str) -> None:
    """SettingsError if folder `out` holds a study of another plan than `plan` (its report
    would be replaced by this one's)."""
    if not holds_a_study(out):
        return
    try:
        held = json.loads(read_bytes(Path(out) / "study.json")).get("plan")
    except (UnreadableFile, ValueError, AttributeError):
        held = None
    if held != plan:
        raise SettingsError(
            f"--out {out}: holds the study {held!r}, not {plan!r}; give another --out"
        )


def claim_folder(sp: StudyPlan, out: Path | None) -> Path:
    """The study's folder `out` (default: runs/study-PLAN_NAME), made and checked before any
    run: one holding something else than a study, or the study of another plan, is refused,
    one line."""
    out = out or Path("runs") / f"study-{sp.plan.name}"
    prepare_out_folder(out, "study", holds_a_study)
    check_study_folder(out, sp.plan.name)
    return out


def total_runs(sp: StudyPlan) -> int:
    return len(sp.readings) * len(sp.plan.experiments) * sp.plan.seeds


def finished_runs(sp: StudyPlan, out: Path) -> int:
    """How many of the plan's runs `out` holds finished."""
    return sum(
        1 for c, f in sp.jobs(out) if (held := read_result(f)) is not None and c.ran_in(f, held[0])
    )


def start_line(
    sp: StudyPlan, path: Path, out: Path, parallel_runs: int, scheduler: str | None, report: bool
) -> str:
    """What `morpho study` does with plan file `path` in `out`: the grid, the runs finished and
    those to run (at once, or on `scheduler`), or only the `report`."""
    total = total_runs(sp)
    done = finished_runs(sp, out) if out.is_dir() else 0
    at_once = f" on {scheduler}" if scheduler else f", {parallel_runs} at once"
    what = "writing the report" if report else f"{total - done} to run{at_once}"
    return (
        f"study {sp.plan.name} ({path}): {len(sp.readings)} readings × experiments "
        f"{', '.join(map(str, sp.plan.experiments))} × {sp.plan.seeds} seed(s) = {total} runs "
        f"on {sp.plan.engine}, {done} finished, {what}; writing {out}/"
    )
