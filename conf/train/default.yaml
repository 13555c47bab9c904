# The training run's own settings (herdctl.train.config.TrainConfig).
checkpoint_every: 5000000  # [agent-steps] periodic checkpoints herdctl_<steps>_steps.zip (0: off)
keep_checkpoints: 3        # [-] periodic checkpoints kept, newest first
trajectory_every: 100      # [episodes] world 0's every n-th episode goes to logs/train.mcap (0: off)
trajectory_hz: 10.0        # [Hz] steps per simulated second in a logged trajectory
log_every: 1               # [updates] metrics written every n-th PPO update
display: auto              # auto (live panel on a terminal, else log lines) | live | plain
