# herdctl's ring preset: the paper's terms, plus a ring that follows the herd (FACTS.md section 7).
# The paper's fixed spacing (0.8 m) and nearest-cow standoff are met as well by drones bunched on one side of
# the herd as by a ring (FACTS section 7: 0 % effectiveness); here the desired spacing and the standoff follow
# the herd's size, the evaluation's score is a dense term, and near misses are penalised before they become
# collisions. Formulas in herdctl/env/rewards.py. Units in brackets; sources in parentheses.
defaults:
  - paper   # every other parameter as in the paper preset
  - _self_

weights:
  centroid: 1.0       # [-] drone centroid towards herd centroid, per step progress (paper 4.1)
  drone_drone: 0.0    # [-] the paper's fixed 0.8 m spacing: replaced by ring_spacing
  drone_cattle: 0.0   # [-] the paper's nearest-cow standoff: replaced by ring (standoff from the herd's edge)
  centring: 1.0       # [-] exp(-centroid distance / 2 m): drones' centroid on the herd's (FACTS section 7)
  terminal: 1.0       # [-] the paper's terminal bonus
  failure: 30.0       # [-] -30 when a failure (collision, isolation, lost herd) ends the episode (herdctl)
  ring: 1.0           # [-] exp(-|r - R| / 1.5 m), R = herd radius + standoff (herdctl)
  ring_spacing: 0.5   # [-] spacing d* = 2 R sin(pi / N) to the two nearest drones (herdctl)
  enclosure: 2.0      # [-] fraction of cows inside the drones' polygon this step (herdctl)
  proximity: 1.0      # [-] -(1 - r / 1.5 m)^2 for the nearest drone within 1.5 m (herdctl); at 4.0 a
                      #     cluster of drones at spawn earned less than ending the episode: they fled the herd
  alive: 1.0          # [-] +1 per flying drone and step: a failure forfeits the rest of the episode (herdctl)

ring:
  safety_distance: 1.5  # [m] proximity penalty below this; at weight 2 and 1 m, and failure 10, 10 M
                        #     agent-steps left 15 of 17 herding episodes ending in a collision
