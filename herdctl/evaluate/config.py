"""Typed configuration of the evaluation protocol (``conf/eval/``)."""

from __future__ import annotations

from dataclasses import dataclass

from herdctl.config.defaults import conf_defaults
from herdctl.config.mapping import require, require_at_least, require_non_negative, require_positive
from herdctl.config.schema import MAX_DRONES, MIN_DRONES
from herdctl.errors import ConfigError
from herdctl.progress import DISPLAY_MODES
from herdctl.world.scenario import EVAL_SPLITS, SPLITS

CONTROLLERS = ("rl", "cbf", "random", "rush", "strombom")


@dataclass(frozen=True)
@conf_defaults("eval")
class EvalConfig:
    """The paper's protocol: every drone count plays the same ``episodes`` scenarios of ``seed``, the first
    ``episodes`` ids of ``split`` (``dev``: ids 0 ..; ``test``: the held-out ids,
    :data:`herdctl.world.scenario.SPLITS`). With ``herd_sizes`` (issue 16's herd-size axis) the protocol is
    played once per herd size, ``env.cattle.count`` set to it."""

    drone_counts: tuple[int, ...]
    episodes: int
    seed: int
    split: str
    episode_seconds: float
    batch_size: int
    series_hz: float
    trajectory_episodes: int
    min_cow_distance: float
    display: str  # progress: live bars on a terminal (auto), always (live) or plain lines
    display_every: float  # [s] between plain progress lines
    herd_sizes: tuple[int, ...] | None  # cows: every size plays every drone count (None: env's count)
    live: bool  # serve the scenes, step scalars and episodes to Foxglove over WebSocket as they are logged
    live_host: str  # the live view's bind address
    live_port: int  # its TCP port (0: any free port)
    live_wait_s: float  # [s] wait for a Foxglove client to subscribe before the first scene
    live_hz: float  # [Hz] scenes per simulated second the live view streams while a batch plays

    def validate(self, prefix: str = "eval") -> None:
        require(
            len(self.drone_counts) > 0, f"{prefix}.drone_counts", list(self.drone_counts), "a non-empty list"
        )
        for count in self.drone_counts:
            require(
                MIN_DRONES <= count <= MAX_DRONES,
                f"{prefix}.drone_counts",
                list(self.drone_counts),
                f"drone counts in [{MIN_DRONES}, {MAX_DRONES}]",
            )
        require(
            len(set(self.drone_counts)) == len(self.drone_counts),
            f"{prefix}.drone_counts",
            list(self.drone_counts),
            "distinct counts",
        )
        require_at_least(self, prefix, 1, "episodes")
        if self.split not in EVAL_SPLITS:
            raise ConfigError(f"{prefix}.split={self.split!r} is unknown: allowed {', '.join(EVAL_SPLITS)}")
        size = SPLITS[self.split].size
        require(
            self.episodes <= size,
            f"{prefix}.episodes",
            self.episodes,
            f"<= {size:,}, the scenarios of the {self.split} split",
        )
        require(self.seed >= 0, f"{prefix}.seed", self.seed, "a non-negative integer")
        require_positive(self, prefix, episode_seconds="s")
        require_at_least(self, prefix, 1, "batch_size")
        require_positive(self, prefix, series_hz="Hz")
        require_non_negative(self, prefix, trajectory_episodes="", min_cow_distance="m")
        if self.display not in DISPLAY_MODES:
            allowed = ", ".join(DISPLAY_MODES)
            raise ConfigError(f"{prefix}.display={self.display!r} is unknown: allowed {allowed}")
        require_positive(self, prefix, display_every="s")
        if self.herd_sizes is not None:
            sizes = list(self.herd_sizes)
            require(
                len(sizes) > 0, f"{prefix}.herd_sizes", sizes, "null (env.cattle.count) or a non-empty list"
            )
            require(all(n >= 1 for n in sizes), f"{prefix}.herd_sizes", sizes, "herd sizes >= 1 cow")
            require(len(set(sizes)) == len(sizes), f"{prefix}.herd_sizes", sizes, "distinct sizes")
        require(
            0 <= self.live_port <= 65535, f"{prefix}.live_port", self.live_port, "a TCP port in [0, 65535]"
        )
        require(bool(self.live_host.strip()), f"{prefix}.live_host", self.live_host, "a host name or address")
        require_non_negative(self, prefix, live_wait_s="s")
        require_positive(self, prefix, live_hz="Hz")
        if self.live and self.trajectory_episodes == 0:
            raise ConfigError(
                f"{prefix}.live=true shows the recorded episodes, but {prefix}.trajectory_episodes=0 records "
                "none: allowed trajectory_episodes >= 1 with live=true"
            )
