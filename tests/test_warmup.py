"""``herdctl env warmup``: every compiled loop a training uses is compiled (or loaded from numba's cache)."""

from __future__ import annotations

import subprocess
import sys

from typer.testing import CliRunner

from herdctl.cli import app

# In a fresh interpreter: no loop is compiled before the warm-up, each one training steps through after it.
_SCRIPT = """
from herdctl import metrics
from herdctl.env import reward_kernel
from herdctl.env.warmup import compile_loops
from herdctl.world import shield_kernel, step_kernel

loops = {
    "shield_step": shield_kernel.shield_step,
    "lattice_pairs": step_kernel.lattice_pairs,
    "near_pairs": step_kernel.near_pairs,
    "grid_pairs": step_kernel.grid_pairs,
    "drone_push_terms": step_kernel.drone_push_terms,
    "nearest_keys": step_kernel.nearest_keys,
    "write_observation": step_kernel.write_observation,
    "goal_metrics": step_kernel.goal_metrics,
    "reward_exponents": reward_kernel.exponents,
    "reward_terms": reward_kernel.terms,
    "winding": metrics._compiled_winding(),
    "enclosure_offsets": metrics._compiled_enclosure()[0],
    "enclosure_polygon": metrics._compiled_enclosure()[1],
}
before = sorted(name for name, loop in loops.items() if loop.signatures)
compile_loops(steps=1)
after = sorted(name for name, loop in loops.items() if not loop.signatures)
print(before, after)
"""


def test_the_warmup_compiles_every_loop_a_training_steps_through() -> None:
    out = subprocess.run([sys.executable, "-c", _SCRIPT], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[] []"  # none before, none left uncompiled after


def test_herdctl_env_warmup_says_how_long_it_took() -> None:
    result = CliRunner().invoke(app, ["env", "warmup"])
    assert result.exit_code == 0, result.output
    assert result.output.startswith("herdctl: compiled loops ready in ") and result.output.endswith(" s\n")
