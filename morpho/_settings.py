"""Settings records declared once: `@settings` makes a class a frozen, strict pydantic dataclass
whose one declaration gives its validation (at construction: `SettingsError` naming the class
and the field), its JSON (`to_json` / `from_json`) and its JSON Schema (`schema`). `@record`
does the same for a record morpho writes and reads back (a champion's checks, an explore
iteration): a checkpoint's model validates it from its JSON with that declaration. A leaf: it
imports only pydantic, numpy and `morpho.errors`.

A field's type and bounds are declared on it (`Whole`, `Positive`, `Field(ge=...)`); a check
across fields (elite < population) is a `__post_init__` raising `SettingsError`. No coercion:
a string where a number belongs, a float where a whole number belongs, a bool for either, are
refused; numpy scalars are taken as the Python numbers they hold.

A settings record read back (from a checkpoint or a run.json) may come from an older morpho that
had fewer fields: a missing field takes its default. A field this version does not know means
the record comes from a newer morpho (or was edited) and is refused. `default_of`,
`description_of` and `bounds_of` read a field's declared default, docstring and bounds (the
command line's options are declared from them).
"""

from __future__ import annotations

import dataclasses
import functools
import json
from collections.abc import Iterator, Mapping
from typing import (
    Annotated,
    Any,
    ClassVar,
    Self,
    TypeVar,
    cast,
    dataclass_transform,
    get_args,
    get_origin,
)

import numpy as np
from pydantic import BeforeValidator, ConfigDict, Field, TypeAdapter, ValidationError
from pydantic.dataclasses import dataclass as pydantic_dataclass

from .errors import SettingsError

__all__ = [
    "BOUND_SIGNS",
    "NUMPY",
    "Fitness",
    "Fraction",
    "NonNegative",
    "Number",
    "Positive",
    "Record",
    "Settings",
    "Whole",
    "bounds_of",
    "default_of",
    "description_of",
    "is_number",
    "record",
    "settings",
    "settings_error",
]

T = TypeVar("T")

#: The one configuration of every settings record: no coercion, no unknown field.
#: Strict, closed records; a field's docstring (the string after it) is its schema description.
CONFIG = ConfigDict(strict=True, extra="forbid", use_attribute_docstrings=True)


def _plain(value: Any) -> Any:
    """A numpy scalar as the Python number it holds (a numpy bool stays refused)."""
    if isinstance(value, np.integer | np.floating):
        return value.item()
    return value


#: Metadata taking a numpy scalar as the Python number it holds; it goes last in an
#: `Annotated` field (after its `Field` bounds, which the JSON Schema then shows as such):
#: `Annotated[int, Field(ge=1), NUMPY]`.
NUMPY = BeforeValidator(_plain)
#: A whole number (Python or numpy integer), not a bool.
Whole = Annotated[int, NUMPY]
#: A real number (Python or numpy; an int is a number too), not a bool.
Number = Annotated[float, NUMPY]
#: A positive finite number.
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False), NUMPY]
#: A finite number >= 0.
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False), NUMPY]
#: A number in [0, 1].
Fraction = Annotated[float, Field(ge=0, le=1), NUMPY]
#: A fitness (or a fitness term): a finite number in [0, 1].
Fitness = Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False), NUMPY]


class Settings:
    """What every `@settings` record has: `to_json`, `from_json`, `schema`; `json_name` names
    the record in messages about a JSON object that is not one (a list where it belongs)."""

    json_name: ClassVar[str] = ""
    __dataclass_fields__: ClassVar[dict[str, Any]]  # made by `settings` (for dataclasses.replace)

    def to_json(self) -> dict[str, Any]:
        """The record as a JSON object (field order; tuples as lists)."""
        out: dict[str, Any] = _adapter(type(self)).dump_python(self, mode="json")
        return out

    @classmethod
    def from_json(cls, data: Any) -> Self:
        """The record of JSON object `data` (missing fields take their defaults);
        SettingsError naming the class and the field otherwise."""
        if not isinstance(data, dict):
            where = cls.json_name or cls.__name__
            raise SettingsError(f"{where}: expected an object, got {type(data).__name__}")
        try:
            out: Self = _adapter(cls).validate_json(json.dumps(data))
        except ValidationError as e:
            raise settings_error(cls, e) from None
        return out

    @classmethod
    def schema(cls) -> dict[str, Any]:
        """The record's JSON Schema."""
        out: dict[str, Any] = _adapter(cls).json_schema()
        return out


def default_of(cls: type, name: str) -> Any:
    """The default of field `name` of dataclass `cls` (a settings record's; for help texts)."""
    for f in dataclasses.fields(cls):
        if f.name == name:
            if f.default is not dataclasses.MISSING:
                return f.default
            if f.default_factory is not dataclasses.MISSING:
                return f.default_factory()
    raise KeyError(name)


def description_of(cls: type, name: str) -> str:
    """The description of field `name` of settings record `cls`: its docstring."""
    return str(cls.__pydantic_fields__[name].description)  # type: ignore[attr-defined]


def bounds_of(cls: type, name: str) -> dict[str, Any]:
    """The bounds declared on field `name` of settings record `cls`, by pydantic's names:
    `{"ge": 2, "le": 1000000}` for `Annotated[int, Field(ge=2, le=1_000_000)]`."""
    return _bounds(cls.__pydantic_fields__[name])  # type: ignore[attr-defined]


_ADAPTERS: dict[type, TypeAdapter[Any]] = {}


def _adapter(cls: type) -> TypeAdapter[Any]:
    """The pydantic adapter of a settings record (made once per class)."""
    if cls not in _ADAPTERS:
        _ADAPTERS[cls] = TypeAdapter(cls)
    return _ADAPTERS[cls]


@dataclass_transform(frozen_default=True, field_specifiers=(dataclasses.field, Field))
def settings(cls: type[T]) -> type[T]:
    """Make `cls` (a `Settings` subclass with annotated fields) a frozen strict pydantic
    dataclass whose construction raises `SettingsError` (`Cls.field: message`, the innermost
    settings record named) instead of pydantic's ValidationError."""
    made = pydantic_dataclass(frozen=True, config=CONFIG)(cls)
    validated_init = made.__init__

    @functools.wraps(validated_init)
    def __init__(self: Any, *args: Any, **kwargs: Any) -> None:
        try:
            validated_init(self, *args, **kwargs)
        except ValidationError as e:
            raise settings_error(made, e) from None

    made.__init__ = __init__  # type: ignore[method-assign]
    return cast(type[T], made)


class Record(Mapping[str, Any]):
    """What every `@record` has: `to_json` (its fields but those that are None, in declaration
    order, nested records as objects) and, for code written when these records were JSON
    objects, read-only `record["field"]` access to the same object."""

    __dataclass_fields__: ClassVar[dict[str, Any]]

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value is None:
                continue
            if isinstance(value, Record):
                value = value.to_json()
            elif isinstance(value, tuple):
                value = list(value)
            elif isinstance(value, dict):
                value = dict(value)
            out[f.name] = value
        return out

    def __getitem__(self, key: str) -> Any:
        return self.to_json()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.to_json())

    def __len__(self) -> int:
        return len(self.to_json())


@dataclass_transform(
    frozen_default=True, kw_only_default=True, field_specifiers=(dataclasses.field, Field)
)
def record(cls: type[T]) -> type[T]:
    """Make `cls` (a `Record` subclass with annotated fields) a frozen strict pydantic dataclass
    with keyword-only fields: a record morpho writes and reads back (a checkpoint validates it
    from its JSON with the same declaration: `TypeAdapter(cls).validate_json`)."""
    return cast(type[T], pydantic_dataclass(frozen=True, kw_only=True, config=CONFIG)(cls))


def settings_error(cls: type, e: ValidationError) -> SettingsError:
    """The first problem of a settings record's ValidationError as one line, from the error's
    own location and context (never its text): `Inner.field: message`."""
    error = e.errors(include_url=False)[0]
    cause = (error.get("ctx") or {}).get("error")
    if isinstance(cause, SettingsError):  # a cross-field check: it names its field itself
        return cause
    owner, path = _owner(cls, tuple(error["loc"]))
    if error["type"] in ("unexpected_keyword_argument", "extra_forbidden"):
        owner, parent = _owner(cls, tuple(error["loc"])[:-1])
        where = ".".join((owner.__name__, *parent))
        return SettingsError(f"{where}: unknown field {str(error['loc'][-1])!r}")
    where = ".".join((owner.__name__, *path))
    info = getattr(owner, "__pydantic_fields__", {}).get(path[0]) if len(path) == 1 else None
    return SettingsError(f"{where}: {_message(error, cause, _range(info))}")


def _owner(cls: type, loc: tuple[Any, ...]) -> tuple[type, tuple[str, ...]]:
    """The innermost settings record along `loc` from `cls`, and the rest of the path (union
    members' tags and list indices as pydantic puts them in a location are dropped)."""
    owner, rest = cls, [str(part) for part in loc if not isinstance(part, int)]
    if rest and rest[-1] in ("float", "int", "none"):  # a union member's tag
        rest = rest[:-1]
    while len(rest) > 1:  # the error is inside a nested record
        field = getattr(owner, "__pydantic_fields__", {}).get(rest[0])
        inner = _settings_class(field.annotation) if field is not None else None
        if inner is None:
            break
        owner, rest = inner, rest[1:]
    fields = getattr(owner, "__pydantic_fields__", {})
    return owner, tuple(rest[:1]) if rest and rest[0] in fields else tuple(rest)


def _settings_class(annotation: Any) -> type | None:
    if isinstance(annotation, type) and issubclass(annotation, Settings):
        return annotation
    if get_origin(annotation) is Annotated:
        return _settings_class(get_args(annotation)[0])
    return None


#: A bound by pydantic's name (also `operator`'s) -> its sign.
BOUND_SIGNS = {"ge": ">=", "gt": ">", "le": "<=", "lt": "<"}
_KINDS = {
    "int_type": "a whole number",
    "int_from_float": "a whole number",
    "float_type": "a number",
    "string_type": "a string",
    "bool_type": "True or False",
    "tuple_type": "a list",
    "list_type": "a list",
    "finite_number": "a finite number",
}


def _shown(bound: Any) -> str:
    return f"{bound:,}" if isinstance(bound, int) and abs(bound) >= 1000 else f"{bound:g}"


def _bounds(info: Any) -> dict[str, Any]:
    """The bounds (`ge`, `gt`, `le`, `lt`) declared on a field (its pydantic FieldInfo)."""
    found: dict[str, Any] = {}

    def collect(items: Any) -> None:
        for item in items:
            for key in BOUND_SIGNS:
                if getattr(item, key, None) is not None:
                    found[key] = getattr(item, key)
            collect(getattr(item, "metadata", ()))

    collect(info.metadata)
    for arg in get_args(info.annotation):  # an optional bounded number: `Annotated[...] | None`
        collect(getattr(arg, "__metadata__", ()))
    return found


def _range(info: Any) -> str:
    """A field's declared range as `[2, 1,000,000]` or `(0, 100,000]`, when it has both ends."""
    if info is None:
        return ""
    found = _bounds(info)
    low = ("[", found["ge"]) if "ge" in found else ("(", found["gt"]) if "gt" in found else None
    high = ("]", found["le"]) if "le" in found else (")", found["lt"]) if "lt" in found else None
    if low is None or high is None:
        return ""
    return f"{low[0]}{_shown(low[1])}, {_shown(high[1])}{high[0]}"


def _message(error: Any, cause: Any, declared: str = "") -> str:
    """`must be ...` for a bound, a kind or a choice; the cause's own words for a check."""
    kind, ctx, value = error["type"], error.get("ctx") or {}, error.get("input")
    got = f", got {value!r}" if not isinstance(value, dict | tuple) else ""
    for key, sign in BOUND_SIGNS.items():
        if key in ctx:
            if declared:
                return f"must be in {declared}{got}"
            return f"must be {sign} {_shown(ctx[key])}{got}"
    if kind in _KINDS:
        return f"must be {_KINDS[kind]}{got}"
    if kind == "literal_error":
        return f"must be one of {ctx.get('expected', '')}{got}"
    if kind in ("dataclass_exact_type", "dataclass_type", "is_instance_of", "model_type"):
        name = ctx.get("class_name", ctx.get("class", "record"))
        return f"expected a {name}, got {type(value).__name__}"
    if kind in ("too_short", "too_long"):
        return f"expected {ctx.get('max_length', ctx.get('min_length'))} values{got}"
    if cause is not None:
        return str(cause)
    return str(error["msg"])


def is_number(value: Any) -> bool:
    """A real number (Python or numpy), not a bool."""
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)
