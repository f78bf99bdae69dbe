"""Shared fixtures. Every test uses real Box2D and real files; nothing is mocked."""

from __future__ import annotations

from pathlib import Path

import pytest

import morpho

DATA = Path(__file__).parent / "data"

#: Engines that the engine-level tests are parametrised over.
ENGINES_UNDER_TEST = ["box2d", "box2d3"]


@pytest.fixture(params=ENGINES_UNDER_TEST)
def engine(request) -> str:
    return request.param


@pytest.fixture(scope="session")
def quadruped() -> morpho.Morphology:
    return morpho.load("quadruped")
