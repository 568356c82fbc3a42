"""The brute-force reference of the refinement benchmark: every cell of the finest lattice, natively.

The slice is the cracker box's tx, ty (±3 cm at 1 cm) and rz (periodic at 10°) grid, tz = rx = ry =
0, refined two levels at factor 2: its finest lattice is 28 x 28 x 1 x 1 x 1 x 144 = 112,896 cells at
2.5 mm / 2.5 mm / 2.5°. Cells are simulated in chunks of `--chunk` cells, each written to
`CACHE/chunks/<i>.npy` as it completes (rename into place), so a run resumes where it stopped; the
complete map is `CACHE/fine_codes.npy` (uint8 of the lattice's shape) with `CACHE/fine.json`.

    nice -n 10 python benchmarks/refine_slice_brute.py --cache benchmarks/results/refine_slice
"""

import argparse
import dataclasses
import json
import os
import time
from pathlib import Path

import numpy as np

from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.core.multiscale import RefineSpec, level_lattices
from taskpose_mjx.sim import boundary
from taskpose_mjx.sim.scenes.grasp import SimConfig
from taskpose_mjx.sim.tasks import grasp

SLICE_GRID = ErrorGrid((0.03, 0.03, 0.0), 0.01, (0.0, 0.0, np.pi), np.pi / 18)
SLICE_SPEC = RefineSpec(levels=2, factor=2)


def native_config(object_name: str = "cracker_box", workers: int = 0) -> grasp.GraspConfig:
    """The object's default grasp on the native backend."""
    cfg = grasp.default_config(object_name)
    sim = SimConfig(backend="native", batch_size=256, workers=workers)
    return dataclasses.replace(cfg, sim=sim)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cache", type=Path, required=True)
    parser.add_argument("--chunk", type=int, default=2048)
    parser.add_argument("--workers", type=int, default=0)
    args = parser.parse_args()
    fine = level_lattices(SLICE_GRID, SLICE_SPEC)[-1]
    chunks = args.cache / "chunks"
    chunks.mkdir(parents=True, exist_ok=True)
    index = np.stack(np.unravel_index(np.arange(fine.size), fine.shape), axis=-1)
    errors = fine.centres(index)
    cfg = native_config(workers=args.workers)
    sim = grasp.make_simulator(cfg)
    start, done = time.perf_counter(), 0
    try:
        for i, lo in enumerate(range(0, fine.size, args.chunk)):
            path = chunks / f"{i:05d}.npy"
            if path.exists():
                continue
            codes = boundary.run_batches(sim, errors[lo : lo + args.chunk])
            tmp = path.with_suffix(".partial.npy")
            np.save(tmp, codes)
            os.replace(tmp, path)
            done += len(codes)
            rate = done / (time.perf_counter() - start)
            print(f"chunk {i}: {lo + len(codes)}/{fine.size} cells, {rate:.1f} cells/s", flush=True)
    finally:
        sim.close()
    n = -(-fine.size // args.chunk)
    codes = np.concatenate([np.load(chunks / f"{i:05d}.npy") for i in range(n)])
    np.save(args.cache / "fine_codes.npy", codes.reshape(fine.shape))
    info = {
        "grid": SLICE_GRID.to_attrs(),
        "spec": dataclasses.asdict(SLICE_SPEC),
        "lattice": fine.to_attrs(),
        "cells": fine.size,
        "simulations": fine.size,
        "physics": "native MuJoCo, default grasp config (sim.impratio 3)",
        "counts": np.bincount(codes, minlength=5).tolist(),
        "wall_s_this_run": time.perf_counter() - start,
    }
    (args.cache / "fine.json").write_text(json.dumps(info, indent=1))
    print(json.dumps(info))


if __name__ == "__main__":
    main()
