"""The default 6-D grasp grid refined two levels on the GPU: time and simulations against uniform.

For each object: the default grasp grid (7, 7, 7, 9, 9, 24) = 666,792 cells is level 0; two levels
at factor 2 bring it to 2.5 mm and 3.75° (a uniform grid at that step would have 4,096 times as many
cells, 2.7 G). The refinement runs with MJX (`impl=auto`: warp on an NVIDIA GPU) into a store under
`--store-dir` (default `maps/refine_gpu`, ignored by git; resumed when there, so a second call
on the same machine continues a run the budget stopped), within
`--budget-s` seconds of refined levels per object. Written to `--out` (JSON): per level its cells,
blocks, simulations, completeness, wall time and rate, and the uniform fine grid's estimated cost
at the level-0 sweep's measured rate.

    XLA_PYTHON_CLIENT_PREALLOCATE=false python benchmarks/refine_gpu.py --objects cracker_box \
        --batch-size 32768 --budget-s 300 --out $OUT/refine_gpu_h100.json

`--tiny --backend native --batch-size 64` runs a small grid natively (the CPU check of the script).
"""

import argparse
import dataclasses
import json
import math
import platform
import time
from pathlib import Path

import numpy as np

from taskpose_mjx.core import multiscale
from taskpose_mjx.core.acceptance_map import open_acceptance, versions
from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.sim import refine
from taskpose_mjx.sim.tasks import grasp

DEFAULT_GRID = ErrorGrid(
    (0.03, 0.03, 0.03), 0.01, (math.pi / 3, math.pi / 3, math.pi), math.pi / 12
)
TINY_GRID = ErrorGrid((0.01, 0.01, 0.0), 0.01, (0.0, math.pi / 12, math.pi), math.pi / 12)


def device() -> str:
    import jax

    d = jax.devices()[0]
    return f"{d.platform}: {getattr(d, 'device_kind', d)}"


def run_object(name: str, grid: ErrorGrid, args) -> dict:
    cfg = grasp.default_config(name)
    cfg = dataclasses.replace(
        cfg,
        sim=dataclasses.replace(
            cfg.sim, backend=args.backend, impl=args.impl, batch_size=args.batch_size
        ),
    )
    rcfg = refine.RefineConfig(enabled=True, levels=args.levels, factor=2)
    store = Path(args.store_dir) / f"{name}.zarr"
    t0 = time.perf_counter()
    sim = grasp.make_simulator(cfg)
    try:
        t1 = time.perf_counter()
        sim.dispatch(np.zeros((sim.batch_size, 6)))()  # compile outside the timed levels
        t2 = time.perf_counter()
        summary = refine.run_refine(store, grid, sim, rcfg, stop_after_s=args.budget_s)
        wall = time.perf_counter() - t2
        steps = sim.steps_per_cell
        impl = sim.config.sim.impl if args.backend == "mjx" else "native"
    finally:
        sim.close()
    level0 = open_acceptance(store).attrs.get("summary", {})
    rate0 = level0.get("cells_per_s") or float("nan")
    amap = multiscale.open_multiscale(store)
    levels = [dataclasses.asdict(s) for s in summary.levels]
    uniform = summary.uniform_simulations
    return {
        "object": name,
        "impl": impl,
        "batch_size": args.batch_size,
        "steps_per_cell": steps,
        "setup_s": t1 - t0,
        "compile_s": t2 - t1,
        "wall_s": wall,
        "levels": levels,
        "level0_sweep": level0,
        "simulations": summary.simulations,
        "uniform_fine_cells": uniform,
        "uniform_fine_estimated_s": uniform / rate0,
        "level1_uniform_cells": int(amap.lattices[1].size) if amap.depth else None,
        "complete": [s["complete"] for s in levels],
        "refine_summary_line": summary.line(),
        "codes_per_level": [
            np.bincount(amap.codes(m), minlength=5).tolist() for m in range(amap.depth + 1)
        ],
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--objects", nargs="+", default=["cracker_box"])
    p.add_argument("--levels", type=int, default=2)
    p.add_argument("--batch-size", type=int, default=32768)
    p.add_argument("--impl", default="auto")
    p.add_argument("--backend", default="mjx", help="mjx, or native for a CPU check")
    p.add_argument("--budget-s", type=float, default=420.0)
    p.add_argument("--store-dir", default="maps/refine_gpu")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--tiny", action="store_true")
    args = p.parse_args()
    grid = TINY_GRID if args.tiny else DEFAULT_GRID
    out = {
        "device": device(),
        "host": platform.node(),
        "versions": versions(),
        "grid": grid.to_attrs(),
        "physics": "procedural stand-ins, default grasp config (sim.impratio 3)",
        "objects": [],
    }
    for name in args.objects:
        out["objects"].append(run_object(name, grid, args))
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(out, indent=1))  # after each object: nothing lost
        print(out["objects"][-1]["refine_summary_line"], flush=True)


if __name__ == "__main__":
    main()
