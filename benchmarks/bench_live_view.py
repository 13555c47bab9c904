"""The live view's cost (issue 19): ``herdctl eval controller=cbf`` without it, with it and no client, and
with it and a client subscribed to every channel (a thread here, as Foxglove's app would), interleaved.

Each run is the ``herdctl`` command in a process of its own; the figure is the evaluation's own wall time
(``summary.json``'s ``wall_s``: from the plan to the last batch, without Python's start-up), the median of
``--repeats`` rounds of every variant in turn; ratios are against the run without the view. ``--compare
PATH`` adds the run without the view of another checkout (``PYTHONPATH=PATH``, e.g. ``git worktree add``
of the revision before a change) to each round, so that the path without the view can be compared before
and after.

Run: ``.venv/bin/python benchmarks/bench_live_view.py [--episodes 10] [--repeats 3] [--compare PATH]
[KEY=VALUE ...]`` (further overrides of every run, e.g. ``eval.drone_counts=[8] eval.episode_seconds=20`` for
a shorter protocol). A first round, untimed, warms numba's cache and the file cache of every checkout.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import print_table  # noqa: E402

SUBPROTOCOL = "foxglove.sdk.v1"


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _listen(port: int, counts: dict[str, int], deadline_s: float) -> None:
    """Subscribe to every channel the server advertises and count the messages per topic until it closes."""
    import websockets

    async def run() -> None:
        deadline = time.monotonic() + deadline_s
        while True:
            try:
                ws = await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL])
                break
            except OSError:
                if time.monotonic() > deadline:
                    return
                await asyncio.sleep(0.05)
        topics: dict[int, str] = {}
        async with ws:
            try:
                async for raw in ws:
                    if isinstance(raw, str):
                        msg = json.loads(raw)
                        if msg["op"] == "advertise":
                            fresh = [c for c in msg["channels"] if c["id"] not in topics]
                            topics.update({c["id"]: c["topic"] for c in fresh})
                            subs = [{"id": c["id"], "channelId": c["id"]} for c in fresh]
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                    elif raw[0] == 1:
                        topic = topics[int.from_bytes(raw[1:5], "little")]
                        counts[topic] = counts.get(topic, 0) + 1
            except websockets.ConnectionClosed:
                return

    asyncio.run(run())


def run_once(
    variant: str, episodes: int, out: Path, pythonpath: str | None, extra: list[str]
) -> tuple[float, dict[str, int]]:
    """One ``herdctl eval`` of ``variant`` (off, live, live+client); its eval wall seconds, messages seen."""
    herdctl = str(Path(sys.executable).parent / "herdctl")
    args = [herdctl, "eval", "controller=cbf", f"eval.episodes={episodes}", *extra, f"out={out}", "--force"]
    counts: dict[str, int] = {}
    client = None
    if variant != "off":
        port = _free_port()
        args += ["eval.live=true", f"eval.live_port={port}"]
        if variant == "live+client":
            args.append("eval.live_wait_s=60")
            client = threading.Thread(target=_listen, args=(port, counts, 120.0), daemon=True)
            client.start()
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = pythonpath
    subprocess.run(args, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    if client is not None:
        client.join(30.0)
    return float(json.loads((out / "summary.json").read_text())["wall_s"]), counts


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=10, help="eval.episodes (per drone count)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--compare", default=None, help="PYTHONPATH of another checkout: its run without the view"
    )
    parser.add_argument("overrides", nargs="*", help="further KEY=VALUE overrides of every run")
    args = parser.parse_args(argv)
    variants = ["off", "live", "live+client"] + (["off (compare)"] if args.compare else [])
    times: dict[str, list[float]] = {v: [] for v in variants}
    seen: dict[str, int] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats + 1):  # round 0 warms up, untimed
            for v in variants:
                path = args.compare if v == "off (compare)" else None
                out = Path(tmp) / f"{r}-{v.replace(' ', '_')}"
                wall, counts = run_once(v.split(" ")[0], args.episodes, out, path, list(args.overrides))
                print(f"round {r}{' (warm-up)' if r == 0 else ''}: {v}: {wall:.1f} s", flush=True)
                if r == 0:
                    continue
                times[v].append(wall)
                if counts:
                    seen = counts
    base = statistics.median(times["off"])
    rows = [
        (
            v,
            f"{statistics.median(ts):.1f}",
            " ".join(f"{t:.1f}" for t in ts),
            f"{statistics.median(ts) / base:.3f}",
        )
        for v, ts in times.items()
    ]
    print_table(
        f"herdctl eval controller=cbf eval.episodes={args.episodes} {' '.join(args.overrides)}: eval wall s "
        f"(median of {args.repeats}, interleaved)",
        ("variant", "median s", "runs", "x off"),
        rows,
    )
    print("messages the client received (last live+client run):", json.dumps(seen, sort_keys=True))


if __name__ == "__main__":
    main()
