"""herdctl's rollout loop (herdctl.train.ppo): what SB3's loop collects, acting for flying drones only."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure

from herdctl.config.hydra import compose
from herdctl.tracking import RunFolder
from herdctl.train.plan import plan_training
from herdctl.train.trainer import Trainer

pytestmark = pytest.mark.filterwarnings("ignore:You have specified a mini-batch size")

# Short episodes, so that a rollout holds time-limit ends (bootstrapped) and fresh starts.
BASE = ["+experiment=smoke", "algo.n_worlds=3", "algo.n_steps=40", "curriculum.episode_scale=0.02", "seed=5"]


class Steps(BaseCallback):
    def _on_step(self) -> bool:
        return True


def _rollout(
    tmp_path: Path, name: str, overrides: list[str], loop, share: bool = True
) -> tuple[Trainer, dict[str, np.ndarray]]:
    plan = plan_training(compose([*BASE, *overrides]))
    trainer = Trainer(plan, RunFolder.create(tmp_path / name, "t", plan.config, seed=plan.seed))
    model = trainer.model
    model.policy.share_global_layer = share
    callback = Steps()
    model._setup_learn(10**6, callback)
    model.set_logger(configure(None, []))
    callback.init_callback(model)
    loop(model, model.env, callback, model.rollout_buffer, model.n_steps)
    buf = model.rollout_buffer
    data = {k: getattr(buf, k).copy() for k in ("observations", "actions", "rewards", "values", "log_probs")}
    data["episode_starts"] = buf.episode_starts.copy()
    data["advantages"] = buf.advantages.copy()
    trainer.herding.close()
    return trainer, data


@pytest.mark.parametrize("share", [False, True])
def test_with_every_slot_flying_the_loop_collects_what_sb3s_does(tmp_path: Path, share: bool) -> None:
    every_slot = ["drones.min=8", "drones.max=8"]
    _, ours = _rollout(tmp_path, "ours", every_slot, lambda m, *a: m.collect_rollouts(*a), share)
    _, sb3 = _rollout(tmp_path, "sb3", every_slot, lambda m, *a: PPO.collect_rollouts(m, *a))
    assert ours["episode_starts"][1:].any(), "no episode ended in the rollout: the bootstrap went untested"
    # The actor reads the local slice either way: the same actions, bit for bit.
    for key in ("observations", "actions", "log_probs", "episode_starts"):
        np.testing.assert_array_equal(ours[key], sb3[key], err_msg=key)
    if share:  # the critic's global-state layer once per world: its sums in another order
        np.testing.assert_allclose(ours["values"], sb3["values"], rtol=1e-5, atol=1e-6)
        assert not np.array_equal(ours["values"], sb3["values"])  # the shared layer did run
    else:
        np.testing.assert_array_equal(ours["values"], sb3["values"])
    # The time-limit bootstrap values all truncated slots in one batch, SB3 one slot at a time: the same
    # up to float rounding.
    np.testing.assert_allclose(ours["rewards"], sb3["rewards"], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(ours["advantages"], sb3["advantages"], rtol=1e-4, atol=1e-5)


def test_padded_slots_get_no_action_log_probability_or_value(tmp_path: Path) -> None:
    trainer, data = _rollout(
        tmp_path, "pad", ["drones.min=3", "drones.max=8"], lambda m, *a: m.collect_rollouts(*a)
    )
    flag = trainer.herding.active_flag_index
    padded = data["observations"][..., flag] < 0.5
    assert padded.any() and (~padded).any()
    assert not data["actions"][padded].any() and not data["log_probs"][padded].any()
    assert not data["values"][padded].any()
    assert np.abs(data["actions"][~padded]).sum(-1).min() > 0  # every flying drone got an action
    assert np.isfinite(data["log_probs"][~padded]).all() and (data["log_probs"][~padded] != 0).all()


def test_rollouts_run_with_their_own_torch_threads_and_updates_with_theirs(tmp_path: Path) -> None:
    seen: list[int] = []

    class Threads(BaseCallback):
        def _on_step(self) -> bool:
            seen.append(th.get_num_threads())
            return True

    plan = plan_training(compose([*BASE, "algo.torch_threads=2", "algo.rollout_threads=1"]))
    trainer = Trainer(plan, RunFolder.create(tmp_path / "threads", "t", plan.config, seed=plan.seed))
    try:
        model = trainer.model
        callback = Threads()
        model._setup_learn(10**6, callback)
        model.set_logger(configure(None, []))
        callback.init_callback(model)
        model.collect_rollouts(model.env, callback, model.rollout_buffer, 4)
        assert seen == [1, 1, 1, 1]
        assert th.get_num_threads() == 2
    finally:
        trainer.herding.close()
        th.set_num_threads(1)
