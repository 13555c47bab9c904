# The paper's rewards (herdctl.env.config.RewardConfig; formulas in herdctl/env/rewards.py), by the rule of
# docs/reproduction.md: the paper's text where it gives a value (sections 3.3-3.4, 4.1), the authors' code
# (RL-Cattle-Herding d53e371, gym_pybullet_drones/sb3_envs/CattleAviary.py) where it is silent, herdctl's
# choice where neither says. Units in brackets; sources in parentheses. The curriculum (curriculum/paper.yaml)
# sets the weights level by level; the values here are the paper's section 4.1 weights.
preset: paper   # this preset's name (a curriculum's reward_presets names the presets it fits)
weights:  # applied to the terms after each is normalised to [-1, 1]
  centroid: 1.0       # [-] drone centroid towards herd centroid (paper 4.1)
  drone_drone: 0.8    # [-] drone-drone spacing, eq. (4) (paper 4.1)
  drone_cattle: 0.6   # [-] drone-cattle spacing, eq. (2) (paper 4.1)
  centring: 0.0       # [-] herdctl's centring term: off
  terminal: 1.0       # [-] both parts of the terminal bonus, as sized below (herdctl: the paper gives no weight)
  failure: 50.0       # [-] -50 when a collision, isolation, lost herd or altitude ends the episode (authors'
                      #     code: -50 on every truncation; the paper names no penalty)
  ring: 0.0           # [-] herdctl's ring terms: off
  ring_spacing: 0.0   # [-]
  enclosure: 0.0      # [-] effectiveness / 100 every step (authors' code: weight 1 in the herding levels,
                      #     set by the curriculum; not in the paper)
  proximity: 0.0      # [-] herdctl's near-miss penalty: off
  alive: 0.0          # [-] per flying drone and step (authors' "drone survival" 0.1 x -0.5 in some levels,
                      #     set by the curriculum; not in the paper)
  time_limit: 50.0    # [-] -50 when the time limit ends the episode (authors' code, as failure above)
  drone_drone_simple: 0.0  # [-] the authors' piecewise-linear spacing reward: not the paper's eq. (4)
  shield_intervention: 0.0  # [-] -1 per drone and step whose command the safety shield changed (herdctl)
  shield_change: 0.0        # [-] -|change of the command| / env.drone.max_speed, same (herdctl)
  goal_progress: 0.0        # [-] task=drive's herd progress to the paddock: off (herdctl; reward=drive)
  goal_fraction: 0.0        # [-] task=drive's share of the herd in the paddock: off (herdctl; reward=drive)

normalise: true       # the spacing terms divided by their peak, clipped to [-1, 1] (paper 3.3: "normalised
                      #     to produce a reward between [-1, 1]"; the authors' code uses raw values)
team_average: true    # every drone gets its world's mean of the spacing terms (authors' code: one reward for
                      #     the whole team; its per-drone "difference rewards" average out to zero)

centroid:  # section 3.3's centroid term (the paper: normalised to [-1, 1], no formula)
  gain: 5.0                   # [-] (authors' code: x 5, so 20 % of top speed towards the herd scores 1)
  include_cattle_speed: false # the largest progress a step allows is the drone's top speed x dt (authors' code)

drone_cattle:  # eq. (2)-(3), repulsion-attraction of a drone and a cow
  a: 1.5          # [-] A, positive amplification coefficient (paper 4.1; authors' code: 1.2)
  b: 2.1          # [-] B, negative amplification coefficient (paper 4.1)
  c: 3.3          # [m] c, width of the positive Gaussian (paper 4.1)
  k: 0.3          # [m] k, width of the negative Gaussian (paper 4.1; authors' code: 0.2)
  d: -1.0         # [m] d, positive peak offset (paper 4.1)
  r0: 1.3         # [m] R_0, piecewise threshold; C of eq. (3) keeps f continuous here (paper 4.1)
  lam: 0.8        # [1/m] lambda, exponential decay beyond r0 (paper 4.1)
  nearest_cows: 1 # [cows] a drone scores f of its nearest cow (authors' code)

drone_drone:  # eq. (4)-(7), R = G + C + L between two drones
  d_star: 0.8     # [m] d*, desired inter-drone distance, where R peaks (paper 4.1)
  sigma: 0.25     # [m] sigma, width of G, eq. (5) (paper 4.1; authors' code: 0.4)
  r_coll: 0.3     # [m] r_coll, collision-penalty threshold, eq. (6) (paper 4.1)
  p_coll: 1.0     # [-] P_coll, penalty at r = 0, eq. (6) (authors' code; the paper gives none)
  r_l: 1.5        # [m] r_L, start of the long-range penalty, eq. (7) (paper 4.1)
  r_max: 5.0      # [m] r_max, L = -1 here, eq. (7) (authors' code; the paper gives none)
  neighbours: 2   # [drones] a drone scores the mean of R over its two nearest drones (authors' code)
  long_range_gain: 1.0  # [-] L of eq. (7) as written (paper; authors' code: 0.3)
  distance_bonus: 0.0   # [-] no extra term (paper eq. 4; authors' code: + 0.1 x (1 - |r - d*|))

drone_drone_simple:  # the authors' piecewise-linear spacing reward (weight 0 here)
  tolerance: 0.3  # [fraction of d*] (authors' code)
  max_range: 7.0  # [m] (authors' code)

centring:
  scale: 2.0      # [m] (herdctl; unused here)

ring:  # herdctl's ring terms' parameters (unused here)
  standoff: 1.0
  radius_scale: 1.5
  spacing_sigma: 0.25
  spacing_neighbours: 2
  safety_distance: 1.0

terminal:  # paper 4.1: "when a training episode was successfully terminated ... a bonus of two parts"
  reach_distance: 0.6        # [m] the drones "reached the cattle centroid" within this (authors' code: the
                             #     first approach level's success distance)
  reached_bonus: 50.0        # [-] centroid part when they did (authors' code: its success bonus is 50)
  distance_penalty: 1.5      # [1/m] otherwise the centroid part is -this x distance (paper 4.1)
  herded_all_bonus: 200.0    # [-] herding part when every cow is enclosed; a fraction f earns f x this
                             #     (authors' code: 2 x effectiveness, i.e. 200 for all, proportional between)
  herded_none_penalty: -10.0 # [-] herding part when no cow is enclosed (herdctl: the paper says "a penalty",
                             #     the authors' code pays 0; -10 keeps a formation level's success, with no cow
                             #     enclosed ~10 m from the herd (-15 - 10), above a truncation's -50)
  on_time_limit: false       # paid on a success ending only (paper 4.1: "successfully terminated"; authors'
                             #     code: on termination, its success test)
  success_bonus: 0.0         # [-] the authors' one-part bonus: reward=authors
  effectiveness_bonus: 0.0   # [1/%]
