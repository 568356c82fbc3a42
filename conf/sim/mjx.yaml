# MJX: jax.jit(jax.vmap(rollout)) over fixed batches. impl: auto (warp on an NVIDIA GPU when
# mujoco_warp imports, else jax), jax, or warp.
backend: mjx
impl: auto
batch_size: 1024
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
