"""Benchmarks: a definition in ``conf/benchmark/``, its training sweeps and evaluations, and its results.

:mod:`~herdctl.benchmark.config` reads a definition, :mod:`~herdctl.benchmark.plan` lists its jobs,
:mod:`~herdctl.benchmark.runner` trains and evaluates,
:mod:`~herdctl.benchmark.stats` computes each cell's interval estimates and
:mod:`~herdctl.benchmark.results` writes ``results/<name>/`` and the README's copies of its tables.
"""

from herdctl.benchmark.config import BenchmarkConfig, load_benchmark
from herdctl.benchmark.plan import plan_benchmark
from herdctl.benchmark.runner import run_benchmark

__all__ = ["BenchmarkConfig", "load_benchmark", "plan_benchmark", "run_benchmark"]
