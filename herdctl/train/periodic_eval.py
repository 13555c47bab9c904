"""Evaluation during training: the current actor on a fixed set of dev-split scenarios (``train.eval``).

rl-baselines3-zoo's ``EvalCallback`` (SB3 ``stable_baselines3/common/callbacks.py``) evaluates the policy
deterministically every ``eval_freq`` steps on a separate environment and keeps ``best_model.zip``. herdctl
does the same with the paper's protocol (section 4.2, :func:`herdctl.protocol.play.run_protocol`, the one
``herdctl eval`` runs): every ``train.eval.every`` agent-steps, at the next rollout boundary, the actor's
mean action (:class:`herdctl.control.learned.LearnedController`) flies the first ``episodes`` scenarios of
the dev split of the eval seed at each of ``drone_counts``, in the run's own world, cattle preset and safety
shield, episodes of ``episode_seconds`` with success endings off. The scenarios are the same at every point,
so successive points differ by the weights alone; they are also the first episodes ``herdctl eval`` plays on
the dev split, so a point compares with a full evaluation of the same weights.

A point's *score*, which ``best.zip`` keeps the best of, is the task's own measure: the mean final
effectiveness (%) when encircling, the mean final share of the herd inside the goal paddock (%) with
``task=drive`` (an encirclement score would keep a checkpoint that rings the herd where it stands).

Training is not disturbed: the evaluation plays in its own environment, on a copy of the actor, with one
torch thread, and the NumPy, torch and Python global random streams are put back as they were, so a run with
evaluations trains the same weights, bit for bit, as one without.
"""

from __future__ import annotations

import copy
import dataclasses
import random
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th

from herdctl.control.learned import LearnedController, actor_of
from herdctl.env import HerdingEnvCore
from herdctl.env.config import HerdingEnvConfig
from herdctl.protocol.episodes import episode_rows, summarise
from herdctl.protocol.play import run_protocol
from herdctl.tracking.formats import EVAL_SCORES
from herdctl.train.config import PeriodicEvalConfig
from herdctl.world.scenario import split_ids

SPLIT = "dev"  # training never selects on held-out scenarios
SCORES = EVAL_SCORES  # score name -> what it is; the task picks one (PeriodicEvaluator.score_name)


@dataclass(frozen=True)
class EvalPoint:
    """One evaluation during training.

    :param effectiveness: drone count -> mean final effectiveness (%) over the episodes (0 for a collision).
    :param collisions: drone count -> episodes ended by a drone-drone collision.
    :param centroid_distance: drone count -> mean final distance between the drones' and the herd's
        centroids, m.
    :param endings: drone count -> how many episodes ended by each reason.
    :param eval_s: wall seconds the evaluation took.
    :param goal_fraction: drone count -> mean final share of the herd inside the goal paddock (%); empty
        without a paddock.
    """

    effectiveness: dict[int, float]
    collisions: dict[int, int]
    centroid_distance: dict[int, float]
    endings: dict[int, dict[str, int]]
    eval_s: float
    goal_fraction: dict[int, float] = dataclasses.field(default_factory=dict)

    def score(self, name: str) -> dict[int, float]:
        """Drone count -> the score ``name`` (a key of :data:`SCORES`)."""
        if name not in SCORES:
            raise KeyError(f"unknown score {name!r}: allowed {sorted(SCORES)}")
        return self.effectiveness if name == "effectiveness" else self.goal_fraction


def eval_env(env: HerdingEnvConfig, cfg: PeriodicEvalConfig) -> HerdingEnvConfig:
    """The run's environment with the evaluation's episode length (the drone slots stay the run's, so the
    actor reads the observation it was trained on)."""
    task = env.task
    termination = dataclasses.replace(task.termination, episode_seconds=cfg.episode_seconds)
    return dataclasses.replace(env, task=dataclasses.replace(task, termination=termination))


class PeriodicEvaluator:
    """Plays the fixed evaluation scenarios with a policy's actor.

    :param env: the run's environment (world, cattle, shield, observation).
    :param cfg: ``train.eval``.
    """

    def __init__(self, env: HerdingEnvConfig, cfg: PeriodicEvalConfig) -> None:
        self.cfg = cfg
        self.env = eval_env(env, cfg)

    @property
    def score_name(self) -> str:
        """The score ``best.zip`` keeps the best of: ``goal_fraction`` with a goal paddock (``task=drive``),
        else ``effectiveness``."""
        return "goal_fraction" if self.env.world.env.goal.enabled else "effectiveness"

    @property
    def scenario_ids(self) -> np.ndarray:
        """``(episodes,)`` the dev-split scenario ids every point plays."""
        return split_ids(SPLIT, self.cfg.episodes)

    def evaluate(self, policy: Any) -> EvalPoint:
        """Evaluate ``policy``'s actor (:func:`~herdctl.control.learned.actor_of`, copied) on the
        fixed scenarios; the global random streams and torch's thread count are left as they were."""
        started = time.perf_counter()
        actor = copy.deepcopy(actor_of(policy))
        actor.requires_grad_(False)
        streams = (th.get_rng_state(), np.random.get_state(), random.getstate())  # noqa: NPY002
        threads = th.get_num_threads()
        th.set_num_threads(1)  # the same numbers whatever threads training uses
        rows: list[dict[str, Any]] = []
        try:

            def make(core: HerdingEnvCore) -> LearnedController:
                return LearnedController(actor, core)

            collision = self.env.task.termination.collision_distance
            for batch in run_protocol(
                make,
                self.env,
                tuple(self.cfg.drone_counts),
                self.cfg.episodes,
                self.cfg.seed,
                batch_size=self.cfg.episodes,
                split=SPLIT,
            ):
                # (the closest-approach threshold, 0.5 m, feeds no figure logged here)
                rows.extend(episode_rows(batch, "rl", collision, 0.5))
        finally:
            th.set_num_threads(threads)
            th.set_rng_state(streams[0])
            np.random.set_state(streams[1])  # noqa: NPY002
            random.setstate(streams[2])
        summary = {int(r["drone_count"]): r for r in summarise(rows)}
        endings: dict[int, dict[str, int]] = {}
        centroid: dict[int, list[float]] = {}
        for row in rows:
            centroid.setdefault(int(row["drone_count"]), []).append(row["centroid_distance_final"])
            per = endings.setdefault(int(row["drone_count"]), {})
            per[row["ending"]] = per.get(row["ending"], 0) + 1
        goal: dict[int, float] = {}
        if self.score_name == "goal_fraction":
            goal = {c: 100.0 * float(s["goal_fraction_final_mean"]) for c, s in summary.items()}
        return EvalPoint(
            effectiveness={c: float(s["effectiveness_mean"]) for c, s in summary.items()},
            collisions={c: int(s["collisions"]) for c, s in summary.items()},
            centroid_distance={c: float(np.mean(d)) for c, d in centroid.items()},
            endings=endings,
            eval_s=time.perf_counter() - started,
            goal_fraction=goal,
        )

    def message(self, point: EvalPoint, **context: Any) -> dict[str, Any]:
        """The ``/train/eval`` message of ``point``.

        Per drone count ``n``: ``drones_<n>/effectiveness`` (mean final, %), with a paddock
        ``drones_<n>/goal_fraction`` (mean final share in it, %), ``drones_<n>/collisions`` and
        ``drones_<n>/endings/<reason>``; ``effectiveness`` and the ``score`` (named ``score_name``) at
        ``best_at``; what the scenarios are (split, seed, first and last id, episodes, seconds, shield); and
        ``context`` (agent-steps, wall seconds, the level, the best so far).
        """
        cfg = self.cfg
        ids = self.scenario_ids
        name = self.score_name
        out: dict[str, Any] = {
            **context,
            "score_name": name,
            "score": point.score(name)[cfg.best_at],
            "effectiveness": point.effectiveness[cfg.best_at],
            "best_at": cfg.best_at,
            "eval_s": point.eval_s,
            "split": SPLIT,
            "seed": cfg.seed,
            "episodes": cfg.episodes,
            "first_scenario": int(ids[0]),
            "last_scenario": int(ids[-1]),
            "episode_seconds": cfg.episode_seconds,
            "shield": self.env.world.shield.label,
            "drone_counts": list(cfg.drone_counts),
        }
        for count in cfg.drone_counts:
            out[f"drones_{count}/effectiveness"] = point.effectiveness[count]
            if count in point.goal_fraction:
                out[f"drones_{count}/goal_fraction"] = point.goal_fraction[count]
            out[f"drones_{count}/collisions"] = point.collisions[count]
            out[f"drones_{count}/centroid_distance"] = point.centroid_distance[count]
            for reason, n in sorted(point.endings[count].items()):
                out[f"drones_{count}/endings/{reason}"] = n
        return out
