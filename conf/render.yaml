# taskpose-render: PNG frames of one rollout, e.g.
#   taskpose-render object=mug 'error=[0.01,0,0,0,0,0.2]'
defaults:
  - config
  - _self_

error: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # (tx, ty, tz, rx, ry, rz), metres and radians
out_dir: renders/${hydra:runtime.choices.task}/${hydra:runtime.choices.object}
width: 640
height: 480
