# The grasp task's default simulation (task=grasp selects it): sim=auto (conf/sim/auto.yaml).
defaults:
  - auto
