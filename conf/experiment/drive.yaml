# @package _global_
# Learn the drive (issue 16): bring the herd into the goal paddock (task=drive: 15 m away, 180 s), behind the
# full shield. Fine-tunes of the encirclement policy never learned it (results/drive_first: 0 of 100 test
# episodes at 80 %), so this starts from Strombom's collect-and-drive herder instead: the shared actor clones
# it (behaviour cloning with DAgger rounds, herdctl.train.imitation) on the drones' own observations, then
# PPO trains on the drive reward through the drive curriculum. `herdctl train +experiment=drive`.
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
