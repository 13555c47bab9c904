"""The conf/ tree and the typed schemas: overrides reach them, bad values are named."""

from __future__ import annotations

from typing import Any

import pytest

from herdctl.config.hydra import compose
from herdctl.config.mapping import from_mapping
from herdctl.config.schema import WorldConfig, world_config
from herdctl.errors import ConfigError


def assert_close(actual: Any, expected: Any, path: str = "") -> None:
    if isinstance(expected, dict):
        assert set(actual) == set(expected), f"{path}: keys differ"
        for key in expected:
            assert_close(actual[key], expected[key], f"{path}.{key}")
    elif isinstance(expected, list):
        assert len(actual) == len(expected), path
        for i, (a, e) in enumerate(zip(actual, expected, strict=True)):
            assert_close(a, e, f"{path}[{i}]")
    elif isinstance(expected, float):
        assert actual == pytest.approx(expected, rel=1e-6), path
    else:
        assert actual == expected, path


def test_overrides_reach_the_typed_config() -> None:
    world = world_config(compose(["env.cattle.count=32", "drones.max=8", "env.control_hz=30"]))
    assert world.env.cattle.count == 32
    assert world.drones.max == 8
    assert world.env.dt == pytest.approx(1 / 30)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("env.cattle.count=-3", r"env.cattle.count=-3 is out of range: allowed an integer >= 1"),
        ("drones.min=13", r"drones.min=13 is out of range: allowed <= drones.max \(12\)"),
        ("drones.min=2", r"drones.min=2 is out of range: allowed an integer in \[3, 64\]"),
        ("drones.max=-1", r"drones.max=-1 is out of range"),
        ("env.backend=warp", r"env.backend='warp' is unknown: allowed .*kinematic"),
        (
            "env.cattle.count=abc",
            r"env.cattle.count='abc' has the wrong type: expected an integer, got a string",
        ),
        ("env.drone.max_speed=fast", r"env.drone.max_speed='fast' has the wrong type: expected a number"),
        ("env.cattle.interaction_range=0.5", r"interaction_range=0.5 .* >= lattice_distance"),
        ("env.nonsense=1", r"Could not override 'env.nonsense'"),
        ("env=nonexistent", r"Could not find 'env/nonexistent'"),
    ],
)
def test_bad_overrides_are_named(override: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        world_config(compose([override]))


def test_strict_loader_rejects_unknown_keys_and_wrong_shapes() -> None:
    with pytest.raises(ConfigError, match=r"unknown key env.cattle.speed: allowed keys are"):
        from_mapping(WorldConfig, {"env": {"cattle": {"speed": 1}}})
    with pytest.raises(ConfigError, match=r"target: expected a list of 2 values"):
        from_mapping(WorldConfig, {"env": {"cattle": {"group_objective": {"target": [1, 2, 3]}}}})
    with pytest.raises(
        ConfigError, match=r"enabled='yes' has the wrong type: expected true or false, got a string"
    ):
        from_mapping(WorldConfig, {"env": {"cattle": {"group_objective": {"enabled": "yes"}}}})
