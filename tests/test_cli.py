"""The command line on real files: in process through the command's own runner (the `cli`
fixture), and as a real process where the process is the property (a run frozen mid-way)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

import morpho
from morpho.engines import ENGINES

REPO = Path(__file__).resolve().parents[1]


def assert_clean_error(proc, *needles):
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr + proc.stdout
    for needle in needles:
        assert needle in proc.stderr, proc.stderr


#: The run's trial [s]: short (what the tests read does not depend on it), and what the
#: replay of its champion must be given.
TRIAL_TIME = "5"
#: In process, on one worker: where the trials run does not change what the tests read (the
#: same history on any number of workers: tests/test_evolution.py); the pool's processes and
#: signals are tests/test_faults.py's and tests/test_resume.py's.
EVOLVE = [
    "--experiment",
    "3",
    "--generations",
    "3",
    "--population",
    "10",
    "--trial-time",
    TRIAL_TIME,
    "--seed",
    "1",
    "--workers",
    "1",
    "--quiet",
]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, cli) -> Path:
    out = tmp_path_factory.mktemp("run")
    # From an unrelated folder, by bundled name: "must work exactly as typed, from any folder".
    cli("evolve", "quadruped.json", *EVOLVE, "--out", out, cwd=out.parent, check=True)
    return out


def test_evolve_writes_the_four_files(run_dir):
    for name in ("history.csv", "best.json", "fitness.png", "run.json"):
        assert (run_dir / name).stat().st_size > 0, name
    lines = (run_dir / "history.csv").read_text().splitlines()
    assert lines[0].startswith("generation,best,mean,std")
    assert len(lines) == 4
    best = json.loads((run_dir / "best.json").read_text())
    assert set(best["terms"]) == {"distance", "altitude"}
    # Both engines' terms of the champion, and its fitness under dt, k, friction nudges.
    assert set(best["crosscheck"]["reference_terms"]) == {"distance", "altitude"}
    assert best["crosscheck"]["fitness"] == best["fitness"]
    assert len(best["perturbation"]["fitness"]) == 6
    assert len(best["genome"]) == 16
    morpho.morphology.from_data(best["morphology"])  # the applied morphology is a valid file
    info = json.loads((run_dir / "run.json").read_text())
    assert info["seed"] == 1 and info["versions"]["Box2D"] and info["wall_time_s"] > 0
    assert (run_dir / "fitness.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_same_command_gives_identical_history(run_dir, tmp_path, cli):
    cli("evolve", REPO / "morphologies" / "quadruped.json", *EVOLVE, "--out", tmp_path, check=True)
    assert (tmp_path / "history.csv").read_bytes() == (run_dir / "history.csv").read_bytes()


def test_simulate_replays_the_best_genome(run_dir, cli):
    proc = cli(
        "simulate",
        "quadruped",
        "--experiment",
        "3",
        "--trial-time",
        TRIAL_TIME,
        "--genome",
        run_dir / "best.json",
        "--json",
        check=True,
    )
    replay = json.loads(proc.stdout)
    best = json.loads((run_dir / "best.json").read_text())
    assert replay["fitness"] == pytest.approx(best["fitness"], abs=0)
    assert replay["terms"] == best["terms"]


def test_validate_reports_every_problem_with_its_path(tmp_path, cli):
    data = json.loads(morpho.bundled.resolve("quadruped").read_text())
    data["springs"][0]["b"] = 99
    data["muscles"][0]["amplitude"] = 3
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    proc = cli("validate", bad)
    assert_clean_error(
        proc, f"{bad}: $.springs[0].b: no mass with id 99", f"{bad}: $.muscles[0].amplitude"
    )
    assert cli("validate", "morphologies/quadruped.json", cwd=REPO).returncode == 0


@pytest.mark.parametrize(
    "content, needle",
    [(b"{not json", "invalid JSON"), (b"\xff\xfe", "not UTF-8"), (b"", "invalid JSON")],
)
def test_unreadable_input_gets_one_line(tmp_path, content, needle, cli):
    f = tmp_path / "x.json"
    f.write_bytes(content)
    for command in ("validate", "simulate", "evolve"):
        proc = cli(command, f)
        assert_clean_error(proc, needle)
        assert len(proc.stderr.strip().splitlines()) == 1


def test_missing_file_and_directory(tmp_path, cli):
    assert_clean_error(cli("evolve", tmp_path / "nope.json"), "no such file")
    assert_clean_error(cli("simulate", tmp_path), "is a directory")


def test_unwritable_out_is_refused_before_any_work(tmp_path, cli):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    proc = cli("evolve", "quadruped", *EVOLVE, "--out", blocker / "sub")
    assert_clean_error(proc, "--out")
    stranger = tmp_path / "stranger"
    stranger.mkdir()
    (stranger / "thesis.tex").write_text("precious")
    proc = cli("evolve", "quadruped", *EVOLVE, "--out", stranger)
    assert_clean_error(proc, "not empty")
    assert sorted(os.listdir(stranger)) == ["thesis.tex"]


def test_bad_genome_file(tmp_path, cli):
    g = tmp_path / "g.json"
    g.write_text('{"parameters": {"phi": [1]}}')
    assert_clean_error(
        cli("simulate", "quadruped", "--genome", g), "g.json: $.parameters.R: Field required"
    )


def test_bad_engine_name(cli):
    assert_clean_error(cli("simulate", "quadruped", "--engine", "bullet"), "'bullet' is not one of")


def test_schema_list_help(cli):
    schema = json.loads(cli("schema", check=True).stdout)
    assert schema["title"] == "morpho morphology"
    listing = cli("list", check=True).stdout
    assert "quadruped" in listing and "caterpillar" in listing
    for command in ("evolve", "simulate", "validate", "schema", "list"):
        out = cli(command, "--help", check=True).stdout
        assert "Example:" in out, command


# The first hour (issue 14): evolve talks, CLI conventions, hand-editing. ----------------------
SHORT = ["--experiment", "3", "--population", "4", "--trial-time", "3", "--seed", "2"]
SHORT += ["--workers", "1", "--crosscheck-every", "0"]


def test_evolve_talks_when_piped(tmp_path, cli):
    out = tmp_path / "run"
    proc = cli(
        "evolve",
        "quadruped",
        *SHORT,
        "--generations",
        "3",
        "--log-every",
        "2",
        "-o",
        out,
        check=True,
    )
    lines = proc.stdout.splitlines()
    start = lines[0]
    for needle in (
        "quadruped",
        "experiment 3",
        "16 genes",
        "population 4 x 3 generations",
        "trial 3 s on box2d",
        "1 worker;",
        f"writing {out}/",
        "about ",
    ):
        assert needle in start, start
    generations = [line for line in lines if line.startswith("generation ")]
    assert [g.split()[1:3] for g in generations] == [["1", "(2/3)"], ["2", "(3/3)"]]
    assert lines[-1].startswith(f"next: morpho render {out}")


def test_evolve_refreshes_its_outputs_after_every_generation(tmp_path, cli):
    import signal

    out = tmp_path / "run"
    # A real process: frozen (SIGSTOP) mid-run, its files are what it has written so far.
    proc = cli.start("evolve", "quadruped", *SHORT, "--generations", "60", "-o", out)
    try:
        assert proc.stdout.readline().startswith("evolving quadruped")
        assert proc.stdout.readline().startswith("generation 0 (1/60)")  # one line each
        proc.send_signal(signal.SIGSTOP)  # frozen mid-run: its files so far
        rows = (out / "history.csv").read_text().splitlines()
        assert 2 <= len(rows) < 61
        best = json.loads((out / "best.json").read_text())
        assert best["generation"] < len(rows) - 1 and len(best["genome"]) == 16
        assert (out / "fitness.png").read_bytes()[:4] == b"\x89PNG"
        assert not (out / "champion_strip.png").exists()
        proc.send_signal(signal.SIGCONT)
        stdout, stderr = proc.communicate(timeout=600)
    finally:
        proc.kill()
    assert proc.returncode == 0, stderr
    assert len((out / "history.csv").read_text().splitlines()) == 61


def test_help_keeps_units_and_shows_defaults_one_way():
    from typer.testing import CliRunner

    from morpho.cli import app

    runner = CliRunner()
    helps = {}
    for command in (
        "evolve",
        "simulate",
        "crosscheck",
        "render",
        "show",
        "reproduce",
        "new",
        "watch",
        "import",
        "export",
        "bench fitness",
        "bench accuracy",
        "bench speed",
        "bench stability",
    ):
        result = runner.invoke(app, [*command.split(), "--help"])
        assert result.exit_code == 0, result.output
        helps[command] = " ".join(result.output.split())  # click wraps at 80 columns
        assert "(default" not in result.output, command  # every default as [default: ...]
    evolve = helps["evolve"]
    for needle in (
        "Trial time [s].",
        "The time step [s].",
        "morpho[dask]",
        "-o, --out",
        "-q, --quiet",
        "--gap-tolerance",
        "[default: 1/120 s]",
        "[default: the experiment's, else 100 (Table 3)]",
        f"<{'|'.join(ENGINES)}>",  # every registered engine, in registry order
        "-e, --experiment <1|2|3|4>",
        "--log-every",
    ):
        assert needle in evolve, needle
    assert "--gap-tolerance" in helps["crosscheck"] and "--tolerance " not in helps["crosscheck"]
    assert "-f, --format <gif|mp4|html|gait|strip>" in helps["render"]
    for command in ("bench accuracy", "reproduce"):
        assert "-o, --out" in helps[command] and "-q, --quiet" in helps[command], command
    top = " ".join(runner.invoke(app, ["--help"]).output.split())
    assert "--install-completion" in top and "-V, --version" in top
    assert runner.invoke(app, ["-V"]).output == f"morpho {morpho.version_label()}\n"


def test_old_tolerance_name_still_works_with_a_warning(cli):
    proc = cli("crosscheck", "quadruped", "--analytic", "--tolerance", "0.2", "--json")
    assert "warning: --tolerance is deprecated; use --gap-tolerance" in proc.stderr
    assert proc.returncode in (0, 1) and json.loads(proc.stdout)


def test_engine_and_format_are_choices(cli):
    assert_clean_error(cli("render", "quadruped", "--format", "avi"), "'avi' is not one of")
    assert_clean_error(cli("simulate", "quadruped", "-e", "5"), "'5' is not one of")


def _quadruped_text() -> str:
    return morpho.bundled.resolve("quadruped").read_text()


@pytest.mark.parametrize(
    "old, new, needle",
    [
        (
            '"id": 3,',
            '"id": "3",',
            "$.masses[2].id: Input should be a valid integer, not the string",
        ),
        ('"id": 3,', '"id": true,', "$.masses[2].id: Input should be a valid integer, not true"),
        (
            '"mass": 0.15',
            '"mass": true',
            "$.masses[4].mass: Input should be a valid number, not true",
        ),
        ('"mass": 0.15', '"mass": "0.15"', "$.masses[4].mass: Input should be a valid number"),
        (
            '"radius": 0.05}',
            '"radius": 0.05, "fixed": "yes"}',
            "$.masses[0].fixed: Input should be a valid boolean",
        ),
        (
            "[0.55, 0.05]",
            '["0.55", 0.05]',
            "$.masses[0].position[0]: Input should be a valid number",
        ),
    ],
)
def test_validate_refuses_coerced_types_where_the_schema_does(tmp_path, old, new, needle, cli):
    jsonschema = pytest.importorskip("jsonschema")
    text = _quadruped_text().replace(old, new, 1)
    assert text != _quadruped_text()
    f = tmp_path / "robot.json"
    f.write_text(text)
    proc = cli("validate", f)
    assert_clean_error(proc, f"{f}: {needle}")
    schema = json.loads(cli("schema", check=True).stdout)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(json.loads(text), schema)


def test_validate_points_at_the_line_and_suggests_the_key(tmp_path, cli):
    text = _quadruped_text().replace('"position": [0.25, 0.05]', '"positon": [0.25, 0.05]')
    text = text.replace('{"a": 1, "b": 6, "phase": 0.0', '{"a": 1, "b": 6, "phase": 90.0')
    f = tmp_path / "robot.json"
    f.write_text(text)
    proc = cli("validate", f)
    assert_clean_error(proc)
    lines = proc.stderr.splitlines()
    typo_line = next(n for n, t in enumerate(text.splitlines(), 1) if "positon" in t)
    assert lines[0] == (
        f"error: {f}: $.masses[1].positon: unknown field; did you mean 'position'? "
        f"(line {typo_line}, column {text.splitlines()[typo_line - 1].index('[') + 1})"
    )
    assert "radians, 0 … 2π" in lines[1] and "$.muscles[0].phase" in lines[1]
    assert len(lines) == 2  # no "Field required", no "no mass with id 2"


def test_trailing_comma_is_named(tmp_path, cli):
    f = tmp_path / "robot.json"
    f.write_text(_quadruped_text().replace('"radius": 0.05}\n  ],', '"radius": 0.05},\n  ],', 1))
    proc = cli("validate", f)
    assert_clean_error(proc, "invalid JSON: a trailing comma before ']' (line 15, column")


def test_new_writes_an_editable_compact_copy(tmp_path, cli):
    f = tmp_path / "mine.json"
    proc = cli("new", "quadruped", f, check=True)
    assert str(f) in proc.stdout
    text = f.read_text()
    data = json.loads(text)
    assert data["$schema"] == morpho.morphology.SCHEMA_ID and data["name"] == "mine"
    assert len(text.splitlines()) < 80  # one mass, spring or muscle per line
    assert '{"id": 1, "position": [0.55, 0.05], "mass": 0.1, "radius": 0.05}' in text
    assert cli("validate", f).returncode == 0
    assert_clean_error(cli("new", "quadruped", f), "exists; add --force")
    assert cli("new", "quadruped", f, "--force").returncode == 0
    assert_clean_error(cli("new", "hexapod", tmp_path / "h.json"), "not a bundled robot")


def test_a_path_with_a_folder_is_never_the_bundled_robot(tmp_path, cli):
    proc = cli("validate", "robot/quadruped.json", cwd=tmp_path)
    assert_clean_error(proc, "robot/quadruped.json: no such file (the bundled one is plain")
    assert cli("validate", "quadruped.json", cwd=tmp_path).returncode == 0


def test_schema_is_shipped_with_an_id(cli):
    shipped = morpho.bundled.resolve("quadruped").parents[1] / "morphology.schema.json"
    assert json.loads(shipped.read_text()) == morpho.morphology.schema()
    assert json.loads(cli("schema", check=True).stdout)["$id"] == "urn:morpho:morphology-1"


def test_a_genome_of_another_robot_is_refused(run_dir, tmp_path, cli):
    eleven = json.loads(_quadruped_text())
    eleven["name"] = "eleven"
    eleven["masses"].append({"id": 11, "position": [0.0, 1.2], "mass": 0.1, "radius": 0.05})
    eleven["springs"].append({"a": 5, "b": 11})
    robot = tmp_path / "eleven.json"
    robot.write_text(json.dumps(eleven))
    best = json.loads((run_dir / "best.json").read_text())
    assert best["parameters"]["robot"] == morpho.genome.body_fingerprint(morpho.load("quadruped"))
    proc = cli("simulate", robot, "-e", "3", "--genome", run_dir / "best.json")
    assert_clean_error(
        proc,
        "a genome of robot 'quadruped' (10 masses, 14 springs, 8 muscles), not of 'eleven' "
        "(11 masses, 15 springs, 8 muscles)",
    )
    # A best.json from before the fingerprint: the morphology stored beside it tells.
    del best["parameters"]["robot"]
    old = tmp_path / "old.json"
    old.write_text(json.dumps(best))
    assert_clean_error(cli("simulate", robot, "--genome", old), "a genome of robot")
    out = tmp_path / "g.png"
    cli("show", "quadruped", "-e", "3", "--genome", old, "-o", out, check=True)
    assert out.read_bytes()[:4] == b"\x89PNG"


def test_list_keeps_whole_words(cli):
    listing = cli("list", check=True).stdout
    assert "The quadruped of Fig. 2" in listing


def test_show_genome_draws_the_genome(tmp_path):
    from PIL import Image, ImageChops
    from typer.testing import CliRunner

    from morpho.cli import app
    from morpho.genome import GenomeLayout, parameters_record

    robot = morpho.apply_experiment(morpho.load("quadruped"), 3)
    layout = GenomeLayout.of(robot)
    pictures = {}
    for name, genes in (("low", layout.low), ("mid", (layout.low + layout.high) / 2)):
        record = {"parameters": parameters_record(layout.decode(genes), robot)}
        (tmp_path / f"{name}.json").write_text(json.dumps(record))
    runner = CliRunner()
    for name in ("low", "mid", "none"):
        args = ["show", "quadruped", "-e", "3", "-o", str(tmp_path / f"{name}.png")]
        args += [] if name == "none" else ["--genome", str(tmp_path / f"{name}.json")]
        result = runner.invoke(app, args)
        assert result.exit_code == 0, result.output
        pictures[name] = Image.open(tmp_path / f"{name}.png").convert("RGB")
    # Two genomes on one robot give two pictures, and neither is the plain robot's.
    assert ImageChops.difference(pictures["low"], pictures["mid"]).getbbox() is not None
    assert pictures["low"].size == pictures["mid"].size
    assert (
        pictures["none"].size != pictures["low"].size
        or ImageChops.difference(pictures["none"], pictures["low"]).getbbox() is not None
    )


def test_show_genome_takes_the_name_as_plain_text(tmp_path):
    from morpho.genome import Parameters
    from morpho.render.pictures import show_genome

    data = json.loads(_quadruped_text())
    robot = morpho.morphology.from_data({**data, "name": "$\\sqrt{$" * 3})  # bad mathtext
    show_genome(robot, Parameters.of(robot), tmp_path / "g.png")
    assert (tmp_path / "g.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(
    "engine, option, expected",  # (the cross-check's step, the reference engine's step)
    [
        ("reference", "--reference-step", (1 / 120, 0.004)),
        ("box2d3", "--crosscheck-step", (0.004, None)),
    ],
)
def test_each_step_option_sets_its_step(tmp_path, engine, option, expected, cli):
    """--reference-step is the reference engine's own internal step, --crosscheck-step the
    cross-check's on Box2D; the checkpoint keeps it, --resume holds the user to it, and the
    other option is refused (it means nothing on this engine)."""
    out = tmp_path / "run"
    tiny = ["-e", "3", "--generations", "1", "--population", "4", "--trial-time", "1", "-q"]
    tiny += ["--workers", "1"]  # where the trials run does not change the steps
    cli("evolve", "quadruped", *tiny, "--engine", engine, option, 0.004, "-o", out, check=True)
    settings = json.loads((out / "checkpoint.json").read_text())["settings"]
    steps = (settings["crosscheck_step"], settings["trial"]["numerics"].get("max_step"))
    assert steps == expected  # the other keeps its default; Box2D has no such step
    proc = cli("evolve", "--resume", out, "--generations", "2", option, 0.002)
    assert_clean_error(proc, f"made with {option} 0.004, not 0.002")
    other = "--crosscheck-step" if option == "--reference-step" else "--reference-step"
    proc = cli("evolve", "--resume", out, "--generations", "2", other, 0.004)
    assert_clean_error(proc, f"{other}: ")
    again = ["--generations", "2", option, 0.004, "--workers", "1", "-q"]
    cli("evolve", "--resume", out, *again, check=True)


def test_no_periodic_turns_the_shortcut_off_and_resume_holds_to_it(tmp_path, cli):
    """--no-periodic: the run's trials are simulated to their end (the checkpoint says so), and
    --resume refuses the other setting."""
    out = tmp_path / "run"
    tiny = ["-e", "3", "--generations", "1", "--population", "4", "--trial-time", "1", "-q"]
    cli("evolve", "quadruped", *tiny, "--workers", "1", "--no-periodic", "-o", out, check=True)
    settings = json.loads((out / "checkpoint.json").read_text())["settings"]
    assert settings["trial"]["engine"] == "box2d3" and settings["trial"]["periodic"] is False
    proc = cli("evolve", "--resume", out, "--generations", "2", "--periodic")
    assert_clean_error(proc, "made with --no-periodic, not --periodic")


@pytest.mark.parametrize("command", ["evolve", "explore"])
def test_resume_of_a_missing_folder_or_a_file_is_one_line(tmp_path, command, cli):
    """The folder is checked and locked before its checkpoint is read."""
    (tmp_path / "file").write_text("x")
    for path in (tmp_path / "nosuch", tmp_path / "file"):
        assert_clean_error(cli(command, "--resume", path), f"--resume {path}: no such folder")
