"""The library pieces behind the thin commands (issue 23): an evolve run in its folder
(morpho.apps.evolve_run through morpho.apps.folder_run), a genome's replay physics
(report.replay_settings), `morpho new`'s copy (bundled.write_copy), the default run folder
(runfolder.default_folder), each used alone."""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path

import pytest

from morpho import bundled
from morpho.apps import evolve_run, folder_run
from morpho.apps.reproduce import holds_a_reproduction
from morpho.errors import OptionError
from morpho.evolution import EvolutionSettings, evolve
from morpho.ga import GASettings
from morpho.morphology import SCHEMA_ID
from morpho.report import check_step_fits, check_trial_time, replay_settings
from morpho.runfolder import default_folder
from morpho.trial import TrialSettings

TINY = EvolutionSettings(
    generations=2, ga=GASettings(population=4, elite=1), trial=TrialSettings(trial_time=0.5)
)


def test_a_run_starts_and_resumes_in_its_folder(tmp_path, quadruped):
    run = folder_run.start(
        evolve_run.KIND, quadruped, TINY, ["morpho"], "q.json", None, "q.json", tmp_path / "r"
    )
    assert run.state is None and run.out == tmp_path / "r" and run.info["command"] == ["morpho"]
    with run.folder.running():
        result = evolve(run.robot, run.settings, run.saved)
        evolve_run.write_outputs(result, run.out, run.info, render=False)
    assert {"checkpoint.json", "history.csv", "best.json", "run.json"} <= {
        p.name for p in run.out.iterdir()
    }
    # every option given must agree with the checkpoint; generations extend, never shorten
    with pytest.raises(OptionError, match="the run was made with --population 4, not 5"):
        folder_run.resume(evolve_run.KIND, run.out, ["morpho"], None, {"population": 5})
    with pytest.raises(OptionError, match="--generations 1 is fewer than the 2 generations"):
        folder_run.resume(evolve_run.KIND, run.out, ["morpho"], None, {"seed": None}, count=1)
    again = folder_run.resume(
        evolve_run.KIND, run.out, ["morpho"], lambda: quadruped, {"population": 4}
    )
    assert again.finished and again.state is not None and again.state.generations_done == 2
    more = folder_run.resume(evolve_run.KIND, run.out, ["morpho"], None, {}, count=3)
    assert not more.finished and more.settings.generations == 3
    more.folder.release()
    with pytest.raises(OptionError, match="the checkpoint is of another morphology"):
        folder_run.resume(
            evolve_run.KIND, run.out, ["morpho"], lambda: bundled.load("caterpillar"), {}
        )


def test_the_reference_step_of_a_run_is_its_engines_or_its_crosschecks():
    assert evolve_run.reference_step_of(TINY) == TINY.crosscheck_step
    on_reference = replace(TINY, trial=TrialSettings(engine="reference"))
    step = on_reference.trial.numerics.max_step
    assert evolve_run.reference_step_of(on_reference) == step


def test_settings_of_sets_each_step_its_option_means_and_refuses_the_other():
    on_reference = evolve_run.settings_of(None, {"engine": "reference", "reference_step": 0.01})
    assert on_reference.trial.numerics.max_step == 0.01
    assert on_reference.crosscheck_step == EvolutionSettings().crosscheck_step
    crosschecked = evolve_run.settings_of(3, {"crosscheck_step": 0.01, "population": 6})
    assert crosschecked.crosscheck_step == 0.01 and crosschecked.ga.population == 6
    assert crosschecked.generations == 100  # experiment 3's preset (Table 3)
    for settings in (on_reference, crosschecked):  # the inverse: the reference's step in the run
        assert evolve_run.reference_step_of(settings) == 0.01
    with pytest.raises(OptionError, match="^--reference-step: the reference engine's own"):
        evolve_run.settings_of(3, {"reference_step": 0.01})  # on the default engine
    with pytest.raises(OptionError, match="^--crosscheck-step: a run on the reference engine"):
        evolve_run.settings_of(3, {"engine": "reference", "crosscheck_step": 0.01})
    with pytest.raises(OptionError, match="--trial-time 1e-06: shorter than one time step"):
        evolve_run.settings_of(None, {"trial_time": 1e-6})


def test_the_plot_pacer_draws_first_then_only_a_fifth_of_the_time():
    pacer = evolve_run.PlotPacer()
    assert pacer.due()
    pacer.drew(time.perf_counter() - 10.0)  # a drawing that took 10 s
    assert not pacer.due()  # 40 s must pass before the next


def test_the_final_files_line_names_what_write_outputs_writes():
    assert evolve_run.final_files(False).endswith("the film strip")
    assert evolve_run.final_files(True).endswith(", GIF, player and MP4")


def test_replay_settings_return_the_overrides_as_warnings(tmp_path, quadruped):
    best = tmp_path / "best.json"
    trial = TrialSettings(trial_time=5.0).to_json()
    best.write_text(json.dumps({"physics": {"trial": trial, "reference_step": None}}))
    replay = replay_settings(best, quadruped, dt=0.01)
    assert replay.trial.numerics.dt == 0.01 and replay.trial.time_for(quadruped) == 5.0
    assert replay.warnings == (
        f"--dt 0.01 overrides the run's {trial['numerics']['dt']:.6g} s ({best})",
    )
    plain = replay_settings(None, quadruped, "euler", trial_time=2.0)
    assert (plain.trial.engine, plain.trial.trial_time, plain.warnings) == ("euler", 2.0, ())
    with pytest.raises(OptionError, match="--trial-time 1e-05: shorter than one time step"):
        check_trial_time(1e-5, 0.01)
    with pytest.raises(OptionError, match="--dt 2: longer than the trial"):
        check_step_fits(2.0, 1.0)


def test_write_copy_names_the_robot_after_the_file(tmp_path):
    file = tmp_path / "robots" / "mine.json"
    bundled.write_copy("quadruped", file)
    data = json.loads(file.read_text())
    assert data["name"] == "mine" and data["$schema"] == SCHEMA_ID
    with pytest.raises(OptionError, match="exists; add --force to replace it"):
        bundled.write_copy("quadruped", file)
    bundled.write_copy("quadruped", file, force=True)
    with pytest.raises(OptionError, match="'nobody' is not a bundled robot"):
        bundled.write_copy("nobody", tmp_path / "x.json")
    with pytest.raises(OptionError, match="expected a file ending in .json"):
        bundled.write_copy("quadruped", tmp_path / "x.txt")


def test_the_default_folder_is_under_runs_with_the_date(tmp_path):
    folder = default_folder("my robot!", "-explore")
    assert folder.parent == Path("runs") and folder.name.startswith("my-robot-explore-")
    assert not holds_a_reproduction(tmp_path)
    (tmp_path / "exp1" / "seed0").mkdir(parents=True)
    (tmp_path / "exp1" / "seed0" / "result.json").write_text("{}")
    assert holds_a_reproduction(tmp_path)  # the layout before runs were grouped by engine


def test_render_names_its_outputs_by_format():
    from morpho import render

    assert render.format_of(Path("a.PNG")) == "strip" and render.format_of(Path("a.txt")) is None
    assert render.output_paths(Path("robots/q.json"), ("gif", "gait")) == {
        "gif": Path("q.gif"),
        "gait": Path("q_gait.png"),
    }
    assert render.output_paths(Path("runs/try"), ("strip",), run=True) == {
        "strip": Path("runs/try/champion_strip.png")
    }
    assert render.output_paths(Path("runs/try"), ("html",), Path("x.html"), run=True) == {
        "html": Path("x.html")
    }
