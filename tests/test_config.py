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


def test_the_shared_range_checks_name_the_first_bad_field_with_its_unit() -> None:
    from dataclasses import dataclass

    from herdctl.config.mapping import require_at_least, require_non_negative, require_positive

    @dataclass
    class Limits:
        speed: float = 1.0
        gap: float = 0.0
        count: int = 2

    require_positive(Limits(), "x", speed="m/s")
    require_non_negative(Limits(), "x", gap="m", speed="m/s")
    require_at_least(Limits(), "x", 2, "count")
    with pytest.raises(ConfigError, match=r"^x\.speed=-1\.0 is out of range: allowed > 0 m/s$"):
        require_positive(Limits(speed=-1.0, gap=-1.0), "x", speed="m/s", gap="m")
    with pytest.raises(ConfigError, match=r"^x\.gap=0\.0 is out of range: allowed > 0$"):
        require_positive(Limits(), "x", speed="", gap="")
    with pytest.raises(ConfigError, match=r"^x\.gap=-0\.5 is out of range: allowed >= 0 m$"):
        require_non_negative(Limits(gap=-0.5), "x", speed="m/s", gap="m")
    with pytest.raises(ConfigError, match=r"^x\.count=1 is out of range: allowed an integer >= 2$"):
        require_at_least(Limits(count=1), "x", 2, "count")


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("env.drone.max_speed=0", r"^env\.drone\.max_speed=0\.0 is out of range: allowed > 0 m/s$"),
        ("env.drone.max_acceleration=-2", r"^env\.drone\.max_acceleration=-2\.0 .*: allowed > 0 m/s\^2$"),
        (
            "env.scenario.cow_min_separation=-1",
            r"^env\.scenario\.cow_min_separation=-1\.0 .*: allowed >= 0 m$",
        ),
    ],
)
def test_fields_checked_by_the_shared_helpers_keep_their_messages(override: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        world_config(compose([override]))
