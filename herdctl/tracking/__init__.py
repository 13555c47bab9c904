"""Tracking: run folders with their manifests, MCAP logs of metrics and trajectories, git revisions.

Train, eval and report use it as::

    from herdctl.tracking import McapLogWriter, RunFolder

    with RunFolder.create("runs", "paper", cfg, seed=0) as run, McapLogWriter(run.log_path()) as log:
        log.write_metrics("/train/metrics", {"timesteps": n, "reward/centroid": r}, log.elapsed_s())
        run.update(level=2, level_name="approach-1", timesteps=n)

and read back with :class:`McapLogReader`. The SB3 logger adaptor is in :mod:`herdctl.tracking.sb3`
(kept apart so that importing tracking does not import torch); checkpoints in
:mod:`herdctl.tracking.checkpoint`; every file name, topic and schema that one layer writes and another
reads in :mod:`herdctl.tracking.formats`; atomic writes in :mod:`herdctl.tracking.atomic`. Tracking imports
no other layer of herdctl, so that training, evaluation, the report and the registry can all use it.
"""

from herdctl.tracking.errors import McapLogError, RunFolderError, TrackingError
from herdctl.tracking.foxglove import ScenePositions, SceneStyle, scene_positions, scene_update
from herdctl.tracking.git import GitRevision, git_revision
from herdctl.tracking.manifest import RunManifest, RunStatus
from herdctl.tracking.mcap_log import McapLogWriter
from herdctl.tracking.mcap_reader import LoggedMessage, McapLogReader, read_topic
from herdctl.tracking.metric_names import flatten_metrics, nest_metrics
from herdctl.tracking.process import ProcessIdentity, current_process, process_alive
from herdctl.tracking.run_folder import DEAD, RunFolder, discard_unstarted, iter_run_dirs, write_hydra_config

__all__ = [
    "DEAD",
    "GitRevision",
    "LoggedMessage",
    "McapLogError",
    "McapLogReader",
    "McapLogWriter",
    "ProcessIdentity",
    "RunFolder",
    "RunFolderError",
    "RunManifest",
    "RunStatus",
    "ScenePositions",
    "SceneStyle",
    "TrackingError",
    "current_process",
    "discard_unstarted",
    "flatten_metrics",
    "git_revision",
    "iter_run_dirs",
    "nest_metrics",
    "process_alive",
    "read_topic",
    "scene_positions",
    "scene_update",
    "write_hydra_config",
]
