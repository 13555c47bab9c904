# paper_table at the budget that this project's 2-core machine finishes within 2 hours (issue 14's target):
# the same setups, seeds, baselines, conditions, split and protocol (100 episodes of 80 s at each of the 5
# drone counts), with 12 M agent-steps a setup, 1/6 of paper_table's 72 M. The budget is what the two cores
# leave after the evaluations: here (2026-12-16, 466306f) the 40 evaluations took 50 min, and with the 3 seeds
# of a setup training at once the paper's PPO (10 epochs of 512-sample minibatches) ran at about 5 k
# agent-steps/s a job against the ring setup's 32 k; the whole benchmark took 1 h 38 min. Its learned rows say
# where each setup stands after 12 M agent-steps (the ring's own budget is 110 M), not what it reaches.
# `herdctl benchmark paper_table_2h`.
description: >-
  2-HOUR BUDGET. Ring setup (herdctl) and paper setup (+experiment=paper), 3 training seeds each at 12 M
  agent-steps (1/6 of paper_table's), against the CBF herder, the Strömbom herder, the random floor and the
  rush controller; test split, eval seed 1000, 100 episodes of 80 s at each of 4, 6, 8, 10 and 12 drones;
  still and moving herd; shield off and full at evaluation.
seeds: [0, 1, 2]
agent_steps: 12000000        # [agent-steps] per setup: 1/6 of paper_table's (see above for why)
setups:
  ring: []                   # the default config (its own shield, drones, in training)
  paper: [+experiment=paper] # the paper's setup as docs/reproduction.md lists it (no shield in training)
train_overrides: [train.trajectory_every=0]
launcher_overrides: [hydra.launcher.n_jobs=3] # all 3 seeds at once, one thread each: with 2 jobs on 2 cores the
                             #     third seed trains alone afterwards and leaves a core idle for its whole run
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
eval_overrides: [eval.split=test, eval.trajectory_episodes=0]
eval_jobs: 2
headline:                    # the README's table: the harder herd, every controller behind the same shield
  herd: moving
  shield: full
compare_with: cbf             # every learned setup against the CBF herder, scenario by scenario (where it is behind)
