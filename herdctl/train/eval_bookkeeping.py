"""What a training run keeps of its evaluations during training (``train.eval``): when the next is due, the
best so far (``best.zip``: the best score, :attr:`herdctl.train.periodic_eval.PeriodicEvaluator.score_name`)
and each point's ``/train/eval`` message.

The evaluation itself is :class:`herdctl.train.periodic_eval.PeriodicEvaluator`; this is the
:class:`herdctl.train.trainer.Trainer`'s bookkeeping around it, a mixin of the trainer. Its counters live in
the trainer's ``counters`` (checkpointed with the others), so a resumed run evaluates at the same points and
keeps the same best.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING, Any

from herdctl.tracking import formats
from herdctl.train.periodic_eval import PeriodicEvaluator

if TYPE_CHECKING:
    from stable_baselines3 import PPO

    from herdctl.tracking import McapLogWriter, RunFolder
    from herdctl.tracking.sb3 import SB3Outputs
    from herdctl.train.display import TrainingDisplay
    from herdctl.train.plan import TrainingPlan

log = logging.getLogger("herdctl.train")


class EvalBookkeepingMixin:
    """The evaluation part of :class:`herdctl.train.trainer.Trainer`, which inherits it: it reads the
    trainer's plan, run state, counters, model, wall clock and outputs (declared below), and owns
    ``evaluator`` and the ``counters`` of ``train.eval``."""

    plan: TrainingPlan
    run_folder: RunFolder
    model: PPO
    mcap: McapLogWriter | None
    ui: TrainingDisplay | None
    outputs: SB3Outputs | None
    state: dict[str, Any]
    counters: dict[str, Any]
    evaluator: PeriodicEvaluator | None
    wall_s: float

    def _start_evals(self) -> None:
        """The evaluator and its counters (none with ``train.eval.enabled=false``), at the run's start."""
        plan = self.plan
        self.evaluator = None
        if plan.train.eval.enabled:
            self.evaluator = PeriodicEvaluator(plan.env, plan.train.eval)
            self.counters.update(
                next_eval=plan.train.eval.every,  # agent-steps past which the next evaluation is due
                eval_due=False,  # one is due at the next rollout boundary
                evals=0,  # evaluations so far
                best_score=None,  # the best score (effectiveness, or share in the paddock) at best_at drones
                best_agent_steps=None,  # agent-steps of that evaluation (best.zip)
                evals_wall_s=0.0,  # of which spent in evaluations
                last_eval_steps=-1,  # agent-steps of the last evaluation (the run's end gets one if not)
            )

    def _periodic_eval(self, final: bool = False) -> bool:
        """Evaluate the current actor on the fixed scenarios, log the point to ``/train/eval`` and keep the
        best; True if this point is the best so far (strictly better, as ``EvalCallback`` keeps its best).
        ``final``: the point at the run's end, after the last level."""
        assert self.evaluator is not None
        counters = self.counters
        wall, spent = self.wall_s, float(counters["evals_wall_s"])  # as the weights stand, before this one
        if self.ui is not None:
            self.ui.set_status(
                f"evaluating: {self.plan.train.eval.episodes} dev episodes at each of "
                f"{list(self.plan.train.eval.drone_counts or ())} drones"
            )
        point = self.evaluator.evaluate(self.model.policy)
        if self.ui is not None:
            self.ui.set_status("")
        counters["evals"] += 1
        counters["evals_wall_s"] = spent + point.eval_s
        counters["last_eval_steps"] = int(self.state["agent_steps"])
        if "best_effectiveness" in counters:  # resumed from an older revision's checkpoint: its name for it
            counters["best_score"] = counters.pop("best_effectiveness")
        name = self.evaluator.score_name
        scores = point.score(name)  # per drone count
        score = scores[self.plan.train.eval.best_at]
        best = counters["best_score"] is None or score > counters["best_score"]
        if best:
            counters.update(best_score=score, best_agent_steps=int(self.state["agent_steps"]))
            counters["best_point_effectiveness"] = point.effectiveness[self.plan.train.eval.best_at]
        level = int(self.state["level"])
        message = self.evaluator.message(
            point,
            agent_steps=int(self.state["agent_steps"]),
            wall_s=wall,
            evals_wall_s=spent,
            evaluation=int(counters["evals"]),
            final=final,
            level=level + 1,
            level_name=self.plan.curriculum.levels[level].name,
            best=best,
            best_score=counters["best_score"],
            best_agent_steps=counters["best_agent_steps"],
        )
        if self.mcap is not None:
            self.mcap.write_metrics(formats.TRAIN_EVAL, message, self.mcap.elapsed_s())
        if self.outputs is not None:
            self.outputs.write("eval", message, int(self.state["agent_steps"]), keep_namespaces=False)
        counts = ", ".join(f"{c}: {scores[c]:.1f} %" for c in self.plan.train.eval.drone_counts)
        log.info(
            "eval %d at %s agent-steps (%d dev episodes per count, %.0f s): %s %s%s",
            counters["evals"],
            f"{self.state['agent_steps']:,}",
            self.plan.train.eval.episodes,
            point.eval_s,
            name.replace("_", " "),
            counts,
            " (best so far: best.zip)" if best else "",
        )
        if best:
            self.run_folder.update(extra={"eval_best": self._best_record()})
        return best

    def _final_eval_due(self) -> bool:
        """Whether the run's end gets an evaluation: one of ``train.eval`` that has evaluated before (a run
        shorter than ``every`` gets none) and not yet at these agent-steps."""
        if self.evaluator is None or not self.counters["evals"]:
            return False
        return int(self.counters["last_eval_steps"]) != int(self.state["agent_steps"])

    def _best_record(self) -> dict[str, Any]:
        """What ``best.zip`` scored and on what (the manifest's ``extra.eval_best``)."""
        cfg = self.plan.train.eval
        assert self.evaluator is not None
        return {
            "score_name": self.evaluator.score_name,
            "score": self.counters["best_score"],
            "effectiveness": self.counters.get("best_point_effectiveness"),
            "agent_steps": self.counters["best_agent_steps"],
            "drone_count": cfg.best_at,
            "episodes": cfg.episodes,
            "split": "dev",
            "seed": cfg.seed,
            "episode_seconds": cfg.episode_seconds,
            "shield": self.plan.env.world.shield.label,
            "checkpoint": "best.zip",
        }
