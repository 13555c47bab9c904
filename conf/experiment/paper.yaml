# @package _global_
# The paper's training setup as the paper and its authors' code specify (rule and departures:
# docs/reproduction.md): the paper's rewards (sections 3.3-3.4, 4.1) with the authors' code where the paper
# is silent, its observation (eq. 8), its 7-level curriculum (section 3.5) with the code's knobs, the authors'
# PPO settings mapped onto per-drone samples, the authors' drone spawn grid, no safety shield.
# `herdctl train +experiment=paper`; `reward=authors` swaps in the code's reward constants and bonus sizes.
defaults:
  - override /obs: default
  - override /reward: paper
  - override /curriculum: paper
  - override /algo: authors
  - override /shield: "off"
  - _self_

name: paper
env:
  scenario:
    drone_spawn: grid        # the authors' grid (sb3_envs/BaseAviary.py initialize_drone_positions)
    drone_grid_spacing: 1.75 # [m] (authors' code)
    spawn_clearance: 0.0     # [m] the authors' spawn moves no herd clear of the drones: 2.8 % of its scenarios
                             #     start with a cow within 1 m of a drone (authors' code, utils/cattle_spawn.py)
  cattle:
    group_objective:         # the authors' herd is drawn to a consensus point (utils/flockUtils.py
      enabled: false         #     _global_clustering); the paper's eq. (1) has no such term: off.
      target: [1.0, 1.0]     # [m] their initial_consensus=1, i.e. (1, 1) (sb3_envs/BaseAviary.py), so that
                             #     env.cattle.group_objective.enabled=true gives the authors' herd
