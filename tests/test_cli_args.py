"""Arguments as people type them, and a run's genome replayed with the run's own physics
(issue 20: S1-S3, C1-C3, C10, C12, C15-C17 and the cosmetics). In-process through the command
line's own runner (`morpho.cli.main`, the code path of the `morpho` command) on real files, and
as real processes where the process matters (warnings, the version)."""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest

import morpho
from morpho.bundled import bundled_morphologies
from morpho.cli import main
from morpho.cli._common import as_typed, parse_seconds
from morpho.engines import Numerics
from morpho.evolution import EvolutionSettings, evolve
from morpho.ga import GASettings
from morpho.render import Replay
from morpho.report import RunSettingsWarning, run_physics, write_run
from morpho.scene import build_scene
from morpho.trial import MIN_DT, TrialSettings, run_trial

REPO = Path(__file__).resolve().parents[1]
#: The run's physics: none of them the defaults (box2d3, 1/120 s, the file's 100 s), so that a
#: replay on the defaults gives another fitness.
RUN_ENGINE, RUN_DT, RUN_TIME = "box2d", 0.02, 3.0


def cli(capsys, *args: str) -> tuple[int, str, str]:
    """`morpho ARGS` in this process (the `morpho` command's own `main`): status, stdout,
    stderr."""
    argv = sys.argv
    sys.argv = ["morpho", *map(str, args)]
    try:
        status = main()
    finally:
        sys.argv = argv
    out, err = capsys.readouterr()
    return status, out, err


def assert_one_line_error(status: int, err: str, *needles: str) -> None:
    assert status == 2, err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    for needle in needles:
        assert needle in err, err


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, quadruped) -> Path:
    """A tiny experiment-3 run on box2d at 0.02 s, 3 s trials, no cross-check (fast)."""
    robot = morpho.apply_experiment(quadruped, 3)
    trial = TrialSettings(engine=RUN_ENGINE, trial_time=RUN_TIME, numerics=Numerics(dt=RUN_DT))
    settings = EvolutionSettings(
        generations=1, ga=GASettings(population=4), trial=trial, seed=5, crosscheck="off"
    )
    out = tmp_path_factory.mktemp("run")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # box2d's damping notice at 0.02 s
        write_run(evolve(robot, settings), out, {"experiment": 3})
    return out


def _simulate_json(capsys, *args: str) -> tuple[dict, str]:
    status, out, err = cli(capsys, "simulate", *args, "--json")
    assert status == 0, err
    return json.loads(out), err


# S1, S2, item 1: a genome replays with the physics it was evolved with -------------------------
def test_best_json_records_the_runs_physics(run_dir):
    physics = json.loads((run_dir / "best.json").read_text())["physics"]
    assert physics["trial"]["engine"] == RUN_ENGINE
    assert physics["trial"]["numerics"]["dt"] == RUN_DT
    assert physics["trial"]["trial_time"] == RUN_TIME
    run = json.loads((run_dir / "run.json").read_text())
    assert physics["trial"] == run["trial"]
    assert physics["reference_step"] == run["crosscheck"]["reference_step"]


def test_simulate_replays_a_genome_with_its_runs_physics(run_dir, capsys):
    best = json.loads((run_dir / "best.json").read_text())
    result, err = _simulate_json(capsys, "quadruped", "-e", "3", "--genome", run_dir / "best.json")
    # The same engine, step and trial: the same simulation, so the same number to the bit.
    assert result["fitness"] == best["fitness"]
    assert result["trial"]["duration"] == RUN_TIME
    assert result["trial"]["steps"] == round(RUN_TIME / RUN_DT)
    assert "overrides" not in err


def test_the_python_api_replays_a_genome_with_its_runs_physics(run_dir, quadruped):
    best = run_dir / "best.json"
    robot = morpho.apply_experiment(quadruped, 3)
    params = morpho.genome.load_parameters(best, robot)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # box2d's damping notice at 0.02 s
        trial = morpho.run_trial(robot, params, morpho.run_physics(best).trial)
    fitness, _ = morpho.fitness.score(trial, robot.environment.fitness)
    assert fitness == json.loads(best.read_text())["fitness"]


def test_an_override_warns_naming_both_values(run_dir, capsys):
    genome = run_dir / "best.json"
    result, err = _simulate_json(capsys, "quadruped", "-e", "3", "--genome", genome, "--dt", "0.01")
    assert "warning: --dt 0.01 overrides the run's 0.02 s" in err
    assert result["trial"]["steps"] == round(RUN_TIME / 0.01)  # the override is used
    _, err = _simulate_json(
        capsys,
        "quadruped",
        "-e",
        "3",
        "--genome",
        genome,
        "--engine",
        "box2d3",
        "--trial-time",
        "1",
    )
    assert "warning: --engine box2d3 overrides the run's box2d" in err
    assert "warning: --trial-time 1 overrides the run's 3 s" in err


def test_a_robot_in_another_environment_than_the_runs_warns(run_dir, capsys, tmp_path):
    data = json.loads(bundled_morphologies()["quadruped"].read_text())
    data["environment"]["fitness"] = ["distance"]  # experiment 3 scores distance x altitude
    robot = tmp_path / "other.json"
    robot.write_text(json.dumps(data))
    _, err = _simulate_json(capsys, robot, "--genome", run_dir / "best.json")
    assert "environment differs from the run's in fitness" in err


def test_an_older_best_json_falls_back_to_run_json_then_to_the_defaults(run_dir, tmp_path):
    best = json.loads((run_dir / "best.json").read_text())
    del best["physics"]  # as morpho 0.1 wrote it
    beside = tmp_path / "old_run"
    beside.mkdir()
    (beside / "best.json").write_text(json.dumps(best))
    (beside / "run.json").write_text((run_dir / "run.json").read_text())
    physics = run_physics(beside / "best.json")
    assert physics.trial.engine == RUN_ENGINE and physics.trial.numerics.dt == RUN_DT
    assert physics.source == str(beside / "run.json")
    alone = tmp_path / "alone.json"
    alone.write_text(json.dumps(best))
    with pytest.warns(RunSettingsWarning, match="no run.json is beside it"):
        assert run_physics(alone).trial == TrialSettings()


def test_a_broken_physics_record_is_one_line_naming_the_field(run_dir, tmp_path, capsys):
    best = json.loads((run_dir / "best.json").read_text())
    best["physics"]["trial"]["numerics"]["dt"] = -1
    bad = tmp_path / "best.json"
    bad.write_text(json.dumps(best))
    status, _, err = cli(capsys, "simulate", "quadruped", "-e", "3", "--genome", bad)
    assert_one_line_error(status, err, f"{bad}: $.physics: ", "dt")


@pytest.mark.parametrize(
    ("edits", "needle"),
    [
        ({("numerics", "velocity_iterations"): 10**6}, "velocity_iterations: must be <= 100"),
        ({("numerics", "max_step"): 1e-12}, "unknown field 'max_step'"),  # not Box2D's knob
        (
            {("engine",): "reference", ("numerics",): {"dt": 1 / 120, "max_step": 1e-12}},
            "max_step: must be >= 1e-05",
        ),
        ({("sample_interval",): 1e300}, "sample_interval: must be at most the trial time"),
    ],
)
@pytest.mark.parametrize("command", ["simulate", "crosscheck"])
def test_a_physics_record_beyond_the_command_lines_bounds_is_refused(
    run_dir, tmp_path, capsys, edits, needle, command
):
    """A hand-edited best.json cannot ask for what the command line refuses (before, a
    replay ran until killed, or scored with no sample at all): one line, at once."""
    best = json.loads((run_dir / "best.json").read_text())
    for field, value in edits.items():
        record = best["physics"]["trial"]
        for key in field[:-1]:
            record = record[key]
        record[field[-1]] = value
    bad = tmp_path / "best.json"
    bad.write_text(json.dumps(best))
    status, _, err = cli(capsys, command, "quadruped", "-e", "3", "--genome", bad)
    assert_one_line_error(status, err, f"{bad}: $.physics: ", needle)


def test_a_run_json_whose_crosscheck_is_not_an_object_is_one_line(run_dir, tmp_path, capsys):
    best = json.loads((run_dir / "best.json").read_text())
    del best["physics"]  # an older best.json: the physics comes from the run.json beside it
    run = json.loads((run_dir / "run.json").read_text())
    run["crosscheck"] = 5
    (tmp_path / "best.json").write_text(json.dumps(best))
    (tmp_path / "run.json").write_text(json.dumps(run))
    status, _, err = cli(
        capsys, "simulate", "quadruped", "-e", "3", "--genome", tmp_path / "best.json"
    )
    assert_one_line_error(status, err, "run.json: $.crosscheck: expected an object")


def test_crosscheck_replays_a_genome_with_its_runs_physics(run_dir, capsys):
    best = json.loads((run_dir / "best.json").read_text())
    status, out, err = cli(
        capsys, "crosscheck", "quadruped", "-e", "3", "--genome", run_dir / "best.json", "--json"
    )
    assert status in (0, 1), err  # 1: a gap over the tolerance (a result, not an error)
    check = json.loads(out)
    assert check["fitness"] == best["fitness"]
    assert check["engine"] == RUN_ENGINE
    assert check["horizon"] <= RUN_TIME


def test_render_of_the_run_folder_and_of_its_genome_agree(run_dir, tmp_path, capsys):
    best = json.loads((run_dir / "best.json").read_text())
    targets = ([run_dir], ["quadruped", "-e", "3", "--genome", run_dir / "best.json"])
    for k, target in enumerate(targets):
        out = tmp_path / f"p{k}.html"
        status, _, err = cli(capsys, "render", *target, "-o", out, "-q")
        assert status == 0, err
        data = re.search(r'type="application/json">(.*?)</script>', out.read_text(), re.S)
        assert json.loads(data.group(1))["fitness"] == pytest.approx(best["fitness"], abs=1e-12)


# C16: the recording ends where the scored trial ended -------------------------------------------
def test_a_replay_reaching_the_goal_ends_at_the_goal_time(quadruped):
    # The goal is the band under the start centre of mass (0.512 m): the robot settles into it
    # between two 10 Hz samples, where a 30 Hz recording stopped earlier than the score.
    data = quadruped.model_dump(mode="json")
    data["environment"]["goal"] = {"x_min": -5.0, "x_max": 5.0, "y_min": -1.0, "y_max": 0.506}
    robot = morpho.Morphology.model_validate(data)
    settings = TrialSettings(trial_time=5.0)
    scored = run_trial(robot, None, settings)
    assert scored.reached_goal and scored.goal_time > 0
    replay = Replay.run(robot, scoring=settings)
    assert replay.trial.goal_time == scored.goal_time
    assert replay.trial.times[-1] == pytest.approx(scored.goal_time, abs=1e-12)
    # The same simulation: the last frame is the scored trial's final state, to the bit.
    weights = build_scene(robot).weights
    assert np.array_equal(weights @ replay.trial.trajectory[-1], np.array(scored.final_com))
    assert np.allclose(np.diff(replay.trial.times), 1 / 30)


# S3: a path with a folder part is only ever that file -------------------------------------------
@pytest.mark.parametrize("name", ["./quadruped.json", "./quadruped", ".//quadruped"])
@pytest.mark.parametrize("command", ["validate", "simulate"])
def test_a_path_with_a_folder_part_is_never_the_bundled_robot(
    name, command, tmp_path, monkeypatch, capsys
):
    monkeypatch.chdir(tmp_path)  # a folder without such a file
    status, out, err = cli(capsys, command, name)
    assert_one_line_error(status, err, f"{name}: no such file")
    assert out == ""


def test_a_plain_name_is_still_the_bundled_robot(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    status, out, _ = cli(capsys, "validate", "quadruped", "quadruped.json")
    assert status == 0 and out.count(": ok (") == 2


# C1: typer's own "Missing argument" messages ----------------------------------------------------
@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["new", "quadruped"], "error: Missing argument 'FILE'."),
        (["simulate"], "error: Missing argument 'MORPHOLOGY'."),
        (["validate"], "error: Missing argument 'FILES'."),
        (["render"], "error: Missing argument 'TARGET'."),
        (["crosscheck"], "error: Missing argument 'MORPHOLOGY'"),
    ],
)
def test_a_missing_argument_is_named(args, message, capsys):
    status, _, err = cli(capsys, *args)
    assert_one_line_error(status, err, message)


def test_crosscheck_analytic_needs_no_robot(capsys):
    status, out, err = cli(capsys, "crosscheck", "--analytic", "--json")
    assert status == 0, err
    assert {row["case"] for row in json.loads(out)}  # the closed-form cases ran
    status, out, err = cli(capsys, "crosscheck", "quadruped", "--analytic", "--json")
    assert status == 0 and json.loads(out)
    assert err == "warning: --analytic runs the closed-form cases; it does not use quadruped\n"


# C2: `morpho new` makes the folder ---------------------------------------------------------------
def test_new_makes_the_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    status, _, err = cli(capsys, "new", "quadruped", "robots/deep/mine.json")
    assert status == 0, err
    assert morpho.load("robots/deep/mine.json").name == "mine"


def test_new_leaves_no_folder_when_it_cannot_write(tmp_path, capsys):
    # The folders can be made, the file cannot (a name longer than the file system's 255
    # bytes): the folders made for it are removed again.
    file = tmp_path / "deep" / "er" / ("x" * 300 + ".json")
    status, _, err = cli(capsys, "new", "quadruped", file)
    assert_one_line_error(status, err, "cannot write there", "File name too long")
    assert list(tmp_path.iterdir()) == []


# C3: `a/b` wherever a step or a time is asked for ------------------------------------------------
@pytest.mark.parametrize(
    ("text", "value"),
    [("1/240", 1 / 240), (" 1 / 120 ", 1 / 120), ("0.02", 0.02), ("2e-3", 2e-3), ("3", 3.0)],
)
def test_seconds_are_numbers_or_fractions(text, value):
    assert parse_seconds(text) == value


@pytest.mark.parametrize(
    "text", ["x", "1/0", "1/2/3", "inf", "nan", "1/", "/2", "", "１/２４０", "1_0/2400", "0x10"]
)
def test_other_seconds_are_refused(text):
    with pytest.raises(ValueError, match="such as 0.02 or 1/240"):
        parse_seconds(text)


def test_simulate_takes_fractions(capsys):
    result, _ = _simulate_json(capsys, "quadruped", "--dt", "1/60", "--trial-time", "1/2")
    assert result["trial"]["steps"] == 30 and result["trial"]["duration"] == 0.5


#: Every command's step and time options: (command, its robot argument, option).
STEP_OPTIONS = [
    *[(["simulate"], ["quadruped"], o) for o in ("--dt", "--trial-time")],
    *[(["crosscheck"], ["quadruped"], o) for o in ("--dt", "--trial-time", "--crosscheck-step")],
    *[(["render"], ["quadruped"], o) for o in ("--dt", "--trial-time")],
    *[
        (["evolve"], ["quadruped"], o)
        for o in ("--dt", "--trial-time", "--reference-step", "--crosscheck-step")
    ],
    *[(["explore"], ["quadruped"], o) for o in ("--dt", "--trial-time")],
    (["reproduce"], [], "--trial-time"),
    (["bench", "experiment"], [], "--trial-time"),
    (["bench", "experiment"], [], "--reference-step"),
]


@pytest.mark.parametrize(("command", "robot", "option"), STEP_OPTIONS)
def test_every_step_option_parses_fractions_with_one_parser(command, robot, option, capsys):
    """A bad value gets the parser's one line in every command that has the option, so all
    share the one parser that accepts `1/240`."""
    status, help_text, _ = cli(capsys, *command, "--help")
    assert status == 0 and option in help_text
    status, _, err = cli(capsys, *command, *robot, option, "1/x")
    assert_one_line_error(status, err, f"{option}: expected a number of seconds such as 0.02")


def test_a_fraction_below_the_bound_names_the_bound(capsys):
    status, _, err = cli(capsys, "simulate", "quadruped", "--dt", "1/1e9")
    assert_one_line_error(status, err, "--dt: must be >= 0.00001, got 1/1e9")
    assert MIN_DT == 1e-5


@pytest.mark.parametrize(
    "command", [("simulate", "quadruped"), ("reproduce", "--out", "never-written")]
)
def test_a_trial_shorter_than_one_step_is_refused(capsys, tmp_path, monkeypatch, command):
    monkeypatch.chdir(tmp_path)
    status, _, err = cli(capsys, *command, "--trial-time", "0.0001")
    assert_one_line_error(status, err, "--trial-time 0.0001: shorter than one time step")
    assert not (tmp_path / "never-written").exists()


# C10: a run's own files given as a morphology --------------------------------------------------
@pytest.mark.parametrize(
    ("name", "hint"),
    [
        ("best.json", "this is a best.json (a run's champion)"),
        ("run.json", "this is a run.json"),
        ("history.csv", "this is a history.csv"),
    ],
)
def test_a_runs_file_given_as_a_morphology_says_what_it_is(run_dir, name, hint, capsys):
    status, _, err = cli(capsys, "simulate", run_dir / name)
    assert_one_line_error(status, err, hint)
    if name == "best.json":
        assert f"use `morpho simulate ROBOT --genome {run_dir / name}`" in err


def test_a_checkpoint_given_as_a_morphology_says_what_it_is(tmp_path, capsys):
    checkpoint = tmp_path / "checkpoint.json"
    checkpoint.write_text(json.dumps({"format": "morpho-checkpoint-2", "state": {}}))
    status, _, err = cli(capsys, "validate", checkpoint)
    assert_one_line_error(status, err, "this is a checkpoint.json", "--resume")


# C12: a warning is one `warning:` line ------------------------------------------------------------
def test_a_library_warning_is_one_warning_line(cli, monkeypatch):
    # In process as in a new one: the `cli` fixture shows every warning afresh (Python's own
    # once-per-place record is reset), and morpho's once-per-step record starts empty.
    from morpho.engines import numerics

    monkeypatch.setattr(numerics, "_warned", set())
    proc = cli("simulate", "quadruped", "--engine", "box2d", "--dt", "0.02", "--trial-time", "1")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines and all(line.startswith("warning: ") for line in lines), proc.stderr
    assert "numerical damping" in proc.stderr
    assert "NumericalDampingWarning" not in proc.stderr and "self._add" not in proc.stderr


def test_the_worker_processes_of_a_command_show_warnings_as_lines_too():
    # What a spawned worker of `evolve` or `explore` does: import morpho with the environment
    # the command line's runner set (`morpho.one_line_warnings`), then warn.
    code = "import warnings, morpho; warnings.warn('damping\\n  and more', UserWarning)"
    env = {**os.environ, morpho.WARNING_LINES_ENV: "1"}
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=env
    )
    assert proc.stderr == "warning: damping and more\n"
    before = os.environ.get(morpho.WARNING_LINES_ENV)
    with morpho.one_line_warnings():
        assert os.environ[morpho.WARNING_LINES_ENV] == "1"
    assert os.environ.get(morpho.WARNING_LINES_ENV) == before  # the caller's environment is back


# C15: a real version, with the commit -------------------------------------------------------------
def test_the_version_is_the_release_with_the_commit(run_dir):
    pyproject = tomllib.loads((REPO / "pyproject.toml").read_text())
    assert pyproject["project"]["version"] == morpho.__version__ == "0.2.0.dev0"
    proc = subprocess.run(
        [sys.executable, "-m", "morpho", "-V"], capture_output=True, text=True, timeout=60
    )
    commit = subprocess.run(
        ["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    expected = f"morpho 0.2.0.dev0 (git {commit})" if commit else "morpho 0.2.0.dev0"
    assert proc.stdout.strip() == expected
    run = json.loads((run_dir / "run.json").read_text())
    assert run["versions"]["morpho"] == expected.removeprefix("morpho ")


# C17: errors name options as typed ----------------------------------------------------------------
def test_an_error_about_a_setting_names_its_option(capsys, tmp_path):
    assert as_typed("GASettings.elite: must be in [0, population), got 4") == (
        "--elite: must be in [0, population), got 4"
    )
    assert as_typed("run.json: $.ga.elite: bad") == "run.json: $.ga.elite: bad"  # a file's field
    status, _, err = cli(
        capsys, "evolve", "quadruped", "--population", "4", "--elite", "4", "--out", tmp_path / "r"
    )
    assert_one_line_error(status, err, "error: --elite: must be in [0, population)")
    assert not (tmp_path / "r").exists()


# Cosmetics ----------------------------------------------------------------------------------------
def test_a_fitness_term_typo_gets_a_did_you_mean(tmp_path, capsys):
    data = json.loads(bundled_morphologies()["quadruped"].read_text())
    data["environment"]["fitness"] = ["distanse", "altitude"]
    robot = tmp_path / "typo.json"
    robot.write_text(json.dumps(data))
    status, _, err = cli(capsys, "validate", robot)
    assert_one_line_error(status, err, "$.environment.fitness[0]", "did you mean 'distance'?")


def test_dir_of_the_package_lists_its_api():
    names = dir(morpho)
    assert {"load", "run_trial", "evolve", "Morphology", "TrialSettings", "version_label"} <= set(
        names
    )
    assert set(morpho.__all__) <= set(names)


def test_reproduce_takes_evolves_spelling_of_the_experiment(capsys, tmp_path, monkeypatch):
    """C17: `-e 3` and `--experiment 3`, as evolve spells them, are reproduce's --experiments
    (refused here by the malformed list, before anything runs, naming the value)."""
    monkeypatch.chdir(tmp_path)
    for spelling in ("-e", "--experiment", "--experiments"):
        status, _, err = cli(capsys, "reproduce", spelling, "3,,4", "--out", "never")
        assert status == 2 and "3,,4" in err and len(err.splitlines()) == 1, (spelling, err)
    assert not (tmp_path / "never").exists()


@pytest.mark.parametrize("command", ["reproduce", "study"])
def test_a_folder_another_reproduce_or_study_is_writing_is_refused(capsys, tmp_path, command):
    """reproduce and study hold their --out locked while they run, as evolve does: a second
    command on the same folder is one line, and writes nothing."""
    from morpho._files import lock_folder

    out = tmp_path / "busy"
    out.mkdir()
    args = ["--seeds", "1", "--generations", "1", "--population", "4", "--trial-time", "1"]
    if command == "study":
        plan = tmp_path / "plan.toml"
        plan.write_text(
            'name = "tiny"\nexperiments = [3]\nseeds = 1\n'
            "[size]\ngenerations = 1\npopulation = 4\ntrial_time = 1.0\n"
        )
        args = [str(plan)]
    fd = lock_folder(out)
    try:
        status, _, err = cli(capsys, command, *args, "--out", str(out), "-q")
    finally:
        os.close(fd)
    assert_one_line_error(status, err, "another morpho process is writing to this run folder")
    assert list(out.iterdir()) == []


def test_reproduce_seeds_are_bounded(capsys, tmp_path, monkeypatch):
    """--seeds 10^6 built a million cells before its start line (25 s, 740 MB; 10^8 ran until
    killed): refused at once, naming the bound."""
    monkeypatch.chdir(tmp_path)
    status, _, err = cli(capsys, "reproduce", "--seeds", "1000000", "--out", "never")
    assert_one_line_error(status, err, "--seeds: must be <= 1000")
    assert not (tmp_path / "never").exists()


def test_reproduce_refuses_a_population_the_ga_cannot_hold_before_it_starts(
    capsys, tmp_path, monkeypatch
):
    """--population 2 was refused inside the first run, after the start line, naming --elite
    (which reproduce does not have) and leaving an empty --out: now before anything."""
    monkeypatch.chdir(tmp_path)
    status, out, err = cli(capsys, "reproduce", "--population", "2", "--out", "never")
    assert_one_line_error(status, err, "--population: must be more than the GA's 2 elites")
    assert out == "" and not (tmp_path / "never").exists()


def test_a_step_longer_than_the_files_trial_is_refused(capsys):
    """--dt 150 on the 100 s file ran one 150 s step (and --dt 300 'simulated 0.00 s')."""
    status, _, err = cli(capsys, "simulate", "quadruped", "--dt", "150")
    assert_one_line_error(status, err, "--dt 150: longer than the trial (100 s)")


def test_an_undefined_rank_correlation_is_said_so_not_nan():
    """evolve's population cross-check line printed 'Spearman nan' when one engine's fitnesses
    were all equal."""
    from morpho.report import rank_text

    assert rank_text(math.nan) == "n/a (constant fitness)"
    assert rank_text(0.8125) == "0.812"
