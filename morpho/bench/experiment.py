"""`morpho bench experiment`: paper experiment 3 end to end, this code and the previous release's.

Each run is a real `morpho evolve quadruped -e 3` in a fresh process (its pool of workers
included), timed from outside: wall seconds, CPU seconds of the whole process tree
(`RUSAGE_CHILDREN`), trials per second (generations x population / wall; a genome repeated
within a generation is simulated once, so slightly fewer trials run than that), and the
resident memory of every process of the tree read from /proc every `POLL` seconds: the peak per
worker (VmHWM) and its growth from a third of the run to the end (VmRSS), which is zero when a
worker leaks nothing. The previous release (v0.1, commit `PREVIOUS_RELEASE`) is extracted from
git into a temporary folder and run the same way, with that folder first on PYTHONPATH; every
repeat runs every code path and worker count once, in turn, so that the machine's changing
load hits all of them alike. Parallel efficiency = wall(1 worker) / (W x wall(W workers)), W =
all cores, from the medians; CPU efficiency = cpu(1) / cpu(W), the part of it that does not
depend on other jobs sharing the cores (the pool's own cost).
"""

from __future__ import annotations

import csv
import io
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from .._files import read_text
from ..engines import DEFAULT_ENGINE, ENGINES, check_engine
from ..errors import MorphoError, SettingsError
from .common import Progress, load_average, simd_level, write_csv
from .fitness import default_label

__all__ = ["PREVIOUS_RELEASE", "check_commits", "check_step", "commit_options", "run"]

#: Version 0.1, the previous release: the last commit before the engine and speed issues.
PREVIOUS_RELEASE = "5cd4789"
#: Seconds between two reads of the process tree's memory.
POLL = 0.25
_ROOT = Path(__file__).resolve().parents[2]  # the checkout this package runs from


def _previous_release(commit: str, into: Path) -> tuple[Path | None, str]:
    """The morpho package of `commit` (any commit of this checkout) extracted into `into`, or
    None and why not."""
    try:
        into.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(
            ["git", "archive", commit, "morpho"], cwd=_ROOT, capture_output=True, check=True
        ).stdout
        subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    except (OSError, subprocess.CalledProcessError) as e:
        return None, f"{commit} not available from {_ROOT}: {e}"
    return into, ""


def check_step(engines: Sequence[str], reference_step: float | None) -> None:
    """SettingsError unless --reference-step, if given, has the reference among `engines`."""
    if reference_step is not None and check_engine() not in engines:
        raise SettingsError(
            f"--reference-step: the reference engine's own step; add --engine {check_engine()}"
        )


def commit_options(engines: Sequence[str], reference_step: float | None) -> list[str]:
    """The `morpho evolve` options an --also commit runs with: with one --engine, that engine
    and (on the reference) its --reference-step; with several, none (the commit's default
    engine: one row per commit)."""
    one = engines[0] if len(engines) == 1 else None
    step = ["--reference-step", repr(reference_step)] if reference_step is not None else []
    return (["--engine", one] if one else []) + (step if one == check_engine() else [])


def check_commits(
    commits: tuple[str, ...], engines: Sequence[str], reference_step: float | None
) -> None:
    """SettingsError naming the option unless --reference-step goes with the reference
    (`check_step`) and every --also commit exists in this checkout and its `morpho evolve`
    has every option it would be run with (`commit_options`: e.g. --reference-step, newer
    than an old commit)."""
    check_step(engines, reference_step)
    options = [o for o in commit_options(engines, reference_step) if o.startswith("--")]
    with tempfile.TemporaryDirectory(prefix="morpho-bench-check-") as tmp:
        for i, commit in enumerate(commits):
            known = subprocess.run(
                ["git", "rev-parse", "--verify", "--quiet", f"{commit}^{{commit}}"],
                cwd=_ROOT,
                capture_output=True,
            )
            if known.returncode != 0:
                raise SettingsError(f"--also {commit}: not a commit of {_ROOT}")
            tree, why = _previous_release(commit, Path(tmp) / str(i))
            if tree is None:
                raise SettingsError(f"--also {commit}: {why}")
            helps = subprocess.run(
                [sys.executable, "-m", "morpho", "evolve", "--help"],
                env={**os.environ, "PYTHONPATH": str(tree), "COLUMNS": "200"},
                cwd=tmp,
                capture_output=True,
                text=True,
            ).stdout
            missing = ", ".join(o for o in options if o not in helps)
            if missing:
                raise SettingsError(f"--also {commit}: its morpho evolve has no {missing}")


def _descendants(pid: int) -> list[int]:
    """Every process below `pid` (Linux /proc)."""
    parent: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            parent[int(entry.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    out, frontier = [], [pid]
    while frontier:
        p = frontier.pop()
        children = [c for c, pp in parent.items() if pp == p]
        out += children
        frontier += children
    return out


def _memory_kib(pid: int) -> tuple[int, int] | None:
    """(VmRSS, VmHWM) [KiB] of a process, None once it is gone."""
    try:
        fields = dict(
            line.split(":", 1) for line in Path(f"/proc/{pid}/status").read_text().splitlines()
        )
        return int(fields["VmRSS"].split()[0]), int(fields["VmHWM"].split()[0])
    except (OSError, KeyError, ValueError):
        return None


def _last_generation(folder: Path) -> dict[str, str]:
    """The last row of the run's history.csv (empty if there is none)."""
    try:
        rows = list(csv.DictReader(io.StringIO(read_text(folder / "history.csv"), newline="")))
    except (OSError, MorphoError):
        return {}
    return rows[-1] if rows else {}


def _one_run(pythonpath: Path | None, args: list[str], folder: Path) -> dict[str, float | str]:
    """Run `python -m morpho evolve ARGS --out FOLDER` and measure it from outside."""
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(pythonpath), env.get("PYTHONPATH", "")])
    command = [sys.executable, "-m", "morpho", "evolve", *args, "--out", str(folder), "--quiet"]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    load_start = load_average()
    t0 = time.perf_counter()
    # Run from the run's parent folder: `python -m` puts the working directory first on
    # sys.path, and a checkout's own morpho/ there would shadow the code path under test.
    process = subprocess.Popen(
        command,
        env=env,
        cwd=folder.parent,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    samples: dict[int, list[tuple[float, int, int]]] = {}  # pid -> (t, rss, hwm)
    while process.poll() is None:
        now = time.perf_counter() - t0
        for pid in [process.pid, *_descendants(process.pid)]:
            memory = _memory_kib(pid)
            if memory is not None:
                samples.setdefault(pid, []).append((now, *memory))
        time.sleep(POLL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    stderr = process.stderr.read() if process.stderr else ""
    if process.returncode != 0:
        why = (stderr.strip().splitlines() or ["(nothing on stderr)"])[-1]
        raise SettingsError(f"{' '.join(command)} exited {process.returncode}: {why}")
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    workers = {p: s for p, s in samples.items() if p != process.pid and len(s) >= 3}
    if not workers:  # one worker evaluates in the main process
        workers = {p: s for p, s in samples.items() if p == process.pid and len(s) >= 3}
    peak = max((max(h for _, _, h in s) for s in workers.values()), default=0)
    growth = 0
    for s in workers.values():
        third = s[0][0] + (s[-1][0] - s[0][0]) / 3
        start = next(rss for t, rss, _ in s if t >= third)
        growth = max(growth, s[-1][1] - start)
    main = samples.get(process.pid, [(0.0, 0, 0)])
    last = _last_generation(folder)
    package = subprocess.run(
        [sys.executable, "-c", "import morpho; print(morpho.__file__)"],
        env=env,
        cwd=folder.parent,
        capture_output=True,
        text=True,
    ).stdout.strip()
    return {
        "stderr": stderr,
        "package": package,  # the morpho that ran (which code path)
        "wall_s": round(wall, 2),
        "cpu_s": round(cpu, 2),
        "worker_processes_seen": len(workers),
        "peak_rss_per_worker_MiB": round(peak / 1024, 1),
        "rss_growth_per_worker_MiB": round(growth / 1024, 1),
        "peak_rss_main_MiB": round(max(h for _, _, h in main) / 1024, 1),
        "last_best_fitness": last.get("best", ""),
        "last_mean_fitness": last.get("mean", ""),
        "load_1min_start": round(load_start, 2),
        "load_1min_end": round(load_average(), 2),
    }


#: A first-use compile line of a compiled engine (`morpho.engines.compile.compiled`).
_COMPILE_LINE = re.compile(r"^compiling the .* kernel .* \.\.\. ([0-9.]+) s$", re.MULTILINE)


def compile_seconds(stderr: str) -> float:
    """Seconds of the first-use compile lines in a run's stderr (0 when nothing compiled)."""
    return round(sum(float(s) for s in _COMPILE_LINE.findall(stderr)), 2)


def run(
    out: Path,
    progress: Progress = None,
    quick: bool = False,
    generations: int = 100,
    population: int = 100,
    trial_time: float = 100.0,
    repeats: int = 1,
    engines: tuple[str, ...] = (),
    previous: str | None = PREVIOUS_RELEASE,
    workers: tuple[int, ...] | None = None,
    reference_step: float | None = None,
    also: tuple[str, ...] = (),
    fitness: Path | None = None,
) -> list[Path]:
    """Time experiment 3 (`generations` x `population`, `trial_time` s trials; `quick`: 2 x 8,
    2 s) on each of `workers` (default 1 and all cores), for this code on each of `engines`
    (default: the default engine; with `reference_step`, the reference engine's own internal
    step, evolve's --reference-step, which only the reference's rows take), for each
    commit of `also` (this checkout's history, with the same options) and for the `previous`
    release at its own defaults (None: skipped), `repeats` times each, the code paths
    alternated. Before its timed runs, each code path runs a tiny untimed experiment that
    compiles its kernels (or loads them from numba's cache): its first-use compile seconds are
    the rows' `compile_s`, never in `wall_s`. With `fitness` (a `bench fitness` table), each
    row carries its engine's default setting's accuracy (p90 |gap|, share above 0.1, pool
    "all"). Writes experiment.csv (one row per run) and experiment_summary.csv (medians; the
    efficiencies when 1 worker is timed).

    generations: Generations (paper: 100).
    population: Population (paper: 100).
    trial_time: Trial time [s] (paper: 100).
    repeats: Runs of each code path (medians).
    engines: Physics engines, one or more (repeatable): one row per engine, side by side;
        none: the default engine.
    fitness: A `bench fitness` table (fitness.csv): each engine's accuracy beside its time.
    also: Commits of this checkout also timed, one or more (repeatable); with one engine each
        runs that engine (and the reference step given), with several its own default engine."""
    if quick:
        generations, population, trial_time = 2, 8, 2.0
    cores = os.cpu_count() or 1
    worker_counts = sorted(set(workers or (1, cores)))
    args = ["quadruped", "-e", "3", "--seed", "0", "--generations", str(generations)]
    args += ["--population", str(population), "--trial-time", f"{trial_time:g}"]
    step = ["--reference-step", repr(reference_step)] if reference_step is not None else []
    check_step(engines, reference_step)
    accuracy = _accuracy(fitness)
    simd = simd_level()
    rows: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="morpho-bench-experiment-") as tmp:
        paths: dict[str, tuple[Path | None, list[str]]] = {}
        for engine in engines or (None,):
            label = f"this code, {engine}" if len(engines) > 1 else "this code"
            own = step if engine == check_engine() else []
            paths[label] = (None, (["--engine", engine] if engine else []) + own)
        options = commit_options(engines, reference_step)
        notes = []
        for i, commit in enumerate(also):
            tree, why = _previous_release(commit, Path(tmp) / f"commit-{i}")
            if tree is None:
                raise SettingsError(f"--also {commit}: {why}")
            paths[f"commit {commit}"] = (tree, options)
        if previous:
            tree, why = _previous_release(previous, Path(tmp) / "previous")
            notes.append(why)
            if tree is not None:
                paths[f"v0.1 ({previous})"] = (tree, [])
        note = "; ".join(n for n in notes if n)
        tiny = ["quadruped", "-e", "3", "--seed", "0", "--generations", "1"]
        tiny += ["--population", "4", "--trial-time", "0.2", "--workers", str(max(worker_counts))]
        compile_s: dict[str, float] = {}
        for code, (tree, extra) in paths.items():
            if progress:
                progress(0, 1, f"{code}: compiling (untimed)")
            warm = _one_run(tree, [*tiny, *extra], Path(tmp) / f"warm-{len(compile_s)}")
            compile_s[code] = compile_seconds(str(warm["stderr"]))
        total, done = repeats * len(paths) * len(worker_counts), 0
        for repeat in range(repeats):
            for code, (tree, extra) in paths.items():
                engine = extra[extra.index("--engine") + 1] if "--engine" in extra else None
                for count in worker_counts:
                    if progress:
                        progress(done, total, f"{code}, {count} worker(s), repeat {repeat + 1}")
                    folder = Path(tmp) / f"run-{done}"
                    measured = _one_run(tree, [*args, "--workers", str(count), *extra], folder)
                    wall = float(measured["wall_s"])
                    stderr = str(measured.pop("stderr"))
                    name = engine or "default"
                    mine = (engine or DEFAULT_ENGINE) if tree is None else ""  # accuracy: ours only
                    rows.append(
                        {
                            "code": code,
                            "engine": name,
                            "reference_step": reference_step if "--reference-step" in extra else "",
                            "workers": count,
                            "generations": generations,
                            "population": population,
                            "trial_time_s": trial_time,
                            "repeat": repeat + 1,
                            **measured,
                            "trials_per_s": round(generations * population / wall, 1),
                            "compile_s": compile_s[code],
                            "compile_s_in_timed_run": compile_seconds(stderr),
                            **accuracy.get(mine, NO_ACCURACY),
                            "simd": simd,
                        }
                    )
                    done += 1
                    if progress:
                        progress(done, total, f"{code}, {count} worker(s): {wall:.1f} s wall")
    if progress:
        progress(total, total, "done")
    summary = _summary(rows, worker_counts, note)
    return [
        write_csv(out / "experiment.csv", rows),
        write_csv(out / "experiment_summary.csv", summary),
    ]


NO_ACCURACY = {"fitness_setting": "", "fitness_p90_abs_gap": "", "fitness_share_gt_0.1": ""}


def _accuracy(fitness: Path | None) -> dict[str, dict[str, object]]:
    """Engine -> p90 |gap| and share of |gap| above 0.1 of its default setting on the pool
    "all" of a `bench fitness` table (empty without one)."""
    if fitness is None:
        return {}
    try:
        with fitness.open() as f:
            rows = list(csv.DictReader(f))
    except OSError as e:
        raise SettingsError(f"--fitness {fitness}: cannot read it ({e.strerror})") from None
    out: dict[str, dict[str, object]] = {}
    for engine in ENGINES:
        label = default_label(engine)
        row = next((r for r in rows if r.get("set") == "all" and r.get("setting") == label), None)
        if row is not None:
            out[engine] = {
                "fitness_setting": label,
                "fitness_p90_abs_gap": float(row["p90_abs_gap"]),
                "fitness_share_gt_0.1": float(row["share_gt_0.1"]),
            }
    return out


def _summary(rows: list[dict], worker_counts: list[int], note: str) -> list[dict]:
    """Medians per code path and worker count, and the parallel efficiency on all cores."""
    out = []
    for code in dict.fromkeys(r["code"] for r in rows):
        walls = {
            w: statistics.median(
                r["wall_s"] for r in rows if r["code"] == code and r["workers"] == w
            )
            for w in worker_counts
        }
        cpus = {
            w: statistics.median(
                r["cpu_s"] for r in rows if r["code"] == code and r["workers"] == w
            )
            for w in worker_counts
        }
        top = worker_counts[-1]
        timed_one = 1 in walls and top > 1  # the efficiencies compare all cores with one
        efficiency = walls[1] / (top * walls[top]) if timed_one else None
        for w in worker_counts:
            mine = [r for r in rows if r["code"] == code and r["workers"] == w]
            out.append(
                {
                    "code": code,
                    "engine": mine[0]["engine"],
                    "workers": w,
                    "runs": len(mine),
                    "wall_s_median": round(walls[w], 2),
                    "wall_s_min": min(r["wall_s"] for r in mine),
                    "wall_s_max": max(r["wall_s"] for r in mine),
                    "cpu_s_median": round(statistics.median(r["cpu_s"] for r in mine), 2),
                    "trials_per_s_median": round(
                        statistics.median(r["trials_per_s"] for r in mine), 1
                    ),
                    "parallel_efficiency": (
                        round(efficiency, 3) if efficiency is not None and w == top else ""
                    ),
                    # the work the pool adds: cpu(1) / cpu(W); the wall efficiency reaches it
                    # only on otherwise idle cores
                    "cpu_efficiency": (
                        round(cpus[1] / cpus[top], 3) if efficiency is not None and w == top else ""
                    ),
                    "peak_rss_per_worker_MiB_max": max(r["peak_rss_per_worker_MiB"] for r in mine),
                    "rss_growth_per_worker_MiB_max": max(
                        r["rss_growth_per_worker_MiB"] for r in mine
                    ),
                    "load_1min_range": f"{min(r['load_1min_start'] for r in mine)}-"
                    f"{max(r['load_1min_end'] for r in mine)}",
                    "compile_s": mine[0]["compile_s"],
                    "fitness_p90_abs_gap": mine[0].get("fitness_p90_abs_gap", ""),
                    "fitness_share_gt_0.1": mine[0].get("fitness_share_gt_0.1", ""),
                    "simd": mine[0]["simd"],
                    "note": note,
                }
            )
    return out
