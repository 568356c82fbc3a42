"""IK-task throughput (cells/s) on the default device, batch size swept.

Cells are drawn uniformly from the default IK grid (+-30 cm at 10 cm, rx and rz periodic at pi/8,
ry +-pi/2 at pi/8), so the mix of invalid, reachable and unreachable cells is the grid's own (every
cell costs the same: the DLS budget is fixed). Each batch size builds a fresh simulator, compiles it on one batch
(reported as `compile s`), then times `--repeats` dispatches of fresh cells. Prints a markdown table
last, with the full default grid's projected time at each batch size.

    python benchmarks/ik.py [--object mug] [--batch 256,1024,4096] [--repeats 3]
"""

import argparse
import dataclasses
import os
import time

import jax
import numpy as np

from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.outcomes import SIMULATED
from taskpose_mjx.sim.tasks import ik

IK_GRID = ErrorGrid((0.3, 0.3, 0.3), 0.1, (np.pi, np.pi / 2, np.pi), np.pi / 8)


def measure(cfg: ik.IkConfig, repeats: int, rng: np.random.Generator) -> dict:
    sim = ik.make_simulator(cfg)
    n = sim.batch_size

    def cells():
        return IK_GRID.errors(rng.integers(0, IK_GRID.size, n))

    t0 = time.perf_counter()
    sim.dispatch(cells())()
    t1 = time.perf_counter()
    codes = []
    batches = [cells() for _ in range(repeats)]
    t2 = time.perf_counter()
    for errors in batches:
        codes.append(sim.dispatch(errors)())
    t3 = time.perf_counter()
    codes = np.concatenate(codes)
    return {
        "compile_s": t1 - t0,
        "run_s": t3 - t2,
        "cells": len(codes),
        "cells_per_s": len(codes) / (t3 - t2),
        "steps_per_cell": sim.steps_per_cell,
        "codes": {c.key: int(np.sum(codes == c)) for c in SIMULATED},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--object", default="mug")
    parser.add_argument("--batch", default="256,1024,4096")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    base = ik.default_config(args.object)
    rng = np.random.default_rng(0)
    rows = []
    for batch in (int(b) for b in args.batch.split(",") if b):
        cfg = dataclasses.replace(base, sim=dataclasses.replace(base.sim, batch_size=batch))
        r = measure(cfg, args.repeats, rng)
        rows.append((batch, r))
        print(batch, r, flush=True)
    dev = jax.devices()[0]
    print(
        f"\n{args.object}, {os.cpu_count()} CPU cores, jax {jax.__version__} on "
        f"{jax.default_backend()} ({dev.device_kind}); default IK grid {IK_GRID.size:,} cells"
    )
    print(
        "| batch | cells | FK passes/cell | compile s | run s | cells/s | full grid (projected) |"
    )
    print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for batch, r in rows:
        full = IK_GRID.size / r["cells_per_s"]
        print(
            f"| {batch} | {r['cells']} | {r['steps_per_cell']} | {r['compile_s']:.1f} | "
            f"{r['run_s']:.2f} | {r['cells_per_s']:,.0f} | {full / 60:.1f} min |"
        )


if __name__ == "__main__":
    main()
