"""The morphology file format: masses, springs, muscles, oscillator, environment and genes.

A morphology is a JSON file validated into frozen pydantic models. Units are SI throughout
(m, kg, s, N, N/m, rad); the y axis points up and the floor, when enabled, is the line y = 0.

`loads`/`load` parse and validate; every problem, structural (types, ranges, non-finite numbers)
or semantic (ids, connectivity, geometry), is reported with its JSON path (and, when parsed from
text, the line and column of the offending value) in a single `MorphologyError`. Types are
strict, as the JSON Schema declares them: no string, boolean or float is coerced into a number,
an id or a flag. A top-level `"$schema"` (an editor's hook) is accepted and ignored; `dumps`
writes one in a compact layout (one mass, spring or muscle per line).
"""

from __future__ import annotations

import difflib
import json
import math
import re
import typing
import unicodedata
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator
from pydantic.fields import FieldInfo
from pydantic_core import InitErrorDetails, PydanticCustomError

from ._files import json_depth, no_duplicate_keys, read_bytes, refuse_constant
from .errors import MorphologyError, Problem, UnreadableFile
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
    "Muscle",
    "Oscillator",
    "SCHEMA_ID",
    "Spring",
    "dumps",
    "load",
    "loads",
    "name_problem",
    "schema",
    "schema_text",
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
#: Largest morphology file read [bytes] (the reader's bound: `_files.MAX_FILE_BYTES`).
MAX_FILE_BYTES = 16 * 1024 * 1024
#: Deepest nesting of a morphology file (the reader's bound: `_files.MAX_JSON_DEPTH`).
MAX_DEPTH = 64
#: Longest robot name and description [characters] (the name becomes file and folder names
#: and plot titles).
MAX_NAME_LENGTH = 100
MAX_DESCRIPTION_LENGTH = 10000
#: The `$id` of the morphology JSON Schema, and the `"$schema"` value `dumps` writes.
SCHEMA_ID = "urn:morpho:morphology-1"

#: A fitness term's name: a key of `morpho.fitness.TERMS`, the only list of them.
FitnessTerm = Literal[*TERMS]  # type: ignore[valid-type]
#: Strict JSON types (no coercion: "0.1", true, "3", "yes" are refused, as the schema says).
Number = Annotated[float, Field(strict=True)]
Integer = Annotated[int, Field(strict=True)]
Flag = Annotated[bool, Field(strict=True)]
Vec2 = tuple[Number, Number]


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class Mass(_Frozen):
    """A point mass with a circular contact shape."""

    id: Integer = Field(
        description="Identifier used by springs and muscles (the paper numbers 1-10)."
    )
    position: Vec2 = Field(description="Start position [m], y up.")
    mass: Number = Field(gt=0, description="Mass [kg].")
    radius: Number = Field(default=0.05, gt=0, description="Contact radius with the floor [m].")
    fixed: Flag = Field(
        default=False, description="Pinned in place (an anchor): it never moves and takes no force."
    )


class Link(_Frozen):
    """What springs and muscles share: the two masses they join."""

    a: Integer = Field(description="Id of the first mass.")
    b: Integer = Field(description="Id of the second mass.")


class Spring(Link):
    """A structural spring between masses `a` and `b`; its rest length is their start distance."""


class Muscle(Link):
    """A spring whose rest length follows eq. 3: L(t) = L0 (1 + R A sin(2 pi t / T - phi))."""

    phase: Number = Field(
        default=0.0, ge=0, le=TWO_PI, description="Phase phi [rad], in [0, 2 pi]."
    )
    amplitude: Number = Field(
        default=0.0, ge=0, le=1, description="Relative amplitude R [-], in [0, 1]."
    )


class Oscillator(_Frozen):
    """The body-wide oscillator driving every muscle."""

    amplitude: Number = Field(default=0.3, ge=0, le=1, description="Amplitude A [-], in [0, 1].")
    period: Number = Field(
        default=6.0, ge=0, description="Period T [s]; 0 switches the oscillator off."
    )


class Floor(_Frozen):
    """The floor, the line y = 0."""

    enabled: Flag = Field(default=True, description="Whether the floor exists.")
    friction: Number = Field(default=1.0, ge=0, description="Coulomb friction coefficient [-].")
    restitution: Number = Field(
        default=0.0, ge=0, le=1, description="Coefficient of restitution [-], in [0, 1]."
    )


class Box(_Frozen):
    """An axis-aligned rectangle [x_min, x_max] x [y_min, y_max] in metres."""

    x_min: Number
    x_max: Number
    y_min: Number
    y_max: Number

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
    drag: Number = Field(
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
    trial_time: Number = Field(
        default=100.0, gt=0, le=MAX_TRIAL_TIME, description="Trial duration [s] (Table 3)."
    )
    fitness: tuple[FitnessTerm, ...] = Field(
        default=("distance", "altitude"),
        min_length=1,
        description="Fitness terms multiplied together (section 3.3).",
    )


class GeneRange(_Frozen):
    """Search range [low, high] of one gene."""

    low: Number
    high: Number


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

    name: str = Field(
        default="robot",
        min_length=1,
        max_length=MAX_NAME_LENGTH,
        description="Short name of the robot (printable characters).",
    )
    description: str = Field(
        default="", max_length=MAX_DESCRIPTION_LENGTH, description="Free text."
    )
    masses: Annotated[list[Mass], Field(min_length=1, max_length=MAX_MASSES)]
    springs: Annotated[list[Spring], Field(default_factory=list, max_length=MAX_CONNECTIONS)]
    muscles: Annotated[list[Muscle], Field(default_factory=list, max_length=MAX_CONNECTIONS)]
    oscillator: Oscillator = Field(default_factory=Oscillator)
    spring_constant: Number = Field(
        default=125.0, ge=0, description="k [N/m], shared by every spring and muscle (eq. 1)."
    )
    damping_ratio: Number = Field(
        default=0.0,
        ge=0,
        description="Axial damping of every spring and muscle as a fraction of critical [-]: "
        "c = 2 zeta sqrt(k m_eff).",
    )
    environment: Environment = Field(default_factory=Environment)
    genes: Genes = Field(default_factory=Genes)

    @field_validator("name", "description")
    @classmethod
    def _printable(cls, text: str, info: Any) -> str:
        allowed = "" if info.field_name == "name" else "\n\t"
        bad = _unprintable(text, allowed)
        if bad is not None:
            raise PydanticCustomError("text", f"contains {bad}: only printable characters")
        return text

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

    def parts(self) -> str:
        """'10 masses, 14 springs, 8 muscles' (for messages)."""
        return (
            f"{len(self.masses)} masses, {len(self.springs)} springs, {len(self.muscles)} muscles"
        )

    def start_com(self) -> Vec2:
        """Centre of mass [m] of the start positions."""
        total = sum(m.mass for m in self.masses)
        x = sum(m.mass * m.position[0] for m in self.masses) / total
        y = sum(m.mass * m.position[1] for m in self.masses) / total
        return (x, y)


def name_problem(name: str) -> str | None:
    """What is wrong with `name` as a robot name (None: nothing)."""
    if not 1 <= len(name) <= MAX_NAME_LENGTH:
        return f"must be 1 to {MAX_NAME_LENGTH} characters long"
    bad = _unprintable(name)
    return None if bad is None else f"contains {bad}: only printable characters"


def _unprintable(text: str, allowed: str = "") -> str | None:
    """A description of the first control or surrogate character of `text` (None if none)."""
    for ch in text:
        if ch not in allowed and unicodedata.category(ch) in ("Cc", "Cs"):
            kind = "a surrogate" if unicodedata.category(ch) == "Cs" else "a control character"
            return f"{kind} (U+{ord(ch):04X})"
    return None


Loc = tuple[str | int, ...]


def _semantic_problems(
    m: Morphology, unvalidated_ids: frozenset[int] = frozenset()
) -> Iterator[tuple[Loc, str]]:
    """Cross-field checks that single-field validation cannot express, in the file's order:
    the masses (`_mass_problems`), the environment's boxes, where the masses start, the links,
    the gene ranges and the start centre of mass.

    List entries may be None (an entry that failed structural validation): they are skipped,
    and links to the ids in `unvalidated_ids` (of such entries) are not reported as dangling.
    """
    links = len(m.springs) + len(m.muscles)
    if links > MAX_CONNECTIONS:
        yield (
            ("muscles",),
            f"{len(m.springs)} springs + {len(m.muscles)} muscles = {links} links: at most "
            f"{MAX_CONNECTIONS} together",
        )
        return
    yield from _mass_problems(m)
    yield from _box_problems(m.environment)
    yield from _placement_problems(m)
    yield from _coincident_masses(m)
    yield from _link_problems(m, unvalidated_ids)
    yield from _gene_problems(m.genes)
    yield from _start_problems(m)


def _mass_problems(m: Morphology) -> Iterator[tuple[Loc, str]]:
    """A mass id used twice (at its second use), and a body whose every mass is fixed."""
    seen: dict[int, int] = {}
    for i, mass in enumerate(m.masses):
        if mass is None:
            continue
        if mass.id in seen:
            yield ("masses", i, "id"), f"duplicate mass id {mass.id} (also masses[{seen[mass.id]}])"
        else:
            seen[mass.id] = i
    fixed = {mass.id: mass.fixed for mass in m.masses if mass is not None}
    if fixed and all(fixed.values()):
        yield ("masses",), "every mass is fixed: nothing can move"


def _box_problems(env: Environment) -> Iterator[tuple[Loc, str]]:
    """A field or goal box whose low edge is not below its high edge (x and y)."""
    for name, box in (("field", env.field), ("goal", env.goal)):
        for lo, hi in (("x_min", "x_max"), ("y_min", "y_max")):
            if getattr(box, lo) >= getattr(box, hi):
                yield ("environment", name, lo), f"{lo} must be below {hi}"


def _placement_problems(m: Morphology) -> Iterator[tuple[Loc, str]]:
    """A mass that starts below an enabled floor (its contact circle, 1 nm of slack) or
    outside the field."""
    env = m.environment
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


def _coincident_masses(m: Morphology) -> Iterator[tuple[Loc, str]]:
    """Masses within `COINCIDENT_DISTANCE` [m] of an earlier one, each reported at the later of
    the pair; sorted by x so that the check stays near-linear for large files."""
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


def _link_problems(
    m: Morphology, unvalidated_ids: frozenset[int] = frozenset()
) -> Iterator[tuple[Loc, str]]:
    """Springs, then muscles: an end naming no mass (unless it names one of `unvalidated_ids`),
    a link from a mass to itself, a second link between the same two masses (springs and
    muscles together), a zero rest length, a link between two fixed masses."""
    valid_masses = [mass for mass in m.masses if mass is not None]
    positions = {mass.id: mass.position for mass in valid_masses}
    fixed = {mass.id: mass.fixed for mass in valid_masses}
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
                    if mid not in unvalidated_ids:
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


#: The domain of each gene's range: (lowest low, highest high; None: unbounded).
_GENE_BOUNDS: dict[str, tuple[float, float | None]] = {
    "phi": (0.0, TWO_PI),
    "R": (0.0, 1.0),
    "k": (0.0, None),
    "T": (0.0, None),
    "A": (0.0, 1.0),
}


def _gene_problems(genes: Genes) -> Iterator[tuple[Loc, str]]:
    """A gene range whose low is above its high, or that leaves its gene's domain
    (`_GENE_BOUNDS`; the high edge with 1e-12 of slack for a 2 pi written in decimals)."""
    for name in Genes.model_fields:
        rng: GeneRange | None = getattr(genes, name)
        if rng is None:
            continue
        if rng.low > rng.high:
            yield ("genes", name), f"low {rng.low} is above high {rng.high}"
        low, high = _GENE_BOUNDS[name]
        if rng.low < low:
            yield ("genes", name, "low"), f"must be >= {low:g}"
        if high is not None and rng.high > high + 1e-12:
            yield ("genes", name, "high"), f"must be <= {high:.6g}"


def _start_problems(m: Morphology) -> Iterator[tuple[Loc, str]]:
    """A start centre of mass [m] at or below y = 0 with the altitude term, or inside the goal;
    nothing for a partly broken file (its centre of mass means nothing)."""
    valid_masses = [mass for mass in m.masses if mass is not None]
    if len(valid_masses) < len(m.masses) or not valid_masses:
        return
    cx, cy = m.start_com()
    if "altitude" in m.environment.fitness and cy <= 0:
        yield ("environment", "fitness"), "the altitude term needs a start centre of mass above y=0"
    if m.environment.goal.contains(cx, cy):
        yield ("environment", "goal"), "the centre of mass starts inside the goal"


# ---------------------------------------------------------------------------------------------
def _json_path(loc: Loc) -> str:
    path = "$"
    for part in loc:
        path += f"[{part}]" if isinstance(part, int) else f".{part}"
    return path


#: Words for the units written in the fields' descriptions, for range errors.
_UNIT_WORDS = {
    "rad": "radians",
    "m": "metres",
    "kg": "kilograms",
    "s": "seconds",
    "N/m": "N/m",
    "-": "dimensionless",
}


def _inner_model(annotation: Any) -> type[BaseModel] | None:
    """The pydantic model inside an annotation such as `list[Mass]` or `GeneRange | None`."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in typing.get_args(annotation):
        model = _inner_model(arg)
        if model is not None:
            return model
    return None


def _field_at(loc: Loc) -> tuple[type[BaseModel] | None, FieldInfo | None]:
    """The model holding the value at `loc` (for its sibling keys) and that value's field."""
    model: type[BaseModel] | None = Morphology
    info: FieldInfo | None = None
    for n, part in enumerate(loc):
        if isinstance(part, int):
            continue
        if model is None or part not in model.model_fields:
            return (model if n == len(loc) - 1 else None), None
        info = model.model_fields[part]
        if n < len(loc) - 1:
            model = _inner_model(info.annotation)
    return model, info


def _number(value: float) -> str:
    return "2π" if math.isclose(value, TWO_PI) else f"{value:g}"


def _range_hint(info: FieldInfo | None) -> str:
    """'(radians, 0 … 2π)': a field's unit and range, from its description and constraints."""
    if info is None:
        return ""
    bounds = {}
    for m in info.metadata:  # annotated_types.Ge(ge=0), Lt(lt=1), ...
        kind = type(m).__name__.lower()
        if kind in ("ge", "gt", "le", "lt"):
            bounds[kind] = getattr(m, kind)
    low = (bounds["ge"], "") if "ge" in bounds else (bounds["gt"], "> ") if "gt" in bounds else None
    high = (
        (bounds["le"], "") if "le" in bounds else (bounds["lt"], "< ") if "lt" in bounds else None
    )
    if low and high:
        span = f"{_number(low[0])} … {_number(high[0])}"
    elif low:
        span = f"{low[1] or '≥ '}{_number(low[0])}"
    elif high:
        span = f"{high[1] or '≤ '}{_number(high[0])}"
    else:
        return ""
    unit = re.search(r"\[([^\]]+)\]", info.description or "")
    words = _UNIT_WORDS.get(unit.group(1), unit.group(1)) if unit else ""
    return f" ({words}, {span})" if words else f" ({span})"


def _json_kind(value: Any) -> str:
    """How a JSON value looks, for type errors: 'the string "0.1"', 'true', 'null'."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, str):
        return f"the string {json.dumps(value[:40], ensure_ascii=False)}"
    if isinstance(value, float):
        return f"the fraction {value!r}"
    if isinstance(value, dict | list):
        return "an object" if isinstance(value, dict) else "a list"
    return repr(value)


_RANGE_ERRORS = {"greater_than", "greater_than_equal", "less_than", "less_than_equal"}


def _problems_from(error: ValidationError) -> list[tuple[Loc, str]]:
    """(location, message) of each pydantic error: an unknown key or choice (a fitness term)
    with its likely intended name ("did you mean"), a range error with the field's unit and
    range."""
    found: list[tuple[Loc, str, str]] = []
    for e in error.errors(include_url=False):
        # pydantic puts the tagged-union / function-wrapper names into loc; keep only data keys.
        loc = tuple(p for p in e["loc"] if not (isinstance(p, str) and p.startswith("function-")))
        message = e["msg"]
        if e["type"] in ("float_type", "int_type", "bool_type", "string_type"):
            message += f", not {_json_kind(e['input'])}"
        elif e["type"] == "literal_error" and isinstance(e["input"], str):  # a fitness term
            choices = re.findall(r"'([^']*)'", str(e.get("ctx", {}).get("expected", "")))
            near = difflib.get_close_matches(e["input"], choices, n=1)
            message += f"; did you mean {near[0]!r}?" if near else ""
        found.append((loc, e["type"], message))
    missing = {loc for loc, kind, _ in found if kind == "missing"}
    out: list[tuple[Loc, str]] = []
    dropped: set[Loc] = set()
    for loc, kind, message in found:
        if kind == "extra_forbidden":
            message = "unknown field"
            parent, _ = _field_at(loc)
            if parent is not None and isinstance(loc[-1], str):
                near = difflib.get_close_matches(loc[-1], list(parent.model_fields), n=1)
                if near:
                    message += f"; did you mean {near[0]!r}?"
                    dropped.add((*loc[:-1], near[0]))  # its "Field required" says nothing new
        elif kind in _RANGE_ERRORS:
            message += _range_hint(_field_at(loc)[1])
        out.append((loc, message))
    return [(loc, m) for loc, m in out if not (loc in dropped and loc in missing)]


def _line_column(text: str, offset: int) -> tuple[int, int]:
    """1-based line and column of character `offset` of `text`."""
    line = text.count("\n", 0, offset) + 1
    return line, offset - (text.rfind("\n", 0, offset) + 1) + 1


_WHITESPACE = re.compile(r"[ \t\n\r]*")


def _offset_of(text: str, loc: Loc) -> int | None:
    """Offset in JSON `text` of the value at `loc` (or of the deepest existing part of it)."""
    decoder = json.JSONDecoder()
    i = _WHITESPACE.match(text, 0).end()  # type: ignore[union-attr]
    try:
        for key in loc:
            start = i
            if isinstance(key, str) and text.startswith("{", i):
                i = _WHITESPACE.match(text, i + 1).end()  # type: ignore[union-attr]
                while text.startswith('"', i):
                    name, i = json.decoder.scanstring(text, i + 1)  # type: ignore[attr-defined]
                    i = _WHITESPACE.match(text, i).end() + 1  # type: ignore[union-attr]
                    i = _WHITESPACE.match(text, i).end()  # type: ignore[union-attr]
                    if name == key:
                        break
                    i = _WHITESPACE.match(text, decoder.raw_decode(text, i)[1]).end()  # type: ignore[union-attr]
                    i = _WHITESPACE.match(text, i + 1).end()  # type: ignore[union-attr]
                else:
                    return start
            elif isinstance(key, int) and text.startswith("[", i):
                i = _WHITESPACE.match(text, i + 1).end()  # type: ignore[union-attr]
                for _ in range(key):
                    i = _WHITESPACE.match(text, decoder.raw_decode(text, i)[1]).end()  # type: ignore[union-attr]
                    if not text.startswith(",", i):
                        return start
                    i = _WHITESPACE.match(text, i + 1).end()  # type: ignore[union-attr]
            else:
                return start
    except (ValueError, RecursionError):
        return None
    return i


#: Problems located in the text at most (each is a scan of the file).
_MAX_LOCATED = 100


def _problems(found: list[tuple[Loc, str]], text: str | None) -> list[Problem]:
    out = []
    for n, (loc, message) in enumerate(found):
        where: dict[str, int] = {}
        if text is not None and loc and n < _MAX_LOCATED:
            offset = _offset_of(text, loc)
            if offset is not None:
                where["line"], where["column"] = _line_column(text, offset)
        out.append(Problem(path=_json_path(loc), message=message, **where))
    return out


def _json_error(text: str, e: json.JSONDecodeError) -> str:
    """A JSONDecodeError as a message, naming a trailing comma (which JSON does not allow)."""
    before = text[: e.pos].rstrip()
    if before.endswith(",") and text[e.pos : e.pos + 1] in ("}", "]"):
        line, column = _line_column(text, len(before) - 1)
        where = f"(line {line}, column {column})"
        return f"invalid JSON: a trailing comma before '{text[e.pos]}' {where}"
    return f"invalid JSON: {e.msg} (line {e.lineno}, column {e.colno})"


def loads(text: str | bytes, source: str = "<string>") -> Morphology:
    """Parse and validate a morphology from JSON text; raise `MorphologyError` on any problem."""
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8-sig")  # a byte-order mark is tolerated
        except UnicodeDecodeError as e:
            raise MorphologyError(
                source, [Problem(path="", message=f"not UTF-8 text ({e})")]
            ) from None
    depth = json_depth(text.encode("utf-8", "surrogatepass"))  # bounded before parsing
    if depth > MAX_DEPTH:
        message = f"JSON nested {depth} levels deep; morpho reads at most {MAX_DEPTH}"
        raise MorphologyError(source, [Problem(path="", message=message)])
    try:
        data = json.loads(text, parse_constant=refuse_constant, object_pairs_hook=no_duplicate_keys)
    except json.JSONDecodeError as e:
        raise MorphologyError(source, [Problem(path="", message=_json_error(text, e))]) from None
    except ValueError as e:  # a refused constant or a duplicate key
        raise MorphologyError(source, [Problem(path="", message=f"invalid JSON: {e}")]) from None
    return _validate(data, source, text)


def _salvage(data: Any) -> tuple[Morphology, frozenset[int]] | None:
    """A best-effort, unvalidated model of structurally broken data, so that the cross-field
    checks can still report their problems: entries that fail validation become None and
    broken sections take their defaults. Also the integer ids of the masses that failed."""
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
    raw: list[Any] = data["masses"] if isinstance(data.get("masses"), list) else []
    broken = frozenset(
        m["id"]
        for m, ok in zip(raw, fields["masses"], strict=True)
        if ok is None and isinstance(m, dict) and type(m.get("id")) is int
    )
    return Morphology.model_construct(**fields), broken


def from_data(data: Any, source: str = "<data>") -> Morphology:
    """Validate already-parsed JSON data."""
    return _validate(data, source, None)


def _validate(data: Any, source: str, text: str | None) -> Morphology:
    """Validate parsed JSON `data` (from `text`, if given, for line numbers)."""
    if isinstance(data, dict) and "$schema" in data:
        if not isinstance(data["$schema"], str):
            problem = Problem(path="$.$schema", message="must be a string (the schema's URI)")
            raise MorphologyError(source, _problems([(("$schema",), problem.message)], text))
        data = {k: v for k, v in data.items() if k != "$schema"}
    try:
        return Morphology.model_validate(data)
    except ValidationError as e:
        found = _problems_from(e)
    except RecursionError:
        raise MorphologyError(source, [Problem(path="", message="nested too deeply")]) from None
    salvaged = _salvage(data)
    if salvaged is not None:
        known = {loc for loc, _ in found}
        for loc, message in _semantic_problems(*salvaged):
            if loc not in known:
                found.append((loc, message))
    raise MorphologyError(source, _problems(found, text))


def load(path: str | Path) -> Morphology:
    """Read and validate a morphology file; raise `MorphologyError` naming the file."""
    try:  # a regular file only (a FIFO or a device is refused without blocking), size bounded
        raw = read_bytes(path, MAX_FILE_BYTES)
    except UnreadableFile as e:
        raise MorphologyError(str(path), [Problem(path="", message=e.reason)]) from None
    return loads(raw, str(path))


def compact_json(value: Any, width: int = 100) -> str:
    """JSON of `value` for hand-editing: a list or object on one line when it fits in `width`
    columns, else one item per line (so one mass, spring or muscle per line)."""

    def form(value: Any, indent: int, column: int) -> str:
        flat = json.dumps(value, ensure_ascii=False)
        if column + len(flat) <= width or not isinstance(value, dict | list) or not value:
            return flat
        pad = " " * (indent + 2)
        if isinstance(value, dict):
            lines = []
            for key, item in value.items():
                head = f"{pad}{json.dumps(key, ensure_ascii=False)}: "
                lines.append(head + form(item, indent + 2, len(head) + 1))
        else:
            lines = [pad + form(item, indent + 2, len(pad) + 1) for item in value]
        brackets = "{}" if isinstance(value, dict) else "[]"
        return brackets[0] + "\n" + ",\n".join(lines) + "\n" + " " * indent + brackets[1]

    return form(value, 0, 0) + "\n"


def dumps(morphology: Morphology) -> str:
    """Serialise a morphology to JSON that `loads` reads back to an equal model: every field,
    with a `"$schema"` for editors, in the `compact_json` layout."""
    return compact_json({"$schema": SCHEMA_ID, **morphology.model_dump(mode="json")})


def schema() -> dict[str, Any]:
    """The JSON Schema of the morphology format (shipped as morpho/morphology.schema.json)."""
    s = Morphology.model_json_schema()
    s = {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": SCHEMA_ID,
        "title": "morpho morphology",
        **{k: v for k, v in s.items() if k != "title"},
    }
    s["properties"] = {
        "$schema": {"type": "string", "description": "The schema of this file (for editors)."},
        **s["properties"],
    }
    return s


def schema_text() -> str:
    """The shipped JSON Schema file (morpho/morphology.schema.json) as text: `schema()` written
    out, what `morpho schema` prints."""
    from importlib import resources

    return (resources.files("morpho") / "morphology.schema.json").read_text()
