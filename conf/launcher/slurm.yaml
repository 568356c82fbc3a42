# @package _global_
# SLURM through Hydra's submitit launcher (pip install "taskpose_mjx[slurm]"): a multirun submits
# one SLURM job per combination, each running the ordinary sweep on its node's GPU into its own
# store. No code of ours is involved beyond this config; sbatch options go under hydra.launcher
# (see the hydra-submitit-launcher docs for every key). The stores must be on a filesystem the
# nodes share; the submitting directory is the jobs' working directory.
#   taskpose-sweep -m launcher=slurm object=cracker_box,mustard_bottle,bleach_cleanser,bowl,mug
#   taskpose-sweep -m launcher=slurm hydra.launcher.partition=gpu gripper=2f85 grid=grasp,ik
defaults:
  - override /hydra/launcher: submitit_slurm

launcher:
  name: local  # inside each job: the local sweep over the job's devices

hydra:
  launcher:
    submitit_folder: ${hydra.sweep.dir}/.submitit/%j  # job scripts and logs
    timeout_min: 60
    nodes: 1
    tasks_per_node: 1
    gpus_per_node: 1
    cpus_per_task: 8
    mem_gb: 32
    partition: null
    array_parallelism: 16  # jobs of the array running at once
    setup: []              # shell lines run before each job (module load, source a venv)
