# taskpose-sweep: simulate every cell of an error grid into an acceptance map.
#   taskpose-sweep                                   # grasp of the cracker box on the grasp grid
#   taskpose-sweep grid=quickstart sim=native        # a small grid on CPU cores
#   taskpose-sweep -m object=cracker_box,mug         # one store per object
# Re-running the same command resumes; `store=PATH` picks another store.
defaults:
  - task: grasp
  - object: cracker_box
  - gripper: 2f85
  - grid: ${task}  # the grid group holds one default grid per task
  - sim: ${task}  # the task's own simulation node: sim/grasp.yaml (MJX), sim/ik.yaml
  - override hydra/job_logging: stdout  # log to the terminal, never a file in the cwd
  - _self_

store: maps/${hydra:runtime.choices.task}/${hydra:runtime.choices.object}.zarr
progress: true

sim:
  # Robustness mode: simulate each cell under n physics draws (the nominal one first), writing
  # success_rate (float16) beside outcome (the majority code). Each field is scaled by a factor
  # drawn uniformly in [1 - spread, 1 + spread].
  randomize:
    n: 0
    seed: 0
    spread: 0.2
    fields: [object.friction, object.mass, gripper.grip_force]

hydra:
  output_subdir: null  # no .hydra/ folder: the store's attributes record the config
  job_logging:
    root:
      level: WARNING  # keep JAX's backend probing (INFO) off the terminal
  job:
    chdir: false  # relative store paths are relative to where the command runs
  run:
    dir: .
  sweep:
    # Multirun must write multirun.yaml somewhere; keep it out of the working directory.
    dir: ${oc.env:TMPDIR,/tmp}/taskpose_mjx/multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
