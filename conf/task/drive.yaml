# @package _global_
# Drive the herd into a goal paddock (issue 16; herdctl.config.schema.GoalConfig): a circle at a distance from the
# herd's spawn centre. Mustering moves a herd somewhere (the paper's introduction); the target set for it:
# 8 drones, 16 cows, a paddock 15 m away, 180 s (cows top out at 0.2 m/s, so 75 s is the floor). Evaluation
# adds the goal's per-episode metrics (herdctl.evaluate.episodes: GOAL_COLUMNS). Train with reward=drive
# (conf/reward/drive.yaml), curriculum=drive from an encirclement checkpoint (init_from=<checkpoint>).
# Units in brackets; sources in parentheses.
env:
  goal:
    task: drive
    distance: 15.0      # [m] herd spawn centre to the paddock's centre (issue 16's target scenario)
    radius: 4.0         # [m] paddock radius: 50 m^2 for 16 cows at 1 m spacing, about 3x the herd's own
                        #     area (herdctl)
    bearing: away       # away: beyond the herd on the ray from the origin (the drones' spawn) through its
                        #     centre, so the drones start behind the herd; random: drawn per scenario (herdctl)
obs:
  goal: true                   # the paddock's centre in the observation (conf/obs/default.yaml): the drones
                               #     see only relative vectors to drones and cows otherwise (herdctl)
termination:
  episode_seconds: 180.0       # [s] the drive target's time limit (issue 16)
  success_goal_fraction: 0.9   # [-] success (terminates) once this share of the herd is in the paddock
                               #     (issue 16: "time until 90 % are in"); evaluation runs to the limit
eval:
  episode_seconds: 180.0       # [s] the drive target's episode length (issue 16)
train:
  eval:
    episode_seconds: 180.0     # [s] evaluation during training plays the drive's whole episodes too, and keeps
                               #     the best share of the herd in the paddock in best.zip (herdctl)
