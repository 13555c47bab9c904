# @package _global_
# Suspect: the drone physics. herdctl's pybullet Crazyflie instead of the kinematic point mass fitted to it
# (the paper ran pybullet). About 50x the env's cost per world-step; with the authors' PPO, whose update
# dominates, level 1 still trains at 2,178-2,270 agent-steps/s on one core (results/paper_pybullet_level1/).
env:
  backend: pybullet
