"""Hostile input to compare, import/export, show and watch (issue 20, item 6): each case is a
real file given to the real command (in process, through the command's own runner: the `cli`
fixture), and must end in one `error:` line naming the file or option, exit status 2, no
traceback, no hang (a SIGALRM bound) and nothing written."""

from __future__ import annotations

import csv
import json
import os
import re
import subprocess
from pathlib import Path

import pytest

#: Seconds a refusal may take; every refusal here is immediate (well under a second in process
#: on the loaded 2-core machine), so reaching this is a hang.
REFUSAL_TIMEOUT = 60


def refused(proc: subprocess.CompletedProcess, *needles: str) -> None:
    """Exit 2 with error lines only, each needle in them, and no traceback."""
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines and all(line.startswith("error: ") for line in lines), proc.stderr
    for needle in needles:
        assert needle in proc.stderr, (needle, proc.stderr)


# ------------------------------------------------------------------------------------ compare
def _run_folder(folder: Path) -> Path:
    """The three files `compare` reads, as `morpho evolve` writes them (two generations)."""
    folder.mkdir()
    rows = [
        {"generation": 0, "best": 0.25, "mean": 0.1, "std": 0.05, "best_class": "crawl"},
        {"generation": 1, "best": 0.5, "mean": 0.2, "std": 0.1, "best_class": "walk"},
    ]
    with (folder / "history.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    (folder / "run.json").write_text(json.dumps({"generations": 2, "seed": 1}))
    (folder / "best.json").write_text(json.dumps({"generation": 1, "behaviour": {"class": "walk"}}))
    return folder


def test_compare_reads_a_well_formed_folder(tmp_path, cli):
    """The folder the hostile cases below break is itself accepted."""
    run = _run_folder(tmp_path / "good")
    proc = cli("compare", run, "-o", tmp_path / "cmp", timeout=REFUSAL_TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "cmp" / "compare.md").is_file()


def _fifo(path: Path) -> None:
    path.unlink()
    os.mkfifo(path)


def _dev_zero(path: Path) -> None:
    path.unlink()
    path.symlink_to("/dev/zero")


def _deep(path: Path) -> None:
    path.write_text("[" * 100_000 + "]" * 100_000)


def _large(path: Path) -> None:
    """A valid file padded past 16 MiB (trailing whitespace, so only its size is wrong)."""
    with path.open("a") as f:
        f.write(" " * (17 * 2**20))


def _sparse_100mb(path: Path) -> None:
    with path.open("r+b") as f:
        f.truncate(100 * 10**6)


@pytest.mark.parametrize(
    ("name", "damage", "reason"),
    [
        ("history.csv", _fifo, "not a regular file (a FIFO)"),
        ("run.json", _fifo, "not a regular file (a FIFO)"),
        ("best.json", _fifo, "not a regular file (a FIFO)"),
        ("history.csv", _dev_zero, "not a regular file (a device or socket)"),
        ("best.json", _dev_zero, "not a regular file (a device or socket)"),
        ("run.json", _deep, "JSON nested 100000 levels deep"),
        ("best.json", _deep, "JSON nested 100000 levels deep"),
        ("history.csv", _large, "file is larger than 16 MiB"),
        ("run.json", _large, "file is larger than 16 MiB"),
        ("best.json", _sparse_100mb, "file is larger than 16 MiB"),
    ],
    ids=lambda v: getattr(v, "__name__", str(v))[:24],
)
def test_compare_refuses_a_hostile_run_file_at_once(tmp_path, name, damage, reason, cli):
    """A FIFO (blocked for ever before), /dev/zero (MemoryError), a 100,000-deep run.json
    (RecursionError), 17 MiB and 100 MB files (read in full) are refused, naming the file."""
    run = _run_folder(tmp_path / "run")
    damage(run / name)
    proc = cli("compare", run, "-o", tmp_path / "cmp", timeout=REFUSAL_TIMEOUT)
    refused(proc, f"{run / name}: {reason}")
    assert not (tmp_path / "cmp").exists()


def test_compare_refuses_a_history_that_is_not_utf8(tmp_path, cli):
    run = _run_folder(tmp_path / "run")
    (run / "history.csv").write_bytes(b"generation,best,mean\n0,\xff\xfe,0\n")
    refused(
        cli("compare", run, "-o", tmp_path / "cmp", timeout=REFUSAL_TIMEOUT),
        f"{run / 'history.csv'}: not UTF-8",
    )


# ------------------------------------------------------------------------ import and export
SODA = Path(__file__).parent / "data" / "soda"
QUADRUPED = Path(__file__).parents[1] / "morpho" / "morphologies" / "quadruped.json"
HEAD = (
    '<model><environment gravity="0.3" friction="0.02" springyness="0.3"/>'
    '<wave amplitude="0.5" phase="0" speed="0.01"/>'
)


@pytest.mark.parametrize("value", ["inf", "1e300", "nan", "-1", "0"])
@pytest.mark.parametrize("option", ["--scale", "--mass", "--radius", "--frame-rate"])
def test_import_refuses_a_unit_out_of_its_range(tmp_path, option, value, cli):
    """inf and 1e300 were ValueError / OverflowError tracebacks with exit 1."""
    out = tmp_path / "w.json"
    refused(
        cli("import", SODA / "worm.xml", "-o", out, option, value, timeout=REFUSAL_TIMEOUT),
        f"error: {option}: ",
    )
    assert not out.exists()


@pytest.mark.parametrize("value", ["inf", "1e300"])
@pytest.mark.parametrize("option", ["--scale", "--frame-rate"])
def test_export_refuses_a_unit_out_of_its_range(tmp_path, option, value, cli):
    out = tmp_path / "q.xml"
    refused(
        cli("export", QUADRUPED, "-o", out, option, value, timeout=REFUSAL_TIMEOUT),
        f"error: {option}: ",
    )
    assert not out.exists()


def test_import_refuses_fullwidth_digits(tmp_path, cli):
    """x="３００" was read as 300 (float() and `\\d` take every Unicode digit)."""
    path = tmp_path / "wide.xml"
    path.write_text(
        HEAD + '<nodes><mass id="m0" x="３００" y="400"/><mass id="m1" x="100" y="400"/></nodes>'
        '<links><spring a="m0" b="m1" restlength="200"/></links></model>',
        encoding="utf-8",
    )
    refused(
        cli("import", path, "-o", tmp_path / "o.json", timeout=REFUSAL_TIMEOUT),
        "@x: '３００' is not a number",
    )


def test_import_names_a_robot_after_a_long_stem_cut_to_the_name_limit(tmp_path, cli):
    """A stem over 100 characters was refused for the name it would give."""
    path = tmp_path / ("w" * 150 + ".xml")
    path.write_bytes((SODA / "worm.xml").read_bytes())
    out = tmp_path / "long.json"
    proc = cli("import", path, "-o", out, timeout=REFUSAL_TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(out.read_text())["name"] == "w" * 100
    assert cli("validate", out).returncode == 0


def test_import_names_a_robot_after_a_stem_with_control_characters(tmp_path, cli):
    """A control character in the file's name was refused in the description it would give."""
    path = tmp_path / "a\x01b\nc.xml"
    path.write_bytes((SODA / "worm.xml").read_bytes())
    out = tmp_path / "ctrl.json"
    proc = cli("import", path, "-o", out, timeout=REFUSAL_TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.read_text())
    assert data["name"] == "a_b_c" and "a_b_c.xml" in data["description"]


def test_import_refuses_more_links_than_a_morphology_at_once(tmp_path, cli):
    """20,001 links took 80 s before the morphology's limit refused them; now counted as they
    are parsed. Bound: the refusal takes well under REFUSAL_TIMEOUT (about 3 s here)."""
    masses = "".join(
        f'<mass id="m{i}" x="{10 + i % 100 * 5}" y="{100 + i // 100 * 5}"/>' for i in range(400)
    )
    links = "".join(
        f'<spring a="m{i % 400}" b="m{(i * 7 + 1) % 400}" restlength="5"/>' for i in range(20_001)
    )
    path = tmp_path / "links.xml"
    path.write_text(f"{HEAD}<nodes>{masses}</nodes><links>{links}</links></model>")
    refused(
        cli("import", path, "-o", tmp_path / "o.json", timeout=REFUSAL_TIMEOUT),
        "more than 20000 <spring> and <muscle>",
    )


def test_import_refuses_more_masses_than_a_morphology(tmp_path, cli):
    masses = "".join(f'<mass id="m{i}" x="{i % 50 * 5}" y="{i // 50 * 5}"/>' for i in range(2001))
    path = tmp_path / "masses.xml"
    path.write_text(f"{HEAD}<nodes>{masses}</nodes></model>")
    refused(
        cli("import", path, "-o", tmp_path / "o.json", timeout=REFUSAL_TIMEOUT),
        "more than 2000 <mass> elements",
    )


def test_import_names_the_dialect_of_a_node_link_file(tmp_path, cli):
    """A <node>/<link> file was refused one missing element at a time with no hint."""
    path = tmp_path / "other.xml"
    path.write_text(
        '<model><nodes><node id="1" x="0" y="0"/><node id="2" x="1" y="0"/></nodes>'
        '<links><link a="1" b="2"/></links></model>'
    )
    refused(
        cli("import", path, "-o", tmp_path / "o.json", timeout=REFUSAL_TIMEOUT),
        "another spring-mass XML dialect",
    )


def test_export_writes_the_shortest_decimals(tmp_path, cli):
    """36.00000000000001 and the like were written with their float noise."""
    out = tmp_path / "q.xml"
    assert cli("export", QUADRUPED, "-o", out, timeout=REFUSAL_TIMEOUT).returncode == 0
    text = out.read_text()
    assert 'restlength="36"' in text and 'width="640"' in text
    numbers = re.findall(r'="(-?[0-9.e+-]+)"', text)
    digits = [n.lstrip("-").split("e")[0].replace(".", "").lstrip("0") for n in numbers]
    assert numbers and max(len(d) for d in digits) <= 9


def _near_dbl_max(tmp_path: Path, name: str, change, cli) -> Path:
    data = json.loads(QUADRUPED.read_text())
    change(data)
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(data))
    assert cli("validate", path).returncode == 0  # valid, so it must export or be refused
    return path


NEAR_DBL_MAX = {
    "field": lambda d: d["environment"]["field"].update(x_max=1.7e308),
    "gravity": lambda d: d["environment"].update(gravity=[0, -1.7e308]),
    "drag": lambda d: d["environment"].update(drag=1.7e308),
    "spring_constant": lambda d: d.update(spring_constant=1.7e308),
}


@pytest.mark.parametrize("field", sorted(NEAR_DBL_MAX))
def test_export_of_a_field_near_dbl_max_is_refused_naming_it(tmp_path, field, cli):
    """width="inf" was written, which import refuses."""
    path = _near_dbl_max(tmp_path, field, NEAR_DBL_MAX[field], cli)
    out = tmp_path / "x.xml"
    proc = cli("export", path, "-o", out, timeout=REFUSAL_TIMEOUT)
    if field == "spring_constant":  # 1.7e308 N/m / (0.1 kg * 3600 / s^2) is finite: written
        assert proc.returncode == 0, proc.stderr
        assert (
            cli("import", out, "-o", tmp_path / "back.json", timeout=REFUSAL_TIMEOUT).returncode
            == 0
        )
    else:
        refused(proc, f"{path}: $.environment.{field}: too large to export")
        assert not out.exists()
