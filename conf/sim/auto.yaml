# The grasp task's default (sim=auto): MJX impl=warp on an NVIDIA GPU with MuJoCo Warp installed,
# native MuJoCo on every CPU core otherwise; MJX jax only when asked (sim.impl=jax, or sim=mjx).
# batch_size 0: chosen for the machine (the GPU's free memory; 32 cells per native worker);
# workers 0: one per core. Neither changes any outcome.
backend: auto
impl: auto
batch_size: 0
workers: 0
timestep: 0.004
iterations: 8
ls_iterations: 8
solver: newton
cone: pyramidal
integrator: implicitfast
table_friction: 0.5
contact_timeconst: 0.02
impratio: 3.0   # friction impedance over normal: less creep of a held object
naconmax: 48   # contacts allocated per environment (impl=warp)
njmax: 256     # constraint rows allocated per environment (impl=warp)
