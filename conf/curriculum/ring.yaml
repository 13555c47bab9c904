# herdctl's curriculum for reward=ring: the paper's 7 levels in its three phases (section 3.5), judged on
# the ring the drones should form around the herd (docs/facts.md section 7) instead of a fixed 0.8 m spacing.
# Every level keeps the ring preset's weights and the whole drone count range (4-12): a ring has to close
# for every count from the start, and a warm-started policy (train.pretrain) lost its 8-drone skill
# training on 4 drones only. The levels lengthen the episodes and tighten what counts as a success. Budgets are in agent-steps (one drone, one control step) and sum to
# what `make train` can spend in 60 minutes here (see the README's figures).
start_level: 0    # [level index] start here, e.g. with init_from=<checkpoint>
stop_level: null  # [level index] the last level trained (inclusive); null: the curriculum's last
budget_scale: 1.0 # [-] every level's max_timesteps x this (the smoke experiment shrinks them)
episode_scale: 1.0 # [-] every level's episode length x this, in (0, 1] (the smoke experiment shortens them)

levels:
  # -- formation: reach the ring and hold its spacing, d* = 2 R sin(pi / N) with R = herd radius + standoff
  - name: formation-1
    phase: formation
    overrides: [drones.min=4, drones.max=12, termination.episode_seconds=30]
    success: {spacing_tolerance: 0.3}            # [fraction of d*] authors: 20-30 %
    promotion: {window: 100, success_rate: 0.6, min_successes: 100, max_timesteps: 3000000}
  - name: formation-2
    phase: formation
    overrides: [drones.min=4, drones.max=12, termination.episode_seconds=30]
    success: {spacing_tolerance: 0.25}
    promotion: {window: 100, success_rate: 0.6, min_successes: 100, max_timesteps: 4000000}
  - name: formation-3
    phase: formation
    overrides: [drones.min=4, drones.max=12, termination.episode_seconds=30]
    success: {spacing_tolerance: 0.2}
    promotion: {window: 100, success_rate: 0.6, min_successes: 100, max_timesteps: 5000000}
  # -- approach: every drone at the standoff from the herd's edge, and the herd begins to be enclosed
  - name: approach-1
    phase: approach
    overrides: [drones.min=4, drones.max=12, termination.episode_seconds=40]
    success: {approach_tolerance: 0.6, standoff: 1.0, min_effectiveness: 20}  # [m], [m], [%]
    promotion: {window: 200, success_rate: 0.6, min_successes: 200, max_timesteps: 8000000}
  - name: approach-2
    phase: approach
    overrides: [drones.min=4, drones.max=12, termination.episode_seconds=40]
    success: {approach_tolerance: 0.4, standoff: 1.0, min_effectiveness: 50}
    promotion: {window: 200, success_rate: 0.6, min_successes: 300, max_timesteps: 10000000}
  # -- herding: hold the whole herd enclosed to the end of 80 s episodes
  - name: herding-1
    phase: herding
    overrides: [drones.min=4, drones.max=12, termination.episode_seconds=80]
    success: {min_effectiveness: 70}             # [%] authors: 20 then 50; the target here is 70 at 8 drones
    promotion: {window: 300, success_rate: 0.7, min_successes: 400, max_timesteps: 30000000}
  - name: herding-2
    phase: herding
    overrides: [drones.min=4, drones.max=12, termination.episode_seconds=80]
    success: {min_effectiveness: 90}
    promotion: {window: 300, success_rate: 0.9, min_successes: 600, max_timesteps: 50000000}
