"""The morphology file format: masses, springs, muscles, oscillator, environment and genes.

A morphology is a JSON file validated into frozen pydantic models. Units are SI throughout
(m, kg, s, N, N/m, rad); the y axis points up and the floor, when enabled, is the line y = 0.

`loads`/`load` parse and validate; every problem, structural (types, ranges, non-finite numbers)
or semantic (ids, connectivity, geometry), is reported with its JSON path in a single
`MorphologyError`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError

from ._files import MAX_FILE_BYTES, parse_json, read_bytes
from .errors import MorphologyError, UnreadableFile
from .fitness import TERMS

__all__ = [
    "Box",
    "Environment",
    "Floor",
    "GeneRange",
    "Genes",
    "Link",
    "Mass",
    "Morphology",
    "MorphologyError",
    "Muscle",
    "Oscillator",
    "Problem",
    "Spring",
    "dumps",
    "load",
    "loads",
    "schema",
]

TWO_PI = 2.0 * math.pi
#: Two masses closer than this [m] are "coincident": a spring between them has no direction.
COINCIDENT_DISTANCE = 1e-6
#: Largest number of masses and of springs + muscles accepted in one file (keeps a hostile file
#: from allocating gigabytes; far above any hand-made robot).
MAX_MASSES = 2000
MAX_CONNECTIONS = 20000
#: Longest trial accepted [s] (11.6 days of simulated time; guards against typos).
MAX_TRIAL_TIME = 1e6

#: A fitness term's name: a key of `morpho.fitness.TERMS`, the only list of them.
FitnessTerm = Literal[*TERMS]  # type: ignore[valid-type]
Vec2 = tuple[float, float]


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class Mass(_Frozen):
    """A point mass with a circular contact shape."""

    id: int = Field(description="Identifier used by springs and muscles (the paper numbers 1-10).")
    position: Vec2 = Field(description="Start position [m], y up.")
    mass: float = Field(gt=0, description="Mass [kg].")
    radius: float = Field(default=0.05, gt=0, description="Contact radius with the floor [m].")
    fixed: bool = Field(
        default=False, description="Pinned in place (an anchor): it never moves and takes no force."
    )


class Link(_Frozen):
    """What springs and muscles share: the two masses they join."""

    a: int = Field(description="Id of the first mass.")
    b: int = Field(description="Id of the second mass.")


class Spring(Link):
    """A structural spring between masses `a` and `b`; its rest length is their start distance."""


class Muscle(Link):
    """A spring whose rest length follows eq. 3: L(t) = L0 (1 + R A sin(2 pi t / T - phi))."""

    phase: float = Field(default=0.0, ge=0, le=TWO_PI, description="Phase phi [rad], in [0, 2 pi].")
    amplitude: float = Field(
        default=0.0, ge=0, le=1, description="Relative amplitude R [-], in [0, 1]."
    )


class Oscillator(_Frozen):
    """The body-wide oscillator driving every muscle."""

    amplitude: float = Field(default=0.3, ge=0, le=1, description="Amplitude A [-], in [0, 1].")
    period: float = Field(
        default=6.0, ge=0, description="Period T [s]; 0 switches the oscillator off."
    )


class Floor(_Frozen):
    """The floor, the line y = 0."""

    enabled: bool = Field(default=True, description="Whether the floor exists.")
    friction: float = Field(default=1.0, ge=0, description="Coulomb friction coefficient [-].")
    restitution: float = Field(
        default=0.0, ge=0, le=1, description="Coefficient of restitution [-], in [0, 1]."
    )


class Box(_Frozen):
    """An axis-aligned rectangle [x_min, x_max] x [y_min, y_max] in metres."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float

    def contains(self, x: float, y: float) -> bool:
        return self.x_min <= x <= self.x_max and self.y_min <= y <= self.y_max

    def distance(self, x: float, y: float) -> float:
        """Euclidean distance [m] from (x, y) to the rectangle (0 inside)."""
        dx = max(self.x_min - x, 0.0, x - self.x_max)
        dy = max(self.y_min - y, 0.0, y - self.y_max)
        return math.hypot(dx, dy)


def _default_field() -> Box:
    return Box(x_min=-5.0, x_max=5.0, y_min=-1.0, y_max=10.0)


def _default_goal() -> Box:
    return Box(x_min=2.0, x_max=5.0, y_min=-1.0, y_max=10.0)


class Environment(_Frozen):
    """World and task: gravity, drag, floor, field, goal, trial time and fitness terms."""

    gravity: Vec2 = Field(default=(0.0, -9.81), description="Gravitational acceleration [m/s^2].")
    drag: float = Field(
        default=0.0,
        ge=0,
        description="Viscous drag coefficient c [N s/m] on each mass: F = -c v.",
    )
    floor: Floor = Field(default_factory=Floor)
    field: Box = Field(
        default_factory=_default_field,
        description="Extent of the world [m]; a mass leaving it ends the trial as a blow-up.",
    )
    goal: Box = Field(
        default_factory=_default_goal,
        description="Goal region [m]; the trial ends when the centre of mass enters it.",
    )
    trial_time: float = Field(
        default=100.0, gt=0, le=MAX_TRIAL_TIME, description="Trial duration [s] (Table 3)."
    )
    fitness: tuple[FitnessTerm, ...] = Field(
        default=("distance", "altitude"),
        min_length=1,
        description="Fitness terms multiplied together (section 3.3).",
    )


class GeneRange(_Frozen):
    """Search range [low, high] of one gene."""

    low: float
    high: float


class Genes(_Frozen):
    """Which parameters the GA may change, and within which range (default: Table 2).

    `null` fixes a parameter at the value written in the file.
    """

    phi: GeneRange | None = Field(
        default=GeneRange(low=0.0, high=TWO_PI), description="Each muscle's phase [rad]."
    )
    R: GeneRange | None = Field(
        default=GeneRange(low=0.0, high=1.0), description="Each muscle's relative amplitude."
    )
    k: GeneRange | None = Field(
        default=GeneRange(low=0.0, high=125.0), description="Spring constant [N/m]."
    )
    T: GeneRange | None = Field(
        default=GeneRange(low=0.0, high=60.0), description="Oscillator period [s]."
    )
    A: GeneRange | None = Field(
        default=GeneRange(low=0.0, high=1.0), description="Oscillator amplitude."
    )


class Morphology(_Frozen):
    """A spring-mass robot and its world. Rest lengths are the start distances of the masses."""

    name: str = Field(default="robot", description="Short name of the robot.")
    description: str = Field(default="", description="Free text.")
    masses: Annotated[list[Mass], Field(min_length=1, max_length=MAX_MASSES)]
    springs: Annotated[list[Spring], Field(default_factory=list, max_length=MAX_CONNECTIONS)]
    muscles: Annotated[list[Muscle], Field(default_factory=list, max_length=MAX_CONNECTIONS)]
    oscillator: Oscillator = Field(default_factory=Oscillator)
    spring_constant: float = Field(
        default=125.0, ge=0, description="k [N/m], shared by every spring and muscle (eq. 1)."
    )
    damping_ratio: float = Field(
        default=0.0,
        ge=0,
        description="Axial damping of every spring and muscle as a fraction of critical [-]: "
        "c = 2 zeta sqrt(k m_eff).",
    )
    environment: Environment = Field(default_factory=Environment)
    genes: Genes = Field(default_factory=Genes)

    @model_validator(mode="after")
    def _check(self) -> Morphology:
        problems = list(_semantic_problems(self))
        if problems:
            raise ValidationError.from_exception_data(
                "Morphology",
                [
                    InitErrorDetails(
                        type=PydanticCustomError("morphology", message), loc=loc, input=None
                    )
                    for loc, message in problems
                ],
            )
        return self

    # Derived views -------------------------------------------------------------------------
    def mass_index(self) -> dict[int, int]:
        """Map from mass id to its position in `masses`."""
        return {m.id: i for i, m in enumerate(self.masses)}

    def start_com(self) -> Vec2:
        """Centre of mass [m] of the start positions."""
        total = sum(m.mass for m in self.masses)
        x = sum(m.mass * m.position[0] for m in self.masses) / total
        y = sum(m.mass * m.position[1] for m in self.masses) / total
        return (x, y)


Loc = tuple[str | int, ...]


def _semantic_problems(m: Morphology) -> Iterator[tuple[Loc, str]]:
    """Cross-field checks that single-field validation cannot express.

    List entries may be None (an entry that failed structural validation): they are skipped.
    """
    seen: dict[int, int] = {}
    valid_masses = [mass for mass in m.masses if mass is not None]
    for i, mass in enumerate(m.masses):
        if mass is None:
            continue
        if mass.id in seen:
            yield ("masses", i, "id"), f"duplicate mass id {mass.id} (also masses[{seen[mass.id]}])"
        else:
            seen[mass.id] = i
    positions = {mass.id: mass.position for mass in valid_masses}
    fixed = {mass.id: mass.fixed for mass in valid_masses}
    if fixed and all(fixed.values()):
        yield ("masses",), "every mass is fixed: nothing can move"

    env = m.environment
    for name, box in (("field", env.field), ("goal", env.goal)):
        for lo, hi in (("x_min", "x_max"), ("y_min", "y_max")):
            if getattr(box, lo) >= getattr(box, hi):
                yield ("environment", name, lo), f"{lo} must be below {hi}"
    for i, mass in enumerate(m.masses):
        if mass is None:
            continue
        x, y = mass.position
        if env.floor.enabled and y - mass.radius < -1e-9:
            yield (
                ("masses", i, "position"),
                f"mass {mass.id} is below the floor (y - radius = {y - mass.radius:.6g} m < 0)",
            )
        if not env.field.contains(x, y):
            yield ("masses", i, "position"), f"mass {mass.id} starts outside the field"
    # Coincident masses: sort by x so the check stays near-linear for large files.
    present = [i for i, mass in enumerate(m.masses) if mass is not None]
    order = sorted(present, key=lambda i: m.masses[i].position[0])
    for n, i in enumerate(order):
        xi, yi = m.masses[i].position
        for j in order[n + 1 :]:
            xj, yj = m.masses[j].position
            if xj - xi > COINCIDENT_DISTANCE:
                break
            if math.hypot(xj - xi, yj - yi) <= COINCIDENT_DISTANCE:
                a, b = sorted((i, j))
                yield ("masses", b, "position"), f"coincides with masses[{a}]"

    pairs: dict[frozenset[int], str] = {}
    groups: tuple[tuple[str, Sequence[Link | None]], ...] = (
        ("springs", m.springs),
        ("muscles", m.muscles),
    )
    for kind, items in groups:
        for i, link in enumerate(items):
            if link is None:
                continue
            ok = True
            for end in ("a", "b"):
                mid = getattr(link, end)
                if mid not in positions:
                    ok = False
                    yield (kind, i, end), f"no mass with id {mid}"
            if link.a == link.b:
                yield (kind, i), f"connects mass {link.a} to itself"
                continue
            if not ok:
                continue
            pair = frozenset((link.a, link.b))
            if pair in pairs:
                yield (kind, i), f"duplicates {pairs[pair]} (masses {link.a}-{link.b})"
            else:
                pairs[pair] = f"{kind}[{i}]"
            (xa, ya), (xb, yb) = positions[link.a], positions[link.b]
            if math.hypot(xb - xa, yb - ya) <= COINCIDENT_DISTANCE:
                yield (kind, i), "has zero rest length (its masses coincide)"
            if fixed[link.a] and fixed[link.b]:
                yield (kind, i), "joins two fixed masses"

    for name in Genes.model_fields:
        rng: GeneRange | None = getattr(m.genes, name)
        if rng is None:
            continue
        if rng.low > rng.high:
            yield ("genes", name), f"low {rng.low} is above high {rng.high}"
        bounds = {
            "phi": (0.0, TWO_PI),
            "R": (0.0, 1.0),
            "k": (0.0, None),
            "T": (0.0, None),
            "A": (0.0, 1.0),
        }[name]
        if rng.low < bounds[0]:
            yield ("genes", name, "low"), f"must be >= {bounds[0]:g}"
        if bounds[1] is not None and rng.high > bounds[1] + 1e-12:
            yield ("genes", name, "high"), f"must be <= {bounds[1]:.6g}"

    if len(valid_masses) < len(m.masses) or not valid_masses:
        return  # the centre of mass of a partly broken file means nothing
    cx, cy = m.start_com()
    if "altitude" in env.fitness and cy <= 0:
        yield ("environment", "fitness"), "the altitude term needs a start centre of mass above y=0"
    if env.goal.contains(cx, cy):
        yield ("environment", "goal"), "the centre of mass starts inside the goal"


# ---------------------------------------------------------------------------------------------
class Problem(BaseModel):
    """One thing wrong with a morphology file: where (JSON path) and what."""

    model_config = ConfigDict(frozen=True)
    path: str
    message: str

    def __str__(self) -> str:
        return f"{self.path}: {self.message}" if self.path else self.message


def _json_path(loc: Loc) -> str:
    path = "$"
    for part in loc:
        path += f"[{part}]" if isinstance(part, int) else f".{part}"
    return path


def _problems_from(error: ValidationError) -> list[Problem]:
    out = []
    for e in error.errors(include_url=False):
        # pydantic puts the tagged-union / function-wrapper names into loc; keep only data keys.
        loc = tuple(p for p in e["loc"] if not (isinstance(p, str) and p.startswith("function-")))
        message = e["msg"]
        if e["type"] == "extra_forbidden":
            message = "unknown field"
        out.append(Problem(path=_json_path(loc), message=message))
    return out


def loads(text: str | bytes, source: str = "<string>") -> Morphology:
    """Parse and validate a morphology from JSON text; raise `MorphologyError` on any problem
    (NaN/Infinity, duplicate keys and nesting deeper than `MAX_JSON_DEPTH` are refused)."""
    raw = text if isinstance(text, bytes) else text.encode("utf-8", "surrogatepass")
    try:
        data = parse_json(raw, source, constants=False)
    except UnreadableFile as e:
        raise MorphologyError(source, [Problem(path="", message=e.reason)]) from None
    return from_data(data, source)


def _salvage(data: Any) -> Morphology | None:
    """A best-effort, unvalidated model of structurally broken data, so that the cross-field
    checks can still report their problems: entries that fail validation become None and
    broken sections take their defaults."""
    if not isinstance(data, dict):
        return None

    def part(model, value):
        try:
            return model.model_validate(value)
        except ValidationError:
            return None

    def items(key, model):
        value = data.get(key, [])
        return [part(model, v) for v in value] if isinstance(value, list) else []

    fields = {
        "masses": items("masses", Mass),
        "springs": items("springs", Spring),
        "muscles": items("muscles", Muscle),
    }
    for key, model in (("environment", Environment), ("genes", Genes)):
        fields[key] = part(model, data.get(key, {})) or model()
    return Morphology.model_construct(**fields)


def from_data(data: Any, source: str = "<data>") -> Morphology:
    """Validate already-parsed JSON data."""
    try:
        return Morphology.model_validate(data)
    except ValidationError as e:
        problems = _problems_from(e)
    except RecursionError:
        raise MorphologyError(source, [Problem(path="", message="nested too deeply")]) from None
    salvaged = _salvage(data)
    if salvaged is not None:
        known = {p.path for p in problems}
        for loc, message in _semantic_problems(salvaged):
            if _json_path(loc) not in known:
                problems.append(Problem(path=_json_path(loc), message=message))
    raise MorphologyError(source, problems)


def load(path: str | Path) -> Morphology:
    """Read and validate a morphology file; raise `MorphologyError` naming the file."""
    try:
        raw = read_bytes(path, MAX_FILE_BYTES)
    except UnreadableFile as e:
        raise MorphologyError(str(path), [Problem(path="", message=e.reason)]) from None
    return loads(raw, str(path))


def dumps(morphology: Morphology) -> str:
    """Serialise a morphology to JSON that `loads` reads back to an equal model."""
    return json.dumps(morphology.model_dump(mode="json"), indent=2) + "\n"


def schema() -> dict[str, Any]:
    """The JSON Schema of the morphology format."""
    s = Morphology.model_json_schema()
    s["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    s["title"] = "morpho morphology"
    return s
