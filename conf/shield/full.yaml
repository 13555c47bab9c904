# The safety shield on every controller's velocity commands (herdctl.world.shield; schema
# herdctl.config.schema.ShieldConfig; herdctl's own, the paper names a safety layer as future work). Each drone's
# command is changed as little as keeps braking-distance barriers (Wang, Ames, Egerstedt 2017) to the drones
# and cows it senses. Presets: off, drones (drone-drone barriers only), full (this file: both).
# Units in brackets; sources in parentheses.
drones: true                # barriers between drones
cattle: true                # barriers between drones and cows
drone_distance: 0.5         # [m] minimum drone-drone distance kept; collisions end episodes at 0.2 m
                            #     (termination.collision_distance). Room for the infeasible fallback, which
                            #     gives drone barriers way before cow ones (herdctl; env.avoidance kept 0.6 m)
cow_distance: 0.5           # [m] minimum drone-cow distance kept (eval.min_cow_distance; the CBF herder's)
margin: 0.1                 # [m] added to both distances inside the barriers: covers the 60 Hz command hold
                            #     and the pybullet PID's lag behind the kinematic response (herdctl)
braking_acceleration: 1.0   # [m/s^2] deceleration each drone budgets for, <= env.drone.max_acceleration
                            #     (2.87): the rest of the bound is left for steering and for the pybullet
                            #     PID's lag behind the kinematic model (herdctl; the CBF herder budgets 2.0)
decay_rate: 2.0             # [1/s] alpha of h_dot >= -alpha h: how fast a drone may use up its margin (herdctl)
sensing_range: 4.0          # [m] every drone and cow within this gets a barrier, none beyond (herdctl).
                            #     Two drones closing head-on at top speed (5 m/s) would need 6.25 m to stop
                            #     at 1 m/s^2 each: sensed later, they meet an infeasible QP and its fallback
cow_speed: null             # [m/s] a cow is taken to run straight at the drone this fast; null:
                            #     env.cattle.max_speed (robust to the cow's heading, as the CBF herder)
solver: exact               # exact: projection by enumeration, one compiled loop over the drones (numba);
                            #     daqp: DAQP, one drone at a time, the discs as polygons (herdctl)
polygon_sides: 32           # [-] daqp only: the speed and acceleration discs as inscribed polygons
tolerance: 1.0e-9           # [m/s] a command that meets every barrier within this passes unchanged
