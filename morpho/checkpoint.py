"""The checkpoint format: a run's `EvolutionState` as JSON, its digest, read and write.

A checkpoint (`checkpoint.json` in a run folder, format "morpho-checkpoint-2") stores the
morphology, the history-determining settings (`EvolutionSettings.determining`), the history, the
population to evaluate next, the best so far and the champions' cross-checks and behaviours.

- Its `digest` is the SHA-256 of everything else in the file (canonical JSON: sorted keys), so
  any accidental edit or corruption of any part (a history value, a gene, a fitness) is
  refused. A digest stops accidents, not a determined editor: anyone can recompute it.
- Its `fingerprint` is the SHA-256 of the stored morphology and settings objects exactly as
  stored: the identity of the run (what `--resume` and the run folder's marker compare). It
  covers what is in the file, never a re-serialisation by the reading version, so a checkpoint
  written before a settings field was added still matches; the field takes its default.
- Its content is validated by a strict pydantic model (no coercion: a string fitness, a float
  generation count, a NaN gene are refused) and against the morphology and settings it names
  (population shape, genes in their ranges, one fitness per individual, consecutive
  generations), every problem one line `checkpoint.json: $.path: message`.

Format "morpho-checkpoint-1" (morpho 0.1, tests/data/checkpoint_v0.1/) has no digest: it is read
with its fingerprint checked and its content validated as above (a plausible edited value cannot
be detected), and resuming rewrites it in format 2 after the next generation.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import MISSING, asdict, fields
from pathlib import Path
from typing import Annotated, Any, Literal, Protocol, TypeVar, get_type_hints

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, create_model

from ._files import atomic_write, json_path, model_lines, read_json
from ._settings import Fitness
from .crosscheck import ChampionCheck
from .errors import CheckpointError, SettingsError, UnreadableFile
from .evaluate import Evaluation
from .evolution import EvolutionSettings, EvolutionState, GenerationRecord
from .genome import GenomeLayout
from .morphology import Morphology
from .trial import TrialResult, TrialSettings, check_limits

__all__ = [
    "CHECKPOINT",
    "FORMAT",
    "digest",
    "envelope",
    "fingerprint",
    "from_json",
    "open_envelope",
    "read_checkpoint",
    "read_data",
    "to_json",
    "write_checkpoint",
]

#: File name of the checkpoint in a run folder.
CHECKPOINT = "checkpoint.json"
#: The format tag this module writes; it also reads morpho 0.1's "morpho-checkpoint-1".
FORMAT = "morpho-checkpoint-2"
FORMAT_1 = "morpho-checkpoint-1"
FORMATS = (FORMAT_1, FORMAT)
#: Most generations a checkpoint may ask for (the CLI's bound too).
MAX_GENERATIONS = 1_000_000


class RunSettings(Protocol):
    """What `envelope` and `open_envelope` need of a run's settings: evolve's and explore's
    both declare the trial, the cross-check's reference step and what determines the run."""

    @property
    def trial(self) -> TrialSettings: ...

    @property
    def crosscheck_step(self) -> float: ...

    def determining(self) -> dict[str, Any]:
        """The settings that determine the run's result, as stored (the fingerprint's)."""
        ...


S = TypeVar("S", bound=RunSettings)


def fingerprint(morphology: Any, settings: Any) -> str:
    """SHA-256 (hex) of a checkpoint's stored morphology and settings JSON objects."""
    blob = json.dumps({"morphology": morphology, "settings": settings}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def envelope(format: str, morphology: Morphology, settings: RunSettings, **body: Any) -> dict:
    """A checkpoint's JSON object, evolve's and explore's alike: its format tag, the
    fingerprint of the stored morphology and settings (`fingerprint`), those two, `body` in
    its order, and last the digest of all of it (`digest`)."""
    stored_morphology = morphology.model_dump(mode="json")
    stored_settings = settings.determining()
    content = {
        "format": format,
        "fingerprint": fingerprint(stored_morphology, stored_settings),
        "morphology": stored_morphology,
        "settings": stored_settings,
        **body,
    }
    return {**content, "digest": digest(content)}


def to_json(state: EvolutionState, morphology: Morphology, settings: EvolutionSettings) -> dict:
    """The checkpoint of `state` as a JSON object."""
    return envelope(
        FORMAT,
        morphology,
        settings,
        generations=settings.generations,
        history=[_record_to_json(r) for r in state.history],
        population=state.population.tolist(),
        evaluated=state.evaluated.tolist(),
        fitness=state.fitness.tolist(),
        best_genome=state.best_genome.tolist(),
        best=_evaluation_to_json(state.best),
        best_generation=state.best_generation,
        checks={k: c.to_json() for k, c in state.checks.items()},
        behaviours=state.behaviours,
    )


def digest(content: dict[str, Any]) -> str:
    """SHA-256 (hex) of a checkpoint object's every field but `digest` (canonical JSON)."""
    blob = json.dumps({k: v for k, v in content.items() if k != "digest"}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def open_envelope(
    data: Any,
    source: str,
    models: dict[str, type[BaseModel]],
    settings_of: Callable[[Any], S],
) -> tuple[Any, Morphology, S]:
    """The validated content, morphology and settings of a checkpoint object of one of the
    formats `models` (format tag -> strict pydantic model of the whole file), evolve's or
    explore's: the one envelope check both share. `settings_of(stored)` builds the settings
    from the validated content (SettingsError when malformed). Checked in order: the format,
    the digest (required but in format 1, which had none), format 1's fields, the strict
    model, the fingerprint, the morphology, the settings and the limits the command line
    holds them to (`check_limits`). CheckpointError, one line per problem
    `source: $.path: message`."""
    where = f"{source}: " if source else ""
    if not isinstance(data, dict) or data.get("format") not in models:
        raise CheckpointError(f"{where}not a morpho checkpoint (no format {', '.join(models)})")
    if data["format"] == FORMAT_1:
        _check_format_1(data, where)
    elif data.get("digest") != digest(data):
        raise CheckpointError(
            f"{where}$.digest: the content does not match its digest (edited or corrupt)"
        )
    try:
        # JSON mode: nested records (`@record` dataclasses) validate from their objects
        stored = models[data["format"]].model_validate_json(json.dumps(data))
    except ValidationError as e:
        raise CheckpointError("\n".join(model_lines(source or "checkpoint", e))) from None
    if fingerprint(data["morphology"], data["settings"]) != data["fingerprint"]:
        raise CheckpointError(
            f"{where}$.fingerprint: the morphology and settings do not match the fingerprint"
        )
    try:
        morphology = Morphology.model_validate(data["morphology"])
    except ValidationError as e:
        lines = model_lines(source or "checkpoint", e, at=("morphology",))
        raise CheckpointError("\n".join(lines)) from None
    try:
        settings = settings_of(stored)
        trial = settings.trial
        check_limits(trial, trial.time_for(morphology), settings.crosscheck_step)
    except SettingsError as e:
        raise CheckpointError(f"{where}$.settings: {e}") from None
    return stored, morphology, settings


#: The fields format 1 (morpho 0.1, tests/data/checkpoint_v0.1/) had, by where they sit.
_FORMAT_1_FIELDS = {
    "$": {
        "format", "fingerprint", "morphology", "settings", "generations", "history",
        "population", "evaluated", "fitness", "best_genome", "best", "best_generation",
        "checks", "behaviours",
    },
    "$.settings": {"seed", "ga", "trial", "crosscheck_every", "gap_tolerance"},
    "$.history[]": {
        "generation", "best", "mean", "std", "median", "worst", "blowups", "reached_goal",
        "aliased", "best_terms", "best_genome", "elapsed", "best_class",
    },
    "$.checks{}": {
        "fitness", "reference_fitness", "terms", "reference_terms", "fitness_gap", "rms_gap",
        "horizon", "tolerance", "flags",
    },
}  # fmt: skip


def _check_format_1(data: dict[str, Any], where: str) -> None:
    """A format-1 checkpoint holds only the fields format 1 had (so a later checkpoint
    relabelled as format 1 to skip its digest is refused); CheckpointError otherwise."""
    settings = data.get("settings")
    history = data.get("history")
    checks = data.get("checks")
    parts: list[tuple[str, Any]] = [("$", data), ("$.settings", settings)]
    parts += [("$.history[]", r) for r in (history if isinstance(history, list) else [])]
    parts += [("$.checks{}", c) for c in (checks.values() if isinstance(checks, dict) else [])]
    for at, value in parts:
        extra = sorted(set(value) - _FORMAT_1_FIELDS[at]) if isinstance(value, dict) else []
        if extra:
            name = at.replace("[]", "[i]").replace("{}", ".KEY")
            raise CheckpointError(
                f"{where}{name}: {', '.join(extra)}: not a field of format {FORMAT_1!r}; "
                f"a checkpoint of a later format relabelled as format 1 is refused"
            )


def from_json(data: Any, source: str = "") -> tuple[EvolutionState, Morphology, EvolutionSettings]:
    """The state, morphology and settings of a checkpoint object; CheckpointError (one line
    per problem, `source: $.path: message`) if it is not a consistent checkpoint."""
    where = f"{source}: " if source else ""
    stored, morphology, settings = open_envelope(
        data,
        source,
        {FORMAT_1: _Checkpoint, FORMAT: _Checkpoint},
        lambda c: EvolutionSettings.from_determining(c.settings, generations=c.generations),
    )
    try:
        state = _state(stored, data, GenomeLayout.of(morphology), settings)
    except (SettingsError, TypeError, ValueError) as e:
        raise CheckpointError(f"{where}{e}") from None
    return state, morphology, settings


def read_data(path: Path, kind: str = "") -> Any:
    """The JSON of checkpoint file `path` (bounded reader); CheckpointError naming it when it
    is missing or unreadable (`kind`: "explore " for explore's messages)."""
    try:
        return read_json(path)
    except UnreadableFile as e:
        if e.reason == "no such file":
            raise CheckpointError(
                f"{path}: no checkpoint (not a morpho {kind}run folder?)"
            ) from None
        raise CheckpointError(f"{path}: unreadable checkpoint: {e.reason}") from None


def _state(
    stored: _Checkpoint, data: dict, layout: GenomeLayout, settings: EvolutionSettings
) -> EvolutionState:
    """The state of a validated checkpoint, checked against its morphology's genes and its
    settings; ValueError `$.path: message` otherwise."""
    n, size = settings.ga.population, layout.size

    def genomes(name: str, value: list, rows: int | None) -> np.ndarray:
        array = np.array(value, dtype=float)
        shape = (rows, size) if rows is not None else (size,)
        if array.shape != shape:
            raise ValueError(f"{json_path((name,))}: shape {array.shape}, expected {shape}")
        outside = (array < layout.low) | (array > layout.high)
        if outside.any():
            raise ValueError(f"{json_path((name,))}: genes outside their ranges")
        return array

    history = []
    for i, record in enumerate(data["history"]):
        if record["generation"] != i:
            raise ValueError(f"$.history[{i}].generation: {record['generation']}, expected {i}")
        history.append(_record_from_json(record))
        genomes(f"history[{i}].best_genome", record["best_genome"], None)
    fitness = np.array(stored.fitness, dtype=float)
    if fitness.shape != (n,):
        raise ValueError(f"$.fitness: {len(fitness)} values, expected {n} (the population)")
    if stored.best_generation >= len(history):
        raise ValueError(f"$.best_generation: {stored.best_generation} not in the history")
    return EvolutionState(
        history=tuple(history),
        population=genomes("population", stored.population, n),
        evaluated=genomes("evaluated", stored.evaluated, n),
        fitness=fitness,
        best_genome=genomes("best_genome", stored.best_genome, None),
        best=_evaluation_from_json(data["best"]),
        best_generation=stored.best_generation,
        checks=dict(stored.checks),
        behaviours=dict(data["behaviours"]),
    )


def write_checkpoint(
    out: Path, state: EvolutionState, morphology: Morphology, settings: EvolutionSettings
) -> None:
    """Write the run's state after a generation (atomically: a crash leaves the previous one)."""
    atomic_write(Path(out) / CHECKPOINT, json.dumps(to_json(state, morphology, settings)))


def read_checkpoint(out: Path) -> tuple[EvolutionState, Morphology, EvolutionSettings]:
    """The state, morphology and settings saved in run folder `out`; CheckpointError (one-line
    messages naming the file) if it is missing, unreadable, corrupt or inconsistent."""
    path = Path(out) / CHECKPOINT
    return from_json(read_data(path), str(path))


def _record_to_json(r: GenerationRecord) -> dict[str, Any]:
    return {**asdict(r), "best_genome": r.best_genome.tolist()}


def _record_from_json(data: dict[str, Any]) -> GenerationRecord:
    return GenerationRecord(**{**data, "best_genome": np.array(data["best_genome"], dtype=float)})


def _evaluation_to_json(e: Evaluation) -> dict[str, Any]:
    return {
        "fitness": e.fitness,
        "terms": e.terms,
        "trial": e.trial.summary() if e.trial else None,
        "error": e.error,
    }


def _evaluation_from_json(data: dict[str, Any]) -> Evaluation:
    trial = None
    if data["trial"] is not None:
        names = {f.name for f in fields(TrialResult)} - {"times", "trajectory"}
        values = {k: v for k, v in data["trial"].items() if k in names}
        values["start_com"] = tuple(values["start_com"])
        values["final_com"] = tuple(values["final_com"])
        trial = TrialResult(**values)
    return Evaluation(data["fitness"], data["terms"], trial, data["error"])


# The strict model of a checkpoint's content (no coercion: JSON types as written by to_json).
STRICT = ConfigDict(strict=True, extra="forbid", frozen=True)
_OPEN = ConfigDict(strict=True, extra="allow", frozen=True)  # later fields welcome
Finite = Annotated[float, Field(allow_inf_nan=False)]
Count = Annotated[int, Field(ge=0)]
Key = Annotated[str, Field(pattern=r"^[0-9a-f]*$", max_length=16 * 20000)]
Real = float | None  # a trial's or a descriptor's value: NaN/inf when the physics blew up


class TrialRecord(BaseModel):
    model_config = _OPEN
    trial_time: Finite
    duration: float
    steps: Count
    start_com: Annotated[list[float], Field(min_length=2, max_length=2)]
    final_com: Annotated[list[float], Field(min_length=2, max_length=2)]
    max_com_height: float
    start_goal_distance: float
    min_goal_distance: float
    goal_time: Real
    blowup: str | None
    blowup_time: Real
    aliased: bool


class EvaluationRecord(BaseModel):
    model_config = STRICT
    fitness: Fitness
    terms: dict[str, Fitness]
    trial: TrialRecord | None
    error: str | None


class BehaviourRecord(BaseModel):
    model_config = _OPEN
    class_: Annotated[str, Field(alias="class")]
    descriptors: dict[str, float | int | str | None]


def _record_model() -> type[BaseModel]:
    """The strict model of a history record, from `GenerationRecord`'s fields (so that a field
    added there is read without a change here)."""
    as_json = {
        int: Count,
        float: float,
        str: str,
        np.ndarray: list[Finite],
        dict[str, float]: dict[str, float],
    }
    hints = get_type_hints(GenerationRecord)
    own: dict[str, Any] = {
        f.name: (
            as_json.get(hints[f.name], hints[f.name]),
            ... if f.default is MISSING else f.default,
        )
        for f in fields(GenerationRecord)
    }
    own |= {name: (Fitness, ...) for name in ("best", "mean", "median", "worst")}
    own |= {"std": (Annotated[float, Field(ge=0, allow_inf_nan=False)], ...)}
    own |= {"elapsed": (Annotated[float, Field(ge=0, allow_inf_nan=False)], ...)}
    return create_model("HistoryRecord", __config__=STRICT, **own)


class _Checkpoint(BaseModel):
    model_config = STRICT
    format: Literal[FORMATS]  # type: ignore[valid-type]
    fingerprint: Annotated[str, Field(pattern=r"^[0-9a-f]{64}$")]
    digest: Annotated[str, Field(pattern=r"^[0-9a-f]{64}$")] | None = None
    morphology: dict[str, Any]
    settings: dict[str, Any]
    generations: Annotated[int, Field(ge=1, le=MAX_GENERATIONS)]
    history: Annotated[list[_record_model()], Field(min_length=1, max_length=MAX_GENERATIONS)]  # type: ignore[valid-type]
    population: list[list[Finite]]
    evaluated: list[list[Finite]]
    fitness: list[Fitness]
    best_genome: list[Finite]
    best: EvaluationRecord
    best_generation: Count
    checks: dict[Key, ChampionCheck]
    behaviours: dict[Key, BehaviourRecord]
