# @package _global_
# The grasp decision experiment (BE, VC, GU, Ours) of the seed paper's Table I, in simulation:
# `taskpose-evaluate` (task=grasp). Mirrors experiments.grasp.default_config(); any key may be
# overridden, e.g.
#   taskpose-evaluate objects=[mug] occlusions=[[0.5,2]] grid.t_limits=[0.01,0.01,0.0]
# Maps are swept (or resumed) at ${maps_dir}/<object>.zarr on `grid`; the default is the CPU grid
# (5, 5, 3, 3, 3, 36): tx, ty ±2 cm and tz ±1 cm at 1 cm, rx and ry ±10° at 10°, rz periodic at 10°.
objects: [cracker_box, mustard_bottle, bleach_cleanser, bowl, mug]
occlusions: [[0.0, 4], [0.3, 8], [0.5, 8]]  # [level, trials] per object
seed: 0
trial:
  views: 8
  samples: 1000
  sigma_t: 0.004
  sigma_tilt: 0.026
  sigma_rz: 0.07
  occlusion_gain: 2.5
  distinct_rate: 0.5
  drift_correlation: 0.7
  spurious_rate: 0.6
  spurious_offset: 0.03
  weight_jitter: 0.3
policy:
  vc_threshold: 0.7
  gu_alpha: 0.05
  gu_samples: 500
  ours_threshold: 0.6
  ours_p_thres: 0.0
  count_unstable: true
grid:
  t_limits: [0.02, 0.02, 0.01]
  t_step: 0.01
  r_limits: [0.17453292519943295, 0.17453292519943295, 3.141592653589793]
  r_step: 0.17453292519943295
sim:  # physics options not named here keep the grasp task's defaults (scene.SimConfig)
  backend: native
  batch_size: 512
  workers: 0  # one per CPU core
refine:  # refine.enabled=true: adaptive maps with `grid` as level 0 (taskpose_mjx.sim.refine)
  enabled: false
  levels: 2
  factor: 2
  t_target: 0.0
  r_target: 0.0
  samples_per_cell: 1
  seed: 0
  axes: [tx, ty, tz, rx, ry, rz]
maps_dir: maps/grasp_cpu
results_dir: results
progress: true
