# The learned policy: the shared actor on each drone's own observation, deterministic (herdctl.control.learned).
name: rl
