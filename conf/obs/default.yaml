# The actor's observation, paper eq. (8) and section 3.6 (herdctl.env.config.ObservationConfig).
# `herdctl env describe` prints the resulting layout. Units in brackets; sources in parentheses.
neighbour_drones: 4          # [drones] max_neighbour_drones of eq. (8): nearest drones observed (paper: 4)
neighbour_flags: true        # [-] a 0/1 flag per neighbour slot, 0 where fewer drones exist (herdctl)
neighbour_velocity: false    # [-] each observed neighbour's velocity relative to this drone, / (2 x drone top
                             #     speed); not in eq. (8) (herdctl; obs=velocity turns it on)
active_flag: true            # [-] a last value 1 for a flying drone, 0 in a padded slot, whose observation
                             #     is all zero (herdctl; what a trainer masks padded slots by)
nearby_cattle: null          # [cows] max_nearby_cattle of eq. (8): nearest cows observed; null = the whole
                             #     herd (paper: all 16)
action_buffer_seconds: 0.15  # [s] past actions kept; x env.control_hz = action_buffer_size (authors' code)
angle_scale: 3.141592653589793  # [rad] roll, pitch, yaw divided by this (herdctl)
rate_scale: 10.0             # [rad/s] angular rates divided by this, then clipped to [-1, 1] (herdctl)
drone_range: 8.0             # [m] neighbour vectors divided by this, clipped to the unit disc (herdctl;
                             #     the isolation distance)
cattle_range: 20.0           # [m] cow vectors divided by this, clipped to the unit disc (herdctl; covers
                             #     the 8-13 m spawn distance plus the herd's width)
state_range: 20.0            # [m] global-state positions divided by this, clipped to the unit disc (herdctl)
goal: false                  # [-] true: the goal paddock's centre relative to the drone (/ cattle_range, onto the unit
                             #     disc) in the observation, and relative to the herd centroid in the global state;
                             #     task=drive turns it on: nothing else the drones see says where the paddock is
                             #     (herdctl)
critic_clocks: false         # [-] true: the critic's global state also holds the success test's spacing hold
                             #     progress, s held / termination.success_spacing_hold in [0, 1] (the
                             #     actors never see it). herdctl departure, issue 13: neither the paper nor
                             #     the authors' code has it; off in +experiment=paper
