# taskpose-sweep: simulate every cell of an error grid into an acceptance map.
#   taskpose-sweep                                   # grasp of the cracker box on the grasp grid
#   taskpose-sweep grid=quickstart sim=native        # a small grid on CPU cores
#   taskpose-sweep -m object=cracker_box,mug         # one store per object
#   taskpose-sweep launcher=ray                       # one store, many workers (conf/launcher/)
# Re-running the same command resumes; `store=PATH` picks another store.
defaults:
  - task: grasp
  - object: cracker_box
  - gripper: 2f85
  - grid: ${task}  # the grid group holds one default grid per task
  - sim: ${task}  # the task's own simulation node: sim/grasp.yaml (MJX), sim/ik.yaml
  - launcher: local  # local (this process, every local device), ray, slurm (Hydra submitit)
  - override hydra/job_logging: stdout  # log to the terminal, never a file in the cwd
  - _self_

# One store per task, object and grid: their config names, each with a short hash of its values
# when they are overridden (cli.config_label), e.g. maps/grasp/cracker_box-quickstart.zarr.
store: maps/${hydra:runtime.choices.task}/${taskpose_label:object,${hydra:runtime.choices.object},${object}}-${taskpose_label:grid,${hydra:runtime.choices.grid},${grid}}.zarr
progress: true
# Seconds to wait for one batch's results (after its compilation) before the sweep stops with
# an error naming the stalled batch; the chunks finished until then stay saved. null: no limit.
collect_timeout_s: 600

sim:
  # Robustness mode: simulate each cell under n physics draws (the nominal one first), writing
  # success_rate (float16) beside outcome (the majority code). Each field is scaled by a factor
  # drawn uniformly in [1 - spread, 1 + spread].
  randomize:
    n: 0
    seed: 0
    spread: 0.2
    fields: [gripper.pad_friction, object.mass, gripper.grip_force]  # the pads' rubber is what holds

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
