"""The Python API checks what it is given: errors name the field and what it expects, and they
are `MorphoError`s (the CLI's one-line errors), never a blow-up flag or a silent wrong run."""

from __future__ import annotations

import numpy as np
import pytest

import morpho
from morpho.errors import MorphoError, SettingsError
from morpho.genome import Parameters


@pytest.fixture(scope="module")
def exp3():
    return morpho.apply_experiment(morpho.load("quadruped"), 3)


def test_parameters_of_the_wrong_length_are_refused_with_the_expected_shape(exp3):
    wrong = Parameters(np.zeros(7), np.zeros(7), 125.0, 6.0, 0.3)
    for engine in ("box2d3", "reference"):  # before: box2d3 ran it, the reference blew up
        with pytest.raises(
            SettingsError, match=r"Parameters.phase has shape \(7,\), expected \(8,\)"
        ):
            morpho.run_trial(exp3, wrong, morpho.TrialSettings(engine=engine, trial_time=1.0))


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: Parameters(np.zeros(8), np.zeros(7), 1.0, 1.0, 0.1), "amplitude"),
        (lambda: Parameters(np.zeros((2, 4)), np.zeros((2, 4)), 1.0, 1.0, 0.1), "n_muscles"),
        (lambda: Parameters(np.zeros(8), np.zeros(8), float("nan"), 1.0, 0.1), "Parameters.k"),
        (lambda: Parameters(np.zeros(8), np.zeros(8), "125", 1.0, 0.1), "Parameters.k"),
        (lambda: morpho.TrialSettings(trial_time=-1.0), "TrialSettings.trial_time"),
        (lambda: morpho.TrialSettings(engine="nope"), "TrialSettings.engine: unknown engine"),
        (lambda: morpho.TrialSettings(sample_interval=0.0), "TrialSettings.sample_interval"),
        (lambda: morpho.Numerics(dt=-0.01), "Numerics.dt"),
        (lambda: morpho.engines.Box2D3Numerics(substeps=2.5), "Box2D3Numerics.substeps"),
        (lambda: morpho.GASettings(population=1), "GASettings.population"),
        (lambda: morpho.GASettings(population=10.0), "GASettings.population"),
        (lambda: morpho.EvolutionSettings(workers=0), "EvolutionSettings.workers"),
        (lambda: morpho.EvolutionSettings(trial="fast"), "EvolutionSettings.trial"),
    ],
)
def test_settings_name_the_field(make, message):
    with pytest.raises(SettingsError, match=message):
        make()


def test_a_negative_or_absurd_trial_time_is_refused(exp3):
    """Before, a negative trial time ran one step."""
    scene = morpho.scene.build_scene(exp3)
    for bad in (-1.0, 0.0, float("inf")):
        with pytest.raises(SettingsError, match="trial_time"):
            morpho.trial.run_scene(scene, bad, morpho.TrialSettings())


def test_every_error_about_the_input_is_a_morpho_error():
    for kind in ("MorphologyError", "SettingsError", "CheckpointError", "InputError"):
        assert issubclass(getattr(morpho.errors, kind), MorphoError)
        assert issubclass(getattr(morpho.errors, kind), ValueError)
    assert issubclass(morpho.EngineUnavailable, morpho.errors.DependencyMissing)
    assert issubclass(morpho.errors.DependencyMissing, MorphoError)


def test_the_api_is_lazy_and_complete():
    """Every public name resolves; `import morpho` alone loads none of the pipeline."""
    import subprocess
    import sys

    for name in morpho.__all__:
        assert getattr(morpho, name) is not None
    code = "import sys, morpho; print(sorted(m for m in sys.modules if m.startswith('morpho.')))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
