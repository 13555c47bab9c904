"""The long fault campaign (``make faults``): kill -9 a smoke training at random moments, resume, compare.

A reference smoke run (``herdctl train +experiment=smoke``) trains uninterrupted. Then each trial starts the
same run, kills it with SIGKILL at a moment drawn uniformly over the reference's wall time (seeded), resumes
it (``herdctl train resume=<run>``) and checks that it ends ``completed`` with the reference's level sequence
(every level's outcome in the manifest), final agent-steps and final weights and Adam state (bit for bit),
and that ``herdctl runs`` shows none of the campaign's runs as running. Not part of ``make test`` (tens of
minutes); ``tests/test_faults.py`` runs each fault once within the suite's budget.

Usage: ``python tests/fault_campaign.py [--kills 20] [--seed 0] [--jobs 1] [--root DIR] [override ...]``;
exit status 1 if any trial ended otherwise.
"""

from __future__ import annotations

import argparse
import os
import random
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import torch as th
from stable_baselines3.common.save_util import load_from_zip_file

from herdctl.registry import scan_runs
from herdctl.tracking import RunFolder
from herdctl.tracking.checkpoint import read_state

SMOKE = ["+experiment=smoke"]


def herdctl(args: list[str], cwd: Path) -> subprocess.Popen[bytes]:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    cmd = [sys.executable, "-m", "herdctl.cli", *args]
    return subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def run_folder(cwd: Path) -> Path:
    (folder,) = [p.parent for p in cwd.glob("runs/*/*/manifest.json")]
    return folder


def outcome(folder: Path) -> dict:
    """What a finished run is compared on."""
    manifest = RunFolder.open(folder).manifest
    final = folder / "checkpoints" / "final.zip"
    _, params, _ = load_from_zip_file(final, device="cpu", print_system_info=False)
    return {
        "status": manifest.status.value,
        "levels": {k: v for k, v in manifest.extra.items() if k.startswith("level_")},
        "agent_steps": read_state(final)["agent_steps"],
        "params": params,
    }


def same_weights(a: dict, b: dict) -> bool:
    if a["policy"].keys() != b["policy"].keys():
        return False
    if not all(th.equal(a["policy"][k], v) for k, v in b["policy"].items()):
        return False
    adam_a, adam_b = a["policy.optimizer"]["state"], b["policy.optimizer"]["state"]
    return adam_a.keys() == adam_b.keys() and all(
        th.equal(adam_a[i][n], v) for i, moments in adam_b.items() for n, v in moments.items()
    )


def trial(number: int, at_s: float, root: Path, overrides: list[str], reference: dict) -> tuple[bool, str]:
    cwd = root / f"trial-{number:02d}"
    cwd.mkdir()
    proc = herdctl(["train", *SMOKE, *overrides], cwd)
    time.sleep(at_s)
    finished_first = proc.poll() is not None
    proc.kill()
    proc.wait()
    try:
        folder = run_folder(cwd)
    except ValueError:
        return False, f"trial {number}: no run folder after {at_s:.1f} s"
    status = RunFolder.open(folder).effective_status
    steps_at_kill = RunFolder.open(folder).manifest.timesteps
    if status != "completed":
        resumed = herdctl(["train", f"resume={folder}"], cwd)
        _, err = resumed.communicate()
        if resumed.returncode != 0:
            return False, f"trial {number}: resume failed ({resumed.returncode}): {err.decode()[-400:]}"
    got = outcome(folder)
    problems = [
        what
        for what, ok in (
            ("status", got["status"] == "completed"),
            ("levels", got["levels"] == reference["levels"]),
            ("agent-steps", got["agent_steps"] == reference["agent_steps"]),
            ("weights", same_weights(got["params"], reference["params"])),
        )
        if not ok
    ]
    running = [str(r.path) for r in scan_runs(cwd / "runs").records if r.status == "running"]
    if running:
        problems.append(f"shown as running: {running}")
    line = (
        f"trial {number:2d}: kill -9 at {at_s:6.1f} s ({status} then, {steps_at_kill or 0:,} agent-steps "
        f"recorded){' [finished before the kill]' if finished_first else ''}: "
        f"{'ok' if not problems else 'DIFFERS in ' + ', '.join(problems)}"
    )
    return not problems, line


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kills", type=int, default=20, help="trials, one kill -9 each")
    parser.add_argument("--seed", type=int, default=0, help="seed of the kill moments")
    parser.add_argument("--jobs", type=int, default=1, help="trials at once")
    parser.add_argument(
        "--root", type=Path, default=None, help="folder for the runs (default: a temporary one)"
    )
    parser.add_argument("overrides", nargs="*", help="extra overrides for every run, e.g. seed=3")
    args = parser.parse_args(argv)
    root = args.root or Path(tempfile.mkdtemp(prefix="herdctl-faults-"))
    root.mkdir(parents=True, exist_ok=True)
    ref_dir = root / "reference"
    ref_dir.mkdir()
    started = time.monotonic()
    ref = herdctl(["train", *SMOKE, *args.overrides], ref_dir)
    _, err = ref.communicate()
    wall = time.monotonic() - started
    if ref.returncode != 0:
        print(f"the reference run failed: {err.decode()[-400:]}", file=sys.stderr)
        return 1
    reference = outcome(run_folder(ref_dir))
    print(
        f"reference: {reference['agent_steps']:,} agent-steps, {len(reference['levels'])} levels, "
        f"{wall:.0f} s; runs under {root}",
        flush=True,
    )
    draw = random.Random(args.seed)
    moments = [draw.uniform(0.5, wall) for _ in range(args.kills)]
    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        futures = [
            pool.submit(trial, i + 1, t, root, args.overrides, reference) for i, t in enumerate(moments)
        ]
        results = []
        for future in futures:
            ok, line = future.result()
            print(line, flush=True)
            results.append(ok)
    failed = results.count(False)
    print(f"{len(results) - failed} of {len(results)} trials ended completed, as the uninterrupted run did")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
