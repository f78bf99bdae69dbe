"""How an option is declared: from the declaration of what it sets (`setting`, `preset` and
`seconds`: a settings field's docstring, default and bounds), and the options several commands
share. Commands import it as `opt` and name a shared option `opt.Dt`, `opt.TrialTime`, ...

Options default to None and only what the user gave is passed on (`_common.given`), so that
every default is the library's; the help texts quote the library's values, always as click
shows a real default: `[default: ...]` at the end (`default_text`). Help is plain text (no rich
markup), so units such as `[s]` and extras such as `morpho[dask]` print as written. Engines,
experiments and formats are choices (`Enum`s), so that the help lists them and the shell
completes them.
"""

from __future__ import annotations

import inspect
import itertools
import re
from collections.abc import Callable
from enum import Enum
from pathlib import Path
from typing import Annotated, Any

import typer

from .._settings import bounds_of, default_of, description_of
from ..apps.reproduce import ReproduceSettings
from ..engines import ENGINES, Numerics, ReferenceNumerics
from ..evolution import EvolutionSettings
from ..experiments import EXPERIMENTS
from ..ga import GASettings
from ..trial import MIN_DT, TrialSettings
from ._common import seconds_parser


def default_text(value: Any) -> str:
    """A default as click prints a real one, for the help of options that default to None."""
    return f"[default: {value}]"


def setting(cls: type, name: str, *names: str, shown: Any = None, **kw: Any) -> Any:
    """A typer.Option of settings field `cls.name`, declared by the field: `described` by its
    docstring and default (`shown` where the command's default is not the field's), its `ge`
    and `le` bounds typer's min and max (a `gt` or `lt` bound is the settings class's to
    refuse); `names` and `kw` as typer.Option takes them."""
    bounds = bounds_of(cls, name)
    help = described(description_of(cls, name), default_of(cls, name), shown)
    return typer.Option(*names, help=help, min=bounds.get("ge"), max=bounds.get("le"), **kw)


def preset(cls: type, name: str, **kw: Any) -> Any:
    """`setting` of a Table 3 field: the experiment's preset, else `cls.name`'s default."""
    shown = f"the experiment's, else {default_of(cls, name)} (Table 3)"
    return setting(cls, name, shown=shown, **kw)


def seconds(cls: type, name: str, *names: str, low: float | None = None) -> Any:
    """A typer.Option of duration [s] setting `cls.name` as typed (`0.02`, `1/240`:
    `seconds_parser`), declared by the field as `setting` declares one, its default as `1/120
    s`; `low`, where a rule beyond the field's bounds holds (`MIN_DT`), is the least taken."""
    default = default_of(cls, name)
    shown = None if default is None else _seconds_text(default)
    help, bounds = described(description_of(cls, name), default, shown), bounds_of(cls, name)
    if low is not None:
        bounds = {k: v for k, v in bounds.items() if k not in ("ge", "gt")} | {"ge": low}
    return typer.Option(*names, parser=seconds_parser(**bounds), metavar="SECONDS", help=help)


#: What an unset default (None, an empty list) means, closing a description: "; None: ...".
_UNSET = re.compile(r";\s+[Nn]one:\s+(.*?)\.?$", re.DOTALL)


def described(description: str, default: Any, shown: Any = None) -> str:
    """An option's help from a declaration's `description` and `default`: the description,
    then `shown` or the default as click shows one. An unset default (None, (), "") is what
    the description's closing "; None: ..." says (`Trial time [s]; None: the file's.` ->
    `Trial time [s].  [default: the file's]`), a flag's is typer's to show."""
    text = " ".join(description.split())
    if default is None or default in ((), ""):
        unset = _UNSET.search(text)
        text, default = (text[: unset.start()] + ".", unset[1]) if unset else (text, "")
    shown = default if shown is None else shown
    return text if shown == "" or isinstance(shown, bool) else f"{text}  {default_text(shown)}"


def keyword(fn: Callable[..., Any], name: str, *names: str, shown: Any = None, **kw: Any) -> Any:
    """A typer.Option of function `fn`'s keyword `name`, declared by `fn`: `described` by its
    docstring's line `name: ...` (and the more indented lines after it) and its default in the
    signature; `names` and `kw` as typer.Option takes them."""
    lines = (inspect.getdoc(fn) or "").splitlines()
    first = next(i for i, line in enumerate(lines) if line.startswith(f"{name}: "))
    more = itertools.takewhile(lambda line: line.startswith(" "), lines[first + 1 :])
    text = " ".join([lines[first].removeprefix(f"{name}: "), *more])
    default = inspect.signature(fn).parameters[name].default
    return typer.Option(*names, help=described(text, default, shown), **kw)


def _seconds_text(value: float) -> str:
    """A duration as help shows it: `1/120 s` when it is one over a whole number, else `0.5 s`."""
    per = 1 / value
    return f"1/{per:.0f} s" if value < 1 and abs(per - round(per)) < 1e-6 else f"{value:g} s"


def out_option(what: str, default: str = "") -> Any:
    """--out/-o, the folder or file `what` says, its `default` as click shows one."""
    return typer.Option(
        "--out", "-o", help=what + (f"  {default_text(default)}" if default else "")
    )


#: The choices of --engine (the registry's names) and --experiment (the paper's numbers).
EngineChoice = Enum("EngineChoice", {name: name for name in ENGINES}, type=str)  # type: ignore[misc]
ExperimentChoice = Enum(  # type: ignore[misc]
    "ExperimentChoice", {f"e{n}": str(n) for n in EXPERIMENTS}, type=str
)

_MORPHOLOGY = "Morphology file, or a bundled name."
MorphologyArg = Annotated[str, typer.Argument(help=_MORPHOLOGY)]
#: evolve's and explore's MORPHOLOGY, which --resume does without; reproduce's ROBOT.
MaybeMorphologyArg = Annotated[str | None, typer.Argument(help=_MORPHOLOGY)]
Experiment = Annotated[
    ExperimentChoice | None,
    typer.Option(
        "--experiment",
        "-e",
        help="Paper experiment preset (genes and fitness of Tables 2-4).  "
        + default_text("the morphology file's own genes and fitness"),
    ),
]
Genome = Annotated[
    Path | None,
    typer.Option(
        "--genome", "-g", help="A best.json from a run.  " + default_text("the file's parameters")
    ),
]
TrialTime = Annotated[float | None, seconds(TrialSettings, "trial_time")]
Generations = Annotated[int | None, preset(EvolutionSettings, "generations")]
Population = Annotated[int | None, preset(GASettings, "population")]
Engine = Annotated[EngineChoice | None, setting(TrialSettings, "engine")]
Dt = Annotated[float | None, seconds(Numerics, "dt", low=MIN_DT)]
ReferenceStep = Annotated[
    float | None, seconds(ReferenceNumerics, "max_step", "--reference-step", low=MIN_DT)
]
CrosscheckStep = Annotated[float | None, seconds(EvolutionSettings, "crosscheck_step", low=MIN_DT)]
Scheduler = Annotated[str | None, setting(EvolutionSettings, "scheduler")]
Json = Annotated[bool, typer.Option("--json", help="Print the result as JSON.")]
#: reproduce's and study's: how many runs at once.
ParallelRuns = Annotated[int | None, setting(ReproduceSettings, "workers", shown="all cores")]
Quiet = Annotated[bool, typer.Option("--quiet", "-q", help="Print no progress, only the results.")]
#: evolve's and explore's: a run in a folder that holds one, continued or fresh.
Resume = Annotated[
    Path | None, typer.Option(help="Continue the run in this folder from its checkpoint.")
]
Force = Annotated[
    bool,
    typer.Option(
        help="Start the run in --out even if the folder is not empty (morpho's files "
        "there are replaced)."
    ),
]
