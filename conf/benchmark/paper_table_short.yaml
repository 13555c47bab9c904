# paper_table at a budget this project's 2-core machine finishes in about an hour: the same setups, seeds,
# baselines, conditions and split, 1/24 of the training budget and 6 episodes at each of the 5 drone counts. Its learned
# rows say how far each setup gets in 3 M agent-steps, not what it reaches; the baselines' rows are the
# protocol's, on fewer episodes. `herdctl benchmark paper_table_short`.
description: >-
  SHORT BUDGET. Ring setup (herdctl) and paper setup (+experiment=paper), 3 training seeds each at 3 M
  agent-steps (4 % of paper_table's), against the CBF herder, the Strömbom herder, the random floor and the rush controller; test
  split, eval seed 1000, 6 episodes of 80 s at each of 4, 6, 8, 10 and 12 drones; still and moving herd; shield off and full
  at evaluation.
seeds: [0, 1, 2]
agent_steps: 3000000         # [agent-steps] per setup: 1/24 of paper_table's, what 2 cores train in about
                             #     half an hour for all 6 runs (the paper's PPO runs at about 0.2x the ring's)
setups:
  ring: []                   # the default config (its own shield, drones, in training)
  paper: [+experiment=paper] # the paper's setup as docs/reproduction.md lists it (no shield in training)
train_overrides: [train.trajectory_every=0]
launcher_overrides: [hydra.launcher.n_jobs=2]
baselines:
  cbf: [controller=cbf]
  random: [controller=random]
  rush: [controller=rush]    # flies at the herd's centre: it exists to break shields
  strombom: [controller=strombom] # Strömbom et al. 2014's collect-and-drive rule, one sector per drone
conditions:
  herd:
    still: [env/cattle=still]
    moving: [env/cattle=moving]
  shield:
    "off": [shield=off]
    full: [shield=full]
eval_overrides: [eval.split=test, eval.episodes=6, eval.trajectory_episodes=0]
eval_jobs: 2
headline:                    # the README's table: the harder herd, every controller behind the same shield
  herd: moving
  shield: full
compare_with: cbf             # every learned setup against the CBF herder, scenario by scenario (where it is behind)
