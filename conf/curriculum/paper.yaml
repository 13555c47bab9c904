# The paper's 7-level curriculum (section 3.5; knobs as in the authors' code, FACTS.md section 2).
# Each level: Hydra overrides on top of the run's config, a success test on each episode's final state, and a
# promotion rule (success rate over a window of episodes, with a step budget as a cap).
# Budgets are in agent-steps (one drone, one control step); the sum bounds `make train` (~60 min here).
start_level: 0    # [level index] start here, e.g. with init_from=<checkpoint>
budget_scale: 1.0 # [-] every level's max_timesteps x this (the smoke experiment shrinks them)
episode_scale: 1.0 # [-] every level's episode length x this, in (0, 1] (the smoke experiment shortens them)

levels:
  # -- formation: drones learn to hold their spacing (drone-drone term only), 40 s episodes. Nothing draws
  #    them to the herd yet, so the lost-herd ending moves out to 50 m: at 15 m, every one of 50 episodes of a
  #    quarter-budget run's formation-1 policy ended there, and no formation episode could succeed.
  - name: formation-1
    phase: formation
    overrides: [drones.min=4, drones.max=4, termination.episode_seconds=40,
                reward.weights.centroid=0.0, reward.weights.drone_drone=1.0, reward.weights.drone_cattle=0.0,
                termination.centroid_distance=50.0]
    success: {spacing_tolerance: 0.3}            # [fraction of d*] authors: 20-30 %
    promotion: {window: 100, success_rate: 0.8, min_successes: 100, max_timesteps: 4000000}
  - name: formation-2
    phase: formation
    overrides: [drones.min=4, drones.max=8, termination.episode_seconds=40,
                reward.weights.centroid=0.0, reward.weights.drone_drone=1.0, reward.weights.drone_cattle=0.0,
                termination.centroid_distance=50.0]
    success: {spacing_tolerance: 0.25}
    promotion: {window: 100, success_rate: 0.8, min_successes: 100, max_timesteps: 4000000}
  - name: formation-3
    phase: formation
    overrides: [drones.min=4, drones.max=12, termination.episode_seconds=40,
                reward.weights.centroid=0.0, reward.weights.drone_drone=1.0, reward.weights.drone_cattle=0.0,
                termination.centroid_distance=50.0]
    success: {spacing_tolerance: 0.2}
    promotion: {window: 100, success_rate: 0.8, min_successes: 100, max_timesteps: 6000000}
  # -- approach: fly to the herd and begin to surround it (all three terms, the paper's weights)
  - name: approach-1
    phase: approach
    overrides: [drones.min=4, drones.max=8, termination.episode_seconds=40]
    success: {approach_tolerance: 0.6}           # [m] authors: 0.6 then 0.3
    promotion: {window: 200, success_rate: 0.6, min_successes: 200, max_timesteps: 20000000}
  - name: approach-2
    phase: approach
    overrides: [drones.min=4, drones.max=12, termination.episode_seconds=40]
    success: {approach_tolerance: 0.3, min_effectiveness: 20}
    promotion: {window: 200, success_rate: 0.6, min_successes: 300, max_timesteps: 30000000}
  # -- herding: surround the herd and keep the cattle spacing, 80 s episodes
  - name: herding-1
    phase: herding
    overrides: [drones.min=4, drones.max=12, termination.episode_seconds=80]
    success: {min_effectiveness: 20}             # [%] authors: 20 then 50
    promotion: {window: 300, success_rate: 0.7, min_successes: 400, max_timesteps: 50000000}
  - name: herding-2
    phase: herding
    overrides: [drones.min=4, drones.max=12, termination.episode_seconds=80]
    success: {min_effectiveness: 50}
    promotion: {window: 300, success_rate: 0.7, min_successes: 600, max_timesteps: 70000000}
