"""`morpho reproduce` on a tiny configuration (seconds): every file of the report is written and
the report sets each checked claim beside the paper's."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from morpho.apps.reproduce import ReproduceSettings, reproduce
from morpho.cli import app

runner = CliRunner()


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """Eight tiny runs on two worker processes (about 20 s)."""
    out = tmp_path_factory.mktemp("repro")
    settings = ReproduceSettings(
        experiments=(1, 2, 3, 4), seeds=2, generations=2, population=4, trial_time=1.0, workers=2
    )
    return reproduce(settings, out)


@pytest.mark.slow
def test_report_files(report):
    out = report.parent
    names = {p.name for p in out.iterdir()}
    assert {"report.md", "summary.json", "behaviours.png"} <= names
    for e in (1, 2, 3, 4):
        assert {f"fitness_exp{e}.png", f"typical_exp{e}_box2d3.png"} <= names
        for seed in (0, 1):
            run = out / "box2d3" / f"exp{e}" / f"seed{seed}"
            assert {"history.csv", "best.json", "run.json", "population.json"} <= {
                p.name for p in run.iterdir()
            }


@pytest.mark.slow
def test_report_states_each_claim(report):
    text = report.read_text()
    summary = json.loads((report.parent / "summary.json").read_text())
    assert [c["claim"] for c in summary["checks"]] == [
        "exp. 2 ends above exp. 1",
        "exp. 3 final average",
        "exp. 4 final average",
    ]
    assert summary["engines"] == ["box2d3"]
    for c in summary["checks"]:
        assert list(c["morpho"]) == ["box2d3"]
        assert f"| {c['claim']} | {c['paper']} | {c['morpho']['box2d3']}" in text
    assert "## Where morpho disagrees with the paper" in text
    # Every final individual is classified: 2 seeds x population 4 per experiment.
    assert all(sum(c.values()) == 8 for c in summary["classes"]["box2d3"].values())
    # Every run's champions were cross-checked (box2d3 runs check every individual too).
    for e, row in summary["champions"]["box2d3"].items():
        assert row["crosschecked"] == row["champions"] >= 2, e
        assert row["chaos_tested"] == row["champions"], e


@pytest.mark.slow
def test_a_second_engine_into_the_same_folder_is_set_side_by_side(report, tmp_path):
    """The reference's runs of experiments 1 and 3 beside box2d3's: one report, both engines
    in every table where both ran, '—' where one did not, and each claim judged on each."""
    import shutil

    out = tmp_path / "both"
    shutil.copytree(report.parent, out)
    settings = ReproduceSettings(
        experiments=(1, 3),
        seeds=2,
        generations=2,
        population=4,
        trial_time=1.0,
        workers=1,
        engine="reference",
    )
    text = reproduce(settings, out).read_text()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["engines"] == ["box2d3", "reference"]  # the default engine first
    assert summary["seeds"] == {
        "box2d3": {"1": 2, "2": 2, "3": 2, "4": 2},
        "reference": {"1": 2, "3": 2},
    }
    assert "| exp | paper | box2d3 | reference |" in text
    assert "| 2 | above exp. 1 (Fig. 6) | " in text and " | — |" in text
    claims = {c["claim"]: c for c in summary["checks"]}
    assert list(claims["exp. 3 final average"]["agrees"]) == ["box2d3", "reference"]
    assert list(claims["exp. 4 final average"]["agrees"]) == ["box2d3"]
    # Where one engine did not run a claim's experiments, the verdict says so.
    exp4 = next(line for line in text.splitlines() if line.startswith("| exp. 4 final average"))
    assert exp4.endswith("(reference: not run) (too small a run to tell) |"), exp4
    for e in ("1", "3"):
        assert (out / f"typical_exp{e}_reference.png").exists()
        row = summary["champions"]["reference"][e]
        # On the reference nothing is cross-checked, but every champion is chaos-tested.
        assert row["crosschecked"] == row["flagged"] == 0
        assert row["chaos_tested"] == row["champions"] >= 2


def test_reproduce_command_bad_experiments(tmp_path):
    result = runner.invoke(app, ["reproduce", "--experiments", "1,7", "--out", str(tmp_path / "r")])
    assert result.exit_code == 2 and "--experiments" in result.output
    assert not (tmp_path / "r").exists()


def test_reproduce_command_refuses_a_foreign_folder(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    result = runner.invoke(app, ["reproduce", "--seeds", "1", "--out", str(tmp_path)])
    assert result.exit_code == 2 and "not empty" in result.output


@pytest.mark.slow
def test_a_restarted_reproduction_reuses_finished_runs(report):
    """Same folder, same settings: every run is read back, none simulated again."""
    out = report.parent
    result = out / "box2d3" / "exp1" / "seed0" / "result.json"
    before = result.stat().st_mtime_ns
    settings = ReproduceSettings(
        experiments=(1, 2, 3, 4), seeds=2, generations=2, population=4, trial_time=1.0, workers=1
    )
    report_before = (out / "report.md").read_bytes()
    summary_before = (out / "summary.json").read_bytes()
    calls = []
    reproduce(
        settings, out, lambda cell, r, cached, done, total: calls.append((cached, done, total))
    )
    assert result.stat().st_mtime_ns == before  # read back, not rewritten
    assert calls == [(True, i, 8) for i in range(1, 9)]
    # The report is written from what is on disk: the same, whoever wrote the runs.
    assert (out / "report.md").read_bytes() == report_before
    assert (out / "summary.json").read_bytes() == summary_before


def _no_constants(name: str) -> None:
    raise ValueError(f"{name} in summary.json")


@pytest.mark.slow
def test_copies_and_strays_in_the_folder_are_not_counted(report, tmp_path):
    """A copied seed folder, a stray file and folder, and a folder of the first reproductions'
    layout change no count; the old layout is named as not read; summary.json is strict JSON."""
    import shutil

    out = tmp_path / "r"
    shutil.copytree(report.parent, out)
    shutil.copytree(out / "box2d3" / "exp1" / "seed0", out / "box2d3" / "exp1" / "seed0-backup")
    (out / "box2d3" / "exp2" / "seed9").mkdir()
    (out / "box2d3" / "exp2" / "seed9" / "result.json").write_text('{"key": 3, "result": 4}')
    (out / "notes").mkdir()
    shutil.copytree(out / "box2d3" / "exp3", out / "exp3")  # the old layout
    settings = ReproduceSettings(
        experiments=(1,), seeds=2, generations=2, population=4, trial_time=1.0, workers=1
    )
    text = reproduce(settings, out).read_text()
    summary = json.loads((out / "summary.json").read_text(), parse_constant=_no_constants)
    assert summary["seeds"] == {"box2d3": {"1": 2, "2": 2, "3": 2, "4": 2}}
    assert "Not read: 2 run folder(s) of the first reproductions' layout" in text


def _tiny(out, *extra):
    """`morpho reproduce` of experiment 3 at a tiny size (about a second a run), piped."""
    args = ["reproduce", "--experiments", "3", "--seeds", "1", "--generations", "1"]
    args += ["--population", "4", "--trial-time", "1", "--engine", "reference", "--out", str(out)]
    return runner.invoke(app, [*args, *extra])


def test_a_run_of_another_size_is_refused_and_kept(tmp_path):
    """Issue 20, S4: a second reproduction of another size into the same --out used to replace
    the finished runs it overlapped and drop the others from report.md. Now it is refused
    (one line naming the run folder and the sizes), the first run is kept unchanged, and the
    report lists it."""
    out = tmp_path / "r"
    first = _tiny(out)
    assert first.exit_code == 0, first.output
    lines = first.output.splitlines()
    assert lines[0].startswith("reproducing experiments 3 × 1 seed(s) of quadruped on reference")
    assert lines[1].startswith("run 1/1: quadruped exp 3 seed 0 on reference: final average ")
    result = out / "reference" / "exp3" / "seed0" / "result.json"
    kept = result.read_bytes()
    second = _tiny(out, "--generations", "2")
    assert second.exit_code == 2
    assert "reference/exp3/seed0: holds a finished run of other settings" in second.output
    assert "generations 1 (this run: 2)" in second.output
    assert "Traceback" not in second.output
    assert result.read_bytes() == kept
    # The same size again: read back, nothing run.
    again = _tiny(out)
    assert again.exit_code == 0 and "read back" in again.output


def test_the_report_lists_finished_runs_of_other_sizes(tmp_path):
    """Runs of two sizes on two engines in one folder: each report is of its own size and
    lists the other size's runs instead of dropping them."""
    out = tmp_path / "r"
    assert _tiny(out).exit_code == 0
    other = _tiny(out, "--engine", "box2d3", "--generations", "2")
    assert other.exit_code == 0, other.output
    text = (out / "report.md").read_text()
    assert "## Other finished runs in this folder" in text
    assert (
        "- morphology quadruped, generations 1, population 4, trial time 1 s: reference exp. 3 × 1"
        in text
    )


@pytest.mark.parametrize("bad", ["1,,2", "1,", ",3", "3,3", "1;2", "１"])
def test_reproduce_command_refuses_malformed_experiments(bad, tmp_path):
    result = runner.invoke(app, ["reproduce", "--experiments", bad, "--out", str(tmp_path / "r")])
    assert result.exit_code == 2 and "--experiments" in result.output, result.output
    assert not (tmp_path / "r").exists()


def test_workers_is_the_deprecated_name_of_parallel_runs(tmp_path):
    result = _tiny(tmp_path / "r", "--workers", "1")
    assert result.exit_code == 0, result.output
    assert "warning: reproduce --workers is deprecated; use --parallel-runs" in result.output
    assert "--parallel-runs" in runner.invoke(app, ["reproduce", "--help"]).output


def test_a_result_cached_before_the_key_held_the_settings_is_its_cells_only_if_it_ran_them():
    """docs/reproduce's results were cached under keys of names and sizes only. The reference's
    read as today's cells (their run.json records today's defaults); box2d3's do not (the
    periodic shortcut is on by default since they ran), so a reproduction into that folder
    refuses instead of reading them back as today's. A new key holds the settings."""
    from pathlib import Path

    from morpho import bundled
    from morpho.apps.reproduce import Cell, read_result

    docs = Path(__file__).resolve().parents[1] / "docs" / "reproduce"
    robot = bundled.load("quadruped")
    for engine, expected in (("reference", True), ("box2d3", False)):
        folder = docs / engine / "exp3" / "seed0"
        held = read_result(folder)
        assert held is not None and "settings" not in held[0]
        assert Cell(robot, "quadruped", 3, 0, engine).ran_in(folder, held[0]) is expected
    cell = Cell(robot, "quadruped", 3, 0, "euler")
    assert cell.key()["settings"]["trial"]["numerics"]["max_step"] == 1 / 480
    assert cell.ran_in(docs, cell.key())


def test_a_named_robot_is_reproduced_and_an_edited_file_is_another_run(tmp_path):
    """ROBOT: the runs are of that robot (named in the lines and the report); a file's runs are
    cached under its digest too, so the file edited and run again into the same folder is
    refused as another run (never read back as the old one), and the same file again is read
    back."""
    robot = tmp_path / "low.json"
    robot.write_text(_bundled_text("quadruped_low"))
    out = tmp_path / "r"
    first = _tiny(out, str(robot))
    assert first.exit_code == 0, first.output
    assert f"of {robot} on reference" in first.output.splitlines()[0]
    assert f"Morphology `{robot}`" in (out / "report.md").read_text()
    key = json.loads((out / "reference" / "exp3" / "seed0" / "result.json").read_text())["key"]
    assert len(key["robot_sha256"]) == 64
    again = _tiny(out, str(robot))
    assert again.exit_code == 0 and "read back" in again.output, again.output
    robot.write_text(robot.read_text().replace('"drag": 0.158', '"drag": 0.2'))
    edited = _tiny(out, str(robot))
    assert edited.exit_code == 2, edited.output
    assert "holds a finished run of other settings" in edited.output
    assert "robot_sha256" in edited.output


def _bundled_text(name: str) -> str:
    from morpho.bundled import bundled_morphologies

    return bundled_morphologies()[name].read_text()


def test_a_robot_that_cannot_run_is_refused_before_any_folder_is_made(tmp_path):
    """An unknown name, and a file valid alone that leaves experiment 3 no gene (no muscles
    for phi and R): one line naming it (and the experiment), exit 2, no folder."""
    data = json.loads(_bundled_text("quadruped"))
    data["muscles"] = []
    still = tmp_path / "still.json"
    still.write_text(json.dumps(data))
    for robot, message in (
        ("nosuch", "no bundled morphology named 'nosuch'"),
        (str(still), f"{still} (--experiment 3): $.genes: leaves nothing to evolve"),
    ):
        result = _tiny(tmp_path / "r", robot)
        assert result.exit_code == 2 and message in result.output, result.output
        assert len(result.output.strip().splitlines()) == 1, result.output
        assert not (tmp_path / "r").exists()


def test_only_the_bundled_quadruped_is_keyed_by_its_name(tmp_path, monkeypatch):
    """A file named `quadruped` in the working folder is what `quadruped` loads there
    (docs/cli.md): it is not the bundled robot, so its runs are keyed by its digest too."""
    assert ReproduceSettings().is_the_quadruped()
    assert not ReproduceSettings(morphology="quadruped_low").is_the_quadruped()
    monkeypatch.chdir(tmp_path)
    (tmp_path / "quadruped").write_text(_bundled_text("quadruped_low"))
    assert not ReproduceSettings().is_the_quadruped()
    assert all(cell.pinned for cell, _ in ReproduceSettings(experiments=(3,)).jobs(tmp_path))
