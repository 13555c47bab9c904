# A herd with laggards: the still herd, but a share of the cows, drawn per scenario, reacts late to drones:
# they feel a drone only after a dead time, and then their response builds up slowly. Cattle differ in how
# readily they move: some heifers consistently walk at the rear of spontaneous group movements and leave
# last (Dumont, Boissy, Achard, Sibbald, Erhard 2005, Applied Animal Behaviour Science 95:55-66), and
# temperament tests time how fast each animal leaves a crush (flight speed; Burrow, Seifert, Corbet 1988,
# Proc. Aust. Soc. Anim. Prod. 17:154-157), slow animals a few times slower than fast ones. Keys not set
# here are the still herd's (still.yaml).
defaults:
  - still
  - _self_
name: laggards
laggards:
  fraction: 0.25            # [-] a quarter of the herd, 4 of 16 cows (herdctl's value)
  delay: 1.0                # [s] dead time: a laggard feels a drone's push as it was 1 s ago (herdctl's value;
                            #   the order in which heifers join a movement: Dumont et al. 2005)
  reaction_time: 2.0        # [s] then the push builds up through a first-order lag of this time constant
                            #   (herdctl's value)
