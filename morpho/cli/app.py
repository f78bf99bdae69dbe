"""The `morpho` typer app: the commands of one module per command group, listed here.

Commands declare their options and call one library function; bad input (a missing or invalid
file, an impossible option, a missing optional dependency: any `morpho.errors.MorphoError`)
prints one line per problem to stderr and exits with status 2, never with a traceback.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Any

import typer

from .. import version_label
from . import (
    bench,
    compare,
    crosscheck,
    evolve,
    explore,
    files,
    render,
    reproduce,
    soda,
    study,
    watch,
)
from ._common import run_app

__all__ = ["app", "main"]

app = typer.Typer(
    no_args_is_help=True,
    rich_markup_mode=None,  # help is plain text: "[s]" and "morpho[dask]" print as written
    pretty_exceptions_enable=False,
)


def _print_version(value: bool) -> None:
    if value:
        typer.echo(f"morpho {version_label()}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option(
            "--version",
            "-V",
            is_eager=True,
            callback=_print_version,
            help="Print the version and exit.",
        ),
    ] = False,
) -> None:
    """Evolve the behaviour of 2-D spring-mass robots in Box2D.

    Example: morpho evolve quadruped --experiment 3 --generations 5 --population 20
    """


#: The commands, in the order `morpho --help` lists them; `bench` is a group of its own.
COMMANDS: dict[str, Callable[..., Any]] = {
    "evolve": evolve.evolve,
    "explore": explore.explore,
    "simulate": files.simulate,
    "validate": files.validate,
    "schema": files.schema,
    "list": files.list_,
    "new": files.new,
    "show": render.show,
    "render": render.render,
    "watch": watch.watch,
    "compare": compare.compare,
    "reproduce": reproduce.reproduce,
    "study": study.study,
    "crosscheck": crosscheck.crosscheck,
    "import": soda.import_,
    "export": soda.export,
}
for name, command in COMMANDS.items():
    app.command(name=name)(command)
app.add_typer(bench.app, name="bench")


def main() -> int:
    """Run the command line; its exit status (usage errors one line: `_common.run_app`)."""
    return run_app(app)
