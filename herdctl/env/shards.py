"""The worlds of a vectorised environment in shards that step at the same time, one per CPU core.

Why: NumPy steps the worlds on one core, and the environment step is about a third of training's wall
time; the PPO update already uses every core, the rollout did not. ``W`` worlds split into contiguous
shards; shard 0 steps in the calling process, every other shard in a worker process of its own, all at
once. Each shard is a :class:`HerdingEnvCore` whose worlds keep their global indices for scenario ids
(world ``w``'s ``e``-th episode is scenario ``e * W + w`` whatever the shard), and every world's arithmetic
is the same whichever batch it is stepped in, so a sharded environment plays the same episodes, bit for bit,
as an unsharded one.

Slot observations, the big array, are written by each shard straight into one shared-memory array; only the
actions, rewards, reward terms and the few ended episodes' last states cross the pipe.

This module imports no torch or SB3, so that a worker process starts in about a second.
"""

from __future__ import annotations

import atexit
import multiprocessing as mp
import signal
import sys
import traceback
import weakref
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from herdctl import metrics
from herdctl.env.config import HerdingEnvConfig, TaskConfig
from herdctl.env.core import HerdingEnvCore
from herdctl.env.terminations import FAILURES, end_reason
from herdctl.errors import HerdctlError


class EnvWorkerError(HerdctlError):
    """An environment worker process died or failed a call."""


class TerminalSnapshot(NamedTuple):
    """The last state of the episodes that ended in a step, taken before their worlds reset.

    :param worlds: ``(k,)`` indices of the worlds whose episode ended.
    :param reasons: ``(k,)`` how each ended (a name of :data:`herdctl.env.terminations.ENDINGS`).
    :param failed: ``(k,)`` True where a failure (not the time limit or a success) ended it.
    :param drone_xy: ``(k, D, 2)`` final drone positions, m.
    :param cattle_xy: ``(k, n, 2)`` final cow positions, m.
    :param drone_mask: ``(k, D)`` the drones that flew.
    :param effectiveness: ``(k,)`` final effectiveness, % (0 where a collision ended the episode).
    :param seconds: ``(k,)`` how long each episode ran, s (its control steps times the control period).
    """

    worlds: np.ndarray
    reasons: tuple[str, ...]
    failed: np.ndarray
    drone_xy: np.ndarray
    cattle_xy: np.ndarray
    drone_mask: np.ndarray
    effectiveness: np.ndarray
    seconds: np.ndarray

    @staticmethod
    def join(parts: list[TerminalSnapshot]) -> TerminalSnapshot:
        """One snapshot of several shards' (world indices already global)."""
        return TerminalSnapshot(
            np.concatenate([p.worlds for p in parts]),
            tuple(r for p in parts for r in p.reasons),
            *(np.concatenate([getattr(p, f) for p in parts]) for f in TerminalSnapshot._fields[2:]),
        )


class ShardStep(NamedTuple):
    """What one shard's step hands back (its slot observations are already in the shared array).

    :param reward: ``(k, D)`` float32, weighted rewards.
    :param ended: ``(k,)`` bool, the episode ended (termination or time limit); those worlds are reset.
    :param truncated: ``(k,)`` bool, ended by the time limit.
    :param terms: name -> ``(k, D)`` every unweighted reward term.
    :param endings: name -> ``(k,)`` bool, how each world's episode ended.
    :param terminal: the ended episodes' last states (world indices global), or None.
    :param terminal_obs: ``(j, D, slot_size)`` float32, their last slot observations.
    :param terminal_state: ``(j, state_size)`` float32, their last global states.
    """

    reward: np.ndarray
    ended: np.ndarray
    truncated: np.ndarray
    terms: dict[str, np.ndarray]
    endings: dict[str, np.ndarray]
    terminal: TerminalSnapshot | None
    terminal_obs: np.ndarray
    terminal_state: np.ndarray


class EnvShard:
    """The worlds ``first .. first + k - 1`` of a ``total``-world environment, stepped in this process.

    :param config: the environment config.
    :param first: global index of the shard's first world.
    :param count: worlds in the shard, ``k``.
    :param total: worlds of the whole environment, ``W`` (scenario ids are ``e * W + w``).
    :param seed: experiment seed.
    :param slot_obs: ``(k, D, slot_size)`` float32, where the shard writes its slot observations (a view of
        the
        whole environment's array).
    :param global_state_in_obs: each slot's observation is ``[actor observation | global state]``.
    """

    def __init__(
        self,
        config: HerdingEnvConfig,
        first: int,
        count: int,
        total: int,
        seed: int,
        slot_obs: np.ndarray,
        global_state_in_obs: bool,
    ) -> None:
        self.core = HerdingEnvCore(config, count, seed, world_offset=first, total_worlds=total)
        self.first, self.count = first, count
        self.slot_obs = slot_obs
        self.global_state_in_obs = global_state_in_obs

    def call(self, method: str, *args: Any) -> Any:
        """``method(*args)``, as :meth:`RemoteShard.call` runs it in a worker."""
        return getattr(self, method)(*args)

    # -- calls a worker answers (all of them plain data in, plain data out) ---------------------------------
    def reset(self) -> None:
        self.core.reset()
        self._compose()

    def step(self, actions: np.ndarray) -> ShardStep:
        """Step every world under ``actions`` ``(k, D, 2)``, reset the ones that ended, write observations."""
        core = self.core
        result = core.step(actions)
        ended = result.terminated | result.truncated
        done = np.flatnonzero(ended)
        self._compose()
        terminal = None
        terminal_obs = np.empty((0, *self.slot_obs.shape[1:]), dtype=np.float32)
        terminal_state = np.empty((0, core.state_size), dtype=np.float32)
        if done.size:
            terminal = self._snapshot(done, result.endings)
            terminal_obs = self.slot_obs[done].copy()
            terminal_state = core.global_state(done)
            core.reset(done)
            self._compose(done)
        return ShardStep(
            result.reward,
            ended,
            result.truncated,
            result.terms,
            result.endings,
            terminal,
            terminal_obs,
            terminal_state,
        )

    def set_task(self, task: TaskConfig) -> None:
        self.core.set_task(task)

    def seed(self, seed: int) -> None:
        self.core.seed(seed)

    def episodes_started(self) -> np.ndarray:
        return self.core.world.episodes_started.copy()

    def set_episodes_started(self, counts: np.ndarray) -> None:
        self.core.world.episodes_started[:] = counts

    def active_mask(self) -> np.ndarray:
        return self.core.active_mask.copy()

    def get_state(self) -> dict[str, np.ndarray] | None:
        return self.core.get_state()

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        self.core.set_state(state)
        self._compose()

    def global_state(self, worlds: np.ndarray | None = None) -> np.ndarray:
        return self.core.global_state(worlds)

    def frame(self, world: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World ``world``'s (shard index) drones, cows and mask, copied."""
        w = self.core.world
        return w.drone_pos[world].copy(), w.cattle_pos[world].copy(), w.drone_mask[world].copy()

    def close(self) -> None:
        self.core.close()

    # -- internals -------------------------------------------------------------------------------------------
    def _compose(self, worlds: np.ndarray | None = None) -> None:
        """Write the slot observations of ``worlds`` (default all) from the core's current state."""
        core = self.core
        if not self.global_state_in_obs:
            if worlds is None:
                self.slot_obs[...] = core.obs
            else:
                self.slot_obs[worlds] = core.obs[worlds]
            return
        o = core.obs_size
        idx = slice(None) if worlds is None else worlds
        block = self.slot_obs[idx]
        block[:, :, :o] = core.obs[idx]
        block[:, :, o:] = core.global_state(worlds)[:, None, :]
        block[np.nonzero(~core.active_mask[idx])] = 0.0
        if worlds is not None:
            self.slot_obs[worlds] = block

    def _snapshot(self, worlds: np.ndarray, endings: dict[str, np.ndarray]) -> TerminalSnapshot:
        w = self.core.world
        reasons = tuple(end_reason(endings, int(i)) or "time_limit" for i in worlds)
        failed = np.logical_or.reduce([endings[name][worlds] for name in FAILURES])
        drones, cows, mask = w.drone_pos[worlds], w.cattle_pos[worlds], w.drone_mask[worlds]  # copies
        effectiveness = np.where(endings["collision"][worlds], 0.0, metrics.effectiveness(drones, cows, mask))
        seconds = w.steps[worlds] * w.dt
        return TerminalSnapshot(
            worlds + self.first, reasons, failed, drones, cows, mask, effectiveness, seconds
        )


def _serve(conn: Any, shared: Any, shape: tuple[int, int, int], shard_args: dict[str, Any]) -> None:
    """A worker process's loop: answer ``(method, args)`` calls on one :class:`EnvShard` (built from
    ``shard_args`` and its slice of the shared array) until told to close or until the parent goes (its end
    of the pipe closes)."""
    # A forked worker holds copies of the parent's ends of every worker pipe, this one's too: closed, so
    # that the parent's death (even kill -9) reads as the end of the pipe here, and the worker exits.
    for parent_end in list(RemoteShard.parent_ends):
        parent_end.close()
    # Ctrl-C reaches the whole process group, and Slurm or `timeout` send SIGTERM to every process: the
    # parent stops training, checkpoints and then closes the pipe, which ends this loop (as does the
    # parent's death).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    whole = np.frombuffer(shared, dtype=np.float32).reshape(shape)
    shard: EnvShard | None = None
    try:
        first, count = shard_args["first"], shard_args["count"]
        shard = EnvShard(**shard_args, slot_obs=whole[first : first + count])
        conn.send(("ok", None))
    except Exception as exc:
        conn.send(("error", f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"))
        return
    try:
        while True:
            try:
                method, args = conn.recv()
            except (EOFError, OSError):
                return
            if method == "close":
                conn.send(("ok", None))
                return
            try:
                conn.send(("ok", getattr(shard, method)(*args)))
            except Exception as exc:
                conn.send(("error", f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"))
    finally:
        shard.close()


class RemoteShard:
    """An :class:`EnvShard` in a worker process; :meth:`call` runs one of its methods there.

    :param shared: the shared array of all slot observations (a ``multiprocessing`` raw array).
    :param shape: its shape ``(W, D, slot_size)``.
    :param **shard_args: :class:`EnvShard`'s arguments but ``slot_obs`` (the worker takes its slice of
        ``shared``).
    """

    # Fork on Linux: the worker starts at once, and it runs NumPy only (never torch or OpenMP, whose thread
    # pools do not survive a fork). Spawn elsewhere (macOS frameworks are not fork-safe); spawn re-imports
    # the caller's main module, so a script must then guard its entry point with `if __name__ == "__main__"`.
    _context = mp.get_context("fork" if sys.platform.startswith("linux") else "spawn")
    parent_ends: weakref.WeakSet[Any] = weakref.WeakSet()  # this process's ends of its workers' pipes

    def __init__(self, shared: Any, shape: tuple[int, int, int], **shard_args: Any) -> None:
        self.first, self.count = shard_args["first"], shard_args["count"]
        self._conn, child = self._context.Pipe()
        self.parent_ends.add(self._conn)
        self.process = self._context.Process(
            target=_serve,
            args=(child, shared, shape, shard_args),
            name=f"herdctl-env-worlds-{self._span()}",
            daemon=True,
        )
        self.process.start()
        child.close()
        self._broken = False
        self._pending: str | None = "start"  # the call whose answer is due: first the worker's ready message
        try:
            self.receive()
        except BaseException:
            self.close()  # Ctrl-C during start-up: no worker is left behind
            raise

    def send(self, method: str, *args: Any) -> None:
        """Start ``method(*args)`` in the worker; :meth:`receive` waits for its result. One call at a time:
        a second one before the first's answer is an error, so that answers never go to the wrong call."""
        if self._broken:
            raise EnvWorkerError(
                f"environment worker for worlds {self._span()} is out of step: a call was interrupted "
                "while its message was being written or read"
            )
        if self._pending is not None:
            raise EnvWorkerError(
                f"environment worker for worlds {self._span()}: {method}() sent while the answer to "
                f"{self._pending}() is still due (call step_wait() after step_async())"
            )
        self._pending = method
        try:
            self._conn.send((method, args))
        except (BrokenPipeError, OSError) as exc:
            self._broken = True
            raise self._died() from exc
        except BaseException:
            self._broken = True  # interrupted, perhaps mid-message
            raise

    def receive(self) -> Any:
        """The answer of the call :meth:`send` started."""
        if self._pending is None:
            raise EnvWorkerError(
                f"environment worker for worlds {self._span()}: no call is waiting for an answer"
            )
        try:
            status, value = self._conn.recv()
        except (EOFError, OSError) as exc:
            self._broken = True
            raise self._died() from exc
        except BaseException:
            self._broken = True  # interrupted, perhaps mid-message: the pipe can no longer be trusted
            raise
        self._pending = None
        if status == "error":
            raise EnvWorkerError(f"environment worker for worlds {self._span()} failed: {value}")
        return value

    def call(self, method: str, *args: Any) -> Any:
        self.send(method, *args)
        return self.receive()

    def close(self) -> None:
        """Tell the worker to finish and wait a little; kill it if it does not (or cannot be told)."""
        if self.process.is_alive() and not self._broken:
            try:
                if self._pending is not None and self._conn.poll(5):
                    self.receive()
                if self._pending is None:
                    self._conn.send(("close", ()))
                    if self._conn.poll(5):
                        self._conn.recv()
            except (EnvWorkerError, EOFError, OSError):
                pass
            self.process.join(timeout=5)
        if self.process.is_alive():
            self.process.kill()
            self.process.join(timeout=5)
        self._conn.close()

    def _span(self) -> str:
        return f"{self.first}-{self.first + self.count - 1}"

    def _died(self) -> EnvWorkerError:
        self.process.join(timeout=1)
        return EnvWorkerError(
            f"environment worker for worlds {self._span()} (pid {self.process.pid}) died "
            f"(exit code {self.process.exitcode}); algo.env_processes=1 steps every world in one process"
        )


def _close_parent_ends() -> None:
    """At exit, close the pipes of workers nobody closed: each reads the end of its pipe and exits.
    Registered after multiprocessing's own exit hook, so it runs before that hook joins the workers
    (which ignore SIGTERM, the signal the hook would send them)."""
    for conn in list(RemoteShard.parent_ends):
        conn.close()


atexit.register(_close_parent_ends)


def split_worlds(n_worlds: int, shards: int, first_share: float | None = None) -> list[tuple[int, int]]:
    """``(first, count)`` of ``shards`` contiguous shards of ``n_worlds`` worlds (at most one per world,
    none empty): shard 0 takes ``first_share`` of the worlds (rounded; default an even share), the others
    split the rest evenly, sizes within one."""
    shards = max(1, min(shards, n_worlds))
    if shards == 1:
        return [(0, n_worlds)]
    share = 1.0 / shards if first_share is None else first_share
    if not 0.0 < share < 1.0:
        raise ValueError(f"first_share={first_share} must be in (0, 1)")
    head = min(max(1, round(share * n_worlds)), n_worlds - (shards - 1))
    base, extra = divmod(n_worlds - head, shards - 1)
    out, first = [(0, head)], head
    for i in range(shards - 1):
        count = base + (i < extra)
        out.append((first, count))
        first += count
    return out


def make_shards(
    config: HerdingEnvConfig,
    n_worlds: int,
    seed: int,
    slot_size: int,
    global_state_in_obs: bool,
    processes: int,
    first_share: float | None = None,
) -> tuple[np.ndarray, list[EnvShard | RemoteShard]]:
    """The slot-observation array ``(W, D, slot_size)`` and the shards writing into it: shard 0 here
    (``first_share`` of the worlds), the others in worker processes (``processes`` in all, at most one per
    world)."""
    d = config.world.drones.max
    shape = (n_worlds, d, slot_size)
    spans = split_worlds(n_worlds, processes, first_share)
    if len(spans) == 1:
        slot_obs = np.zeros(shape, dtype=np.float32)
        return slot_obs, [EnvShard(config, 0, n_worlds, n_worlds, seed, slot_obs, global_state_in_obs)]
    shared = RemoteShard._context.RawArray("f", int(np.prod(shape)))
    slot_obs = np.frombuffer(shared, dtype=np.float32).reshape(shape)
    first, count = spans[0]
    shards: list[EnvShard | RemoteShard] = [
        EnvShard(config, first, count, n_worlds, seed, slot_obs[first : first + count], global_state_in_obs)
    ]
    try:
        for first, count in spans[1:]:
            shards.append(
                RemoteShard(
                    shared,
                    shape,
                    config=config,
                    first=first,
                    count=count,
                    total=n_worlds,
                    seed=seed,
                    global_state_in_obs=global_state_in_obs,
                )
            )
    except BaseException:
        close_all(shards)
        raise
    return slot_obs, shards


def close_all(shards: list[EnvShard | RemoteShard]) -> None:
    """Close every shard (workers first told, then joined; a stuck one killed)."""
    for shard in shards:
        shard.close()


def call_all(shards: list[EnvShard | RemoteShard], method: str, *args: Any) -> list[Any]:
    """``method(*args)`` on every shard, the workers running at the same time as shard 0."""
    return scatter(shards, method, [args] * len(shards))


def scatter(shards: list[EnvShard | RemoteShard], method: str, args: list[tuple[Any, ...]]) -> list[Any]:
    """``method(*args[i])`` on shard ``i``, the workers' calls running while shard 0's does."""
    for shard, a in zip(shards[1:], args[1:], strict=True):
        assert isinstance(shard, RemoteShard)
        shard.send(method, *a)
    return gather(shards, lambda: shards[0].call(method, *args[0]))


def gather(shards: list[EnvShard | RemoteShard], run_local: Callable[[], Any]) -> list[Any]:
    """Run shard 0's part of a call here (``run_local``), then collect every worker's answer to the call
    already sent to it; the results in shard order. Every answer is waited for even when a part fails (or
    Ctrl-C cuts shard 0's short), so that no answer is left in a pipe for the next call to read."""
    results: list[Any] = []
    error: BaseException | None = None
    try:
        results.append(run_local())
    except BaseException as exc:  # noqa: BLE001 - re-raised below, once the workers have answered
        error = exc
    for shard in shards[1:]:
        assert isinstance(shard, RemoteShard)
        try:
            results.append(shard.receive())
        except BaseException as exc:  # noqa: BLE001
            error = error or exc
    if error is not None:
        raise error
    return results
