# A tiny version of every step of a benchmark, for the test suite and `make benchmark-smoke` (well under a
# minute): two seeds of the smoke experiment, the CBF baseline, two conditions, two drone counts, a few short
# episodes. Its numbers mean nothing; that it runs end to end does.
description: >-
  Smoke benchmark: every step of a benchmark at a tiny size (smoke experiment, 2 seeds, 3 episodes of 4 s).
seeds: [0, 1]
agent_steps: 10000          # [agent-steps] per setup, over its whole curriculum
setups:
  smoke: [+experiment=smoke]
train_overrides: [train.trajectory_every=0]
launcher_overrides: [hydra.launcher.n_jobs=2]
baselines:
  cbf: [controller=cbf]
conditions:
  herd:
    still: []
    fast: [env.cattle.max_speed=0.4]
eval_overrides: [eval.episodes=3, "eval.drone_counts=[4,8]", eval.episode_seconds=4.0,
                 eval.trajectory_episodes=0]
eval_jobs: 2
compare_with: cbf            # the learned setup against the CBF baseline, scenario by scenario
