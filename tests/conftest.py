"""Shared fixtures: small configs that keep the suite fast."""

from __future__ import annotations

import pytest

from herdctl.config import WorldConfig


@pytest.fixture
def world_config() -> WorldConfig:
    """The paper's default world (16 cows, 4-12 drones, kinematic backend, 60 Hz)."""
    return WorldConfig()
