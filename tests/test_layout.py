"""The package's shape: every module imports alone in a fresh interpreter (no import cycle), its
imports point down the README's layout table, and that table lists exactly the modules there are;
no function in morpho/ is longer than `MAX_FUNCTION_LINES` and cli/ stays thin (issue 23; the
cyclomatic complexity is ruff's C901, configured in pyproject.toml).
"""

from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "morpho"


def modules() -> list[str]:
    """Every module of the package, as a dotted name (packages by their __init__)."""
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        out.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return out


def layout_rows() -> list[list[str]]:
    """The README's layout table: per row, the paths of its first column (`morpho/x.py`,
    `morpho/engines/`), in the table's order."""
    text = (ROOT / "README.md").read_text()
    table = text.split("## Layout", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in table.splitlines() if line.startswith("| `morpho/")]
    return [re.findall(r"`(morpho/[^`]*)`", row.split("|")[1]) for row in rows]


def row_of(module: str, rows: list[list[str]]) -> int | None:
    """Index of the README row that covers `module` (None for the package itself)."""
    if module in ("morpho", "morpho.__main__"):
        return None
    path = module.replace(".", "/")
    for i, row in enumerate(rows):
        for entry in row:
            if entry in (f"{path}.py", f"{path}/__init__.py") or (
                entry.endswith("/") and (path + "/").startswith(entry)
            ):
                return i
    raise AssertionError(f"{module} is not in the README's layout table")


def test_the_layout_table_matches_the_tree():
    rows = layout_rows()
    for module in modules():
        row_of(module, rows)  # every module is listed
    for entry in (e for row in rows for e in row):
        assert (ROOT / entry).exists(), f"the README lists {entry}, which does not exist"


#: The third-party modules morpho's modules import at module level (the optional bindings
#: among them when installed), and what `import pydantic` defers to first use.
THIRD_PARTY = (
    "numpy",
    "pydantic",
    "pydantic.main",
    "pydantic.dataclasses",
    "pydantic.fields",
    "pydantic_core",
    "typer",
    "typer.main",
    "rich",
    "numba",
    "Box2D",
    "pyb2d3",
    "pymunk",
    "pymunk.batch",
    "defusedxml.ElementTree",
)

#: One fresh interpreter (no morpho module loaded) that forks a child per module: the child
#: imports the module alone and reports the morpho modules it then holds. The third-party
#: packages morpho imports at module level (`THIRD_PARTY`, sys.argv[1]) are loaded once before
#: the forks (20% of the children's CPU time measured): they hold no morpho module, so a child
#: loads exactly the morpho modules a fresh interpreter importing the module would.
_IMPORT_EACH_ALONE = """
import importlib, json, os, sys
for name in sys.argv[1].split(","):  # morpho's module-level third-party imports, once
    try:
        importlib.import_module(name)
    except ImportError:  # an optional binding that is not installed
        pass
assert not [m for m in sys.modules if m.split(".")[0] == "morpho"]
names, running = sys.argv[2:], {}

def start(module):
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: import the module alone, report, exit without clean-up
        os.close(r)
        try:
            __import__(module)
            report = {"loaded": sorted(m for m in sys.modules if m.split(".")[0] == "morpho")}
        except BaseException as e:
            report = {"error": f"{type(e).__name__}: {e}"}
        os.write(w, json.dumps(report).encode())
        os._exit(0)
    os.close(w)
    running[pid] = (module, r)

results = {}
while names or running:
    while names and len(running) < 2:  # two at a time: the two cores
        start(names.pop(0))
    pid, _ = os.wait()
    module, r = running.pop(pid)
    with os.fdopen(r) as f:
        results[module] = json.loads(f.read() or '{"error": "the child died"}')
print(json.dumps(results))
"""


def _loaded_alone(names: list[str]) -> dict[str, list[str]]:
    """Per module, the morpho modules loaded by importing it alone (a forked child each)."""
    proc = subprocess.run(
        [sys.executable, "-c", _IMPORT_EACH_ALONE, ",".join(THIRD_PARTY), *names],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr
    results = json.loads(proc.stdout.splitlines()[-1])
    for module, report in results.items():
        assert "error" not in report, f"import {module} alone fails: {report['error']}"
    return {module: report["loaded"] for module, report in results.items()}


@pytest.mark.slow
def test_every_module_imports_alone_and_only_what_is_above_it():
    """A forked child of one fresh interpreter per module: a cycle
    shows as a 'partially initialized module' error; an import pointing up the table shows as
    a module of a later row among those loaded."""
    rows = layout_rows()
    names = [m for m in modules() if m != "morpho.__main__"]  # __main__ runs the CLI
    loaded = _loaded_alone(names)
    for module, deps in loaded.items():
        own = row_of(module, rows)
        for dep in deps:
            theirs = row_of(dep, rows)
            if own is not None and theirs is not None:
                assert theirs <= own, f"{module} (row {own}) loads {dep} (row {theirs}) below it"


#: Issue 23: around a hundred lines is where a reader stops holding a function in mind.
MAX_FUNCTION_LINES = 120
#: Issue 23: cli/ is argument parsing, messages and calls into the library.
MAX_CLI_LINES = 1800
#: Issue 23: functions still over MAX_FUNCTION_LINES, exempt until they are split: none now
#: (the `explore` command was the last, split into morpho/apps/explore_run.py as evolve's was into
#: morpho/apps/evolve_run.py).
RESERVED: tuple[str, ...] = ()


def reserved(path: str) -> bool:
    return any(
        path == entry or (entry.endswith("/") and path.startswith(entry)) for entry in RESERVED
    )


def function_lengths() -> list[tuple[int, str]]:
    """(lines, "file:line name") of every function and method in morpho/, decorators aside."""
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                assert node.end_lineno is not None
                where = f"{path.relative_to(ROOT).as_posix()}:{node.lineno} {node.name}"
                out.append((node.end_lineno - node.lineno + 1, where))
    return out


def test_no_function_in_the_package_is_over_120_lines():
    long = [
        f"{where} ({n} lines)"
        for n, where in function_lengths()
        if n > MAX_FUNCTION_LINES and not reserved(where.split(":")[0])
    ]
    assert not long, f"longer than {MAX_FUNCTION_LINES} lines: split them by job: {long}"


def cli_lines() -> int:
    return sum(len(p.read_text().splitlines()) for p in (PACKAGE / "cli").glob("*.py"))


#: What cli/ has today, so that it cannot grow while it is above MAX_CLI_LINES.
CLI_LINES_TODAY = 1840  # 2,082 - the options declared by what they set (cli/options.py), etc.


def test_the_command_line_does_not_grow():
    assert cli_lines() <= CLI_LINES_TODAY, (
        "cli/ grew: put what is not parsing or talking in the library"
    )


@pytest.mark.xfail(
    strict=True,
    reason="issue 23: cli/ is 1,840 lines of option declarations, help, parsing and printing",
)
def test_the_command_line_is_thin():
    assert cli_lines() <= MAX_CLI_LINES
