# A floor: random velocities held for `hold` seconds (herdctl.control.random_herder).
name: random
hold: 1.0  # [s] how long each random command is held
