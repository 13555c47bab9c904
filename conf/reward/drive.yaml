# herdctl's drive preset (issue 16; task=drive only): bring the herd into the goal paddock while keeping the
# paper's spacing terms, so that the drones push from a spread, safe formation instead of charging the herd.
# Formulas in herdctl/env/rewards.py; keys not set here are the ring preset's (reward/ring.yaml). Not yet
# trained: a first preset, its weights herdctl's choice. Units in brackets; sources in parentheses.
defaults:
  - ring
  - _self_
preset: drive   # this preset's name (curriculum/drive.yaml is written for it)
weights:
  goal_progress: 1.0  # [-] herd centroid's progress to the paddock, per step / (cow top speed x dt) (herdctl)
  goal_fraction: 1.0  # [-] share of the herd in the paddock this step (herdctl; issue 16's metric)
  centroid: 1.0       # [-] drone centroid towards herd centroid, per step progress (paper 4.1)
  drone_drone: 0.8    # [-] drone-drone spacing, eq. (4) (paper 4.1)
  drone_cattle: 0.6   # [-] drone-cattle spacing, eq. (2): the standoff from the nearest cow (paper 4.1)
  centring: 0.0       # [-] the ring preset's terms: off (a ring holds the herd where it is)
  ring: 0.0           # [-]
  ring_spacing: 0.0   # [-]
  enclosure: 0.0      # [-]
  proximity: 1.0      # [-] near-miss penalty below ring.safety_distance, as the ring preset (herdctl)
  alive: 0.0          # [-] off: with a success ending, a per-step bonus would pay for not finishing (herdctl)
  terminal: 1.0       # [-] weights the success bonus below (terminal.success_bonus)
  failure: 30.0       # [-] -30 when a failure ends the episode, as the ring preset (herdctl)
  time_limit: 30.0    # [-] -30 when the time limit ends it before 90 % are in (herdctl)

terminal:  # only the success part: the encirclement bonus (centroid, herding parts) is off here
  reached_bonus: 0.0         # [-]
  distance_penalty: 0.0      # [1/m]
  herded_all_bonus: 0.0      # [-]
  herded_none_penalty: 0.0   # [-]
  on_time_limit: false       # [-] paid on a success ending only
  success_bonus: 100.0       # [-] once termination.success_goal_fraction of the herd is in (herdctl; the
                             #     dense terms forfeited by ending early are at most 2 per drone and step)
