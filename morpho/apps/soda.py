"""sodaconstructor / Sodarace XML models in and out of morpho's SI morphology format.

`parse_xml(data) -> ImportResult` reads a sodaconstructor model (per-frame units: pixels,
frames) into a validated `Morphology` (m, kg, s, N/m, rad), with the warnings about what morpho
cannot represent returned as data; `to_xml(morphology) -> str` writes one back and
`export_warnings(morphology)` lists what the XML format cannot carry. The element set, the unit
mapping and its derivation, and the sources it was built from are in docs/sodaconstructor.md.

Untrusted XML is parsed only with `defusedxml` (no entity expansion, no external entities or
DTD fetching), with bounds on file size, nesting depth, element count and number length; every
problem is a `SodaError` naming the element or attribute by an XPath-like location.
"""

from __future__ import annotations

import io
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal
from xml.etree.ElementTree import Element, ParseError, TreeBuilder
from xml.sax.saxutils import quoteattr

import numpy as np
from defusedxml import DefusedXmlException, DTDForbidden
from defusedxml.ElementTree import DefusedXMLParser, iterparse

from .. import morphology as morph
from .._files import atomic_write, read_bytes
from ..errors import MorphologyError, OptionError, Problem, SettingsError
from ..morphology import (
    MAX_CONNECTIONS,
    MAX_FILE_BYTES,
    MAX_MASSES,
    MAX_NAME_LENGTH,
    Morphology,
)

__all__ = [
    "DEFAULT_CONTAINER",
    "ImportResult",
    "SodaError",
    "SodaWarning",
    "Units",
    "check_out",
    "export_warnings",
    "import_file",
    "parse_xml",
    "robot_name",
    "to_xml",
    "write_out",
]

#: The classic sodaconstructor model area [px] (OpenConstructor's index.html), used when a file
#: has no <container>.
DEFAULT_CONTAINER = (657.0, 428.0)
#: OpenConstructor's defaults for <collisions> (model/model.js), used when a file has none.
DEFAULT_COLLISIONS = {"surface_friction": 0.7, "surface_reflection": -0.75}
DEFAULT_SETTINGS = {"gravitydirection": "down", "wavedirection": "forward", "autoreverse": "off"}
#: The largest slider values of sodaconstructor / Sodarace (martincmartin.com/sodarace).
SLIDER_MAX = {"gravity": 4.0, "friction": 1.0, "springyness": 0.5}
#: Deepest element nesting accepted (a model needs 3: model/nodes/mass).
MAX_DEPTH = 16
MAX_ELEMENTS = MAX_MASSES + MAX_CONNECTIONS + 64
MAX_NUMBER_CHARS = 64
#: Warnings listed one by one; the rest are counted in one last line.
MAX_WARNINGS = 50
#: A rest length differing from its start distance by more than this fraction is "different"
#: (Java floats in the files carry ~7 digits: 1e-4 is 1000 times their rounding, and physically
#: nothing).
REST_LENGTH_TOLERANCE = 1e-4
#: Rest lengths [px] at or below this are zero-length links ("zipsprings"), which morpho cannot
#: represent.
ZERO_LENGTH = 1e-6
RELAX_MAX_SWEEPS = 20000
#: morpho's field extends this many container widths beyond each side wall (sodaconstructor's
#: walls bounce masses back; morpho ends a trial that leaves the field) ...
FIELD_MARGIN = 1.0
#: ... and up to this many container heights above the floor.
FIELD_HEIGHT = 2.0
RELAX_TOLERANCE = 1e-9

#: Units' bounds (inclusive): 1 px per km to 1 px per micrometre, one frame per 1000 s to a
#: MHz, 1 mg to 1000 t, 1 micrometre to 1 km. Within them every product the mapping forms
#: (k m / h^2, g s / h^2, ...) is a finite float; what is still out of a morphology's range is
#: refused by its validation, at the element it came from.
UNIT_RANGES = {
    "scale": (1e-3, 1e6, "px/m"),
    "frame_rate": (1e-3, 1e6, "frames/s"),
    "mass": (1e-6, 1e6, "kg"),
    "radius": (1e-6, 1e3, "m"),
}
#: Significant digits of the numbers `to_xml` writes: every float32 (sodaconstructor's Java
#: floats) round-trips at 9, and import's relaxation is exact only to 1e-9 (RELAX_TOLERANCE),
#: so further digits are noise. Relative error at most 5e-9.
EXPORT_DIGITS = 9

# ASCII digits only: `\d` and float() also take fullwidth and other Unicode digits.
_NUMBER = re.compile(r"[+-]?([0-9]+(\.[0-9]*)?|\.[0-9]+)([eE][+-]?[0-9]+)?")
_INT_ID = re.compile(r"m?([0-9]{1,9})")
#: Element names of other spring-mass XML dialects (refused with a hint, not one missing
#: element at a time).
_OTHER_DIALECT = ("node", "link")
GRAVITY_DIRECTIONS = ("down", "up", "off")
WAVE_DIRECTIONS = {"forward": 1, "backward": -1, "reverse": -1}
SWITCH = ("on", "off")
RestLengths = Literal["relax", "positions"]


@dataclass(frozen=True)
class Units:
    """How sodaconstructor's per-frame, per-pixel numbers become SI.

    scale: pixels per metre; frame_rate: physics steps (frames) per second; mass [kg] and
    radius [m] of every imported mass (sodaconstructor's masses are equal points).
    """

    scale: float = 120.0
    frame_rate: float = 60.0
    mass: float = 0.1
    radius: float = 0.03

    def __post_init__(self) -> None:
        for name, (low, high, unit) in UNIT_RANGES.items():
            value = getattr(self, name)
            if not (isinstance(value, int | float) and low <= value <= high):  # NaN fails too
                raise SettingsError(
                    f"--{name.replace('_', '-')}: must be a number from {low:g} to {high:g} "
                    f"{unit} (got {value!r})"
                )

    @property
    def metre(self) -> float:
        """Metres per pixel."""
        return 1.0 / self.scale


@dataclass(frozen=True)
class SodaWarning:
    """Something morpho could not represent exactly: where (XPath-like) and what."""

    location: str
    message: str

    def __str__(self) -> str:
        return f"{self.location}: {self.message}" if self.location else self.message


@dataclass(frozen=True)
class ImportResult:
    morphology: Morphology
    warnings: tuple[SodaWarning, ...]


class SodaError(MorphologyError):
    """A sodaconstructor file could not be read; `problems` name elements/attributes."""


def _fail(source: str, location: str, message: str) -> SodaError:
    return SodaError(source, [Problem(path=location, message=message)])


def robot_name(stem: str) -> str:
    """The robot name derived from a file's stem: unprintable characters replaced by "_",
    cut to `MAX_NAME_LENGTH` characters ("robot" if nothing is left)."""
    return _printable(stem)[:MAX_NAME_LENGTH].strip() or "robot"


def _printable(text: str) -> str:
    """`text` with every unprintable character (control, surrogate, format) replaced by "_"."""
    return "".join(c if c.isprintable() else "_" for c in text).strip()


class _Parser(DefusedXMLParser):
    """defusedxml's parser (entity declarations and external entities refused) that also
    refuses every DTD except a bare `<!DOCTYPE name>` (no external id, no internal subset),
    the only kind a sodaconstructor file carries."""

    def __init__(self) -> None:
        super().__init__(target=TreeBuilder(), forbid_dtd=False)
        self.parser.StartDoctypeDeclHandler = self._refuse_dtd

    @staticmethod
    def _refuse_dtd(name, sysid, pubid, has_internal_subset) -> None:
        if sysid or pubid or has_internal_subset:
            raise DTDForbidden(name, sysid, pubid)


# --------------------------------------------------------------------------------------------
def _parse_tree(data: bytes | str, source: str) -> tuple[Element, dict[int, str]]:
    """The root element and the XPath-like location of every element (by id()), parsed with
    defusedxml under depth and element-count bounds: more masses or links than a morphology
    may have are refused as soon as they are counted, before anything is built from them; a
    file of another dialect (`<node>`/`<link>`) is refused with a hint."""
    if isinstance(data, str):
        data = data.encode("utf-8")
        # a str was already decoded: drop a declared encoding so the bytes are read as UTF-8
        data = re.sub(rb"^(<\?xml[^>]*?)\sencoding=(['\"])[^'\"]*\2", rb"\1", data)
    if len(data) > MAX_FILE_BYTES:
        raise _fail(source, "", f"larger than {MAX_FILE_BYTES // 2**20} MiB")
    paths: dict[int, str] = {}
    stack: list[tuple[str, dict[str, int]]] = []
    count = 0
    tags = {"mass": 0, "link": 0, "other": 0}  # masses, springs + muscles, <node>/<link>
    root: Element | None = None
    try:
        for event, element in iterparse(
            io.BytesIO(data), events=("start", "end"), parser=_Parser()
        ):
            if event == "end":
                stack.pop()
                continue
            count += 1
            if count > MAX_ELEMENTS:
                raise _fail(source, "", f"more than {MAX_ELEMENTS} elements")
            _count_tag(source, element.tag, tags)
            if len(stack) >= MAX_DEPTH:
                raise _fail(source, stack[-1][0], f"elements nested deeper than {MAX_DEPTH}")
            if stack:
                parent, seen = stack[-1]
                seen[element.tag] = seen.get(element.tag, 0) + 1
                path = f"{parent}/{element.tag}[{seen[element.tag]}]"
            else:
                root = element
                path = f"/{element.tag}"
            paths[id(element)] = path
            stack.append((path, {}))
    except SodaError:
        raise
    except ParseError as e:
        line, column = getattr(e, "position", (0, 0))
        message = str(e).split(":")[0]
        raise _fail(
            source, "", f"not well-formed XML: {message} (line {line}, column {column})"
        ) from None
    except DefusedXmlException as e:
        kind = type(e).__name__
        what = {
            "EntitiesForbidden": "entity declarations are refused (entity expansion)",
            "ExternalReferenceForbidden": "external entities / external DTDs are refused",
            "DTDForbidden": "a DTD with declarations or an external id is refused (only "
            "<!DOCTYPE sodaconstructor> is read: no entity expansion, no external entities)",
        }.get(kind, f"refused ({kind})")
        raise _fail(source, "", what) from None
    except (ValueError, LookupError) as e:  # unknown encodings and the like
        raise _fail(source, "", f"not readable XML: {e}") from None
    assert root is not None  # a well-formed document has a root
    if tags["other"] and not tags["mass"]:
        raise _fail(
            source,
            "",
            "<node>/<link> elements: another spring-mass XML dialect, which morpho does not "
            "read; morpho reads sodaconstructor models: <model> holding <nodes> of <mass id x "
            "y> and <links> of <spring a b restlength> / <muscle ...> (docs/sodaconstructor.md)",
        )
    return root, paths


def _count_tag(source: str, tag: object, tags: dict[str, int]) -> None:
    """Count `tag` in `tags`; refuse a file with more masses or links than a morphology."""
    if tag == "mass":
        tags["mass"] += 1
        if tags["mass"] > MAX_MASSES:
            raise _fail(source, "", f"more than {MAX_MASSES} <mass> elements (morpho's limit)")
    elif tag in ("spring", "muscle"):
        tags["link"] += 1
        if tags["link"] > MAX_CONNECTIONS:
            raise _fail(
                source,
                "",
                f"more than {MAX_CONNECTIONS} <spring> and <muscle> elements together (morpho's "
                "limit)",
            )
    elif tag in _OTHER_DIALECT:
        tags["other"] += 1


def _clean(tag: str) -> str:
    return tag if isinstance(tag, str) else "?"


class _Reader:
    """Attribute access with XPath-like error locations; collects warnings."""

    def __init__(self, source: str, paths: dict[int, str]):
        self.source, self.paths = source, paths
        self.warnings: list[SodaWarning] = []
        self.suppressed = 0

    def where(self, element: Element, attribute: str | None = None) -> str:
        path = self.paths.get(id(element), _clean(element.tag))
        return f"{path}/@{attribute}" if attribute else path

    def warn(self, location: str, message: str) -> None:
        if len(self.warnings) < MAX_WARNINGS:
            self.warnings.append(SodaWarning(location, message))
        else:
            self.suppressed += 1

    def all_warnings(self) -> tuple[SodaWarning, ...]:
        more = [SodaWarning("", f"and {self.suppressed} more warnings")] if self.suppressed else []
        return (*self.warnings, *more)

    def fail(self, location: str, message: str) -> SodaError:
        return _fail(self.source, location, message)

    def text(self, element: Element, name: str, default: str | None = None) -> str:
        value = element.get(name)
        if value is None:
            if default is None:
                raise self.fail(self.where(element), f"missing attribute {name!r}")
            return default
        return value.strip()

    def number(
        self,
        element: Element,
        name: str,
        default: float | None = None,
        low: float | None = None,
        high: float | None = None,
        below: float | None = None,
    ) -> float:
        location = self.where(element, name)
        raw = element.get(name)
        if raw is None:
            if default is None:
                raise self.fail(self.where(element), f"missing attribute {name!r}")
            return default
        raw = raw.strip()
        if len(raw) > MAX_NUMBER_CHARS:
            raise self.fail(location, f"number longer than {MAX_NUMBER_CHARS} characters")
        if not _NUMBER.fullmatch(raw):
            hint = " (digits must be ASCII 0-9)" if not raw.isascii() else ""
            raise self.fail(location, f"{raw!r} is not a number{hint}")
        value = float(raw)
        if not math.isfinite(value):
            raise self.fail(location, f"{raw} is not a finite number")
        if low is not None and value < low:
            raise self.fail(location, f"{value:g} is below {low:g}")
        if high is not None and value > high:
            raise self.fail(location, f"{value:g} is above {high:g}")
        if below is not None and value >= below:
            raise self.fail(location, f"{value:g} must be below {below:g}")
        return value

    def choice(self, element: Element, name: str, allowed, default: str) -> str:
        value = self.text(element, name, default).lower()
        if value not in allowed:
            raise self.fail(
                self.where(element, name), f"{value!r} is not one of {', '.join(allowed)}"
            )
        return value

    def unknown_attributes(self, element: Element, known: tuple[str, ...]) -> None:
        unknown = []
        for name in element.attrib:
            if name in known:
                continue
            if name in ("k", "springyness", "stiffness") and element.tag in ("spring", "muscle"):
                self.warn(
                    self.where(element, name),
                    "per-spring stiffness is not representable: morpho has one k shared by "
                    "every spring and muscle, taken from /model/environment/@springyness",
                )
            else:
                unknown.append(name)
        if len(unknown) == 1:
            self.warn(self.where(element, unknown[0]), "unknown attribute, ignored")
        elif unknown:
            names = ", ".join(unknown[:5]) + (", ..." if len(unknown) > 5 else "")
            self.warn(self.where(element), f"{len(unknown)} unknown attributes ({names}), ignored")


# Element content of the format (docs/sodaconstructor.md, "Element set").
_TOP = ("container", "environment", "collisions", "wave", "settings", "nodes", "links")
_ATTRIBUTES = {
    "container": ("width", "height"),
    "environment": ("gravity", "friction", "springyness"),
    "collisions": ("surface_friction", "surface_reflection"),
    "wave": ("amplitude", "phase", "speed"),
    "settings": ("gravitydirection", "wavedirection", "autoreverse"),
    "mass": ("id", "x", "y", "vx", "vy", "fixed"),
    "spring": ("a", "b", "restlength"),
    "muscle": ("a", "b", "restlength", "amplitude", "phase"),
}


@dataclass
class _Link:
    element: Element
    a: int  # index into the masses
    b: int
    rest: float  # [px]
    amplitude: float | None  # None: a spring
    phi: float = 0.0  # morpho's phase [rad] (muscles)


def parse_xml(
    data: bytes | str,
    source: str = "<string>",
    units: Units | None = None,
    name: str = "robot",
    rest_lengths: RestLengths = "relax",
) -> ImportResult:
    """A sodaconstructor XML model as a validated morphology, and what did not carry over.

    rest_lengths: "relax" moves the masses (least squares) until every start distance equals
    its link's restlength, as sodaconstructor's springs are at rest at `restlength`;
    "positions" keeps the file's positions (morpho's rest lengths are the start distances).
    Raises `SodaError` naming the element/attribute on any problem.

    One parser per element, called in the file format's order (so that the first problem of
    a file is always the same one): `_elements` (the structure), `_container`,
    `_environment`, `_collisions`, `_wave`, `_settings`, `_masses` (`_mass` each), `_link`
    each; then `_rest_shape` and `_spec` (SI).
    """
    units = units or Units()
    if rest_lengths not in ("relax", "positions"):
        raise ValueError(f"rest_lengths: {rest_lengths!r} is not relax or positions")
    root, paths = _parse_tree(data, source)
    r = _Reader(source, paths)
    found = _elements(root, r)
    width, height = _container(found.sections.get("container"), r)
    gravity, friction, springyness = _environment(found.sections["environment"], r)
    surface_friction, restitution = _collisions(found.sections.get("collisions"), r)
    wave = _wave(found.sections["wave"], r)
    gravity_sign, direction = _settings(found.sections.get("settings"), gravity, r)
    masses = _masses(found.masses, height, units, r)
    links = [_link(element, masses.index, wave.phase, direction, r) for element in found.links]
    xy = _rest_shape(masses.xy, masses.fixed, links, height, rest_lengths, r)
    world = _World(
        width=width,
        height=height,
        gravity=gravity_sign * gravity,
        friction=friction,
        springyness=springyness,
        surface_friction=surface_friction,
        restitution=restitution,
        wave_amplitude=wave.amplitude,
        period=_period(wave.speed, units.frame_rate, r.where(wave.element, "speed"), r),
    )
    spec = _spec(name, source, units, world, masses.ids, xy, masses.fixed, links)
    return ImportResult(_validated(spec, source, r, found.masses, links), r.all_warnings())


@dataclass(frozen=True)
class _Elements:
    """A model's elements by role: `sections` the top-level elements by tag (each of `_TOP`
    at most once, <environment> and <wave> always), `masses` the <mass> and `links` the
    <spring>/<muscle> elements in file order (inside <nodes>/<links> or directly in <model>,
    the unwrapped variant; at least one mass)."""

    sections: dict[str, Element]
    masses: list[Element]
    links: list[Element]


def _elements(root: Element, r: _Reader) -> _Elements:
    """The elements of the model `root` by role; warnings for unknown elements and
    attributes, child elements and text content that are ignored; SodaError for a root other
    than <model>, a section given twice, a missing <environment> or <wave>, or no mass."""
    if root.tag != "model":
        raise r.fail(f"/{_clean(root.tag)}", "the root element must be <model>")
    r.unknown_attributes(root, ())
    sections: dict[str, Element] = {}
    masses: list[Element] = []
    links: list[Element] = []
    for child in root:
        tag = _clean(child.tag)
        if tag in ("mass", "spring", "muscle"):  # unwrapped variant: no <nodes>/<links>
            (masses if tag == "mass" else links).append(child)
        elif tag in _TOP:
            if tag in sections:
                raise r.fail(r.where(child), f"<{tag}> appears more than once")
            sections[tag] = child
            if tag in ("nodes", "links"):
                r.unknown_attributes(child, ())
                wanted = ("mass",) if tag == "nodes" else ("spring", "muscle")
                for item in child:
                    if item.tag in wanted:
                        (masses if tag == "nodes" else links).append(item)
                    else:
                        r.warn(r.where(item), f"unknown element in <{tag}>, ignored")
            else:
                r.unknown_attributes(child, _ATTRIBUTES[tag])
        else:
            r.warn(r.where(child), "unknown element, ignored")
        if len(child) and tag in _ATTRIBUTES:
            r.warn(r.where(child), "child elements ignored")
    for element in (root, *sections.values(), *masses, *links):
        if element.text and element.text.strip():
            r.warn(r.where(element), "text content ignored")
    for required in ("environment", "wave"):
        if required not in sections:
            raise r.fail("/model", f"missing element <{required}>")
    if not masses:
        raise r.fail("/model", "no <mass> elements")
    return _Elements(sections, masses, links)


def _container(element: Element | None, r: _Reader) -> tuple[float, float]:
    """<container width height>: the model area's width and height [px], both positive (the
    classic area `DEFAULT_CONTAINER` without one, with a warning). y grows downwards in the
    file and the floor is the container's bottom; its walls and ceiling are not represented
    (a warning says so)."""
    if element is not None:
        width = r.number(element, "width", low=0.0)
        height = r.number(element, "height", low=0.0)
        if width <= 0 or height <= 0:
            raise r.fail(r.where(element), "width and height must be positive")
    else:
        width, height = DEFAULT_CONTAINER
        r.warn("/model", f"no <container>: the classic model area {width:g} x {height:g} px")
    r.warn(
        "/model/container",
        "side walls and ceiling are not represented (morpho has a floor only): morpho's field "
        f"reaches {FIELD_MARGIN:g} container width beyond each wall and {FIELD_HEIGHT:g} "
        "container heights up; leaving it ends a trial as a blow-up",
    )
    return width, height


def _environment(element: Element, r: _Reader) -> tuple[float, float, float]:
    """<environment gravity friction springyness>: gravity [px/frame^2] (>= 0), friction
    (the fraction of its speed a mass loses per frame, in [0, 1)) and springyness (k / m
    [1/frame^2], >= 0)."""
    gravity = r.number(element, "gravity", low=0.0)
    friction = r.number(element, "friction", low=0.0, below=1.0)
    springyness = r.number(element, "springyness", low=0.0)
    return gravity, friction, springyness


def _collisions(element: Element | None, r: _Reader) -> tuple[float, float]:
    """<collisions surface_friction surface_reflection>: the floor's Coulomb friction
    coefficient (in [0, 1]) and restitution (-surface_reflection, clipped to [0, 1] with a
    warning); OpenConstructor's `DEFAULT_COLLISIONS` without one, with a warning."""
    if element is not None:
        surface_friction = r.number(element, "surface_friction", low=0.0, high=1.0)
        reflection = r.number(element, "surface_reflection")
    else:
        surface_friction = DEFAULT_COLLISIONS["surface_friction"]
        reflection = DEFAULT_COLLISIONS["surface_reflection"]
        r.warn("/model", "no <collisions>: surface_friction 0.7, surface_reflection -0.75")
    where = "/model/collisions"
    r.warn(
        f"{where}/@surface_friction",
        f"read as the Coulomb friction coefficient mu = {surface_friction:g} (sodaconstructor "
        "removes a fraction of the sliding speed per contact step, which has no exact "
        "Coulomb equivalent)",
    )
    restitution = -reflection
    if not 0.0 <= restitution <= 1.0:
        clipped = min(max(restitution, 0.0), 1.0)
        r.warn(
            f"{where}/@surface_reflection",
            f"{reflection:g} gives a restitution outside [0, 1]; clipped to {clipped:g}",
        )
        restitution = clipped
    return surface_friction, restitution


@dataclass(frozen=True)
class _Wave:
    """<wave>: the oscillator's amplitude (a fraction of the rest length, in [0, 1]), its phase
    [cycles] and speed [cycles per frame, >= 0; 0: off]; `element` for error locations."""

    element: Element
    amplitude: float
    phase: float
    speed: float


def _wave(element: Element, r: _Reader) -> _Wave:
    """<wave amplitude phase speed>."""
    amplitude = r.number(element, "amplitude", low=0.0, high=1.0)
    phase = r.number(element, "phase")
    speed = r.number(element, "speed", low=0.0)
    return _Wave(element, amplitude, phase, speed)


def _settings(element: Element | None, gravity: float, r: _Reader) -> tuple[float, int]:
    """<settings gravitydirection wavedirection autoreverse>: the sign of gravity along y up
    (-1 down, +1 up, 0 off) and the wave's direction (+1 forward, -1 backward); what morpho
    cannot represent (autoreverse on, gravity up, a `gravity` [px/frame^2] that is off) is a
    warning. `DEFAULT_SETTINGS` without one, with a warning."""
    settings = dict(DEFAULT_SETTINGS)
    if element is not None:
        settings["gravitydirection"] = r.choice(
            element, "gravitydirection", GRAVITY_DIRECTIONS, "down"
        )
        settings["wavedirection"] = r.choice(
            element, "wavedirection", tuple(WAVE_DIRECTIONS), "forward"
        )
        settings["autoreverse"] = r.choice(element, "autoreverse", SWITCH, "off")
    else:
        r.warn("/model", "no <settings>: gravity down, wave forward, autoreverse off")
    where = "/model/settings"
    if settings["autoreverse"] == "on":
        r.warn(
            f"{where}/@autoreverse",
            "not represented: the wave reverses when a mass touches a side wall, and morpho "
            "has no walls (its wave never reverses)",
        )
    sign = {"down": -1.0, "up": 1.0, "off": 0.0}[settings["gravitydirection"]]
    if settings["gravitydirection"] == "up":
        r.warn(f"{where}/@gravitydirection", "up: morpho has no ceiling to fall onto")
    if settings["gravitydirection"] == "off" and gravity:
        r.warn(f"{where}/@gravitydirection", f"off: the gravity value {gravity:g} is not kept")
    return sign, WAVE_DIRECTIONS[settings["wavedirection"]]


@dataclass(frozen=True)
class _Mass:
    """One <mass>: its id, position [px] (y down), speed |v| [px/frame] and whether fixed."""

    id: str
    x: float
    y: float
    speed: float
    fixed: bool


def _mass(element: Element, index: dict[str, int], height: float, r: _Reader) -> _Mass:
    """<mass id x y vx vy fixed>: a non-empty id not in `index` (the ids so far), a position
    not below the floor (y <= `height` [px])."""
    r.unknown_attributes(element, _ATTRIBUTES["mass"])
    mid = r.text(element, "id")
    if not mid:
        raise r.fail(r.where(element, "id"), "empty id")
    if mid in index:
        raise r.fail(r.where(element, "id"), f"duplicate id {mid!r}")
    x, y = r.number(element, "x"), r.number(element, "y")
    if y > height:
        raise r.fail(
            r.where(element, "y"), f"{y:g} is below the floor (container height {height:g})"
        )
    vx, vy = r.number(element, "vx", default=0.0), r.number(element, "vy", default=0.0)
    fixed = r.choice(element, "fixed", ("true", "false"), "false") == "true"
    return _Mass(mid, x, y, math.hypot(vx, vy), fixed)


@dataclass(frozen=True)
class _Masses:
    """The model's masses: `ids` in file order, `index` id -> row, `xy` (n, 2) positions [px]
    (y down), `fixed` (n,) bool."""

    ids: list[str]
    index: dict[str, int]
    xy: np.ndarray
    fixed: np.ndarray


def _masses(elements: list[Element], height: float, units: Units, r: _Reader) -> _Masses:
    """Every <mass> (`_mass`), with one warning for initial velocities (morpho starts at rest)
    and one for fixed masses."""
    index: dict[str, int] = {}
    xy = np.zeros((len(elements), 2))
    fixed = np.zeros(len(elements), dtype=bool)
    moving: list[tuple[Element, float]] = []
    for i, element in enumerate(elements):
        mass = _mass(element, index, height, r)
        index[mass.id] = i
        xy[i] = mass.x, mass.y
        fixed[i] = mass.fixed
        if mass.speed:
            moving.append((element, mass.speed))
    if moving:
        speed_max = max(v for _, v in moving) * units.metre * units.frame_rate
        others = _more(len(moving) - 1, "mass", "masses")
        r.warn(
            f"{r.where(moving[0][0], 'vx')}{others}",
            f"initial velocities are not represented: morpho starts every mass at rest "
            f"(largest |v| {speed_max:.3g} m/s)",
        )
    if fixed.any():
        r.warn(
            r.where(elements[int(np.flatnonzero(fixed)[0])], "fixed"),
            "fixed masses are not in any documented sodaconstructor file; read as anchors",
        )
    return _Masses(list(index), index, xy, fixed)


def _link(
    element: Element, index: dict[str, int], wave_phase: float, direction: int, r: _Reader
) -> _Link:
    """<spring a b restlength> or <muscle a b restlength amplitude phase>: its ends (ids in
    `index`), rest length [px] and, for a muscle, its amplitude (in [-1, 1]) and morpho's phase
    phi [rad] with the wave's phase [cycles], the amplitude's sign and the wave's `direction`
    (+1 forward, -1 backward) folded in."""
    r.unknown_attributes(element, _ATTRIBUTES[element.tag])
    ends = []
    for end in ("a", "b"):
        ref = r.text(element, end)
        if ref not in index:
            raise r.fail(r.where(element, end), f"no mass with id {ref!r}")
        ends.append(index[ref])
    rest = r.number(element, "restlength", low=0.0)
    amplitude, phi = None, 0.0
    if element.tag == "muscle":
        amplitude = r.number(element, "amplitude", low=-1.0, high=1.0)
        phase = r.number(element, "phase")
        angle = 2 * math.pi * (wave_phase + phase) + (math.pi if amplitude >= 0 else 0.0)
        phi = (-angle if direction > 0 else angle - math.pi) % (2 * math.pi)
    return _Link(element, ends[0], ends[1], rest, amplitude, phi)


@dataclass(frozen=True)
class _World:
    """The model's world in file units: container `width`, `height` [px]; `gravity` along y up
    [px/frame^2] (signed); `friction` (per frame) and `springyness` [1/frame^2] of
    <environment>; the floor's `surface_friction` and `restitution`; the oscillator's
    `wave_amplitude` and `period` [s] (0: off)."""

    width: float
    height: float
    gravity: float
    friction: float
    springyness: float
    surface_friction: float
    restitution: float
    wave_amplitude: float
    period: float


def _spec(
    name: str,
    source: str,
    units: Units,
    world: _World,
    ids: list[str],
    xy: np.ndarray,
    fixed: np.ndarray,
    links: list[_Link],
) -> dict[str, Any]:
    """The morphology file's data (SI: x right, y up, the floor at y = 0 touched by a mass's
    contact circle) of masses at `xy` [px] (n, 2) with `ids` and `links`. The field is the
    container widened by FIELD_MARGIN container widths beyond each wall and raised to
    FIELD_HEIGHT container heights; the goal is the field's part from halfway between the
    start and the container's right wall."""
    metre, rad = units.metre, units.radius
    positions = np.column_stack([xy[:, 0] * metre, (world.height - xy[:, 1]) * metre + rad])
    mass_ids = _mass_ids(ids)
    h2 = units.frame_rate**2
    wall = world.width * metre
    x_lo = min(-FIELD_MARGIN * wall, float(positions[:, 0].min()))
    x_hi = max((1 + FIELD_MARGIN) * wall, float(positions[:, 0].max()))
    y_hi = max(FIELD_HEIGHT * world.height * metre + rad, float(positions[:, 1].max()))
    com_x = float(positions[:, 0].mean())
    goal_x = com_x + ((wall if com_x < wall else x_hi) - com_x) / 2
    floor = {"enabled": True, "friction": world.surface_friction, "restitution": world.restitution}
    return {
        "name": name,
        "description": f"Imported from sodaconstructor XML {_printable(Path(source).name)} "
        f"({units.scale:g} px/m, {units.frame_rate:g} frames/s, {units.mass:g} kg masses).",
        "masses": [
            {
                "id": mass_ids[i],
                "position": [float(positions[i, 0]), float(positions[i, 1])],
                "mass": units.mass,
                "radius": rad,
                "fixed": bool(fixed[i]),
            }
            for i in range(len(ids))
        ],
        "springs": [{"a": mass_ids[x.a], "b": mass_ids[x.b]} for x in links if x.amplitude is None],
        "muscles": [
            {"a": mass_ids[x.a], "b": mass_ids[x.b], "phase": x.phi, "amplitude": abs(x.amplitude)}
            for x in links
            if x.amplitude is not None
        ],
        "oscillator": {"amplitude": world.wave_amplitude, "period": world.period},
        "spring_constant": world.springyness * units.mass * h2,
        "damping_ratio": 0.0,
        "environment": {
            "gravity": [0.0, world.gravity * metre * h2],
            "drag": -units.mass * math.log1p(-world.friction) * units.frame_rate,
            "floor": floor,
            "field": {"x_min": x_lo, "x_max": x_hi, "y_min": -1.0, "y_max": y_hi},
            "goal": {"x_min": goal_x, "x_max": x_hi, "y_min": -1.0, "y_max": y_hi},
        },
    }


def _period(speed: float, frame_rate: float, location: str, r: _Reader) -> float:
    """The oscillator period [s] of a wave of `speed` cycles per frame (0: off)."""
    if speed == 0:
        return 0.0
    period = 1.0 / (speed * frame_rate) if speed * frame_rate > 0 else math.inf
    if not math.isfinite(period):
        raise r.fail(location, f"{speed:g} gives a period too long to represent")
    return period


def _more(n: int, one: str, many: str) -> str:
    return f" (and {n} more {one if n == 1 else many})" if n else ""


def _mass_ids(ids: list[str]) -> list[int]:
    """Integer ids: the file's own when every id is `m<n>` or `<n>` (distinct), else 1..N."""
    numbers = [_INT_ID.fullmatch(i) for i in ids]
    if all(numbers):
        values = [int(m.group(1)) for m in numbers if m]
        if len(set(values)) == len(values):
            return values
    return list(range(1, len(ids) + 1))


def _rest_shape(
    xy: np.ndarray,
    fixed: np.ndarray,
    links: list[_Link],
    height: float,
    mode: RestLengths,
    r: _Reader,
) -> np.ndarray:
    """Positions [px] whose distances equal the links' restlengths (mode "relax"), or the
    file's positions with a warning naming the links whose restlength differs."""
    if not links:
        return xy
    a = np.array([x.a for x in links])
    b = np.array([x.b for x in links])
    rest = np.array([x.rest for x in links])
    zero = rest <= ZERO_LENGTH
    for x in np.flatnonzero(zero & (a != b)):
        r.warn(
            r.where(links[x].element, "restlength"),
            "a zero rest length cannot be represented (morpho's rest length is the start "
            "distance): the link keeps its start distance",
        )
    dist = np.linalg.norm(xy[b] - xy[a], axis=1)
    use = ~zero & (a != b) & (dist > 0)
    rel = np.zeros(len(links))
    rel[use] = np.abs(dist[use] - rest[use]) / rest[use]
    differ = np.flatnonzero(use & (rel > REST_LENGTH_TOLERANCE))
    if not len(differ):
        return xy
    first = r.where(links[differ[0]].element, "restlength")
    others = _more(len(differ) - 1, "link", "links")
    worst = 100 * rel[differ].max()
    if mode == "positions":
        r.warn(
            first + others,
            f"rest lengths differ from the start distances by up to {worst:.3g} %; kept the "
            "positions, so morpho's rest lengths are the start distances",
        )
        return xy
    new = _relax(xy, fixed, a[use], b[use], rest[use])
    residual = np.abs(np.linalg.norm(new[b[use]] - new[a[use]], axis=1) - rest[use]) / rest[use]
    if not fixed.any():  # the relaxed body may reach below the floor: lift it
        new[:, 1] -= max(0.0, float(new[:, 1].max() - height))
    moved = float(np.linalg.norm(new - xy, axis=1).max())
    message = (
        f"rest lengths differ from the start distances by up to {worst:.3g} %: masses moved "
        f"by up to {moved:.3g} px so that every start distance is its rest length"
    )
    if residual.max() > 1e-6:
        message += (
            f"; the rest lengths admit no such shape (still up to {100 * residual.max():.3g} % "
            "off after least squares)"
        )
    r.warn(first + others, message + " (--rest-lengths positions keeps the positions)")
    return new


def _relax(xy, fixed, a, b, rest) -> np.ndarray:
    """Least-squares shape for the rest lengths: Jacobi sweeps of position-based constraint
    projection, under-relaxed by the largest vertex degree. Every correction of a link between
    free masses is equal and opposite and along the link, so the centroid and (to first order)
    the orientation of the body are kept."""
    x = xy.astype(float).copy()
    w = (~fixed).astype(float)
    ws = w[a] + w[b]
    ok = ws > 0
    a, b, rest, ws = a[ok], b[ok], rest[ok], ws[ok]
    degree = np.bincount(np.concatenate([a, b]), minlength=len(x))
    omega = 1.0 / max(1, int(degree.max()))
    for _ in range(RELAX_MAX_SWEEPS):
        d = x[b] - x[a]
        length = np.linalg.norm(d, axis=1)
        length[length == 0] = 1e-12
        err = length - rest
        if np.max(np.abs(err) / rest) < RELAX_TOLERANCE:
            break
        corr = (err / length / ws)[:, None] * d
        delta = np.zeros_like(x)
        np.add.at(delta, a, corr * w[a][:, None])
        np.add.at(delta, b, -corr * w[b][:, None])
        x += omega * delta
    return x


def _validated(data: dict, source: str, r: _Reader, masses, links: list[_Link]) -> Morphology:
    """The morphology of `data`; its validation problems renamed from JSON paths to the XML
    elements they came from."""
    try:
        return morph.from_data(data, source)
    except MorphologyError as e:
        springs = [x.element for x in links if x.amplitude is None]
        muscles = [x.element for x in links if x.amplitude is not None]
        lists = {"masses": masses, "springs": springs, "muscles": muscles}
        problems = []
        for p in e.problems:
            match = re.match(r"\$\.(masses|springs|muscles)\[(\d+)\]", p.path)
            path = p.path
            if match:
                path = r.where(lists[match.group(1)][int(match.group(2))])
            problems.append(Problem(path=path, message=p.message))
        raise SodaError(source, problems) from None


# --------------------------------------------------------------------------------------------
def _uniform(values: list[float]) -> bool:
    return max(values) - min(values) <= 1e-12 * max(1.0, abs(max(values)))


def _scale_for_export(robot: Morphology) -> tuple[float, float]:
    """The mass [kg] and radius [m] the conversion uses: the robot's if uniform, else means."""
    n = len(robot.masses)
    # a sum of value / n cannot overflow, as a mean of fields near DBL_MAX summed first would
    return sum(m.mass / n for m in robot.masses), sum(m.radius / n for m in robot.masses)


def _floor_line(robot: Morphology, radius: float) -> float:
    """Height [m] of sodaconstructor's floor for a mass centre: the contact radius above
    morpho's floor, or lower if the floor is off and masses hang below it."""
    lowest = min(m.position[1] for m in robot.masses)
    return min(radius, lowest) if not robot.environment.floor.enabled else radius


def export_warnings(robot: Morphology, units: Units | None = None) -> list[SodaWarning]:
    """What `to_xml` cannot carry from `robot` (each a JSON path and a message)."""
    units = units or Units()
    out: list[SodaWarning] = []
    mass, radius = _scale_for_export(robot)
    masses = [m.mass for m in robot.masses]
    radii = [m.radius for m in robot.masses]
    if not _uniform(masses):
        out.append(
            SodaWarning(
                "$.masses[*].mass",
                f"sodaconstructor's masses are all equal: masses {min(masses):g}-"
                f"{max(masses):g} kg are not kept (k and drag converted with the mean "
                f"{mass:.4g} kg)",
            )
        )
    if not _uniform(radii):
        out.append(
            SodaWarning(
                "$.masses[*].radius",
                f"sodaconstructor's masses are points: radii {min(radii):g}-{max(radii):g} m "
                f"are not kept (heights measured from the mean {radius:.4g} m)",
            )
        )
    fixed = [i for i, m in enumerate(robot.masses) if m.fixed]
    if fixed:
        out.append(
            SodaWarning(
                f"$.masses[{fixed[0]}].fixed",
                'fixed masses are written as fixed="true", which no documented '
                "sodaconstructor file has (a sodaconstructor loader may ignore it)",
            )
        )
    if robot.damping_ratio > 0:
        out.append(
            SodaWarning(
                "$.damping_ratio",
                f"{robot.damping_ratio:g}: sodaconstructor's springs have no damping; dropped",
            )
        )
    env = robot.environment
    gx, gy = env.gravity
    if gx:
        out.append(
            SodaWarning(
                "$.environment.gravity",
                f"sodaconstructor's gravity is vertical: the horizontal {gx:g} m/s^2 is dropped",
            )
        )
    if gy > 0:
        out.append(
            SodaWarning(
                "$.environment.gravity",
                "upward gravity: written as "
                'gravitydirection="up" (sodaconstructor has a ceiling, morpho '
                "has not)",
            )
        )
    if not env.floor.enabled:
        out.append(
            SodaWarning(
                "$.environment.floor.enabled",
                "false: sodaconstructor always has a floor (the container's bottom)",
            )
        )
    if env.floor.friction > 1:
        out.append(
            SodaWarning(
                "$.environment.floor.friction",
                f"{env.floor.friction:g}: surface_friction is at most 1; written as 1",
            )
        )
    values = _export_values(robot, units, mass)
    for name, value in (("gravity", values["g"]), ("springyness", values["k"])):
        if value > SLIDER_MAX[name]:
            out.append(
                SodaWarning(
                    f"/model/environment/@{name}",
                    f"{value:.4g} is above sodaconstructor's slider maximum {SLIDER_MAX[name]:g}",
                )
            )
    out.append(
        SodaWarning(
            "$.name, $.description, $.environment (goal, trial_time, fitness, field y_min), "
            "$.genes",
            "not carried: sodaconstructor models have no name, task or gene ranges (import "
            "places the goal halfway between the start and the container's right wall)",
        )
    )
    return out


def _export_values(robot: Morphology, units: Units, mass: float) -> dict[str, float]:
    """gravity, springyness and friction of the XML (inf where a division overflows)."""
    h2 = units.frame_rate**2
    gy = robot.environment.gravity[1]
    drag = robot.environment.drag
    return {
        "g": abs(gy) * units.scale / h2,
        "k": _ratio(robot.spring_constant, mass * h2),
        "f": -math.expm1(-_ratio(drag, mass * units.frame_rate)),
    }


def _friction(f: float, source: str) -> str:
    """The XML's friction (below 1: the fraction of speed a frame keeps is 1 - f > 0)."""
    text = _num(f)
    if float(text) >= 1:
        raise _fail(
            source,
            "$.environment.drag",
            "too large to export: sodaconstructor's friction would round to 1 (the whole "
            "speed lost every frame; it must be below 1)",
        )
    return text


def _ratio(a: float, b: float) -> float:
    """a / b for a >= 0, b >= 0, inf where b underflowed to 0 (or the quotient overflows)."""
    if b == 0:
        return math.inf if a else 0.0
    try:
        return a / b
    except OverflowError:
        return math.inf


def _num(value: float) -> str:
    """The shortest decimal that reads back to `value` at `EXPORT_DIGITS` significant digits
    (656.9999999999999 -> "657")."""
    return format(float(value), f".{EXPORT_DIGITS}g") if value else "0"


def to_xml(robot: Morphology, units: Units | None = None, source: str = "<morphology>") -> str:
    """The morphology as a sodaconstructor XML model (see `export_warnings` for what is lost).

    The container is the middle of the field (the inverse of import's widening); x is measured
    from its left wall, y downwards from its top, the floor is its bottom. Muscle phases are
    written for a wave of phase 0 running forward. A number that cannot be written (not
    finite in pixels and frames), or XML that would not import back (checked with the same
    scale and frame rate), is a `SodaError` naming the morphology's field (`source`: the file).
    """
    units = units or Units()
    text = _xml_text(robot, units, source)
    try:
        check = Units(scale=units.scale, frame_rate=units.frame_rate)
        parse_xml(text, source, check, "check", rest_lengths="positions")
    except MorphologyError as e:
        first = e.problems[0] if e.problems else Problem(path="", message="?")
        raise _fail(
            source, "", f"cannot be exported: its XML would not import back ({first})"
        ) from None
    return text


def _xml_text(robot: Morphology, units: Units, source: str) -> str:
    """`to_xml` before its import check."""
    mass, radius = _scale_for_export(robot)
    values = _export_values(robot, units, mass)

    def num(value: float, field: str) -> str:
        if not math.isfinite(value):
            raise _fail(
                source, field, "too large to export: not a finite number in pixels and frames"
            )
        return _num(value)

    env = robot.environment
    px = units.scale
    floor = _floor_line(robot, radius)
    # the container is the part of the field import's FIELD_MARGIN / FIELD_HEIGHT widen
    field_width = (env.field.x_max - env.field.x_min) * px
    width = field_width / (1 + 2 * FIELD_MARGIN)
    x0 = env.field.x_min + FIELD_MARGIN * width / px
    top = max(
        (env.field.y_max - floor) / FIELD_HEIGHT, max(m.position[1] for m in robot.masses) - floor
    )
    height = top * px
    gy = env.gravity[1]
    direction = "down" if gy < 0 else ("up" if gy > 0 else "off")
    T = robot.oscillator.period
    speed = _ratio(1.0, T * units.frame_rate) if T > 0 else 0.0
    ident = {m.id: f"m{m.id}" for m in robot.masses}
    positions = {m.id: m.position for m in robot.masses}

    def rest(a: int, b: int) -> float:
        (xa, ya), (xb, yb) = positions[a], positions[b]
        return math.hypot(xb - xa, yb - ya) * px

    def attrs(**kw: str) -> str:
        return " ".join(f"{k}={quoteattr(v)}" for k, v in kw.items())

    field = "$.environment.field"
    lines = [
        '<?xml version="1.0" encoding="ISO-8859-1" standalone="no"?>',
        "<!DOCTYPE sodaconstructor>",
        "<model>",
        f"  <container {attrs(width=num(width, field), height=num(height, field))}/>",
        "  <environment "
        + attrs(
            gravity=num(values["g"], "$.environment.gravity"),
            friction=_friction(values["f"], source),
            springyness=num(values["k"], "$.spring_constant"),
        )
        + "/>",
        "  <collisions "
        + attrs(
            surface_friction=_num(min(env.floor.friction, 1.0)),
            surface_reflection=_num(-env.floor.restitution),
        )
        + "/>",
        "  <wave "
        + attrs(
            amplitude=_num(robot.oscillator.amplitude),
            phase="0",
            speed=num(speed, "$.oscillator.period"),
        )
        + "/>",
        "  <settings "
        + attrs(gravitydirection=direction, wavedirection="forward", autoreverse="off")
        + "/>",
        "  <nodes>",
    ]
    for i, m in enumerate(robot.masses):
        x, y = m.position
        extra = {"fixed": "true"} if m.fixed else {}
        where = f"$.masses[{i}].position"
        lines.append(
            "    <mass "
            + attrs(
                id=ident[m.id],
                x=num((x - x0) * px, where),
                y=num(height - (y - floor) * px, where),
                vx="0",
                vy="0",
                **extra,
            )
            + "/>"
        )
    lines += ["  </nodes>", "  <links>"]
    for i, s in enumerate(robot.springs):
        length = num(rest(s.a, s.b), f"$.springs[{i}]")
        lines.append(f"    <spring {attrs(a=ident[s.a], b=ident[s.b], restlength=length)}/>")
    for i, mu in enumerate(robot.muscles):
        phase = (0.5 - mu.phase / (2 * math.pi)) % 1.0
        lines.append(
            "    <muscle "
            + attrs(
                a=ident[mu.a],
                b=ident[mu.b],
                restlength=num(rest(mu.a, mu.b), f"$.muscles[{i}]"),
                amplitude=_num(mu.amplitude),
                phase=_num(phase),
            )
            + "/>"
        )
    lines += ["  </links>", "</model>", ""]
    return "\n".join(lines)


def check_out(out: Path, force: bool) -> None:
    """Refuse --out `out` before anything is read (OptionError, one line): a folder, an
    existing file without `force`, a file in a missing folder."""
    if out.is_dir():
        raise OptionError(f"--out {out}: is a folder")
    if out.exists() and not force:
        raise OptionError(f"--out {out}: exists; add --force to replace it")
    if not out.parent.is_dir():
        raise OptionError(f"--out {out}: no folder {out.parent}")


def write_out(out: Path, text: str) -> None:
    """`text` written to --out `out` at once (atomically); OptionError, one line, if it cannot
    be."""
    try:
        atomic_write(out, text)
    except OSError as e:
        raise OptionError(f"--out {out}: cannot write there ({e.strerror})") from None


def import_file(file: Path, units: Units, rest_lengths: RestLengths) -> ImportResult:
    """The sodaconstructor XML model in `file` (read through the bounded reader) as a morphology
    named after the file (`robot_name` of its stem)."""
    name = robot_name(file.stem)
    return parse_xml(read_bytes(file), str(file), units, name=name, rest_lengths=rest_lengths)
