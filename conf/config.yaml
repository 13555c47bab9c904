# herdctl's root config. Each group below is one concern; pick a preset with `group=name`, change a value
# with `group.key=value` (e.g. `env.cattle.count=32 drones.max=8`).
#
# The default is herdctl's own training setup, which did better on the paper's evaluation protocol than the
# paper's (see README, "Results"): the ring reward, neighbour velocities in the observation, drone-drone
# safety shield and the ring curriculum. `+experiment=paper` trains the paper's setup as the paper and its
# authors' code specify, with the departures listed in docs/reproduction.md.
defaults:
  - env: default
  - drones: paper
  - obs: velocity
  - reward: ring
  - termination: default
  - curriculum: ring
  - algo: ppo
  - train: default
  - eval: paper
  - controller: rl
  - shield: drones   # safety shield on every controller's commands: off | drones | full (conf/shield/)
  - task: encircle   # encircle: the paper's task; drive: bring the herd into a goal paddock (conf/task/)
  # -m sweeps run their jobs in parallel on this machine, as many at once as there are cores
  # (hydra.launcher.n_jobs=N to change). Clusters: hydra/launcher=submitit_slurm (conf/hydra/launcher/).
  - override hydra/launcher: joblib
  - _self_

seed: 0     # experiment seed: scenarios, drone counts and network initialisation all derive from it
name: ring  # run name: the run folder is runs/<date>/<time>-<name>

resume: null    # herdctl train resume=<run folder>: continue that run from its newest checkpoint
init_from: null # a checkpoint whose weights start this run (with curriculum.start_level: any level)
memory_limit_gb: null # [GiB] refuse a train or eval whose estimated memory exceeds this (null: the memory
                      #     this machine has available when it starts; herdctl.memory)

hydra:
  run:
    dir: runs/${now:%Y-%m-%d}/${now:%H-%M-%S}-${name}
  sweep:
    dir: runs/sweeps/${now:%Y-%m-%d}/${now:%H-%M-%S}-${name}
    subdir: ${hydra.job.num}
  job:
    name: herdctl
    chdir: false
