# herdctl's drive curriculum (issue 16; task=drive reward=drive): start from a policy that already moves
# the herd, and tighten the share of the herd that must reach the paddock. Two starts: Strombom's herder
# cloned (+experiment=drive, train.pretrain.teacher=strombom), or an encirclement policy (init_from=<checkpoint
# of a ring or paper run>, widened to the paddock inputs), which never learned the drive here
# (results/drive_first). A level passes an episode when the drive's success test ended it
# (termination.success_goal_fraction, which the levels set). The paddock's place is the world's (env.goal),
# fixed for the run. Budgets in agent-steps, herdctl's choice.
#   herdctl train +experiment=drive
#   herdctl train task=drive reward=drive curriculum=drive init_from=<encirclement checkpoint>
start_level: 0    # [level index] start here
stop_level: null  # [level index] the last level trained (inclusive); null: the last
budget_scale: 1.0 # [-] every level's max_timesteps x this
episode_scale: 1.0 # [-] every level's episode length x this, in (0, 1]
reward_presets: [drive]  # the levels' overrides are written for reward=drive

levels:
  - name: drive-half       # half the herd in the paddock within 120 s
    phase: herding
    overrides: [termination.success_goal_fraction=0.5, termination.episode_seconds=120]
    success: {success_ending: true}
    promotion: {window: 200, success_rate: 0.6, min_successes: 200, max_timesteps: 10000000}
  - name: drive-most       # 70 % within 180 s
    phase: herding
    overrides: [termination.success_goal_fraction=0.7, termination.episode_seconds=180]
    success: {success_ending: true}
    promotion: {window: 200, success_rate: 0.7, min_successes: 300, max_timesteps: 20000000}
  - name: drive-all        # 90 % within 180 s (issue 16's time to 90 %)
    phase: herding
    overrides: [termination.success_goal_fraction=0.9, termination.episode_seconds=180]
    success: {success_ending: true}
    promotion: {window: 300, success_rate: 0.8, min_successes: 400, max_timesteps: 40000000}
