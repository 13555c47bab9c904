"""Imitation warm start (train.pretrain): demonstrations, behaviour cloning, and the held actor."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch as th
from conftest import TINY_TRAIN

from herdctl.config.hydra import compose
from herdctl.control import CBFController, StrombomController
from herdctl.env.config import env_config
from herdctl.errors import ConfigError
from herdctl.tracking import McapLogReader, RunFolder
from herdctl.tracking.checkpoint import read_state
from herdctl.train.callback import CurriculumCallback
from herdctl.train.imitation import Demonstrations, clone_actor, collect_demonstrations, teacher_of
from herdctl.train.plan import plan_training
from herdctl.train.trainer import Trainer


def test_demonstrations_are_the_teachers_commands_on_local_observations():
    env = env_config(compose(["drones.min=4", "drones.max=6"]))
    demos = collect_demonstrations(env, env.task, CBFController(), n_worlds=3, steps=30, every=3, seed=0)
    from herdctl.env.layout import observation_layout

    assert demos.obs.shape[1] == observation_layout(env.obs, env.world).size  # the actor's observation only
    assert demos.actions.shape[1] == 2
    assert len(demos.obs) == len(demos.actions) == sum(10 * n for n in _counts(env, 3))
    assert (demos.obs[:, -1] == 1.0).all()  # only drones that fly: the active flag is set
    assert (np.hypot(demos.actions[:, 0], demos.actions[:, 1]) <= 1.0 + 1e-6).all()
    assert np.abs(demos.actions).max() > 0.1  # the teacher moves
    again = collect_demonstrations(env, env.task, CBFController(), n_worlds=3, steps=30, every=3, seed=0)
    np.testing.assert_array_equal(demos.actions, again.actions)


def test_strombom_teaches_the_drive_from_the_paddock_in_view():
    """``teacher: strombom`` on task=drive: the labels are Strombom's driving commands over the top speed, on
    observations that hold the paddock (obs.goal)."""
    from herdctl.env import HerdingEnvCore
    from herdctl.env.layout import observation_layout

    assert isinstance(teacher_of("strombom"), StrombomController)
    assert isinstance(teacher_of("cbf"), CBFController)
    with pytest.raises(ValueError, match="allowed cbf, strombom"):
        teacher_of("ppo")
    env = env_config(compose(["task=drive", "reward=drive", "drones.min=8", "drones.max=8"]))
    layout = observation_layout(env.obs, env.world)
    assert "goal_xy" in layout.names  # the student sees where the teacher drives to
    demos = collect_demonstrations(env, env.task, StrombomController(), n_worlds=2, steps=12, every=4, seed=3)
    assert len(demos.obs) == 3 * 2 * 8

    # The first step's labels, recomputed from a fresh world of the same seed.
    core = HerdingEnvCore(env, 2, seed=3)
    core.reset()
    teacher = StrombomController()
    expected = teacher.act(core.world) / env.world.env.drone.max_speed
    assert teacher.last_plan is not None and teacher.last_plan.driving.any()  # it drives, not rings
    np.testing.assert_allclose(demos.actions[:16], expected[core.active_mask], rtol=0, atol=1e-6)
    np.testing.assert_array_equal(demos.obs[:16], core.obs[core.active_mask])
    core.close()


def _counts(env, worlds: int) -> list[int]:
    from herdctl.env import HerdingEnvCore
    from herdctl.world.scenario import training_ids

    # The first episodes' drone counts, of the training split's ids.
    core = HerdingEnvCore(env, worlds, seed=0)
    return core.draw_drone_counts(training_ids(np.zeros(worlds), np.arange(worlds), worlds)).tolist()


def test_cloning_fits_the_teacher():
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(2048, 5)).astype(np.float32)
    target = np.tanh(obs[:, :2] @ np.array([[0.5, -0.3], [0.2, 0.4]], dtype=np.float32))
    actor = th.nn.Sequential(th.nn.Linear(5, 32), th.nn.Tanh(), th.nn.Linear(32, 2))
    losses = clone_actor(
        actor, Demonstrations(obs, target, 1), epochs=30, batch_size=256, learning_rate=3e-3, seed=0
    )
    assert losses[-1] < 0.05 * losses[0] and losses[-1] < 2e-3


def _plan(tmp_path: Path, *extra: str):
    cfg = compose(
        [
            *TINY_TRAIN,
            "train.pretrain.teacher=cbf",
            "train.pretrain.worlds=2",
            "train.pretrain.seconds=1",
            "train.pretrain.epochs=3",
            "train.pretrain.critic_updates=2",
            *extra,
        ]
    )
    plan = plan_training(cfg)
    return plan, RunFolder.create(tmp_path, "imitation", plan.config, seed=0)


def _actor(trainer: Trainer) -> list[th.Tensor]:
    policy = trainer.model.policy
    return [p.detach().clone() for p in (*policy.mlp_extractor.policy_net.parameters(), policy.log_std)]


def _critic(trainer: Trainer) -> list[th.Tensor]:
    return [p.detach().clone() for p in trainer.model.policy.mlp_extractor.value_net.parameters()]


def test_warm_start_holds_the_actor_while_the_critic_learns(tmp_path: Path, monkeypatch):
    # The curriculum cut to 1/6 of the tiny budget: about 20 updates, of which the test reads the first 4.
    plan, run = _plan(tmp_path, "curriculum.budget_scale=0.00005")
    trainer = Trainer(plan, run)
    fresh = _actor(trainer)
    seen: list[tuple[list[th.Tensor], list[th.Tensor]]] = []
    cloned: list[list[th.Tensor]] = []
    pretrain, on_rollout_end = Trainer.pretrain, CurriculumCallback._on_rollout_end

    def record_pretrain(self: Trainer, mcap=None) -> list[float]:
        losses = pretrain(self, mcap)
        assert losses[-1] < losses[0]
        cloned.append(_actor(self))
        return losses

    def record(self: CurriculumCallback) -> None:
        seen.append((_actor(self.trainer), _critic(self.trainer)))
        on_rollout_end(self)

    monkeypatch.setattr(Trainer, "pretrain", record_pretrain)
    monkeypatch.setattr(CurriculumCallback, "_on_rollout_end", record)
    with run:
        trainer.run()
    (cloned,) = cloned
    assert not all(th.equal(a, b) for a, b in zip(fresh, cloned, strict=True))
    assert th.allclose(cloned[-1], th.tensor(plan.train.pretrain.log_std))
    # Updates 1 and 2 ran with the actor held: it is unchanged before the third, the critic is not.
    assert len(seen) >= 4
    assert all(th.equal(a, b) for a, b in zip(seen[0][0], cloned, strict=True))
    assert all(th.equal(a, b) for a, b in zip(seen[2][0], cloned, strict=True))
    assert not all(th.equal(a, b) for a, b in zip(seen[2][1], seen[0][1], strict=True))
    assert not all(th.equal(a, b) for a, b in zip(seen[3][0], cloned, strict=True))  # then it moves
    assert read_state(run.checkpoints_dir / "pretrained.zip")["pretrained"] is True
    assert read_state(run.checkpoints_dir / "final.zip")["pretrained"] is True
    (message,) = McapLogReader(run.log_path("train.mcap")).read("/train/pretrain")
    assert message.data["teacher"] == "cbf" and message.data["samples"] > 0


def test_weights_from_a_checkpoint_skip_the_warm_start(tmp_path: Path, tiny_run):
    plan, run = _plan(tmp_path)
    trainer = Trainer(plan, run, init_from=Path(tiny_run.output_dir) / "checkpoints" / "final.zip")
    assert trainer.state["pretrained"] is True


def test_a_run_from_weights_holds_its_actor_for_init_critic_updates(tmp_path: Path, monkeypatch, tiny_run):
    """``train.init_critic_updates=2``: a run from init_from weights starts with exactly those weights held
    for two updates while its critic moves, then trains them; with 0 the first update moves them."""
    start = Path(tiny_run.output_dir) / "checkpoints" / "final.zip"
    seen: dict[int, list[tuple[list[th.Tensor], list[th.Tensor]]]] = {}
    on_rollout_end = CurriculumCallback._on_rollout_end

    def record(self: CurriculumCallback) -> None:
        seen.setdefault(self.trainer.plan.train.init_critic_updates, []).append(
            (_actor(self.trainer), _critic(self.trainer))
        )
        on_rollout_end(self)

    monkeypatch.setattr(CurriculumCallback, "_on_rollout_end", record)
    for hold in (2, 0):
        cfg = compose([*TINY_TRAIN, f"train.init_critic_updates={hold}", "curriculum.budget_scale=0.00005"])
        plan = plan_training(cfg)
        run = RunFolder.create(tmp_path / str(hold), "hold", plan.config, seed=0)
        trainer = Trainer(plan, run, init_from=start)
        assert trainer.actor_held is (hold > 0)
        with run:
            trainer.run()
    held, free = seen[2], seen[0]
    assert len(held) >= 4 and len(free) >= 2
    assert all(th.equal(a, b) for a, b in zip(held[0][0], held[2][0], strict=True))  # two updates, held
    assert not all(th.equal(a, b) for a, b in zip(held[0][1], held[2][1], strict=True))  # the critic learns
    assert not all(th.equal(a, b) for a, b in zip(held[2][0], held[3][0], strict=True))  # then it moves
    assert all(th.equal(a, b) for a, b in zip(held[0][0], free[0][0], strict=True))  # the same start weights
    assert not all(th.equal(a, b) for a, b in zip(free[0][0], free[1][0], strict=True))


def test_pretrain_only_ends_the_run_with_the_cloned_actor(tmp_path: Path):
    """``train.pretrain.only=true``: no PPO level trains; final.zip is the cloned actor, as pretrained.zip."""
    from herdctl.tracking.checkpoint import load_zip

    plan, run = _plan(tmp_path, "train.pretrain.only=true")
    trainer = Trainer(plan, run)
    with run:
        result = trainer.run()
    names = sorted(p.name for p in run.checkpoints_dir.glob("*.zip"))
    assert names == ["final.zip", "pretrained.zip"]
    assert result.agent_steps == 0
    final, cloned = (load_zip(run.checkpoints_dir / n)[1]["policy"] for n in ("final.zip", "pretrained.zip"))
    assert final.keys() == cloned.keys() and all(th.equal(final[k], cloned[k]) for k in final)
    assert read_state(run.checkpoints_dir / "final.zip")["pretrained"] is True
    with pytest.raises(ConfigError, match=r"train\.pretrain\.only=true needs a teacher"):
        plan_training(compose([*TINY_TRAIN, "train.pretrain.only=true"]))


def test_pretrain_only_from_another_runs_weights_is_refused(tmp_path: Path):
    """A run from ``init_from`` skips the warm start, so ``only`` would end it on the start weights."""
    from herdctl.train.checks import validate_training

    teacher = [*TINY_TRAIN, "train.pretrain.teacher=cbf", "train.pretrain.only=true"]
    with pytest.raises(ConfigError, match=r"train\.pretrain\.only=true with init_from=.*drop init_from"):
        validate_training(compose([*teacher, f"init_from={tmp_path / 'final.zip'}"]))
    assert validate_training(compose(teacher)).train.pretrain.only  # without init_from it plans


def test_bad_pretrain_values_name_their_key():
    with pytest.raises(
        ConfigError, match=r"train\.pretrain\.teacher='ppo' is unknown: allowed null \(off\), cbf, strombom"
    ):
        plan_training(compose([*TINY_TRAIN, "train.pretrain.teacher=ppo"]))
    with pytest.raises(ConfigError, match=r"train\.pretrain\.every=0 is out of range"):
        plan_training(compose([*TINY_TRAIN, "train.pretrain.every=0"]))


def test_the_paper_trains_from_scratch():
    assert plan_training(compose(list(TINY_TRAIN))).train.pretrain.teacher is None
