"""Settings records declared once (`morpho._settings.settings`): validation at construction,
JSON both ways and JSON Schema from the one declaration, errors naming the record and field."""

from __future__ import annotations

import dataclasses
import json
import pickle

import numpy as np
import pytest

from morpho import EvolutionSettings, GASettings, TrialSettings
from morpho.apps.explore import ExploreSettings
from morpho.engines import Numerics
from morpho.errors import SettingsError

RECORDS = (Numerics, TrialSettings, GASettings, EvolutionSettings, ExploreSettings)


@pytest.mark.parametrize("cls", RECORDS)
def test_a_record_round_trips_through_json_and_pickle(cls):
    record = cls()
    assert cls.from_json(json.loads(json.dumps(record.to_json()))) == record
    assert pickle.loads(pickle.dumps(record)) == record
    assert hash(record) == hash(cls())
    with pytest.raises(dataclasses.FrozenInstanceError):
        record.seed = 3  # type: ignore[misc]


@pytest.mark.parametrize("cls", RECORDS)
def test_the_schema_comes_from_the_declaration(cls):
    schema = cls.schema()
    assert schema["additionalProperties"] is False
    assert set(schema["properties"]) == {f.name for f in dataclasses.fields(cls)}


def test_bounds_in_the_schema_are_the_checks_bounds():
    population = GASettings.schema()["properties"]["population"]
    assert (population["minimum"], population["maximum"]) == (2, 1_000_000)
    with pytest.raises(SettingsError, match=r"^GASettings.population: must be in \[2, 1,000,000\]"):
        GASettings(population=1)


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: GASettings(population=10.0), "GASettings.population: must be a whole number"),
        (lambda: GASettings(population=True), "GASettings.population: must be a whole number"),
        (lambda: GASettings(alpha="0.5"), "GASettings.alpha: must be a number, got '0.5'"),
        (lambda: GASettings(colour=1), "GASettings: unknown field 'colour'"),
        (
            lambda: TrialSettings(numerics={"dt": 0.01}),
            "TrialSettings.numerics: expected a Numerics",
        ),
        (lambda: TrialSettings(record=1), "TrialSettings.record: must be True or False"),
        (lambda: Numerics(dt=float("nan")), "Numerics.dt: must be a finite number"),
        (lambda: EvolutionSettings(crosscheck="some"), "EvolutionSettings.crosscheck: must be one"),
        (
            lambda: TrialSettings.from_json({"numerics": {"dt": -1}}),
            "Box2D3Numerics.dt: must be > 0, got -1",  # the default engine's settings
        ),
        (
            lambda: EvolutionSettings.from_json({"trial": {"trial_time": 0}}),
            r"TrialSettings.trial_time: must be in \(0, 1e\+06\], got 0",
        ),
        (lambda: TrialSettings.from_json([]), "trial: expected an object, got list"),
    ],
)
def test_a_bad_value_is_one_line_naming_the_record_and_field(make, message):
    with pytest.raises(SettingsError, match=f"^{message}") as e:
        make()
    assert "\n" not in str(e.value)


def test_numpy_scalars_are_the_numbers_they_hold():
    ga = GASettings(population=np.int64(10), alpha=np.float32(0.25))
    assert ga == GASettings(population=10, alpha=0.25)
    assert type(ga.population) is int


def test_replace_validates():
    with pytest.raises(SettingsError, match="GASettings.elite"):
        dataclasses.replace(GASettings(population=4), elite=4)


def test_a_record_from_an_older_morpho_takes_the_defaults_of_its_missing_fields():
    # periodic is the exception: a record without it predates the shortcut, its trials ran in full
    old = TrialSettings(engine="box2d", periodic=False)
    assert TrialSettings.from_json({"engine": "box2d"}) == old
    assert Numerics.from_json({}) == Numerics()


def test_the_records_morpho_writes_and_reads_validate_against_the_schema():
    """A trial's numerics is any engine's class (or the shared record of morpho 0.1), so the
    run.json of a run of this code and of morpho 0.1 both validate against the schema."""
    import json
    from pathlib import Path

    import jsonschema

    schema = TrialSettings.schema()
    for engine in ("box2d3", "euler", "reference", "box2d"):
        jsonschema.validate(TrialSettings(engine=engine).to_json(), schema)
    old = Path(__file__).parent / "data" / "checkpoint_v0.1" / "run.json"
    jsonschema.validate(json.loads(old.read_text())["trial"], schema)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({"numerics": {"dt": 0.01, "bogus": 1}}, schema)


def test_every_settings_field_is_described_in_its_schema():
    """A field's docstring is its schema description (`_settings.CONFIG`): one declaration
    for the code's readers, `TrialSettings.schema()` and every record's schema."""
    from morpho.apps.explore import ExploreSettings
    from morpho.apps.reproduce import ReproduceSettings
    from morpho.engines import numerics

    classes = [TrialSettings, GASettings, EvolutionSettings, ExploreSettings, ReproduceSettings]
    classes += [
        c
        for c in vars(numerics).values()
        if isinstance(c, type)
        and c.__module__ == numerics.__name__
        and hasattr(c, "schema")
        and c.__name__ != "Settings"
    ]
    for cls in classes:
        properties = cls.schema()["properties"]
        assert properties, cls
        for name, field_schema in properties.items():
            assert field_schema.get("description"), f"{cls.__name__}.{name} has no description"
