# Drone-drone barriers only: herdctl's default (the ring setup), the successor of env.avoidance.
# Every other key as in full.yaml (herdctl.world.shield; schema herdctl.config.schema.ShieldConfig).
defaults:
  - full
  - _self_

cattle: false               # no barrier between drones and cows
