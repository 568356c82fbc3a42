# IK (task=ik): kinematics in JAX, jax.jit(jax.vmap(rollout)) over fixed batches. The grasp's
# sim=mjx node is accepted too (its physics keys are validated, then unused).
backend: mjx
impl: jax
batch_size: 1024
