"""Distributed evaluation on a real Dask LocalCluster gives the serial history exactly."""

from __future__ import annotations

import hashlib

import pytest

import morpho

distributed = pytest.importorskip("distributed")


def history_hash(result) -> str:
    """The history, the champions' checks (run as tasks on the workers) and the spread."""
    rows = [r.row() | {"genome": r.best_genome.tobytes().hex()} for r in result.history]
    assert len(result.checks) >= 2, "two or more champions checked at once (tasks on Dask)"
    checks = sorted(result.checks.items())
    return hashlib.sha256(repr((rows, checks, result.spread)).encode()).hexdigest()


@pytest.mark.slow
def test_history_is_identical_serial_pool_and_dask(quadruped, dask_scheduler):
    robot = morpho.apply_experiment(quadruped, 3)

    def run(**kw):
        settings = morpho.EvolutionSettings(
            generations=3,
            ga=morpho.GASettings(population=12),
            trial=morpho.TrialSettings(trial_time=10.0),
            seed=11,
            **kw,
        )
        return morpho.evolve(robot, settings)

    serial = history_hash(run(workers=1))
    assert history_hash(run(workers=2)) == serial
    assert history_hash(run(scheduler=dask_scheduler)) == serial


def test_unreachable_scheduler_is_a_clear_error(quadruped):
    """Nothing listens on port 1: Dask retries until `scheduler_timeout` (10 s by default; 0.5 s
    here, so the test does not wait)."""
    settings = morpho.EvolutionSettings(
        generations=1,
        ga=morpho.GASettings(population=4),
        scheduler="tcp://127.0.0.1:1",
        scheduler_timeout=0.5,
    )
    with pytest.raises(morpho.SettingsError, match="cannot reach the Dask scheduler"):
        morpho.evolve(morpho.apply_experiment(quadruped, 3), settings)
