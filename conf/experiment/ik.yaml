# @package _global_
# The IK approach experiment (the seed paper's second task, in simulation): `taskpose-evaluate
# task=ik`. Mirrors experiments.ik.default_config(); any key may be overridden, e.g.
#   taskpose-evaluate task=ik objects=[mug] trials=4 policy.ours_threshold=0.9
# Maps are swept (or resumed) at ${maps_dir}/<object>.zarr on `grid`: the IK grid's translations
# (±30 cm at 10 cm, tz ±10 cm), rx and ry within one π/8 step, rz periodic at π/8.
objects: [cracker_box, mustard_bottle, bleach_cleanser, bowl, mug]
trials: 10  # approaches per object
seed: 0
approach:  # the synthetic tracker while the robot drives from `start` to `end` metres
  frames: 8
  start: 3.0
  end: 1.0
  samples: 500
  sigma_t: 0.02      # m per m of distance
  sigma_tilt: 0.01   # rad per m
  sigma_rz: 0.03     # rad per m
  resolve_rate: 0.4
  drift_correlation: 0.7
  visible: [0.5, 1.0]
  weight_jitter: 0.3
policy:
  vc_threshold: 0.7
  gu_alpha: 0.05
  gu_samples: 500
  ours_threshold: 0.6
  ours_p_thres: 0.0
  count_unstable: true
grid:
  t_limits: [0.3, 0.3, 0.1]
  t_step: 0.1
  r_limits: [0.39269908169872414, 0.39269908169872414, 3.141592653589793]
  r_step: 0.39269908169872414
batch_size: 1024  # cells per IK dispatch
maps_dir: maps/ik_experiment
results_dir: results
progress: true
