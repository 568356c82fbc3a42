"""Grasp rollout speed: env-steps/s of MJX (by batch size) and native MuJoCo, per object.

Compile time is reported apart from run time (first call minus a second, timed call). Native runs
over the process pool on all cores and, for reference, in one process. Cells are random cells of
the default grasp grid. Prints a markdown table (also written to --out when given).

    python benchmarks/rollout.py                              # all objects, impl=jax, batches 1..1024
    python benchmarks/rollout.py --objects cracker_box --batches 1 16 256 --impl warp
"""

import argparse
import dataclasses
import importlib.resources
import os
import time
from pathlib import Path

import jax
import mujoco
import numpy as np
import yaml

from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.sim import objects
from taskpose_mjx.sim.scenes.grasp import build_model
from taskpose_mjx.sim.tasks import grasp, grasp_native


def grid_errors(n: int, seed: int = 0) -> np.ndarray:
    conf = importlib.resources.files("taskpose_mjx.conf") / "grid" / "grasp.yaml"
    grid = ErrorGrid(**yaml.safe_load(conf.read_text()))
    return grid.errors(np.random.default_rng(seed).integers(0, grid.size, n))


def _time_two_calls(sim, backend: str, n: int) -> dict:
    """Times two dispatches of n cells: the first compiles or starts the pool, the second runs."""
    try:
        errors = grid_errors(2 * n)
        t = time.perf_counter()
        sim.dispatch(errors[:n])()
        first = time.perf_counter() - t
        t = time.perf_counter()
        sim.dispatch(errors[n:])()
        run = time.perf_counter() - t
    finally:
        sim.close()
    return dict(
        backend=backend,
        batch=n,
        compile_s=first - run,
        run_s=run,
        steps_per_s=n * sim.steps_per_cell / run,
    )


def bench_mjx(cfg, obj, batch: int, impl: str) -> dict:
    sim = grasp.make_simulator(
        dataclasses.replace(
            cfg, sim=dataclasses.replace(cfg.sim, backend="mjx", impl=impl, batch_size=batch)
        ),
        obj,
    )
    return _time_two_calls(sim, f"mjx {sim.config.sim.impl}", batch)


def bench_native_pool(cfg, obj, cells: int) -> dict:
    sim = grasp.make_simulator(
        dataclasses.replace(
            cfg, sim=dataclasses.replace(cfg.sim, backend="native", batch_size=cells, workers=0)
        ),
        obj,
    )
    return _time_two_calls(sim, f"native x{sim.workers}", cells)


def bench_native_single(cfg, obj, cells: int) -> dict:
    m = build_model(obj, cfg.gripper, cfg.sim)
    p = grasp_native.native_params(cfg, m, obj.T_og)
    poses = grasp_native.tool_poses(grid_errors(cells), p)
    d = mujoco.MjData(m)
    t = time.perf_counter()
    grasp_native.run_cells(m, d, poses, p)
    run = time.perf_counter() - t
    return dict(
        backend="native x1",
        batch=cells,
        compile_s=0.0,
        run_s=run,
        steps_per_s=cells * p.back.shape[0] / run,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", nargs="+", default=list(objects.PROCEDURAL_OBJECTS))
    ap.add_argument("--batches", nargs="+", type=int, default=[1, 4, 16, 64, 256, 1024])
    ap.add_argument("--impl", default="jax", choices=["jax", "warp", "auto"])
    ap.add_argument("--native-cells", type=int, default=256)
    ap.add_argument("--out", type=Path, help="also write the markdown table here")
    args = ap.parse_args()

    header = [
        f"Grasp rollout speed on {jax.devices()[0].device_kind} ({jax.default_backend()}), "
        f"{os.cpu_count()} host cores, mujoco {mujoco.__version__}.",
        "",
        "| object | hulls | backend | batch | compile / start (s) | run (s) | env-steps/s |",
        "| --- | ---: | --- | ---: | ---: | ---: | ---: |",
    ]
    rows = []
    for name in args.objects:
        cfg = grasp.default_config(name)
        obj = objects.load_object(cfg.object)
        results = [
            bench_native_single(cfg, obj, 32),
            bench_native_pool(cfg, obj, args.native_cells),
        ]
        results += [bench_mjx(cfg, obj, b, args.impl) for b in args.batches]
        for r in results:
            row = (
                f"| {name} | {len(obj.hulls)} | {r['backend']} | {r['batch']} | "
                f"{r['compile_s']:.1f} | {r['run_s']:.2f} | {r['steps_per_s']:,.0f} |"
            )
            print(row, flush=True)
            rows.append(row)
    table = "\n".join(header + rows)
    print("\n" + table)
    if args.out:
        args.out.write_text(table + "\n")


if __name__ == "__main__":
    main()
