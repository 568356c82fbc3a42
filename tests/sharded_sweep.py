"""One sweep through the vmapped simulator split over this process's JAX devices.

`test_sharding.py` runs it in a subprocess, since XLA reads its device count
(`XLA_FLAGS=--xla_force_host_platform_device_count=N`) once, when JAX starts:

    python tests/sharded_sweep.py STORE {reach,grasp} {mesh,per_device}

It prints one JSON line: the devices and the batch size the simulator used.
"""

import json
import sys
from pathlib import Path

import jax
import jax.numpy as jp
import numpy as np

from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.sim import boundary
from taskpose_mjx.sim.sweep import run_sweep

GRIDS = {
    # 5 x 5 x 3 x 1 x 1 x 30 = 2,250 cells, 5 shards: the toy reach task of test_tasks.py.
    "reach": ErrorGrid((0.02, 0.02, 0.01), 0.01, (0.0, 0.0, np.pi), np.pi / 15),
    # 3 x 3 x 1 x 1 x 1 x 3 = 27 cells, 3 shards around the cracker box's top-down grasp, where
    # successes and failures mix; the procedural box has one hull, so MJX jax compiles fastest.
    "grasp": ErrorGrid((0.01, 0.01, 0.0), 0.01, (0.0, 0.0, 0.2618), 0.2618),
}


def simulator(task: str, placement: str) -> boundary.VmapSimulator:
    """The task's vmapped simulator over every local device."""
    if task == "reach":
        sys.path.insert(0, str(Path(__file__).parent))
        import test_tasks

        cfg = test_tasks.ToyConfig(sim=test_tasks.ToySimConfig(batch_size=24))
        model = {"radius": jp.asarray(cfg.task.radius), "turn": jp.asarray(cfg.task.turn)}
        return boundary.VmapSimulator(
            test_tasks.reach,
            model,
            batch_size=cfg.sim.batch_size,
            steps_per_cell=1,
            config=cfg,
            metadata={"task": {"name": "reach"}},
            placement=placement,
        )
    import dataclasses

    from taskpose_mjx.sim import tasks
    from taskpose_mjx.sim.tasks import grasp

    if placement != "mesh":
        raise SystemExit("the grasp task's simulator splits its batches along the mesh")
    cfg = grasp.default_config("cracker_box")
    cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, impl="jax", batch_size=8))
    return tasks.get("grasp").make_simulator(cfg)


def main() -> None:
    store, task, placement = sys.argv[1:4]
    sim = simulator(task, placement)
    run_sweep(store, GRIDS[task], sim, progress=False)
    print(json.dumps({"devices": jax.device_count(), "batch_size": sim.batch_size}))


if __name__ == "__main__":
    main()
