"""Training: PPO with a shared actor and a centralised critic, the curriculum, checkpoints."""
