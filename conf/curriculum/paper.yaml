# The paper's 7-level curriculum (section 3.5: formation x3, approach x2, herding x2), its knobs as the
# authors' code has them where the paper is silent (RL-Cattle-Herding d53e371, gym_pybullet_drones/utils/
# curriculum_learning.py, levels 0-5; success tests in sb3_envs/CattleAviary.py _computeTerminated).
# docs/reproduction.md maps every level onto the code's and says where herdctl chose. Per level:
#   - the terms the code weights in that level, at the paper's section 4.1 sizes (centroid 1.0, drone-drone
#     0.8, drone-cattle 0.6: the paper gives the sizes, "reweighted across levels", the code which are on);
#     the code's dense enclosure term (effectiveness / 100) and its "survival" term (0.1 x -0.5 per drone
#     and step) at the code's weights;
#   - the code's success test, which ends the episode (terminated, with the terminal bonus);
#   - promotion after the code's tally of such successes (a running count, no success rate), with a step
#     budget per level as herdctl's cap (the code has none): 2 M steps of every drone of a world, the code's
#     MAX_TIMESTEPS per training run (simulator/CTDECattleHerder.py) read as one run per level.
# Budgets are in agent-steps (one drone, one control step).
start_level: 0     # [level index] start here, e.g. with init_from=<checkpoint>
stop_level: null  # [level index] the last level trained (inclusive); null: the curriculum's last
budget_scale: 1.0  # [-] every level's max_timesteps x this
episode_scale: 1.0 # [-] every level's episode length x this, in (0, 1] (the smoke experiment shortens them)
reward_presets: [paper, authors]  # the reward presets whose weights these levels set
vars:  # values the levels below refer to, so that one override changes them all (an ablation)
  enclosure: 1.0   # [-] weight of the dense enclosure term in the herding levels (authors' code: 1)

levels:
  # -- formation: drone-drone spacing only; success: the closest two drones within d* (1 +- tolerance),
  #    d* = 0.8 m, held without a break. 4 drones (the code's first level has 3; the paper: 4 to 12).
  - name: formation-1  # the code's level 0 ("Drone Spacing - Relaxed")
    phase: formation
    overrides: [drones.min=4, drones.max=4, termination.episode_seconds=40,
                reward.weights.centroid=0.0, reward.weights.drone_drone=0.8, reward.weights.drone_cattle=0.0,
                reward.weights.enclosure=0.0, reward.weights.alive=0.0,
                termination.success_spacing_tolerance=0.3, termination.success_spacing_hold=10.0,
                termination.success_strict=true]
    success: {success_ending: true}
    promotion: {window: 1, success_rate: 1.0, min_successes: 100, max_timesteps: 8000000}
  - name: formation-2  # herdctl's: between the code's levels 0 and 1 (the paper has three formation levels)
    phase: formation
    overrides: [drones.min=4, drones.max=4, termination.episode_seconds=40,
                reward.weights.centroid=0.0, reward.weights.drone_drone=0.8, reward.weights.drone_cattle=0.0,
                reward.weights.enclosure=0.0, reward.weights.alive=-0.05,
                termination.success_spacing_tolerance=0.25, termination.success_spacing_hold=15.0,
                termination.success_strict=true]
    success: {success_ending: true}
    promotion: {window: 1, success_rate: 1.0, min_successes: 200, max_timesteps: 8000000}
  - name: formation-3  # the code's level 1 ("Drone Spacing - Strict")
    phase: formation
    overrides: [drones.min=4, drones.max=4, termination.episode_seconds=40,
                reward.weights.centroid=0.0, reward.weights.drone_drone=0.8, reward.weights.drone_cattle=0.0,
                reward.weights.enclosure=0.0, reward.weights.alive=-0.05,
                termination.success_spacing_tolerance=0.2, termination.success_spacing_hold=25.0,
                termination.success_strict=true]
    success: {success_ending: true}
    promotion: {window: 1, success_rate: 1.0, min_successes: 300, max_timesteps: 8000000}
  # -- approach: the drones' centroid onto the herd's; success: the centroids closer than 0.6, then 0.3 m
  - name: approach-1  # the code's level 2 ("Cattle Approach - Relaxed")
    phase: approach
    overrides: [drones.min=4, drones.max=4, termination.episode_seconds=40,
                reward.weights.centroid=1.0, reward.weights.drone_drone=0.8, reward.weights.drone_cattle=0.0,
                reward.weights.enclosure=0.0, reward.weights.alive=0.0,
                termination.success_centroid_distance=0.6, termination.success_strict=true]
    success: {success_ending: true}
    promotion: {window: 1, success_rate: 1.0, min_successes: 100, max_timesteps: 8000000}
  - name: approach-2  # the code's level 3 ("Cattle Approach - Strict")
    phase: approach
    overrides: [drones.min=4, drones.max=4, termination.episode_seconds=40,
                reward.weights.centroid=1.0, reward.weights.drone_drone=0.8, reward.weights.drone_cattle=0.0,
                reward.weights.enclosure=0.0, reward.weights.alive=-0.05,
                termination.success_centroid_distance=0.3, termination.success_strict=true]
    success: {success_ending: true}
    promotion: {window: 1, success_rate: 1.0, min_successes: 400, max_timesteps: 8000000}
  # -- herding: surround the herd, then keep the spacing; 4 to 12 drones (paper 3.6; the code's levels 6-7,
  #    its only ones with more than 4 drones), the dense enclosure term on
  - name: herding-1  # the code's level 4 ("Surrounding Cattle")
    phase: herding
    overrides: [drones.min=4, drones.max=12, termination.episode_seconds=80,
                reward.weights.centroid=1.0, reward.weights.drone_drone=0.8, reward.weights.drone_cattle=0.0,
                "reward.weights.enclosure=${curriculum.vars.enclosure}", reward.weights.alive=0.0,
                termination.success_effectiveness=20.0, termination.success_strict=true]
    success: {success_ending: true}
    promotion: {window: 1, success_rate: 1.0, min_successes: 600, max_timesteps: 16000000}
  - name: herding-2  # the code's level 5 ("Cattle Spacing"): more than half the herd enclosed and the
    #                  closest two drones within 0.8 m +- 10 % (the code's "cattle spacing" tests drones)
    phase: herding
    overrides: [drones.min=4, drones.max=12, termination.episode_seconds=40,
                reward.weights.centroid=1.0, reward.weights.drone_drone=0.8, reward.weights.drone_cattle=0.6,
                "reward.weights.enclosure=${curriculum.vars.enclosure}", reward.weights.alive=-0.05,
                termination.success_effectiveness=50.0, termination.success_spacing_tolerance=0.1,
                termination.success_strict=true]
    success: {success_ending: true}
    promotion: {window: 1, success_rate: 1.0, min_successes: 600, max_timesteps: 16000000}
