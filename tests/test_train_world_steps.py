"""The critic's global-state layer once per world-step: the same values and updates as the per-drone path.

Each slot's observation is ``[local | world's global state]``; :class:`WorldStepRolloutBuffer` keeps the
state once per world-step and ``HerdingPPO`` computes the critic's first layer on it once per world-step
(herdctl.train.policy, herdctl.train.ppo). Where that is meant to be exact (the buffer, SB3's update loop),
the tests ask for equal bits; where only the order of a sum changes (the shared layer), for float rounding.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure

from herdctl.config.hydra import compose
from herdctl.tracking import RunFolder
from herdctl.train.buffer import MaskedRolloutBuffer, WorldStepRolloutBuffer
from herdctl.train.plan import plan_training
from herdctl.train.policy import SharedActorCentralCriticPolicy
from herdctl.train.trainer import Trainer

pytestmark = pytest.mark.filterwarnings("ignore:You have specified a mini-batch size")

LOCAL, STATE, SLOTS, WORLDS, STEPS = 7, 5, 4, 3, 6  # the local part's last value is the active flag
FLAG = LOCAL - 1
OBS = spaces.Box(-10.0, 10.0, shape=(LOCAL + STATE,), dtype=np.float32)
ACT = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)


def make_policy(**kwargs: Any) -> SharedActorCentralCriticPolicy:
    th.manual_seed(0)
    return SharedActorCentralCriticPolicy(
        OBS, ACT, lambda _: 3e-4, actor_obs_dim=LOCAL, net_arch={"pi": [8], "vf": [16, 16]}, **kwargs
    )


def test_shared_critic_gives_the_per_drone_values_and_gradients() -> None:
    rng = th.Generator().manual_seed(3)
    local, state = th.randn(40, LOCAL, generator=rng), th.randn(9, STATE, generator=rng)
    index = th.randint(0, 9, (40,), generator=rng)
    rows = th.cat([local, state[index]], dim=1)
    actions = th.rand(40, 2, generator=rng) * 2 - 1
    policy = make_policy()
    fast = policy.evaluate_actions_shared(local, state, index, actions)
    slow = policy.evaluate_actions(rows, actions)
    for a, b in zip(fast, slow, strict=True):
        th.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    th.testing.assert_close(policy.predict_values_shared(local, state, index), policy.predict_values(rows))
    grads = []
    for values, log_prob, entropy in (fast, slow):
        policy.zero_grad()
        (values.square().mean() - log_prob.mean() + entropy.mean()).backward()
        grads.append([p.grad.clone() for p in policy.parameters()])
    for a, b in zip(*grads, strict=True):
        th.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)  # through the shared layer too
    # The slow path is the per-drone networks themselves, bit for bit.
    policy.share_global_layer = False
    for a, b in zip(policy.evaluate_actions_shared(local, state, index, actions), slow, strict=True):
        assert th.equal(a, b)


def slot_rollout(seed: int = 1) -> list[np.ndarray]:
    """``STEPS`` slot-observation batches ``(WORLDS * SLOTS, LOCAL + STATE)``, as the environment writes
    them: the world's state in every flying slot, padded slots all zero, 1-4 drones per world."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(STEPS):
        obs = rng.normal(size=(WORLDS, SLOTS, LOCAL + STATE)).astype(np.float32)
        obs[:, :, LOCAL:] = rng.normal(size=(WORLDS, 1, STATE))
        obs[:, :, FLAG] = 1.0
        counts = rng.integers(1, SLOTS + 1, size=WORLDS)
        obs[np.arange(SLOTS)[None] >= counts[:, None]] = 0.0
        out.append(obs.reshape(WORLDS * SLOTS, -1))
    return out


def filled(buffer_class: type, **kwargs: Any):
    buffer = buffer_class(
        STEPS, OBS, ACT, n_envs=WORLDS * SLOTS, active_flag_index=FLAG, gamma=0.9, gae_lambda=0.9, **kwargs
    )
    rng = np.random.default_rng(2)
    n = WORLDS * SLOTS
    for obs in slot_rollout():
        flying = obs[:, FLAG] > 0.5
        buffer.add(
            obs,
            rng.uniform(-1, 1, (n, 2)).astype(np.float32) * flying[:, None],
            rng.normal(size=n).astype(np.float32) * flying,
            np.zeros(n, dtype=np.float32),
            th.as_tensor(rng.normal(size=n).astype(np.float32) * flying),
            th.as_tensor(rng.normal(size=n).astype(np.float32) * flying),
        )
    buffer.compute_returns_and_advantage(th.zeros(n), np.zeros(n, dtype=bool))
    return buffer


def world_buffer() -> WorldStepRolloutBuffer:
    return filled(WorldStepRolloutBuffer, local_dim=LOCAL, slots_per_world=SLOTS)


def test_world_step_buffer_serves_what_the_masked_buffer_does_bit_for_bit() -> None:
    ours, theirs = world_buffer(), filled(MaskedRolloutBuffer)
    np.testing.assert_array_equal(ours.observations, np.stack(slot_rollout()))
    np.testing.assert_array_equal(ours.advantages, theirs.advantages)
    assert ours.world_state.nbytes + ours.local_obs.nbytes < 0.8 * theirs.observations.nbytes
    for batch in (5, None):
        np.random.seed(7)  # noqa: NPY002 - both buffers draw from the global stream, as SB3
        a = list(ours.get(batch))
        np.random.seed(7)  # noqa: NPY002 - both buffers draw from the global stream, as SB3
        b = list(theirs.get(batch))
        assert len(a) == len(b) > 0
        for x, y in zip(a, b, strict=True):
            for field_x, field_y in zip(x, y, strict=True):
                assert th.equal(field_x, field_y)


@pytest.mark.parametrize("batch_size", [1, 5, 8, 1000])
def test_world_step_minibatches_hold_whole_world_steps_and_every_row_once(batch_size: int) -> None:
    buffer = world_buffer()
    active = buffer.active_count
    seen: list[tuple[float, ...]] = []
    batches = list(buffer.world_step_batches(batch_size, "world_steps"))
    world_steps_seen = []
    for k, b in enumerate(batches):
        assert len(b.state) == int(b.index.max()) + 1 and b.index.unique().numel() == len(b.state)
        obs = b.observations.numpy()
        assert (obs[:, FLAG] == 1.0).all()
        seen += [tuple(row) for row in obs]
        world_steps_seen += [tuple(row) for row in b.state.numpy()]
        if k < len(batches) - 1:  # cut at the first world-step boundary past batch_size rows
            assert batch_size <= len(b.local) < batch_size + SLOTS
    stored = buffer.observations[buffer.active]
    assert len(seen) == active and sorted(seen) == sorted(tuple(row) for row in stored)
    # Every world-step's drones are in one minibatch: no world-step's state is served twice.
    assert len(world_steps_seen) == len(set(world_steps_seen)) == STEPS * WORLDS
    # Row minibatches serve each world-step's state once per minibatch that has its drones.
    rows = list(buffer.world_step_batches(batch_size, "rows"))
    assert sum(len(b.local) for b in rows) == active
    for b in rows:
        np.testing.assert_array_equal(b.observations[:, LOCAL:].numpy(), b.state[b.index].numpy())


def test_a_padded_slot_0_and_an_unknown_draw_are_errors() -> None:
    buffer = WorldStepRolloutBuffer(
        STEPS, OBS, ACT, n_envs=WORLDS * SLOTS, active_flag_index=FLAG, local_dim=LOCAL, slots_per_world=SLOTS
    )
    obs = slot_rollout()[0]
    obs[0] = 0.0
    n = WORLDS * SLOTS
    with pytest.raises(ValueError, match="slot 0 is padded"):
        buffer.add(obs, np.zeros((n, 2)), np.zeros(n), np.zeros(n), th.zeros(n), th.zeros(n))
    with pytest.raises(ValueError, match="minibatch='drones' is unknown: allowed world_steps, rows"):
        next(world_buffer().world_step_batches(4, "drones"))
    with pytest.raises(ValueError, match="slots_per_world=5 must divide n_envs=12"):
        WorldStepRolloutBuffer(
            STEPS, OBS, ACT, n_envs=12, active_flag_index=FLAG, local_dim=LOCAL, slots_per_world=5
        )


# -- the update, on rollouts of the training environment ---------------------------------------------------
BASE = ["+experiment=smoke", "algo.n_worlds=3", "algo.n_steps=24", "curriculum.episode_scale=0.02", "seed=5"]


class Steps(BaseCallback):
    def _on_step(self) -> bool:
        return True


def _trained(
    tmp_path: Path, name: str, overrides: list[str], share: bool, train, updates: int = 2
) -> list[th.Tensor]:
    """Weights after ``updates`` rollouts and updates (``train(model)``) of a tiny training setup."""
    plan = plan_training(compose([*BASE, *overrides]))
    trainer = Trainer(plan, RunFolder.create(tmp_path / name, "t", plan.config, seed=plan.seed))
    try:
        model = trainer.model
        assert isinstance(model.rollout_buffer, WorldStepRolloutBuffer)
        model.policy.share_global_layer = share
        callback = Steps()
        model._setup_learn(10**6, callback)
        model.set_logger(configure(None, []))
        callback.init_callback(model)
        for _ in range(updates):
            model.collect_rollouts(model.env, callback, model.rollout_buffer, model.n_steps)
            train(model)
        return [p.detach().clone() for p in model.policy.parameters()]
    finally:
        trainer.herding.close()


def test_the_update_is_sb3s_update_bit_for_bit_on_the_per_drone_path(tmp_path: Path) -> None:
    rows = ["algo.minibatch=rows", "algo.batch_size=200"]
    ours = _trained(tmp_path, "ours", rows, False, lambda m: m.train())
    sb3 = _trained(tmp_path, "sb3", rows, False, lambda m: PPO.train(m))
    assert all(th.equal(a, b) for a, b in zip(ours, sb3, strict=True))
    # The shared layer changes the order of sums only: the same weights to float rounding.
    shared = _trained(tmp_path, "shared", rows, True, lambda m: m.train())
    for a, b in zip(shared, sb3, strict=True):
        th.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)
    assert not all(th.equal(a, b) for a, b in zip(shared, sb3, strict=True))  # the fast path did run


def test_world_step_minibatches_of_one_whole_rollout_give_the_same_update(tmp_path: Path) -> None:
    # One minibatch of every row: the gradient does not depend on how the rows were drawn.
    whole = ["algo.batch_size=100000", "algo.n_epochs=2"]
    by_world = _trained(tmp_path, "world", [*whole, "algo.minibatch=world_steps"], True, lambda m: m.train())
    by_row = _trained(tmp_path, "rows", [*whole, "algo.minibatch=rows"], False, lambda m: PPO.train(m))
    for a, b in zip(by_world, by_row, strict=True):
        th.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)


def test_a_checkpoint_of_the_per_drone_buffer_loads_for_evaluation_and_init_from(tmp_path: Path) -> None:
    """Checkpoints written before the world-step buffer (revision 43b66e6 and older) name
    ``MaskedRolloutBuffer`` and its one argument; they must still load."""
    from herdctl.control.learned import LearnedController
    from herdctl.env import HerdingEnvCore
    from herdctl.env.config import env_config

    plan = plan_training(compose(BASE))
    old = Trainer(plan, RunFolder.create(tmp_path / "old", "t", plan.config, seed=plan.seed))
    try:
        old.model.rollout_buffer_class = MaskedRolloutBuffer  # what 43b66e6's trainer saved
        old.model.rollout_buffer_kwargs = {"active_flag_index": old.herding.active_flag_index}
        del old.model.minibatch
        with th.no_grad():
            for p in old.model.policy.parameters():
                p.add_(0.01)  # weights no fresh model has
        path = old.write("old.zip", old._capture())
        weights = old.model.policy.state_dict()
    finally:
        old.herding.close()
    assert isinstance(PPO.load(path, device="cpu").rollout_buffer, MaskedRolloutBuffer)
    core = HerdingEnvCore(env_config(plan.config), 2, seed=0)
    core.reset()
    actor = LearnedController.from_checkpoint(path, core).actor
    obs = th.as_tensor(core.obs.reshape(-1, core.obs_size))
    with th.no_grad():
        expected = old.model.policy.action_net(old.model.policy.mlp_extractor.policy_net(obs))
        assert th.equal(actor(obs), expected)
    warm = Trainer(
        plan, RunFolder.create(tmp_path / "warm", "t", plan.config, seed=plan.seed), init_from=path
    )
    try:
        assert isinstance(warm.model.rollout_buffer, WorldStepRolloutBuffer)
        assert all(th.equal(weights[k], v) for k, v in warm.model.policy.state_dict().items())
    finally:
        warm.herding.close()


def test_an_unknown_minibatch_draw_is_a_config_error() -> None:
    from herdctl.errors import ConfigError

    with pytest.raises(ConfigError, match="algo.minibatch='drones' is unknown: allowed world_steps, rows"):
        plan_training(compose([*BASE, "algo.minibatch=drones"]))
