"""Sweep throughput (cells/s, env-steps/s) on a slice of the default grasp grid, batch size swept.

The slice keeps the default grid's values: tx = ty = tz = 0, rx and ry within `±k` steps of 15°, rz
all 24 values, so `k = 0` is 24 cells, `k = 1` 216 and `k = 2` 600; the default batch sizes divide
the cell counts, so no padded cell is simulated for nothing. Each (backend, batch size) builds a fresh
simulator, warms it with one batch (MJX compilation, pool start-up: reported separately as
`warm-up s`), then runs `run_sweep` into a fresh store, which includes the store writes and the
one-batch-in-flight pipeline. Prints a markdown table last.

    python benchmarks/sweep.py [--object cracker_box] [--native-k 2] [--jax-k 1]
        [--native-batch 24,120,600] [--jax-batch 8,24,72]
"""

import argparse
import dataclasses
import math
import os
import tempfile
import time
from pathlib import Path

import jax
import numpy as np

from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.sim.sweep import run_sweep
from taskpose_mjx.sim.tasks import grasp

STEP = math.pi / 12


def slice_grid(k: int) -> ErrorGrid:
    """The default grasp grid's cells with zero translation and |rx|, |ry| <= k steps."""
    return ErrorGrid((0.0, 0.0, 0.0), 0.01, (k * STEP, k * STEP, math.pi), STEP)


def measure(cfg: grasp.GraspConfig, grid: ErrorGrid, out: Path) -> dict:
    t0 = time.perf_counter()
    sim = grasp.make_simulator(cfg)
    try:
        t1 = time.perf_counter()
        sim.dispatch(np.zeros((sim.batch_size, 6)))()
        t2 = time.perf_counter()
        summary = run_sweep(out, grid, sim, progress=False)
    finally:
        sim.close()
    return {
        "setup_s": t1 - t0,
        "warmup_s": t2 - t1,
        "cells": summary.computed,
        "wall_s": summary.wall_s,
        "cells_per_s": summary.cells_per_s,
        "env_steps_per_s": summary.env_steps_per_s,
        "steps_per_cell": sim.steps_per_cell,
        "success": summary.success,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--object", default="cracker_box")
    parser.add_argument("--native-k", type=int, default=2)
    parser.add_argument("--jax-k", type=int, default=1)
    parser.add_argument("--native-batch", default="24,120,600")
    parser.add_argument("--jax-batch", default="8,24,72")
    args = parser.parse_args()
    base = grasp.default_config(args.object)
    runs = [("native", "jax", args.native_k, b) for b in args.native_batch.split(",") if b]
    runs += [("mjx", "jax", args.jax_k, b) for b in args.jax_batch.split(",") if b]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, (backend, impl, k, batch) in enumerate(runs):
            sim = dataclasses.replace(base.sim, backend=backend, impl=impl, batch_size=int(batch))
            cfg = dataclasses.replace(base, sim=sim)
            grid = slice_grid(k)
            r = measure(cfg, grid, Path(tmp) / f"{i}.zarr")
            label = "native" if backend == "native" else f"mjx {impl}"
            rows.append((label, int(batch), grid.size, r))
            print(label, batch, r, flush=True)
    print(
        f"\n{args.object}, {os.cpu_count()} CPU cores, jax {jax.__version__} on {jax.default_backend()}"
    )
    print("| backend | batch | cells | steps/cell | warm-up s | sweep s | cells/s | env-steps/s |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for label, batch, cells, r in rows:
        print(
            f"| {label} | {batch} | {cells} | {r['steps_per_cell']} | {r['warmup_s']:.1f} | "
            f"{r['wall_s']:.1f} | {r['cells_per_s']:.1f} | {r['env_steps_per_s']:,.0f} |"
        )


if __name__ == "__main__":
    main()
