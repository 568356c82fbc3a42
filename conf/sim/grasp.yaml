# The grasp task's default simulation (task=grasp selects it): MJX, impl auto (conf/sim/mjx.yaml).
defaults:
  - mjx
