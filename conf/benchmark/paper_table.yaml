# The full-size results benchmark (issue 14): herdctl's ring setup and the paper's setup, three training
# seeds each at one budget, against the rule-based baselines, on the held-out test split, on a still and a
# moving herd, with and without the full safety shield. `make benchmark` runs it; `herdctl benchmark
# paper_table --results-only` rebuilds results/paper_table/ from the stored evaluations.
# Its full size: 6 trainings of 72 M agent-steps and 40 evaluations of 500 episodes (hours on 2 cores; the
# README's published table, when it is this one, says so). paper_table_short is the same table at a budget a
# 2-core machine finishes in about an hour.
description: >-
  Ring setup (herdctl) and paper setup (+experiment=paper), 3 training seeds each at 72 M agent-steps,
  against the CBF herder, the Strömbom herder, the random floor and the rush controller; test split, eval seed 1000, 100 episodes
  of 80 s per drone count; still and moving herd; shield off and full at evaluation.
seeds: [0, 1, 2]
agent_steps: 72000000        # [agent-steps] per setup: the paper's curriculum cap (curriculum=paper), so the
                             #     ring setup is scaled to the paper's budget, not the paper to the ring's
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
eval_overrides: [eval.split=test]
eval_jobs: 2
headline:                    # the README's table: the harder herd, every controller behind the same shield
  herd: moving
  shield: full
compare_with: cbf             # every learned setup against the CBF herder, scenario by scenario (where it is behind)
