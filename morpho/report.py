"""Run outputs: history.csv, best.json, fitness.png, run.json (the checkpoint is `checkpoint`'s).
Every file is written atomically (`_files.atomic_write`), so a reader never sees half a file.

matplotlib is imported only when a plot is drawn.
"""

from __future__ import annotations

import json
import math
import platform
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from . import version_label
from ._files import atomic_write, csv_text, model_lines, pyplot, read_json, save_figure
from .crosscheck import CHAOS_SHIFT, CHAOS_TOLERANCE
from .engines import Numerics, check_engine
from .errors import InputError, OptionError, SettingsError
from .evolution import EvolutionResult, EvolutionSettings, is_crosscheck
from .genome import apply, parameters_record
from .morphology import MAX_TRIAL_TIME, Morphology
from .trial import TrialResult, TrialSettings, check_limits, numerics_of, trial_steps

__all__ = [
    "RunPhysics",
    "RunSettingsWarning",
    "best_record",
    "choice",
    "history_csv",
    "plot_fitness",
    "physics_record",
    "read_run_info",
    "run_physics",
    "trial_lines",
    "versions",
    "write_run",
]


def versions(engine: str) -> dict[str, str]:
    """Versions of what a run depends on, including the engine it ran on."""
    import pydantic

    from .engines import get_engine

    return {
        "morpho": version_label(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "pydantic": pydantic.__version__,
        "Box2D": get_engine("box2d").version,
        "engine": f"{engine} {get_engine(engine).version}",
    }


def history_csv(result: EvolutionResult) -> str:
    rows = [r.row(result.check_of(r.best_genome)) for r in result.history]
    return csv_text(
        [{k: repr(v) if isinstance(v, float) else v for k, v in r.items()} for r in rows]
    )


def best_record(result: EvolutionResult) -> dict[str, Any]:
    """best.json: the run's chosen result (`evolution.chosen_record`: the fittest champion the
    cross-check did not flag), with its cross-check, chaos test and perturbations, and what was
    passed over for it."""
    params = result.chosen_parameters
    trial = result.chosen.trial
    genome = result.chosen_genome
    return {
        "fitness": result.chosen.fitness,
        "terms": result.chosen.terms,
        "generation": result.chosen_generation,
        "genome": dict(zip(result.layout.names, genome.tolist(), strict=True)),
        "parameters": parameters_record(params, result.morphology),
        "trial": trial.summary() if trial else None,
        "flags": list(result.chosen.flags),
        "choice": choice(result),
        "chaotic": result.is_chaotic(genome),
        "crosscheck": _json_or_none(result.check_of(genome)),
        "perturbation": vars(result.spread) if result.spread else None,
        "behaviour": result.behaviour_of(genome),
        "physics": physics_record(result.settings, result.morphology),
        "morphology": apply(result.morphology, params).model_dump(mode="json"),
    }


def physics_record(settings: EvolutionSettings, morphology: Morphology) -> dict[str, Any]:
    """How a run simulated its trials, as best.json and run.json store it: the trial settings
    (engine, numerics, sampling; the trial time [s] resolved against the morphology file) and
    the cross-check's reference step [s]."""
    trial = {**settings.trial.to_json(), "trial_time": settings.trial.time_for(morphology)}
    return {"trial": trial, "reference_step": settings.crosscheck_step}


def choice(result: EvolutionResult) -> str:
    """One sentence: why the chosen champion is the result (and what was passed over)."""
    g, best = result.chosen_generation, result.best_generation
    if not any(map(is_crosscheck, result.checks.values())):
        return f"the fittest champion (generation {g}); no champion was cross-checked"
    if result.is_flagged(result.chosen_genome):
        return (
            f"every champion was flagged by the cross-check: generation {g}'s, the fittest, "
            f"has no fitness the reference confirms"
        )
    if g == best:
        return f"the fittest champion (generation {g}), confirmed by the cross-check"
    return (
        f"the fittest champion the cross-check did not flag (generation {g}); the fittest of "
        f"all (generation {best}, fitness {result.best.fitness:.4f}) was flagged"
    )


def plot_fitness(result: EvolutionResult, path: Path) -> None:
    """Best and mean fitness per generation with the population's spread (Figs 5, 6, 8, 10)."""
    plt = pyplot()
    g = [r.generation for r in result.history]
    best = np.array([r.best for r in result.history])
    mean = np.array([r.mean for r in result.history])
    std = np.array([r.std for r in result.history])
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    band = np.clip(mean - std, 0, 1), np.clip(mean + std, 0, 1)
    ax.fill_between(g, *band, alpha=0.2, color="C0", label="mean ± std")
    ax.plot(g, mean, color="C0", label="mean")
    ax.plot(g, best, color="C3", label="best")
    ax.set_xlabel("generation")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.set_ylabel("fitness (" + " × ".join(result.morphology.environment.fitness) + ")")
    ax.set_ylim(0, 1.02)
    # A name is plain text: `$...$` in it is not mathtext.
    ax.set_title(f"{result.morphology.name}, seed {result.settings.seed}", parse_math=False)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    save_figure(fig, path)


def write_run(result: EvolutionResult, out: Path, run_info: dict[str, Any]) -> None:
    """Write the four run files into `out` (which must exist)."""
    out = Path(out)
    atomic_write(out / "history.csv", history_csv(result))
    atomic_write(out / "best.json", json.dumps(best_record(result), indent=2) + "\n")
    plot_fitness(result, out / "fitness.png")
    s = result.settings
    info = {
        **run_info,
        "complete": result.complete,
        "generations_done": len(result.history),
        "seed": s.seed,
        "generations": s.generations,
        "ga": s.ga.to_json(),
        "trial": physics_record(s, result.morphology)["trial"],
        "workers": s.workers,
        "scheduler": s.scheduler,
        "crosscheck": {
            "level": s.crosscheck if s.trial.engine != check_engine() else "off",
            "every": s.crosscheck_every if s.crosschecking else 0,
            "chaos_every": s.crosscheck_every if s.chaos_testing else 0,
            "reference_step": s.crosscheck_step,
            "gap_tolerance": s.gap_tolerance,
            "champions_checked": sum(map(is_crosscheck, result.checks.values())),
            "champions_chaos_tested": sum(c.chaos is not None for c in result.checks.values()),
            "flagged_generations": [r.generation for r in result.flagged()],
            "chaotic_generations": [r.generation for r in result.chaotic()],
            "result_generation": result.chosen_generation,
            "result": choice(result),
        },
        "genes": list(result.layout.names),
        "fitness_terms": list(result.morphology.environment.fitness),
        "wall_time_s": result.wall_time,
        "versions": versions(s.trial.engine),
        "morphology": result.morphology.model_dump(mode="json"),
    }
    atomic_write(out / "run.json", json.dumps(info, indent=2) + "\n")


class RunInfo(BaseModel):
    """What is read back from a run.json (strictly typed; its other fields are not read)."""

    model_config = ConfigDict(strict=True, extra="allow", frozen=True)
    morphology_source: Annotated[str, Field(max_length=4096)] = ""
    experiment: Annotated[int, Field(ge=1, le=4)] | None = None
    complete: bool = False
    morphology: dict[str, Any] | None = None
    trial: dict[str, Any] | None = None


def read_run_info(out: Path, required: bool = False) -> dict[str, Any]:
    """The run.json of run folder `out` as validated by `RunInfo` ({} if there is none and it
    is not `required`); InputError (`run.json: $.path: message` lines) if it is malformed."""
    path = Path(out) / "run.json"
    if not required and not path.exists():
        return {}  # the first session never saved a generation (e.g. it was killed)
    data = read_json(path)
    try:
        RunInfo.model_validate(data)
    except ValidationError as e:
        raise InputError("\n".join(model_lines(str(path), e))) from None
    return data


def check_trial_time(trial_time: float | None, dt: float) -> None:
    """OptionError if --trial-time `trial_time` [s] is shorter than one step `dt` [s]."""
    if trial_time is not None and trial_time < dt:
        raise OptionError(
            f"--trial-time {trial_time:g}: shorter than one time step ({dt:.6g} s); "
            "give at least one step"
        )


def check_step_fits(dt: float | None, trial_time: float) -> None:
    """OptionError if --dt `dt` [s] is longer than the trial it steps (`trial_time` [s], the
    file's when no --trial-time is given)."""
    if dt is not None and dt > trial_time:
        raise OptionError(
            f"--dt {dt:g}: longer than the trial ({trial_time:g} s); give a smaller step"
        )


@dataclass(frozen=True)
class ReplaySettings:
    """The physics to replay a genome with: its run's (`run_physics`) with the options given
    on top. trial: the trial settings; crosscheck_step: the cross-check's reference step [s]
    (None: the library's default); warnings: one line each (without "warning: ") for every
    option that overrides the run's value and for a robot in another environment."""

    trial: TrialSettings
    crosscheck_step: float | None
    warnings: tuple[str, ...] = ()


def replay_settings(
    genome: Path | None,
    robot: Morphology,
    engine: str | None = None,
    dt: float | None = None,
    trial_time: float | None = None,
    crosscheck_step: float | None = None,
) -> ReplaySettings:
    """The settings to replay `genome` (a run's best.json) on `robot` with: the run's engine,
    numerics, trial time and cross-check step, each option given (not None; `engine` a
    registered name) replacing its value with a warning naming both (`--dt 0.01 overrides the
    run's 0.02 s`). Without a genome, the options given over the library's defaults. A robot
    whose environment is not the run's gets a warning too. OptionError for a trial shorter
    than a step or a step longer than the trial."""
    if genome is None:
        numerics = numerics_of(engine, dt)
        check_trial_time(trial_time, numerics.dt)
        trial = TrialSettings(numerics=numerics, **_given(engine=engine, trial_time=trial_time))
        check_step_fits(dt, trial.time_for(robot))
        return ReplaySettings(trial, crosscheck_step)
    physics = run_physics(genome)
    base = physics.trial
    engine = engine or base.engine
    # On another engine, that engine's defaults at the run's step (its knobs are not the run's).
    numerics = base.numerics if engine == base.engine else Numerics(dt=base.numerics.dt)
    settings = replace(
        base,
        engine=engine,
        numerics=replace(numerics, dt=dt) if dt is not None else numerics,
        trial_time=trial_time or base.time_for(robot),
    )
    check_trial_time(trial_time, settings.numerics.dt)
    check_step_fits(dt, settings.time_for(robot))
    trial_steps(settings.time_for(robot), settings.numerics.dt)
    warned: list[str] = []
    if physics.source:
        for option, mine, theirs, unit in (
            ("--engine", engine, base.engine, ""),
            ("--dt", dt, base.numerics.dt, " s"),
            ("--trial-time", trial_time, base.time_for(robot), " s"),
            ("--crosscheck-step", crosscheck_step, physics.reference_step, " s"),
        ):
            if mine is not None and theirs is not None and mine != theirs:
                warned.append(
                    f"{option} {_shown(mine)} overrides the run's {_shown(theirs)}{unit}"
                    f" ({physics.source})"
                )
        warned += _other_environment(robot, physics)
    step = crosscheck_step if crosscheck_step is not None else physics.reference_step
    return ReplaySettings(settings, step, tuple(warned))


def _given(**options: Any) -> dict[str, Any]:
    """The options given (not None)."""
    return {k: v for k, v in options.items() if v is not None}


def _other_environment(robot: Morphology, physics: RunPhysics) -> list[str]:
    """A warning when `robot`'s environment (fitness terms, gravity, floor, ...; the trial time
    aside) is not the run's: the replay then scores the genome in another world or task."""
    if physics.environment is None:
        return []
    mine = robot.environment.model_dump(mode="json")
    differ = [
        key
        for key, theirs in physics.environment.items()
        if key != "trial_time" and key in mine and mine[key] != theirs
    ]
    if not differ:
        return []
    return [
        f"{robot.name}'s environment differs from the run's in "
        f"{', '.join(differ)} ({physics.source}): did the run use an --experiment?"
    ]


def _shown(value: object) -> str:
    """A setting's value in a message: floats to 6 significant digits."""
    return f"{value:.6g}" if isinstance(value, float) else str(value)


class RunSettingsWarning(UserWarning):
    """A genome replayed without the settings of the run that evolved it (none were found)."""


@dataclass(frozen=True)
class RunPhysics:
    """The physics a run's genome was evolved with, to replay it with.

    trial: engine, numerics (dt, substeps, reference_max_step, ...), sampling and the trial time
    [s]; reference_step: the cross-check's reference step [s] (None: not recorded, the
    default); environment: the run's morphology's environment as JSON (gravity, floor,
    fitness terms, ...; None: not recorded); source: the file they were read from ("" for the
    defaults).
    """

    trial: TrialSettings
    reference_step: float | None = None
    environment: dict[str, Any] | None = None
    source: str = ""


def run_physics(genome: Path) -> RunPhysics:
    """The physics the genome file `genome` (a run's best.json) was evolved with: its own
    "physics" record, else (a best.json older than the record) the run.json beside it, else the
    defaults with a `RunSettingsWarning` saying so. InputError naming the file and field if the
    record is there but does not read."""
    genome = Path(genome)
    best = read_json(genome)
    best = best if isinstance(best, dict) else {}
    environment = _environment_of(best)
    if "physics" in best:
        return _physics_from(best["physics"], genome, "$.physics", environment)
    run_json = genome.parent / "run.json"
    if run_json.is_file():
        run = read_run_info(genome.parent, required=True)
        record = {
            "trial": run.get("trial"),
            "reference_step": _reference_step_of(run_json, run.get("crosscheck")),
        }
        return _physics_from(record, run_json, "$", environment or _environment_of(run))
    warnings.warn(
        f"{genome} holds no run settings and no run.json is beside it: replaying on the "
        "default engine, step and trial time, which may not be the run's",
        RunSettingsWarning,
        stacklevel=2,
    )
    return RunPhysics(TrialSettings())


def _environment_of(record: dict[str, Any]) -> dict[str, Any] | None:
    """The environment of the morphology a best.json or run.json `record` stores (None: none)."""
    morphology = record.get("morphology")
    environment = morphology.get("environment") if isinstance(morphology, dict) else None
    return environment if isinstance(environment, dict) else None


def _reference_step_of(run_json: Path, crosscheck: Any) -> Any:
    """run.json's `crosscheck.reference_step` (None when the run had no cross-check)."""
    if crosscheck is None:
        return None
    if not isinstance(crosscheck, dict):
        raise InputError(f"{run_json}: $.crosscheck: expected an object, got {crosscheck!r}")
    return crosscheck.get("reference_step")


def _physics_from(
    record: Any, path: Path, where: str, environment: dict[str, Any] | None
) -> RunPhysics:
    """`RunPhysics` from a physics record (`where` is its JSON path in `path`)."""
    if not isinstance(record, dict) or not isinstance(record.get("trial"), dict):
        raise InputError(f"{path}: {where}.trial: expected the trial settings of a run")
    step = record.get("reference_step")
    try:
        trial = TrialSettings.from_json(record["trial"])
        if step is not None:
            EvolutionSettings(crosscheck_step=step)  # the same check as the run's
        # The command line's bounds (a replay of a hand-edited record never runs for ever).
        check_limits(trial, trial.trial_time or MAX_TRIAL_TIME, step)
    except SettingsError as e:
        raise InputError(f"{path}: {where}: {e}") from None
    return RunPhysics(trial, step, environment, str(path))


def _json_or_none(record: Any) -> Any:
    """A record's JSON object, or None."""
    return None if record is None else record.to_json()


def trial_lines(result: TrialResult, fitness: float, terms: dict[str, float]) -> list[str]:
    """One trial's lines (`morpho simulate`): its `fitness` as the product of its `terms`, the
    goal, the steps and the centre of mass's path, and the trial's flags if any."""
    goal = f"reached at {result.goal_time:.2f} s" if result.reached_goal else "not reached"
    lines = [
        f"fitness {fitness:.6f} = " + " × ".join(f"{k} {v:.6f}" for k, v in terms.items()),
        f"goal {goal}; simulated {result.duration:.2f} s in {result.steps} steps; "
        f"centre of mass ({result.start_com[0]:.3f}, {result.start_com[1]:.3f}) -> "
        f"({result.final_com[0]:.3f}, {result.final_com[1]:.3f}) m",
    ]
    return lines + (["flags: " + ", ".join(result.flags)] if result.flags else [])


def check_lines(result: EvolutionResult, out: Path) -> list[tuple[str, bool]]:
    """A run's closing lines about its checks, as (line, is a warning): the result's
    perturbation spread, the last generation's population cross-check, the result's
    cross-check, and warnings for flagged and chaotic champions (`out`: the run folder)."""
    lines: list[tuple[str, bool]] = []
    if result.spread:
        moves = ", ".join(f"{k} {v:.4f}" for k, v in result.spread.fitness.items())
        lines.append(
            (f"result under perturbations (spread {result.spread.spread:.4f}): {moves}", False)
        )
    last = result.history[-1]
    if not math.isnan(last.gap_median):
        lines.append(
            (
                f"population cross-check, generation {last.generation}: median |gap| "
                f"{last.gap_median:.4f}, p90 {last.gap_p90:.4f}, {last.gap_over:.0%} above "
                f"{result.settings.gap_tolerance}, Spearman {rank_text(last.rank_correlation)}",
                False,
            )
        )
    if not result.checks:
        return lines
    check = result.check_of(result.chosen_genome)
    if is_crosscheck(check):
        lines.append(
            (
                f"cross-check: result's fitness {check.fitness:.4f} on "
                f"{result.settings.trial.engine}, {check.reference_fitness:.4f} on the reference "
                f"(gap {check.fitness_gap:.4f}, RMS trajectory gap {check.rms_gap:.3g} m)",
                False,
            )
        )
    if flagged := result.flagged():
        distinct = sum(1 for c in result.checks.values() if "fitness_gap" in c.flags)
        gens = ", ".join(str(r.generation) for r in flagged)
        lines.append(
            (
                f"warning: {distinct} of {sum(map(is_crosscheck, result.checks.values()))} "
                "distinct champions differ from the "
                f"reference by more than {result.settings.gap_tolerance} in fitness (champions of "
                f"generations {gens}): their gait may be a numerical artefact of the engine; see "
                f"the fitness_gap column of {out}/history.csv and `morpho crosscheck`",
                True,
            )
        )
    if chaotic := result.chaotic():
        gens = ", ".join(str(r.generation) for r in chaotic)
        lines.append(
            (
                f"warning: the champions of generations {gens} are chaotic (fitness moves by more "
                f"than {CHAOS_TOLERANCE} with the start positions moved by {CHAOS_SHIFT:g} m or at "
                f"half the step): their fitness is not worth quoting to three digits",
                True,
            )
        )
    return lines


def rank_text(rho: float) -> str:
    """Spearman's rho for a line; undefined (NaN) when one engine's fitnesses are all equal."""
    return "n/a (constant fitness)" if math.isnan(rho) else f"{rho:.3f}"
