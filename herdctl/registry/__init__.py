"""The run registry: find, inspect and compare the runs under ``runs/`` without opening folders by hand.

::

    from herdctl.registry import compare_runs, list_runs, resolve_run, run_details, scan_runs

    scan, records = list_runs("runs", status="completed", sort="effectiveness")   # herdctl runs
    record = resolve_run(scan, "54c6")                                            # a unique id prefix
    details = run_details(record)          # config, manifest, checkpoints, evaluations (runs show)
    comparison = compare_runs([record, resolve_run(scan, "9f1e")])                # runs compare

Everything here returns data; :mod:`herdctl.registry.render` turns it into rich tables and
:mod:`herdctl.registry.cli` is the ``herdctl runs`` command group. A run's status is its manifest's, except
``dead`` for a run marked running whose process no longer exists (killed, or its machine crashed).
"""

from herdctl.registry.details import (
    ABSENT,
    Checkpoint,
    Comparison,
    LevelProgress,
    RunDetails,
    compare_runs,
    flatten,
    key_metrics,
    level_progress,
    list_checkpoints,
    run_details,
)
from herdctl.registry.records import (
    EVAL_DRONES,
    MIN_ID_LENGTH,
    SORT_KEYS,
    STATUSES,
    Evaluation,
    RegistryError,
    RunRecord,
    Scan,
    best_effectiveness,
    filter_runs,
    latest_runs,
    list_runs,
    read_evaluation,
    read_evaluations,
    resolve_run,
    resolve_runs,
    scan_runs,
    short_ids,
    sort_runs,
)

__all__ = [
    "ABSENT",
    "EVAL_DRONES",
    "MIN_ID_LENGTH",
    "SORT_KEYS",
    "STATUSES",
    "Checkpoint",
    "Comparison",
    "Evaluation",
    "LevelProgress",
    "RegistryError",
    "RunDetails",
    "RunRecord",
    "Scan",
    "best_effectiveness",
    "compare_runs",
    "filter_runs",
    "flatten",
    "key_metrics",
    "latest_runs",
    "level_progress",
    "list_checkpoints",
    "list_runs",
    "read_evaluation",
    "read_evaluations",
    "resolve_run",
    "resolve_runs",
    "run_details",
    "scan_runs",
    "short_ids",
    "sort_runs",
]
