# PPO with one actor shared by all drones and a centralised critic (herdctl.train.config.AlgoConfig).
# MAPPO practice (Yu et al., docs/facts.md section 5): parameter sharing, few epochs, large minibatches.
n_worlds: 256         # [worlds] stepped together; SB3 sees n_worlds x drones.max slots. 256 against 128: 67.1k
                      #     against 59.8k agent-steps/s (herding-1, median of 3 interleaved runs of 1 M), the
                      #     env step's and the forward pass's fixed cost spread over twice the worlds
n_steps: 32           # [control steps] per rollout and slot (a rollout spans 0.53 s of every world)
batch_size: 8192      # [drone-steps] minibatch of active rows (padded slots are never trained on)
minibatch: world_steps # world_steps: each minibatch holds every flying drone of its world-steps, so the
                       #     critic's global-state layer runs once per world-step | rows: SB3's draw of
                       #     single rows (herdctl.train.buffer.WorldStepRolloutBuffer.world_step_batches)
n_epochs: 3           # [-] passes over each rollout (MAPPO: 5-15). 2 trains at 61.1k agent-steps/s against
                      #     57.1k for 3 (bench_train.py, herding-1), but a make train with 2 never learned to
                      #     surround (0 % at 8 drones after 79 M agent-steps); with 3 it did by 36 M
learning_rate: 3.0e-4 # [-] Adam step size (SB3 default)
gamma: 0.995          # [-] discount per control step (60 Hz: horizon ~3.3 s) (herdctl)
gae_lambda: 0.95      # [-] GAE lambda (SB3 default)
clip_range: 0.2       # [-] PPO ratio clip (SB3 default)
ent_coef: 0.0         # [-] entropy bonus (SB3 default)
vf_coef: 0.5          # [-] value-loss weight (SB3 default)
max_grad_norm: 0.5    # [-] gradient clipping (SB3 default)
target_kl: null       # [-] stop an update's epochs past this KL (null: off)
log_std_init: -0.5    # [-] initial log std of the Gaussian actions (herdctl)
ortho_init: true      # orthogonal initialisation of the networks (SB3 default)
actor_net: [64, 64]   # hidden layers of the shared actor (local observation only)
critic_net: [128, 128] # hidden layers of the centralised critic (local observation + global state);
                       #     256x256 trained at 0.61x the agent-steps/s here (20.3k vs 33.3k, approach-1)
activation: tanh      # tanh | relu
normalize_returns: true # divide rewards by a running std of the discounted return (value normalisation)
torch_threads: 2      # [threads] CPU threads for torch. Alone on this 2-core machine, 2 trains at 50.1k agent-steps/s
                      #     against 40.0k for 1 (ring setup, herding-1); but when the other core is taken (a sweep,
                      #     a second run) OpenMP barriers stall and 1 is up to 10x faster: sweeps pass 1
env_processes: 2      # [processes] stepping the worlds at once, one shard each (the first in this process,
                      #     herdctl.env.shards): the same episodes bit for bit as 1, with the rollout's env step
                      #     on both cores. Sweeps pass 1, as for torch_threads
env_main_share: 0.42  # [-] share of the worlds the training process steps itself when env_processes > 1; it
                      #     also runs the policy each step, so it takes fewer (the workers split the rest).
                      #     At 256 worlds: 67.1k agent-steps/s against 61.4k for 0.33
rollout_threads: 1    # [threads] torch threads while collecting rollouts (null: torch_threads). 1 leaves the
                      #     other core to the env worker: with 2, OpenMP's spinning threads slowed the workers'
                      #     env step (54.1k against 65.4k agent-steps/s, herding-1, one run each)
