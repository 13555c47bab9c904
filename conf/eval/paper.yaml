# The paper's evaluation protocol (section 4.2; herdctl.evaluate.config.EvalConfig).
drone_counts: [4, 6, 8, 10, 12] # [drones] every count plays the same episodes (paper: 4, 6, 8, 10, 12)
episodes: 100           # [episodes] per drone count (paper: 100)
seed: 1000              # evaluation seed: its scenarios of the split below (herdctl)
split: dev              # dev: scenario ids 0..episodes-1, the scenarios every result so far was tuned and
                        #   measured on; test: ids 1,000,000.., held out, for published tables only. Training
                        #   plays ids from 2**32, so no seed makes it meet either (herdctl.world.scenario.SPLITS)
episode_seconds: 80.0   # [s] episode length (authors' longest curriculum episodes: 80 s)
batch_size: 100         # [worlds] stepped together
series_hz: 10.0         # [Hz] per-episode series kept in eval.mcap and fragmentation sampling
trajectory_episodes: 5  # [episodes] per drone count whose trajectories go to eval.mcap (Foxglove scenes)
min_cow_distance: 0.5   # [m] a drone closer than this to a cow is an unsafe state (CBF safety distance)
display: auto           # progress on stderr: auto (live bars on a terminal, else lines) | live | plain
display_every: 5.0      # [s] between plain progress lines (herdctl.evaluate.display)
herd_sizes: null         # [cows] e.g. [8, 16, 32, 64]: the protocol once per herd size, env.cattle.count set to
                        #   each (issue 16's herd-size axis); null: env.cattle.count alone
live: false             # serve the scenes and step scalars of each recorded batch's first episode to Foxglove
                        #   as it plays (and /eval/episodes as each batch ends) over foxglove-sdk's WebSocket
                        #   server; open ws://<live_host>:<live_port> in Foxglove (herdctl.evaluate.log)
live_host: 127.0.0.1    # the live view's bind address (127.0.0.1: this machine only; 0.0.0.0: every interface)
live_port: 8765         # [TCP port] the live view's port (8765: Foxglove's default; 0: any free port, printed)
live_wait_s: 0.0        # [s] wait up to this long for a Foxglove client to subscribe before the first scene is
                        #   sent (0: do not wait)
live_hz: 10.0           # [Hz] scenes per simulated second the live view streams while a batch plays: every
                        #   round(control_hz / live_hz)-th control step (60 or more: every step; 10: the rate
                        #   of the file's scenes, series_hz) (herdctl)
