# The cattle-variants benchmark (issue 16, item 3): the learned default (the ring setup at its own curriculum
# budget, three training seeds) against the CBF herder and the driving baseline (Strömbom et al. 2014's
# collect-and-drive rule, one sector per drone, which rings the herd on the encirclement task), on every cattle
# preset of conf/env/cattle, every controller behind the same full shield (drone-drone and drone-cow), on the
# held-out test split. The learned policy is trained on the still herd only: the other herds say how it
# generalises, the baselines how hard each herd is for a rule. Its full size: 3 trainings of 110 M agent-steps
# (about 45 min each on one core here) and 30 evaluations of 500 episodes. `herdctl benchmark variants`
# (`make benchmark-variants`).
description: >-
  Cattle variants. Ring setup (herdctl), 3 training seeds at its own curriculum budget (110 M agent-steps, on
  the still herd), against the CBF herder and the Strömbom herder; every cattle preset (still, moving, grazing,
  panic, laggards, authors) at evaluation, shield full; test split, eval seed 1000, 100 episodes of 80 s at each
  of 4, 6, 8, 10 and 12 drones.
seeds: [0, 1, 2]
agent_steps: null            # [agent-steps] the ring curriculum's own budgets (110 M): its policy herds only
                             #     past about 30 M (results/time_to_quality), so a scaled-down budget measures
                             #     an untrained policy (paper_table_2h's ring row: 3 % at 12 M)
setups:
  ring: []                   # the default config (shield=drones in training, the still herd)
train_overrides: [train.trajectory_every=0]
launcher_overrides: [hydra.launcher.n_jobs=2]
baselines:
  cbf: [controller=cbf]
  strombom: [controller=strombom] # the driving baseline; mode auto: it rings the herd on this task
conditions:
  herd:
    still: [env/cattle=still]
    moving: [env/cattle=moving]
    grazing: [env/cattle=grazing]
    panic: [env/cattle=panic]
    laggards: [env/cattle=laggards]
    authors: [env/cattle=authors]
  shield:
    full: [shield=full]      # one level: every controller behind the same layer, so the rows compare
eval_overrides: [eval.split=test, eval.trajectory_episodes=0]
eval_jobs: 2
headline:                    # the README's table: the panicking herd, the variant that punishes a close drone
  herd: panic
  shield: full
compare_with: cbf            # the learned setup against the CBF herder, scenario by scenario
