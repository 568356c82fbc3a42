"""MJX jax's measures of one object's agreement cells, in a process of its own.

`test_grasp_mjx_vs_native.py` starts one per object at once, so that the objects' compilations and
rollouts, each on one thread, run side by side on the cores. XLA reads its CPU device count
(`XLA_FLAGS=--xla_force_host_platform_device_count=N`) once, when JAX starts; with N > 1 the
batch is split over the devices along a `shard_map`, one thread each (one device runs one
program at a time, however many threads call it).

    python tests/jax_small_set.py NAME CELLS OUT.npz

It compiles the vmapped `grasp_mjx.measure` for CELLS errors of the object's default grasp config
with impl=jax, then reads the (CELLS, 6) errors from stdin as a `.npy` array (the test simulates
the stored set natively meanwhile) and writes their measures and outcome codes to OUT.npz.
"""

import dataclasses
import io
import sys
import time

import jax
import jax.numpy as jp
import numpy as np
from jax.sharding import NamedSharding, PartitionSpec

from taskpose_mjx.sim import boundary, objects, quiet
from taskpose_mjx.sim.scenes import grasp as scene
from taskpose_mjx.sim.tasks import grasp, grasp_mjx

mjx = quiet.import_mjx()


def main() -> None:
    name, cells, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    cfg = grasp.default_config(name)
    cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, impl="jax"))
    obj = objects.load_object(cfg.object)
    m = scene.build_model(obj, cfg.gripper, cfg.sim)
    devices = jax.device_count()
    if cells % devices:
        raise SystemExit(f"{cells} cells do not split over {devices} devices")
    params = grasp.rollout_params(cfg, m, obj.T_og, "jax", cells // devices)
    model = (mjx.put_model(m, impl="jax"), grasp_mjx.device_params(params))

    def measure(mx, errors, p):
        ms = jax.vmap(grasp_mjx.measure, in_axes=(None, 0, None))(mx, errors, p)
        return ms, jax.vmap(lambda x: grasp.classify(x, cfg.task, jp))(ms)

    mesh, spec = boundary.local_mesh(), PartitionSpec(boundary.BATCH_AXIS)
    batch = NamedSharding(mesh, spec)
    if devices > 1:
        measure = jax.shard_map(
            measure,
            mesh=mesh,
            in_specs=(PartitionSpec(), spec, PartitionSpec()),
            out_specs=spec,
            check_vma=False,
        )
        model = jax.device_put(model, NamedSharding(mesh, PartitionSpec()))
    placeholder = jax.device_put(np.zeros((cells, 6), np.float32), batch)
    start = time.process_time()
    lowered = jax.jit(measure).lower(model[0], placeholder, model[1])
    traced = time.process_time()
    compiled = lowered.compile()
    built = time.process_time()
    errors = np.load(io.BytesIO(sys.stdin.buffer.read())).astype(np.float32)
    ms, codes = compiled(model[0], jax.device_put(errors, batch), model[1])
    codes = np.asarray(codes)
    print(
        f"{name} on {devices} device(s), CPU s of this process: tracing {traced - start:.1f}, "
        f"compiling {built - traced:.1f}, rollout of {cells} cells {time.process_time() - built:.1f}"
    )
    np.savez(out, codes=codes, **{k: np.asarray(v) for k, v in ms._asdict().items()})


if __name__ == "__main__":
    main()
