# @package _global_
# Learn the drive (issue 16): bring the herd into the goal paddock (task=drive: 15 m away, 180 s), behind the
# full shield. Fine-tunes of the encirclement policy never learned it (results/drive_first: 0 of 100 test
# episodes at 80 %), so the shared actor clones Strombom's collect-and-drive herder instead (behaviour
# cloning with DAgger rounds, herdctl.train.imitation) on the drones' own observations, and that is the
# run's policy (train.pretrain.only): PPO on the drive reward through the drive curriculum lost the cloned
# drive within 10 M agent-steps in each of three runs (results/drive_imitation/README.md);
# train.pretrain.only=false runs it. `herdctl train +experiment=drive` (about 20-30 min on one core here).
# Units in brackets; sources in parentheses.
defaults:
  - override /task: drive
  - override /reward: drive
  - override /curriculum: drive
  - override /shield: full     # drone-drone and drone-cow barriers, as the drive target's evaluation
  - _self_

name: drive
train:
  pretrain:
    teacher: strombom          # Strombom et al. 2014, one sector per drone, driving with a paddock
                               #     (conf/controller/strombom.yaml)
    seconds: 180.0             # [s] of teacher flight per world: a whole drive episode (the teacher's herds are
                               #     in by about 75 s and the episode restarts), not the ring's 60 s (herdctl)
    only: true                 # the cloned actor is the result: no PPO level (see above; herdctl)
