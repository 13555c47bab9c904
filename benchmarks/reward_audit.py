"""What a curriculum level's reward pays each way an episode can end: returns and terms, per ending.

The paper preset's level-1 training moves away from the level's success and towards drone-drone collisions
(docs/reproduction.md, "Results"). This plays episodes of one level through the environment, reward
weights, level overrides, terminal bonuses and penalties the trainer uses for it (herdctl's own
:func:`herdctl.train.plan.plan_training` and :class:`herdctl.env.HerdingVecEnv`; nothing of the reward is
computed here), under a policy, and prints per ending (collision, success, time limit, ...):

- episodes, mean length, mean undiscounted return per drone and mean discounted return from step 0 at the
  algo's ``gamma``, each with a 95 % interval (normal approximation over episodes);
- the mean contribution of every weighted reward term (``weight x term`` summed over the episode, as the
  trainer's ``train/reward/<term>`` metrics sum them), the terminal bonus and penalties included; the terms
  add up to the return;
- what the trainer's advantage sees near the ending: the mean per-step reward without the terminal terms
  over the episode and over its last second, the discounted return from one second before the end, and the
  critic's value there and at step 0 (learned policies).

    python benchmarks/reward_audit.py [hydra overrides] [--level 1] [--policy init] [--episodes 200]
        [--worlds 24] [--deterministic] [--markdown] [--json FILE]

Overrides default to ``+experiment=paper``. ``--policy init`` is the freshly initialised policy of the
config's ``seed`` as :class:`herdctl.train.trainer.Trainer` builds it; ``--policy <checkpoint.zip>`` a
trained one (its weights, as ``init_from`` loads them); ``random`` and ``cbf`` the scripted controllers.
Actions are sampled from the policy as in a training rollout (``--deterministic``: its mean). Episodes are
chosen by their start, not their end (world ``w``'s ``e``-th episode counts if ``e * worlds + w`` is below
``--episodes``), so short endings are not over-counted; they are the training split's scenarios of the
seed, the first ones the trainer's worlds play when ``--worlds`` is ``algo.n_worlds``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

from herdctl.config.hydra import compose
from herdctl.env import HerdingVecEnv
from herdctl.env.reward_model import TERM_NAMES
from herdctl.env.terminations import ENDINGS
from herdctl.errors import HerdctlError
from herdctl.report.document import Table, markdown_table
from herdctl.train.plan import TrainingPlan, plan_training

DEFAULT_OVERRIDES = ("+experiment=paper",)
# The terms paid once, on an episode's last step: the terminal bonus's parts and the ending penalties.
TERMINAL_TERMS = ("terminal_centroid", "terminal_herding", "terminal_success", "failure", "time_limit")
TAIL_SECONDS = 1.0  # [s] "near the ending": the window before an episode's last step


class AuditError(HerdctlError):
    """Bad input to the audit (level, policy, counts): printed as one line, exit code 2."""


@dataclass
class Episode:
    """One played episode. Per-drone arrays have one value per flying drone; ``terms`` and the tail figures
    are means over its flying drones."""

    world: int
    index: int  # the world's episode number (0 first)
    ending: str
    steps: int
    returns: np.ndarray  # (drones,) undiscounted return per drone
    discounted: np.ndarray  # (drones,) discounted return from step 0 at gamma
    terms: dict[str, float]  # weighted term -> its sum over the episode
    dense_rate: float  # mean per-step reward without the terminal terms, whole episode
    tail_rate: float  # the same over the last TAIL_SECONDS (before and with the last step)
    tail_return: float  # discounted return from TAIL_SECONDS before the end (the ending's terms included)
    value_start: float | None  # critic's value at step 0 (learned policies)
    value_tail: float | None  # critic's value TAIL_SECONDS before the end
    closest_mean: float  # m, the closest two drones' distance, mean over the steps
    closest_min: float  # m, its smallest value
    below_band: float | None  # share of steps with the closest two under the success band (formation levels)
    in_band: float | None  # share of steps with them inside it
    longest_hold: float | None  # s, the longest unbroken stretch inside it (the level asks for its hold)

    @property
    def mean_return(self) -> float:
        return float(self.returns.mean())

    @property
    def mean_discounted(self) -> float:
        return float(self.discounted.mean())

    def record(self) -> dict[str, Any]:
        """A JSON-ready dict of the episode."""
        data = dataclasses.asdict(self)
        data["returns"] = self.returns.tolist()
        data["discounted"] = self.discounted.tolist()
        return data


# -- the level and the policy ------------------------------------------------------------------------------
def audit_plan(overrides: Sequence[str], level: str) -> tuple[TrainingPlan, int]:
    """The validated training plan of the composed config and the 0-based index of ``level`` (1-based
    number or name). The periodic evaluation is switched off and the environment kept in this process
    (neither changes a policy's weights nor an episode)."""
    cfg = compose([*overrides, "train.eval.every=0", "algo.env_processes=1", "algo.torch_threads=1"])
    plan = plan_training(cfg)
    levels = plan.curriculum.levels
    names = [lv.name for lv in levels]
    if level.isdigit() and 1 <= int(level) <= len(levels):
        return plan, int(level) - 1
    if level in names:
        return plan, names.index(level)
    raise AuditError(
        f"--level {level!r} is not a level of this curriculum: allowed 1..{len(levels)} or a name "
        f"({', '.join(names)})"
    )


class Actor:
    """Actions ``(W*D, 2)`` in [-1, 1] for the slot observations, and the critic's values where known."""

    values: bool = False

    def reset(self, env: HerdingVecEnv, worlds: np.ndarray | None) -> None:
        """The worlds ``worlds`` (None: all) started new episodes."""

    def act(self, obs: np.ndarray, flying: np.ndarray, env: HerdingVecEnv) -> np.ndarray:
        raise NotImplementedError

    def value(self, obs: np.ndarray, flying: np.ndarray) -> np.ndarray:
        """``(len(flying),)`` the critic's values of the flying slots."""
        raise NotImplementedError


class PolicyActor(Actor):
    """herdctl's shared actor and central critic, acting as in a training rollout
    (:meth:`herdctl.train.ppo.HerdingPPO.collect_rollouts`): each flying drone's local observation to a
    sampled action, clipped to the action box."""

    values = True

    def __init__(self, policy: Any, actor_obs_dim: int, deterministic: bool = False) -> None:
        self.policy = policy
        self.actor_obs_dim = actor_obs_dim
        self.deterministic = deterministic
        policy.set_training_mode(False)

    def act(self, obs: np.ndarray, flying: np.ndarray, env: HerdingVecEnv) -> np.ndarray:
        actions = np.zeros((len(obs), 2), dtype=np.float32)
        if flying.size:
            with th.no_grad():
                local = th.as_tensor(obs[flying, : self.actor_obs_dim])
                if self.deterministic:
                    acted = self.policy.get_distribution(local).get_actions(deterministic=True)
                else:
                    acted, _ = self.policy.act(local)
            actions[flying] = np.clip(acted.numpy(), -1.0, 1.0)
        return actions

    def value(self, obs: np.ndarray, flying: np.ndarray) -> np.ndarray:
        with th.no_grad():
            return self.policy.predict_values(th.as_tensor(obs[flying])).numpy().reshape(-1)


class ControllerActor(Actor):
    """A scripted controller (:mod:`herdctl.control`): its m/s commands over the drones' top speed."""

    def __init__(self, controller: Any) -> None:
        self.controller = controller

    def reset(self, env: HerdingVecEnv, worlds: np.ndarray | None) -> None:
        self.controller.reset(env.core.world, worlds)

    def act(self, obs: np.ndarray, flying: np.ndarray, env: HerdingVecEnv) -> np.ndarray:
        world = env.core.world
        command = self.controller.act(world) / world.config.env.drone.max_speed
        return command.reshape(-1, 2).astype(np.float32)


def make_actor(plan: TrainingPlan, policy: str, deterministic: bool = False) -> Actor:
    """The actor named by ``--policy``: ``init``, ``random``, ``cbf`` or a checkpoint's path.

    A learned policy is built by :class:`herdctl.train.trainer.Trainer` itself (``init``: a fresh run's
    weights of the config's seed; a checkpoint: its weights as ``init_from`` loads them, after
    :func:`herdctl.train.trainer.check_checkpoint` has checked that it fits the config).
    """
    from herdctl.control import CBFController, RandomController

    if policy == "random":
        return ControllerActor(RandomController(seed=plan.seed))
    if policy == "cbf":
        return ControllerActor(CBFController())
    init_from = None
    if policy != "init":
        init_from = Path(policy)
        if not init_from.is_file():
            raise AuditError(
                f"--policy {policy!r}: no such checkpoint file; allowed init, random, cbf or a "
                "checkpoint .zip"
            )
    from herdctl.train.checks import check_checkpoint
    from herdctl.train.trainer import Trainer

    if init_from is not None:
        check_checkpoint(init_from, plan)
    trainer = Trainer(plan, None, init_from=init_from)  # type: ignore[arg-type]  # no run folder is written
    try:
        return PolicyActor(trainer.model.policy, trainer.herding.actor_obs_dim, deterministic)
    finally:
        trainer.herding.close()


def checkpoint_differences(path: Path, plan: TrainingPlan) -> list[str]:
    """The config keys (env, reward, curriculum, obs, drones, algo) on which a checkpoint's training config
    differs from ``plan``'s: the policy is audited under ``plan``'s, and these say what changed."""
    from herdctl.tracking.checkpoint import read_state

    saved = read_state(path).get("config") or {}

    def flat(d: Any, prefix: str = "") -> dict[str, Any]:
        if not isinstance(d, dict):
            return {prefix: d}
        out: dict[str, Any] = {}
        for k, v in d.items():
            out.update(flat(v, f"{prefix}.{k}" if prefix else str(k)))
        return out

    groups = ("env", "reward", "curriculum", "obs", "drones", "termination", "algo", "shield")
    a = {k: v for k, v in flat(saved).items() if k.split(".")[0] in groups}
    b = {k: v for k, v in flat(plan.config).items() if k.split(".")[0] in groups}
    ignore = {"algo.env_processes", "algo.torch_threads", "algo.rollout_threads"}
    return sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k) and k not in ignore)


# -- playing -----------------------------------------------------------------------------------------------
def play(
    plan: TrainingPlan,
    level: int,
    actor: Actor,
    episodes: int,
    worlds: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> list[Episode]:
    """Play the first ``episodes`` episodes (by start) of curriculum level ``level`` (0-based) under
    ``actor``, through the environment and task the trainer uses for that level.

    Args:
        plan: the validated config.
        level: 0-based level index.
        actor: what acts.
        episodes: how many episodes to keep.
        worlds: worlds stepped together (default ``algo.n_worlds``).
        progress: called with the number of episodes kept so far, whenever one is kept.

    Returns:
        The episodes, in order of ``(episode number, world)``.
    """
    if episodes < 1:
        raise AuditError(f"--episodes {episodes} is out of range: allowed an integer >= 1")
    n_worlds = plan.algo.n_worlds if worlds is None else worlds
    if n_worlds < 1:
        raise AuditError(f"--worlds {n_worlds} is out of range: allowed an integer >= 1")
    n_worlds = min(n_worlds, episodes)
    gamma = plan.algo.gamma
    th.manual_seed(plan.seed)
    task = plan.tasks[level]
    band = None
    tolerance = task.termination.success_spacing_tolerance
    if tolerance is not None:
        d_star = task.reward.drone_drone.d_star
        band = (d_star * (1.0 - tolerance), d_star * (1.0 + tolerance))
    env = HerdingVecEnv(plan.env, n_worlds, seed=plan.seed, global_state_in_obs=True)
    try:
        env.set_task(task)
        return _play(env, actor, episodes, gamma, band, progress)
    finally:
        env.close()


def _play(
    env: HerdingVecEnv,
    actor: Actor,
    episodes: int,
    gamma: float,
    band: tuple[float, float] | None,
    progress: Callable[[int], None] | None,
) -> list[Episode]:
    w_count, d = env.n_worlds, env.n_slots
    weights = env.reward_model.weights
    weighted = [name for name in TERM_NAMES if weights[name] != 0.0]
    terminal = [TERM_NAMES.index(name) for name in TERMINAL_TERMS if name in weighted]
    term_index = {name: TERM_NAMES.index(name) for name in weighted}
    max_steps = env.core.max_steps + 1
    dt = env.config.world.env.dt
    tail = max(1, round(TAIL_SECONDS / dt))
    reward = np.zeros((w_count, max_steps, d))  # each step's reward as the environment gave it
    dense = np.zeros((w_count, max_steps, d))  # the same without the terminal terms
    values = np.full((w_count, max_steps), np.nan)  # critic's value, mean over flying drones
    term_sum = np.zeros((w_count, d, len(TERM_NAMES)))
    closest = np.full((w_count, max_steps), np.inf)  # m, the closest two drones after each step
    t = np.zeros(w_count, dtype=np.int64)
    number = np.zeros(w_count, dtype=np.int64)
    discount = gamma ** np.arange(max_steps)
    kept: list[Episode] = []
    obs = env.reset()
    actor.reset(env, None)
    flag = env.active_flag_index
    assert flag is not None, "the audit needs obs.active_flag"

    def wanted(w: int) -> bool:
        return int(number[w]) * w_count + w < episodes

    while any(wanted(w) for w in range(w_count)):
        flying = np.flatnonzero(obs[:, flag] > 0.5)
        mask = np.zeros(w_count * d, dtype=bool)
        mask[flying] = True
        mask = mask.reshape(w_count, d)
        actions = actor.act(obs, flying, env)
        if actor.values:
            v = np.zeros(w_count * d)
            v[flying] = actor.value(obs, flying)
            vw = (v.reshape(w_count, d) * mask).sum(1) / np.maximum(mask.sum(1), 1)
            values[np.arange(w_count), t] = vw
        obs, rewards, dones, infos = env.step(actions)
        r = np.asarray(env.last_reward, dtype=float).reshape(w_count, d)
        terms = np.stack(
            [np.asarray(env.reward_terms[name], dtype=float).reshape(w_count, d) for name in TERM_NAMES], -1
        )
        contrib = terms * np.array([weights[name] for name in TERM_NAMES])
        rows = np.arange(w_count)
        reward[rows, t] = r * mask
        dense[rows, t] = (r - contrib[..., terminal].sum(-1)) * mask
        term_sum += contrib * mask[..., None]
        closest[rows, t] = _closest_after_step(env)
        t += 1
        ended = np.flatnonzero(dones.reshape(w_count, d)[:, 0])
        for w in ended.tolist():
            if wanted(w):
                kept.append(
                    _episode(
                        w,
                        int(number[w]),
                        infos[w * d]["episode_end"],
                        int(t[w]),
                        mask[w],
                        reward[w],
                        dense[w],
                        values[w],
                        term_sum[w],
                        term_index,
                        discount,
                        tail,
                        closest[w],
                        band,
                        dt,
                    )
                )
                if progress is not None:
                    progress(len(kept))
            number[w] += 1
            t[w] = 0
            reward[w] = dense[w] = 0.0
            values[w] = np.nan
            term_sum[w] = 0.0
            closest[w] = np.inf
        if ended.size:
            actor.reset(env, ended)
    kept.sort(key=lambda e: (e.index, e.world))
    return kept


def _episode(
    world: int,
    index: int,
    ending: str,
    steps: int,
    mask: np.ndarray,
    reward: np.ndarray,
    dense: np.ndarray,
    values: np.ndarray,
    term_sum: np.ndarray,
    term_index: dict[str, int],
    discount: np.ndarray,
    tail: int,
    closest: np.ndarray,
    band: tuple[float, float] | None,
    dt: float,
) -> Episode:
    """One finished episode's record from its world's buffers (``(T, D)`` rewards, ``(T,)`` values and
    closest-pair distances)."""
    r = reward[:steps, mask]
    start = max(0, steps - tail)
    returns = r.sum(0)
    discounted = (r * discount[:steps, None]).sum(0)
    tail_return = float((r[start:] * discount[: steps - start, None]).sum(0).mean())
    rate = float(dense[:steps, mask].mean())
    tail_rate = float(dense[start:steps, mask].mean())
    value_start = None if np.isnan(values[0]) else float(values[0])
    value_tail = None if np.isnan(values[start]) else float(values[start])
    terms = {name: float(term_sum[mask, i].mean()) for name, i in term_index.items()}
    near = closest[:steps]
    finite = near[np.isfinite(near)]
    below = inside = hold = None
    if band is not None and finite.size:
        lo, hi = band
        below = float((near < lo).mean())
        within = (near > lo) & (near < hi)  # strictly inside, as success_strict judges it
        inside = float(within.mean())
        hold = _longest_run(within) * dt
    return Episode(
        world, index, ending, steps, returns, discounted, terms, rate, tail_rate, tail_return,
        value_start, value_tail,
        float(finite.mean()) if finite.size else math.inf,
        float(finite.min()) if finite.size else math.inf,
        below, inside, hold,
    )  # fmt: skip


def _closest_after_step(env: HerdingVecEnv) -> np.ndarray:
    """``(W,)`` the closest two flying drones' distance in every world after the last step, m: an ended
    episode's from its terminal snapshot (its world has been reset since)."""
    world = env.core.world
    pos = np.array(world.drone_pos, dtype=float)
    mask = np.array(world.drone_mask, dtype=bool)
    terminal = env.last_terminal
    if terminal is not None and terminal.worlds.size:
        pos[terminal.worlds] = terminal.drone_xy
        mask[terminal.worlds] = terminal.drone_mask
    diff = pos[:, :, None, :] - pos[:, None, :, :]
    dist = np.sqrt((diff * diff).sum(-1))
    pair = mask[:, :, None] & mask[:, None, :] & ~np.eye(mask.shape[1], dtype=bool)
    return np.where(pair, dist, np.inf).min((1, 2))


def _longest_run(flags: np.ndarray) -> int:
    """The longest run of True in ``flags`` ``(T,)``, in steps."""
    padded = np.concatenate([[False], np.asarray(flags, dtype=bool), [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return int((edges[1::2] - edges[::2]).max()) if edges.size else 0


# -- summary -----------------------------------------------------------------------------------------------
def interval(values: Sequence[float]) -> tuple[float, float, float]:
    """Mean and its 95 % interval (normal approximation; the mean twice for one value)."""
    x = np.asarray(values, dtype=float)
    mean = float(x.mean())
    if x.size < 2:
        return mean, mean, mean
    half = 1.96 * float(x.std(ddof=1)) / math.sqrt(x.size)
    return mean, mean - half, mean + half


def by_ending(episodes: Sequence[Episode]) -> dict[str, list[Episode]]:
    """The episodes grouped by ending, in :data:`herdctl.env.terminations.ENDINGS` order, then ``all``."""
    groups = {name: [e for e in episodes if e.ending == name] for name in ENDINGS}
    groups = {name: group for name, group in groups.items() if group}
    groups["all"] = list(episodes)
    return groups


def tables(episodes: Sequence[Episode], dt: float, gamma: float, title: str) -> list[Table]:
    """The audit's three tables: returns, terms, and what the advantage sees near the ending."""
    groups = by_ending(episodes)
    total = len(episodes)

    def ci(values: Sequence[float], digits: int = 1) -> str:
        mean, lo, hi = interval(values)
        return f"{mean:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"

    returns = Table(
        title=f"{title}: returns per drone by ending",
        columns=(
            "ending",
            "episodes",
            "mean length, steps (s)",
            "return [95 % CI]",
            f"discounted return from step 0, gamma {gamma:g} [95 % CI]",
        ),
        rows=tuple(
            (
                name,
                f"{len(group)} ({100 * len(group) / total:.0f} %)",
                f"{np.mean([e.steps for e in group]):.0f} ({np.mean([e.steps for e in group]) * dt:.1f})",
                ci([e.mean_return for e in group]),
                ci([e.mean_discounted for e in group], 2),
            )
            for name, group in groups.items()
        ),
        note="per drone: each episode's mean over its flying drones; intervals over episodes",
    )
    names = sorted({name for e in episodes for name in e.terms}, key=TERM_NAMES.index)
    terms = Table(
        title=f"{title}: mean contribution of each weighted term (weight x term, summed over the episode)",
        columns=("ending", *names, "sum"),
        rows=tuple(
            (
                name,
                *(f"{np.mean([e.terms[t] for e in group]):.2f}" for t in names),
                f"{np.mean([sum(e.terms.values()) for e in group]):.2f}",
            )
            for name, group in groups.items()
        ),
        note="terminal_*, failure and time_limit are paid on the last step only; the sum is the return",
    )
    has_values = any(e.value_start is not None for e in episodes)

    def mean_of(values: list[float | None]) -> str:
        known = [v for v in values if v is not None]
        return f"{np.mean(known):.2f}" if known else "-"

    tail = Table(
        title=f"{title}: what the advantage sees near the ending",
        columns=(
            "ending",
            "reward per step without terminal terms, whole episode",
            f"same, last {TAIL_SECONDS:g} s",
            "terminal terms",
            f"discounted return from {TAIL_SECONDS:g} s before the end [95 % CI]",
            *(
                ("critic value at step 0", f"critic value {TAIL_SECONDS:g} s before the end")
                if has_values
                else ()
            ),
        ),
        rows=tuple(
            (
                name,
                f"{np.mean([e.dense_rate for e in group]):.3f}",
                f"{np.mean([e.tail_rate for e in group]):.3f}",
                f"{np.mean([sum(e.terms.get(t, 0.0) for t in TERMINAL_TERMS) for e in group]):.1f}",
                ci([e.tail_return for e in group], 2),
                *(
                    (mean_of([e.value_start for e in group]), mean_of([e.value_tail for e in group]))
                    if has_values
                    else ()
                ),
            )
            for name, group in groups.items()
        ),
        note=(
            "per drone; a state's discounted worth of going on at a steady per-step reward r is "
            f"r / (1 - gamma) = {1 / (1 - gamma):.0f} r"
            if gamma < 1
            else "per drone"
        ),
    )
    items = [returns, terms, tail]
    if any(e.in_band is not None for e in episodes):

        def share(values: list[float | None]) -> str:
            known = [v for v in values if v is not None]
            return f"{100 * np.mean(known):.0f} %" if known else "-"

        items.append(
            Table(
                title=f"{title}: the closest two drones (what the level's spacing success test judges)",
                columns=(
                    "ending",
                    "closest pair, mean of steps, m",
                    "closest pair, episode minimum, m",
                    "steps under the success band",
                    "steps inside it",
                    "longest stretch inside it, s",
                ),
                rows=tuple(
                    (
                        name,
                        f"{np.mean([e.closest_mean for e in group]):.2f}",
                        f"{np.mean([e.closest_min for e in group]):.2f}",
                        share([e.below_band for e in group]),
                        share([e.in_band for e in group]),
                        f"{np.mean([e.longest_hold or 0.0 for e in group]):.1f}",
                    )
                    for name, group in groups.items()
                ),
                note="means over episodes; the band is d* (1 +- termination.success_spacing_tolerance)",
            )
        )
    return items


def print_tables(items: Sequence[Table], markdown: bool) -> None:
    if markdown:
        print("\n\n".join(markdown_table(t) for t in items))
        return
    from rich.console import Console
    from rich.table import Table as RichTable

    console = Console(width=max(Console().width, 160))
    for item in items:
        table = RichTable(title=item.title, caption=item.note or None)
        for column in item.columns:
            table.add_column(column)
        for row in item.rows:
            table.add_row(*row)
        console.print(table)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "overrides", nargs="*", help=f"Hydra overrides (default: {' '.join(DEFAULT_OVERRIDES)})"
    )
    parser.add_argument("--level", default="1", help="curriculum level, 1-based number or name (default 1)")
    parser.add_argument(
        "--policy", default="init", help="init, random, cbf or a checkpoint .zip (default init)"
    )
    parser.add_argument("--episodes", type=int, default=200, help="episodes to play (default 200)")
    parser.add_argument(
        "--worlds", type=int, default=None, help="worlds stepped together (default algo.n_worlds)"
    )
    parser.add_argument("--deterministic", action="store_true", help="act with the policy's mean action")
    parser.add_argument("--markdown", action="store_true", help="print Markdown tables")
    parser.add_argument("--json", type=Path, default=None, help="also write every episode's record here")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    overrides = args.overrides or list(DEFAULT_OVERRIDES)
    try:
        plan, level = audit_plan(overrides, args.level)
        if args.episodes < 1:
            raise AuditError(f"--episodes {args.episodes} is out of range: allowed an integer >= 1")
        actor = make_actor(plan, args.policy, args.deterministic)
        changed = (
            []
            if args.policy in ("init", "random", "cbf")
            else checkpoint_differences(Path(args.policy), plan)
        )
        episodes = play(plan, level, actor, args.episodes, args.worlds)
    except HerdctlError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    name = plan.curriculum.levels[level].name
    title = f"level {level + 1} {name}, policy {args.policy}, seed {plan.seed}"
    print(f"{title}: {len(episodes)} episodes; overrides: {' '.join(overrides)}")
    if changed:
        print(f"the checkpoint's training config differs from this one in: {', '.join(changed)}")
    print()
    print_tables(tables(episodes, plan.env.world.env.dt, plan.algo.gamma, title), args.markdown)
    if args.json is not None:
        args.json.write_text(
            json.dumps(
                {
                    "overrides": overrides,
                    "level": level + 1,
                    "level_name": name,
                    "policy": args.policy,
                    "seed": plan.seed,
                    "gamma": plan.algo.gamma,
                    "episodes": [e.record() for e in episodes],
                }
            )
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
