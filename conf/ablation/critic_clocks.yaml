# @package _global_
# Suspect: the success is a non-Markov event for the critic. A formation level ends in success once the
# closest two drones have held the spacing band for termination.success_spacing_hold (10 s in level 1), a
# timer in neither network's input, so the critic cannot foresee a success (the reward audit: one second
# before a collision and before a success it values the state alike). This appends the hold's progress to
# the centralised critic's global state; the actors' observation stays eq. (8). Herdctl departure, issue 13.
obs:
  critic_clocks: true  # [-] the global state's success_hold entry, in [0, 1] (herdctl/env/layout.py)
