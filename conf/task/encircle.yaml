# @package _global_
# The paper's task (herdctl's default): encircle the herd (paper section 4.2, the winding-number
# effectiveness). No goal paddock; nothing of task=drive is computed.
env:
  goal:
    task: encircle
