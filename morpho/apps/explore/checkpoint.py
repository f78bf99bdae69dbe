"""An explore folder's checkpoint: its state, morphology and settings in the envelope evolve's
checkpoint has (`morpho.checkpoint.open_envelope`: the same digest, fingerprint and limits),
format "morpho-explore-checkpoint-1"."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, Field

from ..._files import atomic_write
from ...checkpoint import (
    STRICT,
    Finite,
    Fitness,
    Key,
    envelope,
    open_envelope,
    read_data,
)
from ...crosscheck import ChampionCheck
from ...errors import CheckpointError
from ...genome import GenomeLayout
from ...morphology import Morphology
from .settings import MAX_CELLS, MAX_ITERATIONS, ExploreSettings
from .state import ExploreState, IterationRecord

__all__ = ["CHECKPOINT", "FORMAT", "from_json", "read_checkpoint", "to_json", "write_checkpoint"]

#: File name of the checkpoint in an explore folder, and its format tag.
CHECKPOINT = "checkpoint.json"
FORMAT = "morpho-explore-checkpoint-1"


def to_json(state: ExploreState, morphology: Morphology, settings: ExploreSettings) -> dict:
    """The checkpoint of `state` as a JSON object (`checkpoint.envelope`, as evolve's)."""
    return envelope(
        FORMAT, morphology, settings, iterations=settings.iterations, state=state.to_json()
    )


def write_checkpoint(
    out: Path, state: ExploreState, morphology: Morphology, settings: ExploreSettings
) -> None:
    """Write the exploration's state after an iteration (atomically)."""
    atomic_write(Path(out) / CHECKPOINT, json.dumps(to_json(state, morphology, settings)))


def read_checkpoint(out: Path) -> tuple[ExploreState, Morphology, ExploreSettings]:
    """State, morphology and settings of explore folder `out`; CheckpointError (one line per
    problem, naming the file and the field) when it is missing, corrupt, tampered with, not an
    explore checkpoint or not consistent (the envelope and limits of `checkpoint.open_envelope`,
    evolve's own)."""
    path = Path(out) / CHECKPOINT
    return from_json(read_data(path, "explore "), str(path))


def from_json(data: Any, source: str = "") -> tuple[ExploreState, Morphology, ExploreSettings]:
    """The state, morphology and settings of an explore checkpoint object (see
    `read_checkpoint`)."""
    stored, morphology, settings = open_envelope(
        data,
        source,
        {FORMAT: _ExploreCheckpoint},
        lambda c: ExploreSettings.from_determining(c.settings, iterations=c.iterations),
    )
    try:
        state = _state(data["state"], GenomeLayout.of(morphology).size, settings, stored.state)
    except ValueError as e:
        raise CheckpointError(f"{source or 'checkpoint'}: {e}") from None
    return state, morphology, settings


def _state(
    data: dict[str, Any], genes: int, settings: ExploreSettings, stored: _State
) -> ExploreState:
    """The state of a validated checkpoint's `state` (`data` as read, `stored` as validated),
    checked against the genes and the settings; ValueError `$.state.path: message`
    otherwise."""
    for i, record in enumerate(data["history"]):
        if record["iteration"] != i:
            raise ValueError(f"$.state.history[{i}].iteration: {record['iteration']}, expected {i}")
    if len(data["history"]) > settings.iterations:
        raise ValueError(
            f"$.state.history: {len(data['history'])} iterations, more than the "
            f"{settings.iterations} asked for"
        )
    n = len(data["index"])
    for name, width in (("solutions", genes), ("fitness", None), ("measures", 2)):
        value = data[name]
        if len(value) != n:
            raise ValueError(f"$.state.{name}: {len(value)} elites, expected {n} (the index's)")
        if width is not None and any(len(row) != width for row in value):
            raise ValueError(f"$.state.{name}: rows of {width} values expected")
    index = data["index"]
    if any(b <= a for a, b in zip(index, index[1:], strict=False)):
        raise ValueError("$.state.index: cells not in increasing order")
    if index and index[-1] >= settings.cells**2:
        raise ValueError(
            f"$.state.index: cell {index[-1]} outside the {settings.cells}x{settings.cells} grid"
        )
    state = ExploreState.from_json(data, genes, stored.history, stored.checks)
    if set(state.keys()) != set(state.info):
        raise ValueError("$.state.info: the elites and their info disagree")
    if not set(state.checks) <= set(state.info):
        raise ValueError("$.state.checks: a cross-check of a genome that is not an elite")
    return state


# The strict model of an explore checkpoint (no coercion: JSON types as `to_json` writes them).
Unit = Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)]


class _EliteInfo(BaseModel):
    model_config = STRICT
    terms: dict[str, Fitness]
    class_: Annotated[str, Field(alias="class")]
    descriptors: dict[str, float | int | str | None]


class _State(BaseModel):
    model_config = STRICT
    history: Annotated[list[IterationRecord], Field(min_length=1, max_length=MAX_ITERATIONS)]
    index: list[Annotated[int, Field(ge=0, lt=MAX_CELLS**2)]]
    solutions: list[list[Unit]]
    fitness: list[Fitness]
    measures: list[list[Finite]]
    info: dict[Key, _EliteInfo]
    checks: dict[Key, ChampionCheck]


class _ExploreCheckpoint(BaseModel):
    model_config = STRICT
    format: Literal["morpho-explore-checkpoint-1"]
    fingerprint: Annotated[str, Field(pattern=r"^[0-9a-f]{64}$")]
    digest: Annotated[str, Field(pattern=r"^[0-9a-f]{64}$")]
    morphology: dict[str, Any]
    settings: dict[str, Any]
    iterations: Annotated[int, Field(ge=1, le=MAX_ITERATIONS)]
    state: _State
