"""Shared fixtures: the capstone geometry, the home configuration and a seeded random generator."""

from __future__ import annotations

import numpy as np
import pytest

from youbot_env.core.params import GEOMETRY, N_CONFIG, YoubotGeometry

SEED = 20240613
"""Seed of every random draw in the tests (no randomness without a seed)."""


@pytest.fixture
def geometry() -> YoubotGeometry:
    """The capstone youBot's kinematic constants."""
    return GEOMETRY


@pytest.fixture
def home_config() -> np.ndarray:
    """The all-zero (12,) configuration: chassis at the origin, arm at its zero pose, wheels at 0."""
    return np.zeros(N_CONFIG)


@pytest.fixture
def rng() -> np.random.Generator:
    """A freshly seeded generator, so each test draws the same numbers on every run."""
    return np.random.default_rng(SEED)
