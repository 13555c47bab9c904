# The still herd, herdctl's default (herdctl.config.cattle.CattleConfig): Olfati-Saber alpha-lattice flocking, paper
# eq. (1), and a push away from drones closer than 1.1 m. Nothing moves the herd but the drones. Units in
# brackets; sources in parentheses. Olfati-Saber: R. Olfati-Saber, "Flocking for multi-agent dynamic
# systems: algorithms and theory", IEEE Trans. Automatic Control 51(3), 2006. Authors' code:
# RL-Cattle-Herding, gym_pybullet_drones/utils/flockUtils.py and sb3_envs/BaseAviary.py.
name: still                # the preset's name, a label kept with results (changing keys leaves it)
count: 16                  # [cows] herd size (paper: 16); works up to 200+
max_speed: 0.2             # [m/s] cattle top speed (authors' code: maxVelCattle)
lattice_distance: 1.0      # [m] d, desired cow spacing (Olfati-Saber: r = 1.2 d)
interaction_range: 1.2     # [m] r, alpha neighbourhood radius (authors' code: ALPHA_RANGE 1.2 m)
sigma_epsilon: 0.1         # [-] eps of the sigma-norm (Olfati-Saber)
phi_a: 5.0                 # [-] a of the action function phi (Olfati-Saber: a = b = 5)
phi_b: 5.0                 # [-] b of phi
bump_h: 0.2                # [-] h of the bump function rho_h for alpha agents (Olfati-Saber)
gradient_gain: 3.0         # [1/s^2] c1a, gradient term weight (authors' code: C1_alpha)
consensus_gain: 3.4641016  # [1/s] c2a = 2 sqrt(c1a), velocity consensus weight (authors' code: C2_alpha)
acceleration_scale: 1.0    # [-] multiplies the flocking law's acceleration (1: the law as written)
drone_repulsion_radius: 1.1     # [m] cows react to drones closer than this (authors' code: danger_range)
drone_repulsion_gain: 2.0       # [m^2/s^2] push gain(1/(d+s) - 1/(R+s)); saturates cows at top speed (herdctl)
drone_repulsion_power: 1.0      # [-] p of the push's 1/(d+s)^p: 1 inverse distance (herdctl), 2 inverse square
drone_repulsion_softening: 0.1  # [m] s, added to the distance so the push is finite at 0 (herdctl)
dense_max_cows: 64         # [cows] up to this herd size every pair is tested, beyond a grid of cells (same pairs)
group_objective:           # Olfati-Saber's gamma agent: a consensus point the herd is drawn to (off here)
  enabled: false
  target: [0.0, 0.0]       # [m] where the point starts, in `frame`
  frame: world             # world: world coordinates; herd: from the scenario's herd centre
  position_gain: 5.0       # [m/s^2] c1g (authors' code: C1_gamma)
  velocity_gain: 0.4472136 # [1/s] c2g = 0.2 sqrt(c1g) (authors' code: C2_gamma)
  drift_speed: 0.0         # [m/s] the point's speed (0: fixed)
  drift_turn_sd: 0.0       # [rad/sqrt(s)] random walk of the point's heading (drawn per scenario)
grazing:                   # Langevin noise dv = -v/tau dt + speed_sd sqrt(2/tau) dW on every cow (off here)
  speed_sd: 0.0            # [m/s] stationary standard deviation per axis (0: off)
  correlation_time: 5.0    # [s] tau
panic:                     # top speed rising near a drone (off here)
  enabled: false
  flight_speed: 1.0        # [m/s] top speed with a drone on the cow
  radius: 0.8              # [m] halfway to flight_speed at this nearest-drone distance
  sharpness: 0.1           # [m] width of the rise
  response_time: 0.2       # [s] time constant of the flight straight away from the drone
laggards:                  # cows that react late to drones (none here)
  fraction: 0.0            # [-] share of the herd, drawn per scenario
  reaction_time: 2.0       # [s] first-order lag of their push from the drones
  delay: 0.0               # [s] dead time before they feel a drone at all
