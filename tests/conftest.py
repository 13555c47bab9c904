"""Shared fixtures: small configs that keep the suite fast."""

from __future__ import annotations

import pytest

from herdctl.config import WorldConfig


@pytest.fixture
def world_config() -> WorldConfig:
    """The paper's default world (16 cows, 4-12 drones, kinematic backend, 60 Hz)."""
    return WorldConfig()


# A training run small enough for the suite: the whole 7-level curriculum in a few seconds.
TINY_TRAIN = (
    "+experiment=smoke",
    "algo.n_worlds=2",
    "algo.n_steps=16",
    "algo.batch_size=256",
    "curriculum.budget_scale=0.0003",
    "train.checkpoint_every=1500",
)


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory: pytest.TempPathFactory):
    """One tiny training run (folder path), trained once per test session in a temporary runs/ root, its
    metrics also in SB3's TensorBoard and CSV formats (train.log.formats)."""
    import os

    from herdctl.train.launch import train_from_args

    root = tmp_path_factory.mktemp("tiny-run")
    cwd = os.getcwd()
    os.chdir(root)
    try:
        (outcome,) = train_from_args([*TINY_TRAIN, "train.log.formats=[mcap,tensorboard,csv]"])
    finally:
        os.chdir(cwd)
    return outcome
