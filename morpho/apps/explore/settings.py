"""What determines an exploration besides the morphology: `ExploreSettings`, the behaviour
descriptors an archive axis can be (`MEASURES`) and the bounds the options and a checkpoint are
held to."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Annotated, Any

from pydantic import BeforeValidator, Field

from ..._settings import NUMPY, NonNegative, Settings, settings
from ...crosscheck import CROSSCHECK_STEP, DEFAULT_TOLERANCE
from ...engines import check_engine
from ...errors import DependencyMissing, SettingsError
from ...evaluate import DASK_CONNECT_TIMEOUT
from ...ga import MAX_POPULATION
from ...trial import TrialSettings

__all__ = [
    "DEFAULT_MEASURES",
    "INSTALL",
    "MAX_BATCH",
    "MAX_CELLS",
    "MAX_ITERATIONS",
    "MEASURES",
    "ExploreSettings",
    "Measure",
    "require_ribs",
]

INSTALL = "morpho explore needs pyribs: pip install 'morpho[explore]'"
#: Bounds on an exploration's size (the options' and a checkpoint's): iterations as evolve's
#: generations; a batch of two emitters as evolve's population (`ga.MAX_POPULATION`); cells
#: per axis so that the grid has at most 10^6 cells (archive.html draws every one).
MAX_ITERATIONS = 1_000_000
MAX_BATCH = MAX_POPULATION // 2
MAX_CELLS = 1000


@dataclass(frozen=True)
class Measure:
    """A behaviour descriptor used as an archive axis: `key` of `Descriptors.as_dict`, the
    range [low, high] divided into cells (values outside go to the edge cells), a label."""

    key: str
    low: float
    high: float
    label: str


#: The descriptors an archive axis can be (docs/explore.md says why these ranges).
MEASURES = {
    m.key: m
    for m in (
        Measure("mean_duty_factor", 0.0, 1.0, "mean duty factor of the feet"),
        Measure("com_height_ratio", 0.0, 1.5, "mean COM height / start height"),
        Measure("stride_frequency", 0.0, 1.0, "stride frequency [Hz]"),
        Measure("airborne_fraction", 0.0, 0.2, "airborne fraction"),
        Measure("body_contact_fraction", 0.0, 1.0, "body contact fraction"),
        Measure("pitch_mean", -math.pi, math.pi, "mean pitch [rad]"),
        Measure("phase_lag", -math.pi, math.pi, "front - rear phase lag [rad]"),
    )
}
DEFAULT_MEASURES = ("mean_duty_factor", "com_height_ratio")


def require_ribs() -> Any:
    """The ribs package; DependencyMissing (with the install command) when it is absent."""
    try:
        import ribs.archives
        import ribs.emitters
        import ribs.schedulers
    except ImportError:
        raise DependencyMissing(INSTALL) from None
    return ribs


def _as_tuple(value: Any) -> Any:
    return tuple(value) if isinstance(value, list) else value


@settings
class ExploreSettings(Settings):
    """Everything that determines an archive besides the morphology. `workers`, `scheduler`
    and `scheduler_timeout` choose where trials run and do not change the result.
    """

    iterations: Annotated[int, Field(ge=1, le=MAX_ITERATIONS), NUMPY] = 60
    """Iterations: rounds of the MAP-Elites scheduler (each evaluates a batch per emitter)."""
    batch: Annotated[int, Field(ge=1, le=MAX_BATCH), NUMPY] = 25
    """Genomes per emitter per iteration (two emitters)."""
    cells: Annotated[int, Field(ge=1, le=MAX_CELLS), NUMPY] = 20
    """Cells per descriptor axis."""
    measures: Annotated[tuple[str, ...], BeforeValidator(_as_tuple)] = DEFAULT_MEASURES
    """The two behaviour descriptors, keys of `MEASURES`."""
    iso_sigma: NonNegative = 0.01
    """The iso-line emitter's isotropic spread (in the unit cube of the genes)."""
    line_sigma: NonNegative = 0.2
    """The iso-line emitter's spread along the line between elites (unit cube)."""
    sigma: NonNegative = 0.1
    """The Gaussian emitter's spread (unit cube)."""
    trial: TrialSettings = field(default_factory=TrialSettings)
    """How each genome's trial is simulated."""
    seed: Annotated[int, Field(ge=0), NUMPY] = 0
    """The seed of every random stream of the exploration."""
    crosscheck_every: Annotated[int, Field(ge=0), NUMPY] = 10
    """Re-run the elites not yet checked on the reference engine every this many iterations
    and at the end (0: never)."""
    gap_tolerance: NonNegative = DEFAULT_TOLERANCE
    """The largest fitness gap to the reference engine accepted; a larger one flags the
    elite."""
    workers: Annotated[int, Field(ge=1), NUMPY] = 1
    """Worker processes evaluating (the result does not depend on it)."""
    scheduler: str | None = None
    """A Dask scheduler's address to evaluate on instead of local processes, e.g.
    tcp://HOST:8786 (needs morpho[dask]; the result does not depend on it)."""
    scheduler_timeout: NonNegative = DASK_CONNECT_TIMEOUT
    """Seconds to wait for the Dask scheduler before giving up."""

    def __post_init__(self) -> None:
        measures = self.measures
        if len(measures) != 2 or len(set(measures)) != 2 or not set(measures) <= set(MEASURES):
            raise SettingsError(
                f"ExploreSettings.measures: expected two different names of {', '.join(MEASURES)}"
                f", got {list(measures)}"
            )

    @property
    def axes(self) -> tuple[Measure, Measure]:
        return MEASURES[self.measures[0]], MEASURES[self.measures[1]]

    @property
    def crosschecking(self) -> bool:
        return self.crosscheck_every > 0 and self.trial.engine != check_engine()

    @property
    def crosscheck_step(self) -> float:
        """The reference's internal step [s] in the elites' cross-check: the cross-check's
        default (`crosscheck.CROSSCHECK_STEP`; explore has no option for it)."""
        return CROSSCHECK_STEP

    def determining(self) -> dict[str, Any]:
        """The settings that determine the archive, as a JSON object (what a checkpoint
        stores): everything but iterations, workers and scheduler."""
        out = {k: v for k, v in self.to_json().items() if k not in _NOT_DETERMINING}
        return {**out, "trial": self.trial.to_json()}

    @classmethod
    def from_determining(cls, data: Any, **kw: Any) -> ExploreSettings:
        """Inverse of `determining` (`kw`: the other fields); SettingsError if malformed."""
        if not isinstance(data, dict):
            raise SettingsError("settings: expected an object")
        return cls.from_json({**data, **kw})


_NOT_DETERMINING = {"iterations", "workers", "scheduler", "scheduler_timeout"}
