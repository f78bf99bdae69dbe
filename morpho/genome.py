"""Which parameters are genes, their ranges, and the map between a gene vector and a robot.

The chromosome is laid out as Table 2 of the paper: phi_1..phi_n, R_1..R_n, k, T, A, keeping only
the parameters the morphology's `genes` section leaves free (a `null` range fixes a parameter at
the value in the file). For the quadruped with every gene free this is the paper's 19 loci.

A genome belongs to one robot: the parameters record of a best.json carries the `body_fingerprint`
of the robot it was evolved on, and `load_parameters` refuses it for another body.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from ._files import model_lines, read_json
from ._settings import is_number
from .errors import InputError, SettingsError
from .morphology import MAX_CONNECTIONS, Morphology, Muscle

__all__ = [
    "GenomeLayout",
    "Parameters",
    "apply",
    "body_fingerprint",
    "load_parameters",
    "parameters_record",
]


@dataclass(frozen=True)
class Parameters:
    """The behaviour parameters of Table 1 (SI units).

    phase: (n_muscles,) phi [rad]; amplitude: (n_muscles,) R [-]; k [N/m]; T [s]; A [-].
    """

    phase: np.ndarray
    amplitude: np.ndarray
    k: float
    T: float
    A: float

    def __post_init__(self) -> None:
        for name in ("phase", "amplitude"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.ndim != 1:
                raise SettingsError(
                    f"Parameters.{name} has shape {value.shape}, expected (n_muscles,)"
                )
            if not np.isfinite(value).all():
                raise SettingsError(f"Parameters.{name} must be finite numbers")
            object.__setattr__(self, name, value)
        if self.phase.shape != self.amplitude.shape:
            raise SettingsError(
                f"Parameters.phase has shape {self.phase.shape} and Parameters.amplitude "
                f"{self.amplitude.shape}: expected one value of each per muscle"
            )
        for name in ("k", "T", "A"):
            value = getattr(self, name)
            if not is_number(value):
                raise SettingsError(f"Parameters.{name} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise SettingsError(f"Parameters.{name} must be finite, got {value}")

    def check(self, morphology: Morphology) -> Parameters:
        """These parameters, if they fit `morphology` (one phase and amplitude per muscle);
        SettingsError naming the field and the expected shape otherwise."""
        n = len(morphology.muscles)
        for name in ("phase", "amplitude"):
            shape = getattr(self, name).shape
            if shape != (n,):
                raise SettingsError(
                    f"Parameters.{name} has shape {shape}, expected ({n},): one value per muscle "
                    f"of {morphology.name!r}"
                )
        return self

    def to_json(self) -> dict[str, Any]:
        """The best.json form: {"phi": [...], "R": [...], "k", "T", "A"}."""
        return {
            "phi": self.phase.tolist(),
            "R": self.amplitude.tolist(),
            "k": self.k,
            "T": self.T,
            "A": self.A,
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Parameters:
        """Inverse of `to_json`; SettingsError (a ValueError) for a malformed record."""
        try:
            return cls(
                phase=np.array(data["phi"], dtype=float),
                amplitude=np.array(data["R"], dtype=float),
                k=float(data["k"]),
                T=float(data["T"]),
                A=float(data["A"]),
            )
        except (KeyError, TypeError, ValueError) as e:
            if isinstance(e, SettingsError):
                raise
            raise SettingsError(f"not a parameters record ({type(e).__name__}: {e})") from None

    @classmethod
    def of(cls, morphology: Morphology) -> Parameters:
        """The parameters written in the morphology file."""
        return cls(
            phase=np.array([m.phase for m in morphology.muscles], dtype=float),
            amplitude=np.array([m.amplitude for m in morphology.muscles], dtype=float),
            k=morphology.spring_constant,
            T=morphology.oscillator.period,
            A=morphology.oscillator.amplitude,
        )


@dataclass(frozen=True)
class GenomeLayout:
    """Gene names and search ranges of a morphology, and decoding of gene vectors.

    Invariant: `low <= high` elementwise, all three arrays have one entry per gene.
    """

    names: tuple[str, ...]
    low: np.ndarray
    high: np.ndarray
    defaults: Parameters

    @classmethod
    def of(cls, morphology: Morphology) -> GenomeLayout:
        n = len(morphology.muscles)
        genes = morphology.genes
        names: list[str] = []
        low: list[float] = []
        high: list[float] = []
        for key in ("phi", "R"):
            rng = getattr(genes, key)
            if rng is not None and n:
                names += [f"{key}{i + 1}" for i in range(n)]
                low += [rng.low] * n
                high += [rng.high] * n
        for key in ("k", "T", "A"):
            rng = getattr(genes, key)
            if rng is not None:
                names.append(key)
                low.append(rng.low)
                high.append(rng.high)
        return cls(tuple(names), np.array(low), np.array(high), Parameters.of(morphology))

    @property
    def size(self) -> int:
        return len(self.names)

    def decode(self, genome: np.ndarray) -> Parameters:
        """Parameters of a gene vector (shape `(size,)`); genes absent from the layout keep the
        file's values."""
        genome = np.asarray(genome, dtype=float)
        if genome.shape != (self.size,):
            raise SettingsError(f"genome has shape {genome.shape}, expected ({self.size},)")
        values = dict(zip(self.names, genome.tolist(), strict=True))
        d = self.defaults
        n = len(d.phase)
        phase = np.array([values.get(f"phi{i + 1}", d.phase[i]) for i in range(n)], dtype=float)
        amp = np.array([values.get(f"R{i + 1}", d.amplitude[i]) for i in range(n)], dtype=float)
        return Parameters(
            phase=phase,
            amplitude=amp,
            k=values.get("k", d.k),
            T=values.get("T", d.T),
            A=values.get("A", d.A),
        )

    def encode(self, params: Parameters) -> np.ndarray:
        """The gene vector holding `params` (inverse of `decode` on the free genes)."""
        out = []
        for name in self.names:
            if name[:3] == "phi":
                out.append(params.phase[int(name[3:]) - 1])
            elif name[0] == "R":
                out.append(params.amplitude[int(name[1:]) - 1])
            else:
                out.append(getattr(params, name))
        return np.array(out, dtype=float)


def apply(morphology: Morphology, params: Parameters) -> Morphology:
    """A new morphology with `params` written into it (muscle phases and amplitudes, k, T, A).

    Phases are wrapped into [0, 2 pi] and the other values clipped to their physical domain so
    that the result is always a valid file.
    """
    two_pi = 2 * np.pi
    muscles = [
        Muscle(a=m.a, b=m.b, phase=float(np.mod(p, two_pi)), amplitude=float(np.clip(r, 0, 1)))
        for m, p, r in zip(morphology.muscles, params.phase, params.amplitude, strict=True)
    ]
    data = morphology.model_dump()
    data["muscles"] = [m.model_dump() for m in muscles]
    data["spring_constant"] = max(float(params.k), 0.0)
    data["oscillator"] = {
        "amplitude": float(np.clip(params.A, 0, 1)),
        "period": max(float(params.T), 0.0),
    }
    return Morphology.model_validate(data)


class _ParametersRecord(BaseModel):
    """best.json's "parameters" record, strictly typed (no coercion, finite numbers)."""

    model_config = ConfigDict(strict=True, extra="forbid", frozen=True, allow_inf_nan=False)
    phi: Annotated[list[float], Field(max_length=MAX_CONNECTIONS)]
    R: Annotated[list[float], Field(max_length=MAX_CONNECTIONS)]
    k: Annotated[float, Field(gt=0)]
    T: Annotated[float, Field(gt=0)]
    A: float
    robot: Annotated[str, Field(pattern=r"^[0-9a-f]{64}$")] | None = None


class _BestRecord(BaseModel):
    """What a genome file (a run's best.json) must hold; its other fields are read by
    `_check_robot` or not at all."""

    model_config = ConfigDict(strict=True, extra="allow", frozen=True)
    parameters: _ParametersRecord


def load_parameters(path: Path, morphology: Morphology) -> Parameters:
    """The parameters stored in a run's best.json (its "parameters" record), checked against
    `morphology`; InputError (`best.json: $.path: message` lines) otherwise."""
    path = Path(path)
    data = read_json(path)  # a regular file, bounded in size and depth
    try:
        record = _BestRecord.model_validate(data).parameters
    except ValidationError as e:
        raise InputError("\n".join(model_lines(str(path), e))) from None
    _check_robot(path, data, morphology)
    try:
        return Parameters.from_json(record.model_dump()).check(morphology)
    except SettingsError as e:
        raise InputError(f"{path}: $.parameters: not of this morphology ({e})") from None


def body_fingerprint(morphology: Morphology) -> str:
    """SHA-256 (hex) of a robot's body: its masses (id, position, mass, radius, fixed) and the
    mass pairs of its springs and muscles, in file order: what a genome's phases and amplitudes
    refer to. Gene ranges, oscillator, spring constant and environment are left out: the paper's
    experiments change them on the same body."""
    body = {
        "masses": [m.model_dump(mode="json") for m in morphology.masses],
        "springs": [[s.a, s.b] for s in morphology.springs],
        "muscles": [[m.a, m.b] for m in morphology.muscles],
    }
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def parameters_record(params: Parameters, morphology: Morphology) -> dict[str, Any]:
    """The best.json "parameters" record: `Parameters.to_json` and the robot's fingerprint."""
    return {**params.to_json(), "robot": body_fingerprint(morphology)}


def _describe(morphology: Morphology) -> str:
    return (
        f"{morphology.name!r} ({len(morphology.masses)} masses, {len(morphology.springs)} springs, "
        f"{len(morphology.muscles)} muscles)"
    )


def _check_robot(path: Path, data: dict[str, Any], morphology: Morphology) -> None:
    """InputError unless the genome in best.json `data` was evolved on `morphology`'s body: its
    record's "robot" fingerprint, or (a best.json older than the fingerprint) the fingerprint of
    the morphology stored beside it. A record with neither is only checked for its shape."""
    stored = data["parameters"].get("robot") if isinstance(data["parameters"], dict) else None
    origin = None
    if isinstance(data.get("morphology"), dict):
        try:
            origin = Morphology.model_validate(data["morphology"])
        except ValueError:
            origin = None
    if stored is None and origin is not None:
        stored = body_fingerprint(origin)
    if stored is not None and stored != body_fingerprint(morphology):
        other = f"robot {_describe(origin)}" if origin is not None else "another robot"
        raise InputError(
            f"{path}: a genome of {other}, not of {_describe(morphology)}; give the robot it "
            "was evolved on"
        )
