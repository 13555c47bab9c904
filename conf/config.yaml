# herdctl's root config. Each group below is one concern; pick a preset with `group=name`, change a value
# with `group.key=value` (e.g. `env.cattle.count=32 drones.max=8`).
defaults:
  - env: default
  - drones: paper
  - _self_

seed: 0  # experiment seed: scenarios, drone counts and network initialisation all derive from it
