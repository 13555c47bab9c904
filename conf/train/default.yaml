# The training run's own settings (herdctl.train.config.TrainConfig).
checkpoint_every: 5000000  # [agent-steps] periodic checkpoints herdctl_<steps>_steps.zip (0: off)
keep_checkpoints: 3        # [-] periodic checkpoints kept, newest first
trajectory_every: 100      # [episodes] world 0's every n-th episode goes to logs/train.mcap (0: off)
trajectory_hz: 10.0        # [Hz] steps per simulated second in a logged trajectory
log_every: 1               # [updates] metrics written every n-th PPO update
display: auto              # auto (live panel on a terminal, else log lines) | live | plain (herdctl.train.display)
display_every: 5.0         # [s] between plain progress lines (one per PPO update at most)
log:                       # where the metrics of every update and periodic evaluation go, at agent-steps
  formats: [mcap]          # mcap (always: logs/train.mcap, read by herdctl report) and any of SB3's own
                           #   formats beside it: tensorboard (logs/tensorboard/: tensorboard --logdir runs),
                           #   csv (logs/train.csv, logs/eval.csv), stdout (SB3's key-value table)
pretrain:                  # imitation warm start before the curriculum (herdctl.train.imitation; herdctl)
  teacher: null            # null: off (the paper trains from scratch) | cbf: imitate the rule-based CBF herder |
                           #   strombom: imitate Strombom's collect-and-drive herder (drives with task=drive)
  worlds: 64               # [worlds] flown by the teacher at once, drone counts drawn from the drones group
  seconds: 60.0            # [s] of teacher flight per world: the approach, the ring closing and holding
  every: 3                 # [control steps] keep every n-th step (consecutive steps are near copies)
  epochs: 10               # [-] passes over the demonstrations, each round
  dagger_rounds: 2         # [-] rounds where the student flies and the teacher labels its states (DAgger); 0: off
  batch_size: 4096         # [drone-steps] per gradient step
  learning_rate: 1.0e-3    # [-] Adam step size
  log_std: -1.0            # [-] the actor's log std after imitation (from scratch: algo.log_std_init)
  critic_updates: 10       # [updates] first PPO updates with the actor held, so the critic learns its values
  only: false              # true: the run ends after the warm start, final.zip the cloned actor (no PPO level;
                           #   the drive task's PPO stage lost the cloned drive: results/drive_imitation)
init_critic_updates: 0     # [updates] a run from init_from weights first trains this many PPO updates with the
                           #   actor held, so that its critic learns the start policy's values before the actor
                           #   moves (as pretrain.critic_updates after an imitation warm start); 0: off (herdctl)
eval:                      # evaluation during training (herdctl.train.periodic_eval; rl-zoo's EvalCallback)
  every: 10000000          # [agent-steps] the current actor is evaluated at the first rollout boundary past
                           #   every multiple of this; logged to /train/eval, best: checkpoints/best.zip (0: off)
  episodes: 20             # [episodes] per drone count: dev-split scenario ids 0..episodes-1, the same each time
  drone_counts: null       # [drones] each count plays those episodes (herdctl eval's protocol, paper sec. 4.2);
                           #   null: [8], the paper's headline count, or [drones.max] for a run with fewer slots
  best_at: null            # [drones] the count whose mean final effectiveness picks best.zip (one of
                           #   drone_counts; null: 8 if evaluated, else the first count)
  seed: 1000               # evaluation seed of the scenarios (herdctl eval's default, conf/eval/paper.yaml)
  episode_seconds: 80.0    # [s] episode length (herdctl eval's: the authors' longest curriculum episodes)
