# @package _global_
# The IK approach experiment (the seed paper's second task, in simulation): `taskpose-evaluate
# task=ik`. Mirrors experiments.ik.default_config(); any key may be overridden, e.g.
#   taskpose-evaluate task=ik objects=[mug] trials=4 seeds=[0] policy.ours_threshold=0.9
# Per object the base is the centre of the grasp's inverse-reachability region (`reachability`),
# facing the object; the map is swept (or resumed) at ${maps_dir}/<object>.zarr on `grid`, in the
# canonical frame: translation ±30 cm at 10 cm, rz periodic at π/8, rx and ry within one π/8 step.
objects: [cracker_box, mustard_bottle, bleach_cleanser, bowl, mug]
trials: 10  # approaches per object and seed
seeds: [0, 1, 2]
approach:  # the drive from `start` to `end` metres along a heading drawn in `headings` (rad)
  frames: 30
  start: 3.0
  end: 1.0
  headings: [-0.7853981633974483, 0.7853981633974483]
  camera_height: 0.5
tracker: synthetic
synthetic:  # the synthetic tracker; spreads per metre of distance
  samples: 500
  sigma_depth: 0.03
  sigma_lateral: 0.015
  sigma_vertical: 0.005
  sigma_tilt: 0.01
  sigma_rz: 0.03
  resolve_rate: 0.15
  drift_correlation: 0.9
  spurious_rate: 0.3
  spurious_offset: 0.25
  confidence: [0.5, 1.0]
  weight_jitter: 0.3
policy:
  vc_threshold: 0.7
  gu_alpha: 0.05
  gu_samples: 500
  ours_threshold: 0.6
  ours_p_thres: 0.0
  count_unstable: true
reachability:  # base positions of the inverse-reachability map, object frame (m)
  x: [-1.3, 0.1]
  y: [-1.0, 1.0]
  step: 0.05
grid:
  t_limits: [0.3, 0.3, 0.3]
  t_step: 0.1
  r_limits: [0.39269908169872414, 0.39269908169872414, 3.141592653589793]
  r_step: 0.39269908169872414
batch_size: 1024  # cells per IK dispatch
maps_dir: maps/ik_canonical
results_dir: results
progress: true
