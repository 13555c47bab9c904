# @package _global_
# Suspect: a success ending pays less than going on. A formation level's success ends the episode with the
# two-part bonus (about -22 per drone, ~10 m from the herd), forfeiting a spacing reward worth about
# 100 x its per-step rate (0.3) to go on; this adds a flat +100 to every success (reward.terminal's
# success_bonus, the authors' one-part bonus slot), so that a success is worth more than going on.
reward:
  terminal:
    success_bonus: 100.0  # [-] per drone, on a success ending (authors' code pays 50; herdctl's test value)
