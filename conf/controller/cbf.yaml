# The rule-based CBF herder of Nguyen et al. (2024), reimplemented from its equations (docs/facts.md section 4);
# schema herdctl.control.config.CBFConfig. Units in brackets; sources in parentheses: (Nguyen) the
# equation's form, (herdctl) a value chosen and measured here.
name: cbf  # which controller this group entry builds

nominal:  # edge following: u_nom = k_v (sum_j k_f f(|x_ij|) x_hat_ij + drone term - v_i)
  velocity_gain: 2.0        # [1/s] k_v (herdctl); <= 1/env.drone.time_constant keeps u_nom inside the input bounds
  animal_gain: 0.6          # [m/s] k_f, desired speed added per attracting cow (herdctl)
  animal_distance: 1.6      # [m] d, zero of f(r) = -(1 - exp(-(r - d)/2))^3: desired drone-cow distance (herdctl)
  animal_neighbours: 3      # [cows] the "nearby animals" of each drone: its nearest cows (herdctl)
  length_scale: 2.0         # [m] the 2 in exp(-(r - d)/2) (Nguyen)
  drone_gain: 1.5           # [m/s] k_r, the same law between drones (Nguyen: inter-agent forces; value herdctl)
  drone_neighbours: 2       # [drones] nearest drones in the drone-drone term: ring neighbours (herdctl)
  drone_term_tangential: true # drones push each other along the herd's edge only (edge following; herdctl)
  drone_spacing: null       # [m] desired drone spacing; null: 2 pi (R_herd + d) / N, even on a ring (herdctl)
  drone_spacing_min: 2.5    # [m] lower clip of the ring spacing (herdctl)
  drone_spacing_max: 6.0    # [m] upper clip of the ring spacing, below safety.max_drone_distance (herdctl)
  repulsion_cap: 3.0        # [-] f saturates here, so the exponential repulsion cannot swamp the rest (herdctl)
  max_speed: null           # [m/s] of v_des; null: v_max cos(pi/sides) - tau a_brake, so braking stays possible

convergence:  # the drones have converged when each one's nearest-cow distance stops changing (Nguyen)
  window: 2.0               # [s] over this window
  tolerance: 0.1            # [m] max - min of each drone's nearest-cow distance within the window

drive:  # leader selection and herd driving after convergence (Nguyen: nominal rotated by +-pi/2)
  enabled: false            # the paper's evaluation scores encirclement, so driving is off by default
  target: [0.0, 0.0]        # [m] where the herd is driven to, world frame (herdctl: the drones' spawn area)
  standoff: 0.7             # [m] leader's desired cow distance while pushing, inside the cows' 1.1 m reaction
  circle_speed: 1.0         # [m/s] leader's speed along the herd edge on its way to the back (herdctl)
  bearing_tolerance: 0.3    # [rad] the leader is behind the herd within this bearing error (herdctl)

safety:  # the per-drone QP's constraints (Nguyen; braking-distance form: Wang, Ames, Egerstedt 2017)
  drone_distance: 0.35      # [m] minimum drone-drone distance; the paper's collision is 0.2 m (herdctl)
  animal_distance: 0.5      # [m] minimum drone-cow distance (herdctl)
  max_drone_distance: 7.5   # [m] to the nearest other drone, soft; episodes end beyond 8 m (authors' code)
  margin: 0.1               # [m] added to the minimum distances inside the CBFs: covers the 60 Hz hold (herdctl)
  braking_acceleration: 2.0 # [m/s^2] a_i, deceleration each drone budgets for in the CBFs (herdctl)
  max_acceleration: null    # [m/s^2] u_max; null: env.drone.max_acceleration
  max_speed: null           # [m/s] command speed bound; null: env.drone.max_speed
  polygon_sides: 8          # [-] |u| <= u_max and |v + tau u| <= v_max as inscribed regular polygons
  drone_neighbours: 4       # [drones] nearest drones constrained per drone
  animal_neighbours: 4      # [cows] nearest cows constrained per drone

qp:  # min |u - u_nom|^2 + p_omega (omega - omega_0)^2 + p_delta delta^2 over x = [u_x, u_y, omega, delta]
  decay_rate: 2.0           # [1/s] omega_0, preferred CBF decay (optimal-decay CBF, Zeng et al. 2021)
  decay_weight: 1.0         # [(m/s^2)^2 / (1/s)^2] p_omega
  slack_weight: 10000.0     # [-] p_delta, price of relaxing the soft max-distance row
  tolerance: 1.0e-9         # [-] a nominal command within this of every row passes unfiltered
