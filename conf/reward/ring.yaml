# herdctl's ring preset: the paper's terms, plus a ring that follows the herd (docs/facts.md section 7).
# The paper's fixed spacing (0.8 m) and nearest-cow standoff are met as well by drones bunched on one side of
# the herd as by a ring (docs/facts.md section 7: 0 % effectiveness); here the desired spacing and the standoff follow
# the herd's size, the evaluation's score is a dense term, and near misses are penalised before they become
# collisions. Formulas in herdctl/env/rewards.py. Units in brackets; sources in parentheses.
# Every key is written out: this preset does not inherit from reward/paper.yaml, so that the paper's preset
# can follow the paper and its authors' code without changing herdctl's default setup.
preset: ring    # this preset's name (a curriculum's reward_presets names the presets it fits)
weights:  # applied to the terms after each is normalised to [-1, 1]
  centroid: 1.0       # [-] drone centroid towards herd centroid, per step progress (paper 4.1)
  drone_drone: 0.0    # [-] the paper's fixed 0.8 m spacing: replaced by ring_spacing
  drone_cattle: 0.0   # [-] the paper's nearest-cow standoff: replaced by ring (standoff from the herd's edge)
  centring: 1.0       # [-] exp(-centroid distance / 2 m): drones' centroid on the herd's (docs/facts.md section 7)
  terminal: 1.0       # [-] the paper's terminal bonus
  failure: 30.0       # [-] -30 when a failure (collision, isolation, lost herd) ends the episode (herdctl)
  ring: 1.0           # [-] exp(-|r - R| / 1.5 m), R = herd radius + standoff (herdctl)
  ring_spacing: 0.5   # [-] spacing d* = 2 R sin(pi / N) to the two nearest drones (herdctl)
  enclosure: 2.0      # [-] fraction of cows inside the drones' polygon this step (herdctl)
  proximity: 1.0      # [-] -(1 - r / 1.5 m)^2 for the nearest drone within 1.5 m (herdctl); at 4.0 a
                      #     cluster of drones at spawn earned less than ending the episode: they fled the herd
  alive: 1.0          # [-] +1 per flying drone and step: a failure forfeits the rest of the episode (herdctl)
  time_limit: 0.0     # [-] no penalty when the time limit ends an episode (herdctl)
  drone_drone_simple: 0.0  # [-] the authors' piecewise-linear spacing reward: off
  shield_intervention: 0.0  # [-] -1 per drone and step whose command the safety shield changed (herdctl)
  shield_change: 0.0        # [-] -|change of the command| / env.drone.max_speed, same (herdctl)
  goal_progress: 0.0        # [-] task=drive's herd progress to the paddock: off (herdctl; reward=drive)
  goal_fraction: 0.0        # [-] task=drive's share of the herd in the paddock: off (herdctl; reward=drive)

normalise: true       # the spacing terms divided by their peak, clipped to [-1, 1] (paper 3.3)
team_average: false   # each drone its own spacing terms (herdctl)

centroid:  # section 3.3's centroid term: gain x progress / largest progress a step allows, clipped to [-1, 1]
  gain: 1.0                  # [-] (herdctl)
  include_cattle_speed: true # the largest progress is (drone + cow top speed) x dt (herdctl)

drone_cattle:  # eq. (2)-(3), repulsion-attraction of a drone and a cow (unused: weight 0)
  a: 1.5          # [-] A (paper 4.1)
  b: 2.1          # [-] B (paper 4.1)
  c: 3.3          # [m] c (paper 4.1)
  k: 0.3          # [m] k (paper 4.1)
  d: -1.0         # [m] d (paper 4.1)
  r0: 1.3         # [m] R_0 (paper 4.1)
  lam: 0.8        # [1/m] lambda (paper 4.1)
  nearest_cows: 1 # [cows] a drone scores the mean of f over its this many nearest cows (herdctl)

drone_drone:  # eq. (4)-(7) (unused: weight 0; d_star is still the formation levels' spacing if weighted)
  d_star: 0.8     # [m] d* (paper 4.1)
  sigma: 0.25     # [m] sigma (paper 4.1)
  r_coll: 0.3     # [m] r_coll (paper 4.1)
  p_coll: 1.0     # [-] P_coll (herdctl: not given; R(0) = -0.994)
  r_l: 1.5        # [m] r_L (paper 4.1)
  r_max: 8.0      # [m] r_max, L = -1 here (herdctl: not given; the isolation distance)
  neighbours: 4   # [drones] a drone scores the mean of R over its this many nearest drones (herdctl)
  long_range_gain: 1.0  # [-] L of eq. (7) as written (paper)
  distance_bonus: 0.0   # [-] no extra term (paper eq. 4)

drone_drone_simple:  # the authors' piecewise-linear spacing reward (unused: weight 0)
  tolerance: 0.3  # [fraction of d*]
  max_range: 7.0  # [m]

centring:
  scale: 2.0      # [m] decay length of the centring term (herdctl, docs/facts.md section 7)

ring:  # the ring's parameters (herdctl, docs/facts.md section 7)
  standoff: 1.0         # [m] the ring's distance beyond the herd's edge (farthest cow from its centroid)
  radius_scale: 1.5     # [m] decay length of the ring term exp(-|r - R| / scale)
  spacing_sigma: 0.25   # [fraction of d*] width of the spacing Gaussian, d* = 2 R sin(pi / N)
  spacing_neighbours: 2 # [drones] spacing scored over this many nearest drones (a ring's two neighbours)
  safety_distance: 1.5  # [m] proximity penalty -(1 - r / this)^2 below it (collisions end at 0.2 m); at
                        #     weight 2 and 1 m, and failure 10, 10 M agent-steps left 15 of 17 herding
                        #     episodes ending in a collision

terminal:  # bonus of an episode that ends without failure (paper 4.1)
  reach_distance: 1.0        # [m] the drones "reached the cattle centroid" within this (herdctl)
  reached_bonus: 5.0         # [-] centroid part when they did (herdctl: the paper gives no value)
  distance_penalty: 1.5      # [1/m] otherwise the centroid part is -this x distance (paper 4.1: 1.5)
  herded_all_bonus: 10.0     # [-] herding part when every cow is enclosed; a fraction f earns f x this
                             #     (herdctl: "large bonus", no value given)
  herded_none_penalty: -5.0  # [-] herding part when no cow is enclosed (herdctl: "a penalty", no value)
  on_time_limit: true        # also paid when the time limit ends the episode (herdctl)
  success_bonus: 0.0         # [-] the authors' flat success bonus: off
  effectiveness_bonus: 0.0   # [1/%] the authors' effectiveness bonus: off
