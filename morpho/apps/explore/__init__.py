"""A quality-diversity search: MAP-Elites over a morphology's genes with pyribs (docs/explore.md).

The archive is a `ribs.archives.GridArchive` over two behaviour descriptors of
`morpho.behaviour` (`MEASURES`: default mean duty factor x centre-of-mass height ratio); its
objective is the morphology's fitness (its `environment.fitness` terms, as `morpho evolve`
scores them). Each iteration a `ribs.schedulers.Scheduler` asks an `IsoLineEmitter` and a
`GaussianEmitter` for `batch` genomes each, an `evaluate.Evaluator` runs them (serially, on a
process pool or on Dask), and the scheduler tells the archive the fitness and descriptors.
Solutions live in the unit cube: gene = low + x (high - low).

Reproducibility and resume by construction: iteration i builds its archive afresh from the
elites after iteration i - 1 (sorted by cell), and seeds the archive's and the emitters' random
streams with `SeedSequence([seed, i])`, so an iteration is a pure function of (elites, seed, i)
and a resumed run gives exactly the archive of an uninterrupted one, whatever the number of
workers. Genomes with fitness 0 (blow-ups, robots that never moved towards the goal) never
enter the archive (`threshold_min` 0).

Every `crosscheck_every` iterations and at the end the elites not yet checked are re-run on
the reference engine (`crosscheck.crosscheck_many`), as tasks on the workers
(`Evaluator.map`, `evaluate.CHUNKS_PER_WORKER` per worker, each a reference batch). `ExploreState`
is what a checkpoint stores (`to_json` / `read_checkpoint`).

The package's modules, one job each: `settings` (ExploreSettings, the descriptors), `state`
(the records), `loop` (`explore`), `checkpoint` (the checkpoint file), `tables` (archive.csv,
progress.csv), `archive` (the archive's heatmap, progress plot and clickable page; imported
by name, it needs matplotlib).
"""

from .checkpoint import CHECKPOINT, FORMAT, from_json, read_checkpoint, to_json, write_checkpoint
from .loop import explore
from .settings import (
    DEFAULT_MEASURES,
    INSTALL,
    MAX_BATCH,
    MAX_CELLS,
    MAX_ITERATIONS,
    MEASURES,
    ExploreSettings,
    Measure,
    require_ribs,
)
from .state import ExploreResult, ExploreState, IterationRecord
from .tables import archive_rows, write_tables

__all__ = [
    "CHECKPOINT",
    "DEFAULT_MEASURES",
    "FORMAT",
    "INSTALL",
    "MAX_BATCH",
    "MAX_CELLS",
    "MAX_ITERATIONS",
    "MEASURES",
    "ExploreResult",
    "ExploreSettings",
    "ExploreState",
    "IterationRecord",
    "Measure",
    "archive_rows",
    "explore",
    "from_json",
    "read_checkpoint",
    "require_ribs",
    "to_json",
    "write_checkpoint",
    "write_tables",
]
