# The paper's observation (obs/default) plus each observed neighbour's relative velocity (herdctl).
# Eq. (8) gives a drone its neighbours' positions only; a memoryless policy cannot tell from them whether a
# neighbour closes in, and collisions end episodes. Units in brackets.
defaults:
  - default
  - _self_

neighbour_velocity: true  # [-] (v_j - v_i) / (2 x drone top speed) for each of the neighbour_drones nearest
