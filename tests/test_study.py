"""`morpho study PLAN` on tiny plans (seconds): the plan's validation (every class of bad plan is
one line naming the file and the TOML key, exit 2, nothing written), caching (a second run
runs nothing), resume (an interrupted study finishes where it stopped), and the report (every
reading present, the claims judged, unfinished readings shown as not run yet)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from morpho.apps.study import BEHAVIOUR_CLAIM, load_plan, plan_schema, study
from morpho.cli import app

runner = CliRunner()

#: Two readings (drag 0 and sodaplay's) of the bundled quadruped, experiment 3, 2 seeds, a
#: tiny size: four runs of about a second each on the reference.
TINY = """
name = "tiny"
engine = "reference"
experiments = [3]
seeds = 2

[size]
generations = 2
population = 4
trial_time = 1.0

[axes.drag.none]
drag = 0.0
[axes.drag.soda]
drag = 0.158
"""

DOCS = Path(__file__).parents[1] / "docs" / "study"


def _plan(tmp_path: Path, text: str = TINY, name: str = "plan.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _invoke(*args):
    result = runner.invoke(app, ["study", *map(str, args)])
    assert "Traceback" not in result.output
    return result


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The tiny plan run once by the command (output piped: a line per run)."""
    root = tmp_path_factory.mktemp("study")
    plan = _plan(root)
    out = root / "out"
    result = _invoke(plan, "--out", out, "--parallel-runs", "1")
    assert result.exit_code == 0, result.output
    return plan, out, result.output


def test_the_command_talks_and_writes_every_run(tiny):
    plan, out, output = tiny
    lines = output.splitlines()
    assert lines[0].startswith("study tiny (") and "2 readings" in lines[0]
    assert "4 runs on reference, 0 finished, 4 to run" in lines[0]
    runs = [line for line in lines if line.startswith("run ")]
    assert sorted(r.split(":")[0] for r in runs) == [f"run {i}/4" for i in range(1, 5)]
    for reading in ("none", "soda"):
        for seed in (0, 1):
            folder = out / reading / "reference" / "exp3" / f"seed{seed}"
            assert {"result.json", "best.json", "history.csv", "population.json"} <= {
                p.name for p in folder.iterdir()
            }
    # The drag of each reading is the one its runs evolved with.
    soda = json.loads((out / "soda" / "reference" / "exp3" / "seed0" / "best.json").read_text())
    assert soda["morphology"]["environment"]["drag"] == 0.158


def test_the_report_has_every_reading_and_judges_the_claims(tiny):
    plan, out, _ = tiny
    text = (out / "report.md").read_text()
    summary = json.loads((out / "summary.json").read_text())
    assert [r["reading"] for r in summary["readings"]] == ["none", "soda"]
    # Which claims depend on which reading: each judged claim's readings, from summary.json.
    assert "Of the 2 readings with every run finished (of 2):" in text
    claim = "exp. 3 final average about 0.97"
    held = [r["reading"] for r in summary["readings"] if r["claims"][claim]["holds"]]
    failed = [r["reading"] for r in summary["readings"] if r["claims"][claim]["holds"] is False]
    every = "every one" if not failed else ", ".join(held) or "none"
    assert f"| {claim} | {every} | {', '.join(failed) or 'none'} |" in text
    assert "| exp. 2 ends above exp. 1 | not judged | not judged |" in text
    for r in summary["readings"]:
        assert r["runs"] == r["of"] == 2
        claims = r["claims"]
        assert claims["exp. 2 ends above exp. 1"] == {
            "verdict": "not judged: the plan has no experiment 1 or 2",
            "holds": None,
        }
        exp3 = claims["exp. 3 final average about 0.97"]
        word = "holds" if exp3["holds"] else "does not"
        assert f": {word} (margin " in exp3["verdict"] and "seeds' sd" in exp3["verdict"]
        assert claims["exp. 4 final average near 0.6"]["verdict"].startswith("not judged")
        typical = claims["typical behaviours jump, crawl, walk, run"]
        assert typical["holds"] is not None and "exp. 3: " in typical["verdict"]
        judged = sum(c["holds"] is not None for c in claims.values())
        holding = sum(c["holds"] is True for c in claims.values())
        assert f"| {r['runs']} of {r['of']} | " in text
        assert f" | {holding} of {judged} judged |" in text
    for reading in ("none", "soda"):
        assert f"## {reading}" in text
        assert (out / f"typical_{reading}_exp3.png").stat().st_size > 1000
        assert (out / f"fitness_{reading}_exp3.png").exists()
    assert "far below the paper's size" in text
    assert "perturbation spread" in text and "spread " in text


def test_a_second_run_runs_nothing(tiny, tmp_path):
    plan, out, _ = tiny
    copy = tmp_path / "out"
    shutil.copytree(out, copy)
    results = sorted(copy.glob("*/reference/exp3/seed*/result.json"))
    before = [p.stat().st_mtime_ns for p in results]
    result = _invoke(plan, "--out", copy)
    assert result.exit_code == 0, result.output
    assert "4 finished, 0 to run" in result.output.splitlines()[0]
    assert result.output.count("read back") == 4
    assert [p.stat().st_mtime_ns for p in results] == before


def test_an_interrupted_study_resumes_where_it_stopped(tiny, tmp_path):
    """Interrupted after its first run, a study keeps that run and runs only the rest."""
    plan, _, _ = tiny
    sp = load_plan(plan)
    out = tmp_path / "out"
    seen = []

    def stop_after_one(cell, result, cached, done, total):
        seen.append(cached)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        study(sp, out, 1, on_done=stop_after_one)
    finished = sorted(out.glob("*/reference/exp3/seed*/result.json"))
    assert len(finished) == 1 and seen == [False]
    first = finished[0].stat().st_mtime_ns
    report = _invoke(plan, "--out", out, "--report-only")
    assert report.exit_code == 0, report.output
    text = (out / "report.md").read_text()
    assert "**Not run yet.**" in text  # the reading with no finished run is there, not dropped
    assert "Runs finished: 1 of 2." in text
    events = []
    study(sp, out, 1, on_done=lambda *e: events.append(e[2]))
    assert events == [True, False, False, False]  # the first read back, three run
    assert finished[0].stat().st_mtime_ns == first
    assert len(list(out.glob("*/reference/exp3/seed*/result.json"))) == 4


def test_a_changed_variant_is_refused_not_replaced(tiny, tmp_path):
    """The cache key holds the robot's digest: the same reading name with another drag is
    another run, and the folder holding the old one is refused, not overwritten."""
    plan, out, _ = tiny
    copy = tmp_path / "out"
    shutil.copytree(out, copy)
    changed = _plan(tmp_path, TINY.replace("drag = 0.158", "drag = 0.3"))
    result = _invoke(changed, "--out", copy)
    assert result.exit_code == 2
    assert "soda/reference/exp3/seed0: holds a finished run of other settings" in result.output
    assert "robot_sha256" in result.output


BAD_PLANS = {
    "unknown top-level key": ("colour = 3\n" + TINY, "plan.toml: colour: unknown key"),
    "unknown variant key": (
        TINY.replace("drag = 0.0", "dragg = 0.0"),
        "plan.toml: axes.drag.none.dragg: unknown key",
    ),
    "negative drag": (
        TINY.replace("drag = 0.0", "drag = -1.0"),
        "plan.toml: axes.drag.none.drag: Input should be greater than or equal to 0",
    ),
    "unknown altitude reading": (
        TINY + '[axes.alt.x]\naltitude = "height"\n',
        "plan.toml: axes.alt.x.altitude: Input should be 'altitude' or 'altitude_strict'",
    ),
    "a variant that makes an invalid robot": (
        TINY + "[axes.shape.flat]\npositions_scale = 1e-9\n",
        "plan.toml: axes.drag.none, axes.shape.flat: makes an invalid robot:",
    ),
    "a missing robot file": (
        TINY + '[axes.shape.gone]\nrobot = "robots/gone.json"\n',
        "plan.toml: axes.shape.gone.robot: ",
    ),
    "population of one": (
        TINY.replace("population = 4", "population = 1"),
        "plan.toml: size.population: Input should be greater than or equal to 2",
    ),
    "no generation": (
        TINY.replace("generations = 2", "generations = 0"),
        "plan.toml: size.generations: Input should be greater than or equal to 1",
    ),
    "a trial of too many steps": (
        TINY.replace("trial_time = 1.0", "trial_time = 900000.0"),
        "plan.toml: size.trial_time: ",
    ),
    "generations as text": (
        TINY.replace("generations = 2", 'generations = "2"'),
        "plan.toml: size.generations: Input should be a valid integer",
    ),
    "no experiment": (
        TINY.replace("experiments = [3]", "experiments = []"),
        "plan.toml: experiments: List should have at least 1 item",
    ),
    "an unknown engine": (
        TINY.replace('engine = "reference"', 'engine = "fast"'),
        "plan.toml: engine: ",
    ),
    "two axes override one field": (
        TINY + "[axes.more.x]\ndrag = 1.0\n",
        "plan.toml: axes.more: overrides drag, which axis drag already does",
    ),
    "invalid TOML": (TINY + "[size\n", "plan.toml: invalid TOML: "),
    "a confirmation on the grid's own engine": (
        TINY + '[confirm]\nengine = "reference"\n',
        "plan.toml: confirm: engine 'reference' is the grid's own",
    ),
    "an unknown key of the confirmation": (
        TINY + "[confirm]\nseed = 5\n",
        "plan.toml: confirm.seed: unknown key",
    ),
    "a confirmation on an unknown engine": (
        TINY + '[confirm]\nengine = "fast"\n',
        "plan.toml: confirm.engine: ",
    ),
    "a reading named like the study's own files": (
        TINY + "[axes.format.md]\n",
        "would look like one of the study's own files (*.md)",
    ),
}


@pytest.mark.parametrize("case", list(BAD_PLANS))
def test_a_bad_plan_is_one_line_before_any_run(case, tmp_path):
    text, needle = BAD_PLANS[case]
    plan = _plan(tmp_path, text)
    out = tmp_path / "out"
    result = _invoke(plan, "--out", out)
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    assert needle in lines[0], lines[0]
    assert str(tmp_path) in lines[0]  # the file is named by its path
    assert not out.exists()


def test_a_missing_plan_file_is_one_line(tmp_path):
    result = _invoke(tmp_path / "nope.toml")
    assert result.exit_code == 2 and "nope.toml: " in result.output
    result = _invoke()
    assert result.exit_code == 2 and "error: Missing argument 'PLAN'" in result.output


def test_the_first_plan_is_valid_and_full_size():
    """docs/study/plan.toml: 3 geometries x 2 drags x 2 tasks x 2 altitudes, experiments 3
    and 4, 5 seeds, Table 3's size."""
    sp = load_plan(DOCS / "plan.toml")
    assert len(sp.readings) == 24
    assert sp.plan.experiments == [3, 4] and sp.plan.seeds == 5
    assert (sp.plan.size.generations, sp.plan.size.population) == (100, 100)
    assert len(sp.jobs(Path("x"))) == 240
    names = {r.name for r in sp.readings}
    assert "today.none.goal3m.graded" in names and "half.soda.goal8m.strict" in names
    far = next(r for r in sp.readings if r.variants["task"] == "goal8m")
    assert far.robot.environment.goal.x_min == pytest.approx(8.0)
    strict = next(r for r in sp.readings if r.variants["altitude"] == "strict")
    assert strict.cells(sp.plan)[0].prepared().environment.fitness == (
        "distance",
        "altitude_strict",
    )
    # The confirmation: the default engine, 5 seeds, on the chosen reading's robot.
    assert sp.plan.confirm is not None and sp.plan.confirm.engine == "box2d3"
    jobs = sp.confirmation_jobs(Path("x"), strict)
    assert len(jobs) == 10 and {c.engine for c, _ in jobs} == {"box2d3"}
    assert jobs[0][0].key()["robot_sha256"] == strict.cells(sp.plan)[0].key()["robot_sha256"]


def test_the_schema_is_derived_and_the_help_has_an_example():
    schema = plan_schema()
    assert schema["additionalProperties"] is False and "axes" in schema["properties"]
    assert json.loads(_invoke("--schema").output)["title"] == "Plan"
    assert "Example: morpho study docs/study/plan.toml" in _invoke("--help").output


def _results(out: Path) -> dict[str, dict]:
    """Every run's result summary in `out` but its wall time, by run folder."""
    found = {}
    for path in sorted(out.glob("*/reference/exp3/seed*/result.json")):
        saved = json.loads(path.read_text())
        saved["result"].pop("wall_time_s")
        found[str(path.relative_to(out))] = saved
    return found


@pytest.mark.slow
def test_the_same_plan_gives_the_same_runs_on_a_pool_and_on_dask(tiny, tmp_path, dask_scheduler):
    """Reproducible: the tiny plan's runs, made one after another (the fixture), two at once
    in worker processes, and on a Dask cluster, are the same to the bit."""
    plan, out, _ = tiny
    sp = load_plan(plan)
    serial = _results(out)
    assert len(serial) == 4
    study(sp, tmp_path / "pool", 2)
    assert _results(tmp_path / "pool") == serial
    study(sp, tmp_path / "dask", 1, scheduler=dask_scheduler)
    assert _results(tmp_path / "dask") == serial


def test_a_study_into_another_plans_folder_is_refused(tiny, tmp_path):
    """The folder of plan "tiny" is not replaced by a plan of another name's report."""
    _, out, _ = tiny
    before = (out / "report.md").read_bytes()
    other = _plan(tmp_path, TINY.replace('name = "tiny"', 'name = "other"'))
    result = _invoke(other, "--out", out)
    assert result.exit_code == 2, result.output
    assert "holds the study 'tiny', not 'other'" in result.output
    assert (out / "report.md").read_bytes() == before


#: TINY with a confirmation on box2d3: once both readings have run, the chosen one runs again
#: on box2d3 (one seed) and its final population's accuracy is measured.
CONFIRMED = TINY + '\n[confirm]\nengine = "box2d3"\nseeds = 1\n'


@pytest.fixture(scope="module")
def confirmed(tiny, tmp_path_factory):
    """The tiny plan's finished grid (a copy of `tiny`'s folder, read back) with a
    confirmation added to its plan, as a user adds one once the grid has run."""
    root = tmp_path_factory.mktemp("confirmed")
    plan = _plan(root, CONFIRMED)
    out = root / "out"
    shutil.copytree(tiny[1], out)
    result = _invoke(plan, "--out", out, "--parallel-runs", "2")
    assert result.exit_code == 0, result.output
    return plan, out, result.output


def test_the_confirmation_runs_the_reading_the_rule_chooses(confirmed):
    """The rule: of the readings whose typical behaviours are the paper's, the fewest variants
    changed from each axis's first, then the grid's order (if none: the most claims holding,
    ties the same way); checked against the report's own per-reading claims in summary.json."""
    _, out, output = confirmed
    summary = json.loads((out / "summary.json").read_text())["readings"]
    holding = {r["reading"]: sum(c["holds"] is True for c in r["claims"].values()) for r in summary}
    behaves = {r["reading"]: r["claims"][BEHAVIOUR_CLAIM]["holds"] is True for r in summary}
    changed = {"none": 0, "soda": 1}  # drag.none is the axis's first variant
    if any(behaves.values()):
        expected = min((r for r in behaves if behaves[r]), key=lambda r: (changed[r], r != "none"))
    else:
        expected = min(holding, key=lambda r: (-holding[r], changed[r], r != "none"))
    report = (out / "report.md").read_text()
    assert "## Confirmation on box2d3" in report
    assert f"Chosen: **{expected}**." in report
    folder = out / expected / "box2d3" / "exp3" / "seed0"
    assert (folder / "result.json").is_file()
    assert not (out / ({"none", "soda"} - {expected}).pop() / "box2d3").exists()
    assert "box2d3: final average" in output  # the confirmation's run talks like the grid's
    assert f"confirmation: {expected} on box2d3, 1 runs" in output
    assert "measuring every individual of their final populations" in output
    # Both engines side by side: the reading's grid runs and its confirmation.
    assert "| 3 | reference | 2 |" in report and "| 3 | box2d3 | 1 |" in report


def test_every_individual_of_the_confirmed_population_is_measured(confirmed):
    from morpho.apps.study import gap_summary

    _, out, _ = confirmed
    report = (out / "report.md").read_text()
    folder = next((out).glob("*/box2d3/exp3/seed0"))
    record = json.loads((folder / "accuracy.json").read_text())
    result = json.loads((folder / "result.json").read_text())
    individuals = record["individuals"]
    assert len(individuals) == len(result["result"]["genomes"]) == 4
    assert [i["fitness"] for i in individuals] == result["result"]["fitness"]
    for i in individuals:
        assert 0.0 <= i["reference_fitness"] <= 1.0 and i["chaos_change"] >= 0.0
        assert i["chaotic"] == (i["chaos_change"] > 0.05)
    gaps = gap_summary(individuals)
    assert sum(g["n"] for g in gaps.values()) == 4
    unconverged, chaotic = gaps["unconverged"]["n"], gaps["chaotic"]["n"]
    assert unconverged == sum(not i["reference_converged"] for i in individuals)
    assert f"| 3 | 4 | {unconverged} | {chaotic} | " in report
    assert record["key"]["fine_step"] == 1 / 1920 and record["key"]["truth_step"] == 1 / 7680


def test_a_finished_confirmation_is_read_back_not_rerun(confirmed, tmp_path):
    plan, out, _ = confirmed
    copy = tmp_path / "out"
    shutil.copytree(out, copy)
    folder = next(copy.glob("*/box2d3/exp3/seed0"))
    before = {p.name: p.stat().st_mtime_ns for p in folder.iterdir()}
    result = _invoke(plan, "--out", copy)
    assert result.exit_code == 0, result.output
    assert "0 to run" in result.output.splitlines()[0]
    assert {p.name: p.stat().st_mtime_ns for p in folder.iterdir()} == before


def test_the_rule_prefers_the_paper_s_behaviours_then_the_simplest(monkeypatch):
    """choose() on readings whose claims are given: a walker beats a reading holding more of
    the other claims; among walkers the fewest changes win; with no walker, the most claims,
    then the fewest changes, then the grid's order; nothing until every reading has run."""
    from morpho.apps import study as st

    plan = st.Plan.model_validate(
        {"name": "p", "experiments": [3, 4], "axes": {"a": {"x": {}, "y": {}, "z": {}}}}
    )

    def readings(claims: dict[str, tuple[bool, int]], done: int = 10) -> list:
        out = []
        for name, (walks, others) in claims.items():
            reading = st.Reading(name, {"a": name}, None, "altitude", 100.0)  # type: ignore[arg-type]
            out.append(st._ReadingRuns(reading, done, 10, (walks, others)))  # type: ignore[arg-type]
        return out

    def claims(stats, plan, engine=None):
        walks, others = stats
        return [(BEHAVIOUR_CLAIM, "", walks)] + [("c", "", True)] * others

    monkeypatch.setattr(st, "_claims", claims)
    chosen, ranked = st.choose(readings({"x": (False, 2), "y": (True, 0), "z": (True, 1)}), plan)
    assert chosen.reading.name == "y" and [r[0].reading.name for r in ranked] == ["y", "z", "x"]
    chosen, _ = st.choose(readings({"x": (False, 1), "y": (False, 2), "z": (False, 2)}), plan)
    assert chosen.reading.name == "y"
    chosen, _ = st.choose(readings({"x": (True, 0), "y": (True, 0), "z": (False, 0)}, 9), plan)
    assert chosen is None
