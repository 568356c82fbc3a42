# @package _global_
# The grasp decision experiment (BE, VC, GU, Ours) of the seed paper's Table I, in simulation:
# `taskpose-evaluate` (task=grasp). mode=perception (the default) runs the perception loop
# (rendered views, the particle filter; experiments.grasp_perception.default_config(), its own keys
# under `perception`); mode=synthetic the fast synthetic tracker (experiments.grasp, keys `seed`,
# `trial`, `policy`, `grid`, `refine`, `maps_dir`, `results_dir`). Any key may be overridden, e.g.
#   taskpose-evaluate objects=[mug] occlusions=[[0.5,2]] perception.seeds=[0]
#   taskpose-evaluate perception.world.ycb_dir=../shared/ycb   # render and execute real meshes
#   taskpose-evaluate mode=synthetic results_dir=results/synthetic
# The perception mode's default is a reduced run, well under an hour of CPU on two cores: one
# table seed and one tuning seed (200 trials), 4 physics draws, maps on perception.grid, the
# reduced grid (5, 5, 1, 3, 3, 18): tx, ty ±2 cm at 1 cm, tz fixed, rx and ry ±20° at 20°, rz
# periodic at 20°; into perception.maps_dir and perception.results_dir. RESULTS.md's full run (5
# table seeds, real meshes) is `benchmarks/perception.py`'s command there (BENCHMARKS.md).
# The synthetic mode's maps are swept (or resumed) at ${maps_dir}/<object>.zarr on `grid`, the CPU
# grid (5, 5, 3, 3, 3, 36): tx, ty ±2 cm and tz ±1 cm at 1 cm, rx and ry ±10° at 10°, rz periodic
# at 10°.
mode: perception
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
perception:  # the perception experiment's own keys (fields of its ExperimentConfig)
  seeds: [0]  # the full run: [0, 1, 2, 3, 4]
  tuning_seeds: [100]
  grid:  # the reduced grid (5, 5, 1, 3, 3, 18), 4,050 cells per object
    t_limits: [0.02, 0.02, 0.0]
    t_step: 0.01
    r_limits: [0.3490658503988659, 0.3490658503988659, 3.141592653589793]
    r_step: 0.3490658503988659
  maps_dir: maps/grasp_reduced
  results_dir: results/reduced
  thresholds: {ours: 0.6, vc: 0.7, gu: 0.05}
  gu:  # GU's reductions before the normality test; the first is the table's GU
    - {samples: 100, parametrisation: logmap, dequantize: true}
    - {samples: 500, parametrisation: logmap, dequantize: true}
    - {samples: 500, parametrisation: euler, dequantize: false}
    - {samples: 500, parametrisation: translation, dequantize: true}
  tune_max_failure_rate: 0.05
  world:  # executions: real meshes when ycb_dir is set, physics drawn within +-spread
    ycb_dir: null
    coacd_cache: null
    draws: 4
    spread: 0.2
    seed: 0
  perception:  # the loop: scene, sensor, tracker (defaults of loop.PerceptionConfig)
    tracker:
      translations: 32
      points: 64
      model_points: 128
  sdf_cache: null
maps_dir: maps/grasp_cpu
results_dir: results
progress: true
