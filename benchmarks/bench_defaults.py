"""What a schema's first default costs a process: reading the default config from herdctl's own ``conf/``
tree (``herdctl.config.defaults.default_values``, the YAML read with its defaults lists followed, cached
after the first call) against composing the same config with Hydra's compose API.

Run: ``python benchmarks/bench_defaults.py [repeats]`` (medians of interleaved repeats, default 7; the
two give the same mapping, which the script checks).
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from common import print_table  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

from herdctl.config import defaults  # noqa: E402
from herdctl.config.hydra import compose  # noqa: E402


def main(repeats: int) -> None:
    compose([])  # Hydra's imports and plugin discovery, once, outside the timings
    yaml_s: list[float] = []
    hydra_s: list[float] = []
    for _ in range(repeats):  # interleaved, so a busy machine slows both alike
        defaults._composed_default.cache_clear()
        start = time.perf_counter()
        read = defaults.default_values()
        yaml_s.append(time.perf_counter() - start)
        start = time.perf_counter()
        composed = OmegaConf.to_container(compose([]))
        hydra_s.append(time.perf_counter() - start)
        assert read == composed, "default_values and Hydra's compose disagree"
    a, b = statistics.median(yaml_s), statistics.median(hydra_s)
    print_table(
        f"The default config, cold (medians of {repeats})",
        ["reader", "time", "ratio"],
        [
            ("default_values (YAML)", f"{a * 1e3:,.1f} ms", "1.0x"),
            ("Hydra compose", f"{b * 1e3:,.1f} ms", f"{b / a:.1f}x"),
        ],
    )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 7)
