# The simulated world (herdctl.config.schema.EnvConfig). Units in brackets; sources in parentheses.
defaults:
  # The herd's behaviour, a preset of conf/env/cattle/ (herdctl.config.cattle.CattleConfig): still (the default),
  # authors, moving, grazing, panic, laggards. Pick one with env/cattle=<name>, change a key with
  # env.cattle.<key>=<value>.
  - cattle: still
  - _self_

backend: kinematic  # drone physics: kinematic (fast point mass) or pybullet (Crazyflie 2.x rigid bodies)
control_hz: 60.0    # [Hz] control rate (authors' code: 60 Hz control, 240 Hz physics)
physics_hz: 240.0   # [Hz] pybullet rigid-body step, a whole multiple of control_hz (authors' code: 240 Hz)

drone:  # flight limits and the kinematic backend's response
  max_speed: 2.5            # [m/s] top speed, 0.3 x 30 km/h (authors' code; Crazyflie 2.x top speed)
  altitude: 0.45            # [m] fixed flight altitude (authors' code)
  # The kinematic backend's response, FITTED to the pybullet closed loop below by
  # benchmarks/calibrate_kinematic.py (run `python benchmarks/calibrate_kinematic.py`);
  # refit after changing the pybullet gains or max_tilt.
  time_constant: 0.274      # [s] first-order velocity response of the kinematic backend (fitted)
  max_acceleration: 2.87    # [m/s^2] horizontal acceleration bound of the kinematic backend (fitted)

pybullet:  # the pybullet backend (env.backend=pybullet): Crazyflie 2.x motors and cascaded PID; docs/facts.md section 3
  gui: false                # show world 0 in pybullet's window (needs a display); other worlds stay DIRECT
  attitude_hz: 120.0        # [Hz] attitude loop rate; divides physics_hz, a multiple of control_hz. At 60 Hz
                            #      DSLPIDControl's attitude gains limit-cycle; 240 Hz is a little cleaner, ~25 % slower (herdctl)
  # velocity command -> thrust vector. x, y: velocity loop; z: altitude loop. In velocity mode the horizontal
  # position setpoint is the drone's own position (authors' code), so DSLPIDControl's x/y force P and I have no role.
  velocity_gain: [0.2, 0.2, 0.5]       # [N/(m/s)] force D per axis (DSLPIDControl)
  altitude_gain: 1.25                  # [N/m] force P, z (DSLPIDControl)
  altitude_integral_gain: 0.05         # [N/(m s)] force I, z (DSLPIDControl)
  altitude_integral_limit: 0.15        # [m s] anti-windup bound of the altitude error integral (DSL PID, gym-pybullet-drones)
  max_tilt: 20.0                       # [deg] the thrust leans at most this far (Crazyflie firmware rLimit/pLimit)
  # thrust vector -> attitude -> torque commands, in PWM units before mixing
  attitude_gain: [70000.0, 70000.0, 60000.0]   # [PWM/rad] torque P (DSLPIDControl)
  attitude_integral_gain: [0.0, 0.0, 500.0]    # [PWM/(rad s)] torque I (DSLPIDControl)
  attitude_rate_gain: [20000.0, 20000.0, 12000.0]  # [PWM/(rad/s)] torque D, on the body rates (DSLPIDControl)
  attitude_integral_limit: [1.0, 1.0, 1500.0]  # [rad s] anti-windup bound per axis (DSL PID, gym-pybullet-drones)
  max_torque_pwm: 3200.0               # [PWM] bound of each axis' torque command (DSL PID, gym-pybullet-drones)
  # motors: PWM -> rpm -> thrust kf rpm^2 and drag torque km rpm^2 per rotor
  thrust_coefficient: 3.16e-10         # [N/rpm^2] kf (DSLPIDControl)
  torque_coefficient: 7.94e-12         # [N m/rpm^2] km (DSLPIDControl)
  pwm_to_rpm_scale: 0.2685             # [rpm/PWM] (DSLPIDControl)
  pwm_to_rpm_offset: 4070.3            # [rpm] (DSLPIDControl)
  pwm_min: 20000.0                     # [PWM] (DSLPIDControl)
  pwm_max: 65535.0                     # [PWM] (DSLPIDControl)

scenario:  # spawn distribution; docs/facts.md section 2
  herd_distance_min: 8.0    # [m] herd centre at least this far from the origin (authors' code)
  herd_distance_max: 13.0   # [m] and at most this far, at a uniform bearing (authors' code)
  herd_origin: origin       # what the herd's distance is measured from: origin, the world's origin (authors'
                            #     code, utils/cattle_spawn.py; a drone grid grown from the origin can then start
                            #     beyond termination.centroid_distance) | drones, the flying drones' spawn
                            #     centroid, so that no episode starts beyond it (herdctl)
  herd_half_width: 2.0      # [m] each cow within +- this of the herd centre per axis (authors' code);
                            #     grown automatically when the herd cannot fit at cow_min_separation
  cow_min_separation: 0.8   # [m] minimum spawn distance between cows (authors' code)
  drone_spawn: box          # box: drones at random in a square at the origin (herdctl) | grid: the authors'
                            #     rows from the origin (sb3_envs/BaseAviary.py initialize_drone_positions)
  drone_spawn_half_width: 1.5 # [m] box: drones spawn within +- this of the origin per axis (herdctl)
  drone_min_separation: 0.5 # [m] box: minimum spawn distance between drones (herdctl; > 0.2 m collision)
  drone_grid_spacing: 1.75  # [m] grid: neighbours in a row and the two rows this far apart (authors' code)
  spawn_clearance: 1.0      # [m] a herd drawn nearer than this to a flying drone is moved straight out, away
                            #     from the drones, until it is not (herdctl): a big herd's grown square reaches
                            #     the drones (200 cows: a cow 0.3 m from a drone at step 0); 0: off. The
                            #     paper's 16 cows never come near it (6 m at least)

goal:  # the drive task's goal paddock (herdctl.config.schema.GoalConfig); set by task=drive (conf/task/drive.yaml)
  task: encircle     # encircle (no paddock) | drive
  distance: 15.0     # [m] herd spawn centre to the paddock's centre (issue 16)
  radius: 4.0        # [m] paddock radius (herdctl)
  bearing: away      # away: beyond the herd, seen from the origin; random: drawn per scenario (herdctl)
