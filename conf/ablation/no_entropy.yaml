# @package _global_
# Suspect: the authors' entropy bonus alone (one of herdctl_ppo's switches). SB3's ent_coef 0.1 against the
# PPO default 0: in the level-1 ablation the policy's entropy grew all run long under it (docs/reproduction.md).
algo:
  ent_coef: 0.0
