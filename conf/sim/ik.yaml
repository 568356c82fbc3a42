# IK (task=ik, which selects this node): kinematics in JAX, jax.jit(jax.vmap(rollout)) over fixed
# batches on the default device; no MJX and no physics options.
backend: jax
batch_size: 1024
