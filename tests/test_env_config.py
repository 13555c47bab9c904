"""The obs / reward / termination groups: every reward key named, bad values are named, CLI table."""

from __future__ import annotations

import dataclasses

import pytest

from herdctl.cli import main
from herdctl.config.hydra import compose
from herdctl.config.mapping import to_container
from herdctl.config.schema import DronesConfig, WorldConfig
from herdctl.env import HerdingEnvConfig, RewardConfig, env_config
from herdctl.errors import ConfigError


def _flat(obj, prefix=""):
    if dataclasses.is_dataclass(obj):
        out = {}
        for f in dataclasses.fields(obj):
            out.update(_flat(getattr(obj, f.name), f"{prefix}{f.name}."))
        return out
    return {prefix[:-1]: obj}


@pytest.mark.parametrize("preset", ["paper", "authors", "ring"])
def test_every_reward_preset_names_every_key(preset):
    """No reward key is left to a silent schema default (the paper preset's values are checked row by row
    against docs/reproduction.md, tests/test_reproduction_table.py)."""
    data = to_container(compose([f"reward={preset}"]))["reward"]
    assert set(_flat_yaml(data)) == set(_flat(RewardConfig()))
    assert data["preset"] == preset


def _flat_yaml(data, prefix=""):
    out = []
    for k, v in data.items():
        out += _flat_yaml(v, f"{prefix}{k}.") if isinstance(v, dict) else [f"{prefix}{k}"]
    return out


def test_paper_values_in_the_composed_config():
    cfg = env_config(compose(["+experiment=paper"]))
    r = cfg.task.reward
    assert (r.weights.centroid, r.weights.drone_drone, r.weights.drone_cattle) == (1.0, 0.8, 0.6)
    assert (r.drone_cattle.a, r.drone_cattle.b, r.drone_cattle.c, r.drone_cattle.k) == (1.5, 2.1, 3.3, 0.3)
    assert (r.drone_cattle.d, r.drone_cattle.r0, r.drone_cattle.lam) == (-1.0, 1.3, 0.8)
    assert (r.drone_drone.d_star, r.drone_drone.sigma, r.drone_drone.r_coll, r.drone_drone.r_l) == (
        0.8,
        0.25,
        0.3,
        1.5,
    )
    t = cfg.task.termination
    assert (t.collision_distance, t.isolation_distance, t.centroid_distance) == (0.2, 8.0, 15.0)
    assert cfg.obs.neighbour_drones == 4 and cfg.obs.action_buffer_steps(cfg.world) == 9
    assert cfg.task.drones == cfg.world.drones


@pytest.mark.parametrize(
    "override, key",
    [
        ("obs.nearby_cattle=40", "obs.nearby_cattle"),
        ("obs.drone_range=0", "obs.drone_range"),
        ("reward.drone_drone.r_max=1.0", "reward.drone_drone.r_max"),
        ("reward.drone_cattle.nearest_cows=0", "reward.drone_cattle.nearest_cows"),
        ("termination.episode_seconds=0", "termination.episode_seconds"),
        ("termination.success_effectiveness=150", "termination.success_effectiveness"),
        ("reward.weights.centroid=high", "reward.weights.centroid"),
        ("reward.ring.spacing_neighbours=0", "reward.ring.spacing_neighbours"),
        ("reward.ring.safety_distance=-1", "reward.ring.safety_distance"),
    ],
)
def test_bad_values_name_their_key(override, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        env_config(compose([override]))


def test_the_default_is_the_ring_setup_and_the_paper_one_override_away():
    ring = env_config(compose())
    assert ring.obs.neighbour_velocity and ring.world.shield.label == "drones"
    assert ring.task.reward.weights.ring > 0 and ring.task.reward.weights.alive > 0
    paper = env_config(compose(["+experiment=paper"]))
    assert not paper.obs.neighbour_velocity and paper.world.shield.label == "off"
    assert paper.task.reward.weights.ring == 0 and paper.task.reward.weights.drone_drone == 0.8
    assert to_container(compose(["+experiment=paper"]))["name"] == "paper"


def test_unknown_key_is_named():
    with pytest.raises(ConfigError, match="unknown key reward.weights.speed"):
        env_config({"reward": {"weights": {"speed": 1.0}}})


def test_task_drones_cannot_exceed_the_slots():
    drones = DronesConfig(min=4, max=6)
    config = HerdingEnvConfig(world=WorldConfig(drones=drones))  # task drones default to 4-12
    with pytest.raises(ConfigError, match=r"drones\.max=12 .*slots \(6\)"):
        config.validate()


def test_cli_env_describe_prints_the_layout(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")  # one line per row, whatever the terminal
    assert main(["env", "describe"]) == 0
    out = capsys.readouterr().out
    for name in ("own_state", "neighbour_xy", "neighbour_flag", "cattle_xy", "action_buffer", "active"):
        assert name in out
    assert "10 + 4 x 2 + 16 x 2 + 9 x 2 = 68" in out
    assert main(["env", "describe", "obs.neighbour_drones=2", "env.control_hz=20"]) == 0
    out = capsys.readouterr().out
    assert "10 + 2 x 2 + 16 x 2 + 3 x 2 = 52" in out


def test_cli_env_describe_bad_override(capsys):
    assert main(["env", "describe", "obs.nearby_cattle=99"]) == 2
    err = capsys.readouterr().err
    assert "obs.nearby_cattle=99" in err and "allowed" in err
