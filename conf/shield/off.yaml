# No shield: the controller's commands are flown as sent (the paper's world; +experiment=paper).
# The other keys are full.yaml's, unused (herdctl.world.shield; schema herdctl.config.schema.ShieldConfig).
defaults:
  - full
  - _self_

drones: false               # no barrier between drones
cattle: false               # no barrier between drones and cows
