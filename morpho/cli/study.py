"""`morpho study PLAN`: run a declared grid of readings of the paper, with a report."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from ..apps.study import claim_folder, load_plan, plan_schema, start_line, total_runs
from ..apps.study import study as run_study
from ..evaluate import default_workers
from ..runfolder import locked, sigterm_interrupts
from . import options as opt
from ._common import UserError, guard, report_runs

__all__ = ["study"]


@guard
def study(
    plan: Annotated[
        Path | None, typer.Argument(help="Plan file (TOML), e.g. docs/study/plan.toml.")
    ] = None,
    out: Annotated[Path | None, opt.out_option("Folder.", "runs/study-PLAN_NAME")] = None,
    parallel_runs: opt.ParallelRuns = None,
    scheduler: opt.Scheduler = None,
    report_only: Annotated[
        bool, typer.Option("--report-only", help="Write the report from the finished runs only.")
    ] = False,
    schema: Annotated[
        bool, typer.Option("--schema", help="Print the plan's JSON Schema and exit.")
    ] = False,
    quiet: opt.Quiet = False,
) -> None:
    """Run every reading × experiment × seed of a study plan, cached and resumable, and write
    OUT/report.md: per reading the paper's four claims judged, final average ± sd, behaviour
    classes, a typical film strip and the champions' robustness. Every reading is in the
    report; unfinished ones say "not run yet". Run the same command again to continue an
    interrupted study: finished runs are read back, never run again or replaced. A bad plan is
    refused (one line naming the file and the TOML key) before any run.

    Example: morpho study docs/study/plan.toml --out runs/study-first
    """
    if schema:
        typer.echo(json.dumps(plan_schema(), indent=2))
        return
    if plan is None:
        raise UserError("Missing argument 'PLAN' (a plan file; --schema for its format).")
    sp = load_plan(plan)
    out = claim_folder(sp, out)
    parallel = parallel_runs or default_workers()
    if not quiet:
        typer.echo(start_line(sp, plan, out, parallel, scheduler, report_only))
    runs = report_runs(total_runs(sp), quiet or report_only)
    with locked(out), sigterm_interrupts(), runs as on_done:
        on_stage = None if quiet else typer.echo
        report = run_study(
            sp, out, parallel, scheduler, on_done, run=not report_only, on_stage=on_stage
        )
    typer.echo(f"wrote {report}")
