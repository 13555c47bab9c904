# @package _global_
# Suspect: the credit horizon. At 60 Hz, gamma 0.99 discounts a reward 1.7 s ahead by 1/e and one 10 s
# ahead (a formation level's spacing hold) by 0.0024, so an ending seconds away weighs almost nothing in
# a state's value; gamma 0.999 puts 17 s in view (the level's 40 s episodes' scale).
algo:
  gamma: 0.999  # [-] per control step (the authors' code: 0.99)
