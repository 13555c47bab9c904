# When an episode ends (herdctl.env.config.TerminationConfig; docs/facts.md section 2, authors' code).
# Failures and success terminate (no bootstrap); the time limit truncates. Units in brackets.
collision_distance: 0.2     # [m] two drones closer than this: collision (paper section 5; authors' code)
isolation_distance: 8.0     # [m] a drone farther than this from every other drone (authors' code)
centroid_distance: 15.0     # [m] drone centroid farther than this from the herd centroid (authors' code)
altitude_error: 0.6         # [-] a drone off its target altitude by more than this fraction (authors' code)
episode_seconds: 80.0       # [s] time limit, a truncation (authors' curriculum: 40 or 80 s)
success_effectiveness: null # [%] success (terminates, earns the terminal bonus) once this share of cows is
                            #     enclosed; null = off (herdctl; for curriculum levels)
success_centroid_distance: null  # [m] ... and the centroids are within this; null = off (herdctl)
success_spacing_tolerance: null  # [fraction of d*] ... and the closest two drones are within d* (1 +- this),
                            #     d* = reward.drone_drone.d_star; null = off (authors' code, formation levels)
success_spacing_hold: 0.0   # [s] ... held that long without a break (authors' code: the spacing hold timer)
success_strict: false       # effectiveness strictly above, distances strictly inside the bounds (authors'
                            #     code: > and <); false: >= and <= (herdctl)
success_goal_fraction: null # [-] task=drive: success once this share of the herd is in the goal paddock;
                            #     null = off (herdctl; conf/task/drive.yaml sets 0.9)
