"""CPU the `morpho watch` server spends per generation of the run it follows.

Starts `morpho watch RUN` and, beside it, a client that does what the page does (polls
/state.json every second and loads /champion.html whenever the champion changes), then runs
`morpho evolve quadruped --experiment 3` into RUN; when the view shows the run complete, reads
the watch process's CPU time (user + system, /proc/PID/stat) and subtracts what the same server
spent idle before the run started. CPU time, not wall time: the machine is shared.

    python -m morpho.bench.watch_cpu --label after   # appends to benchmarks/results/watch_cpu.csv
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

from morpho.bench.common import RESULTS, load_average

OUT = RESULTS / "watch_cpu.csv"


def cpu_seconds(pid: int) -> float:
    """User + system CPU time [s] of process `pid` (its threads included)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def state(url: str) -> dict:
    return json.loads(urllib.request.urlopen(f"{url}state.json", timeout=60).read())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--label", required=True, help="what this code is (before / after)")
    parser.add_argument("--generations", type=int, default=6)
    parser.add_argument("--population", type=int, default=32)
    parser.add_argument("--trial-time", type=float, default=10.0)
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / "run"
        watch = subprocess.Popen(
            [sys.executable, "-m", "morpho", "watch", str(run)], stdout=subprocess.PIPE, text=True
        )
        assert watch.stdout is not None
        url = watch.stdout.readline().split(" at ", 1)[1].split()[0]
        time.sleep(3)
        idle = cpu_seconds(watch.pid)
        evolve = subprocess.Popen(
            [sys.executable, "-m", "morpho", "evolve", "quadruped", "--experiment", "3"]
            + ["--generations", str(args.generations), "--population", str(args.population)]
            + ["--trial-time", str(args.trial_time), "--seed", "1", "--workers", "1"]
            + ["--crosscheck-every", "0", "--out", str(run)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        champion, pages = None, 0
        t0 = time.monotonic()
        while True:
            s = state(url)
            if s.get("champion_version") not in (None, champion):
                champion = s["champion_version"]
                urllib.request.urlopen(f"{url}champion.html", timeout=600).read()
                pages += 1
            last = s.get("classes_generation") == args.generations - 1  # the view caught up
            if s.get("status") == "complete" and evolve.poll() is not None and last:
                break
            time.sleep(1.0)
        wall = time.monotonic() - t0
        spent = cpu_seconds(watch.pid) - idle
        watch.terminate()
        watch.wait(timeout=30)
    row = {
        "label": args.label,
        "generations": args.generations,
        "population": args.population,
        "trial_time_s": args.trial_time,
        "champion_pages": pages,
        "watch_cpu_s": round(spent, 2),
        "watch_cpu_s_per_generation": round(spent / args.generations, 3),
        "wall_s": round(wall, 1),
        "load_1min": round(load_average(), 2),
    }
    print(row)
    new = not args.out.exists()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with args.out.open("a") as f:
        if new:
            f.write(",".join(row) + "\n")
        f.write(",".join(str(v) for v in row.values()) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
