# The grasp task's default (sim=auto): MJX impl=warp on an NVIDIA GPU with MuJoCo Warp installed,
# native MuJoCo on every CPU core otherwise; MJX jax only when asked (sim.impl=jax, or sim=mjx).
# batch_size 0: chosen for the machine (the GPU's free memory; 32 cells per native worker);
# workers 0: one per core. Neither changes any outcome. The physics options are those of
# native.yaml and mjx.yaml (docs/physics.md), the same in every backend.
backend: auto
impl: auto
batch_size: 0  # 0: 32 cells per worker
workers: 0
timestep: null  # the object's own (object.timestep; the mug 1 ms), else 4 ms; a number wins
iterations: 20     # Newton (docs/physics.md: the solver study)
ls_iterations: 40  # 20 let a pad push through the mug's wall (docs/physics.md)
tolerance: 1.0e-8  # the solver's early exit (MuJoCo's default); 0 runs every iteration
solver: newton
cone: elliptic
integrator: implicitfast
table_friction: 0.5
contact_timeconst: 0.01   # contact softness (s); at least 2 timesteps
contact_dmin: 0.9
contact_dmax: 0.95
impratio: 10.0  # friction impedance over normal: less creep of a held object (docs/physics.md)
naconmax: 48   # contacts allocated per environment (impl=warp)
njmax: 256     # constraint rows allocated per environment (impl=warp)
