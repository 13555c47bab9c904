# Drone count per episode, drawn uniformly from [min, max] at every reset (paper section 3.6: 4 to 12).
min: 4   # [drones] at least 3: fewer enclose nothing
max: 12  # [drones] also the number of fixed-size drone slots per world
