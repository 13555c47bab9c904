"""The parts of Stable-Baselines3 herdctl relies on beyond its public API: fail loudly when they change.

herdctl's PPO (``herdctl/train/ppo.py``) overrides SB3's rollout and update loops and reads and writes
private attributes of ``PPO`` (the checkpoint's ``MODEL_ATTRS``, the learning-rate schedule), so
``pyproject.toml`` pins SB3 to the minor version these were read from. A new minor version must pass this
file before the pin moves.
"""

from __future__ import annotations

import inspect
import tomllib
from pathlib import Path

import gymnasium as gym
import numpy as np
import stable_baselines3
from packaging.specifiers import SpecifierSet
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

from herdctl.train.boundary import MODEL_ATTRS

ROOT = Path(__file__).resolve().parents[1]


def _sb3_requirement() -> SpecifierSet:
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    (dep,) = [d for d in deps if d.startswith("stable-baselines3")]
    return SpecifierSet(dep.removeprefix("stable-baselines3"))


def test_the_pin_is_one_minor_version_and_the_installed_sb3_meets_it() -> None:
    spec = _sb3_requirement()
    assert stable_baselines3.__version__ in spec
    major, minor = (int(p) for p in stable_baselines3.__version__.split(".")[:2])
    assert f"{major}.{minor + 1}.0" not in spec and f"{major}.{minor}.99" in spec


def test_the_private_attributes_herdctl_reads_and_writes_exist_after_setup() -> None:
    model = PPO("MlpPolicy", gym.make("CartPole-v1"), n_steps=8, batch_size=8, device="cpu", seed=0)
    model._setup_learn(total_timesteps=8)
    for name in MODEL_ATTRS:
        assert hasattr(model, name), f"SB3 {stable_baselines3.__version__}: PPO has no {name}"
    assert isinstance(model._last_obs, np.ndarray) and isinstance(model._last_episode_starts, np.ndarray)
    assert isinstance(model._n_updates, int) and isinstance(model._current_progress_remaining, float)
    # herdctl's update calls SB3's schedule helpers by these names.
    assert callable(model._update_learning_rate) and callable(model.clip_range)


def test_the_loops_herdctl_overrides_keep_their_signatures() -> None:
    """HerdingPPO replaces collect_rollouts and train; RolloutBuffer.add is called with SB3's arguments."""
    collect = inspect.signature(OnPolicyAlgorithm.collect_rollouts)
    assert list(collect.parameters) == ["self", "env", "callback", "rollout_buffer", "n_rollout_steps"]
    assert list(inspect.signature(PPO.train).parameters) == ["self"]
    add = inspect.signature(RolloutBuffer.add)
    assert list(add.parameters) == ["self", "obs", "action", "reward", "episode_start", "value", "log_prob"]
