"""The default 6-D grasp grid refined two levels on the GPU: time and simulations against uniform.

For each object: the default grasp grid (7, 7, 7, 9, 9, 24) = 666,792 cells is level 0; two levels
at factor 2 bring it to 2.5 mm and 3.75° (a uniform grid at that step would have 4,096 times as many
cells, 2.7 G). The refinement runs with MJX (`--impl warp` on an NVIDIA GPU) into a store under
`--store-dir` (default `maps/refine_gpu`, ignored by git; resumed when there, so a later call that
brings the store back continues a run the budget stopped).

`--budget-s` bounds the whole object, level 0 included: refined chunks stop being started at the
budget, and a level-0 sweep still running at the budget is interrupted as Ctrl-C would (its
completed chunks are in the store). Whatever happened, the JSON (`--out`) is written: the
simulator, its compile time, per level its cells, blocks, completeness and simulations, the
level-0 sweep's rate (a uniform sweep's), the cost of the cells already chosen (level 1's blocks
once level 0 is complete) and the uniform fine grid's estimated cost, both at that rate. It is
rewritten after each object.

    XLA_PYTHON_CLIENT_PREALLOCATE=false python benchmarks/refine_gpu.py --objects cracker_box \
        --impl warp --batch-size 32768 --budget-s 240 --out $OUT/refine_gpu.json

`--tiny --backend native --batch-size 64` runs a small grid natively (the CPU check of the script).
"""

import _thread
import argparse
import dataclasses
import json
import math
import platform
import threading
import time
from pathlib import Path

import numpy as np

from taskpose_mjx.core import multiscale
from taskpose_mjx.core.acceptance_map import open_acceptance, versions
from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.sim import refine, sweep
from taskpose_mjx.sim.tasks import grasp

DEFAULT_GRID = ErrorGrid(
    (0.03, 0.03, 0.03), 0.01, (math.pi / 3, math.pi / 3, math.pi), math.pi / 12
)
TINY_GRID = ErrorGrid((0.01, 0.01, 0.0), 0.01, (0.0, math.pi / 12, math.pi), math.pi / 12)
# Past the budget, the level-0 sweep is interrupted after this grace (a refined level stops by
# itself at the budget; the grace lets its batches in flight land).
GRACE_S = 20.0


def device() -> str:
    import jax

    d = jax.devices()[0]
    return f"{d.platform}: {getattr(d, 'device_kind', d)}"


def store_levels(store: Path, draws: int) -> list[dict]:
    """Per stored level: cells, blocks, computed fraction, simulations and codes, from the store."""
    amap = multiscale.open_multiscale(store)
    out = []
    for m in range(amap.depth + 1):
        done = amap.done_cells(m)
        reachable = ~multiscale.unreachable(amap.lattices[m], amap.cell_index(m))
        out.append(
            {
                "level": m,
                "step_mm": 1000 * amap.lattices[m].steps[0],
                "step_deg": math.degrees(amap.lattices[m].steps[5]),
                "blocks": 1 if m == 0 else amap.blocks(m),
                "cells": int(len(done)),
                "complete": float(done.mean()) if len(done) else 1.0,
                "simulations": int((done & reachable).sum()) * draws,
                "to_simulate": int(reachable.sum()) * draws,
                "codes": np.bincount(amap.codes(m), minlength=5).tolist(),
                "refined_next": amap.blocks(m + 1) if m < amap.depth else None,
            }
        )
    return out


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
    result = {"object": name, "store": str(store), "budget_s": args.budget_s}
    before = sum(lv["simulations"] for lv in store_levels(store, 1)) if store.exists() else 0
    t0 = time.perf_counter()
    sim = grasp.make_simulator(cfg)
    stopped, timer = None, None
    try:
        t1 = time.perf_counter()
        sim.dispatch(np.zeros((sim.batch_size, 6)))()  # compile outside the timed levels
        t2 = time.perf_counter()
        result.update(
            impl=sim.config.sim.impl if args.backend == "mjx" else "native",
            sim_device=str(getattr(sim, "device", "")),
            batch_size=int(sim.batch_size),
            steps_per_cell=int(sim.steps_per_cell),
            sim_config=dataclasses.asdict(sim.config.sim),
            setup_s=t1 - t0,
            compile_s=t2 - t1,
        )
        left = args.budget_s - (t2 - t0)
        # The level-0 sweep has no budget of its own: past the budget, interrupt it as Ctrl-C.
        timer = threading.Timer(max(left, 0.0) + GRACE_S, _thread.interrupt_main)
        timer.daemon = True
        timer.start()
        try:
            summary = refine.run_refine(store, grid, sim, rcfg, stop_after_s=max(left, 0.0))
            result["refine_summary_line"] = summary.line()
        except (sweep.SweepInterrupted, KeyboardInterrupt) as e:
            stopped = f"interrupted at the budget: {type(e).__name__}"
        finally:
            timer.cancel()
        wall = time.perf_counter() - t2
    finally:
        if timer is not None:
            timer.cancel()
        sim.close()
    level0 = open_acceptance(store).attrs.get("summary", {})
    levels = store_levels(store, draws=1)
    sims = sum(lv["simulations"] for lv in levels)
    finest = multiscale.level_lattices(grid, rcfg.spec)[-1]
    uniform = int(refine._reachable_cells(finest))
    # This run's cells per second over all its levels (compilation excluded; the work in flight
    # when the budget stopped it is lost), and the level-0 sweep's alone: a uniform sweep's rate.
    rate = (sims - before) / wall if wall > 0 else float("nan")
    rate0 = level0.get("cells_per_s") or float("nan")
    refined_s = wall - (level0.get("wall_s") or 0.0)
    refined = sum(lv["simulations"] for lv in levels[1:])
    result.update(
        wall_s=wall,
        stopped=stopped or ("budget" if any(lv["complete"] < 1 for lv in levels) else None),
        levels=levels,
        level0_sweep=level0,
        simulations=sims,
        simulations_this_run=sims - before,
        cells_per_s=rate,
        env_steps_per_s=rate * result["steps_per_cell"],
        level0_cells_per_s=rate0,
        level0_env_steps_per_s=rate0 * result["steps_per_cell"],
        refined_wall_s=refined_s,
        refined_cells_per_s=refined / refined_s if refined and refined_s > 0 else None,
        uniform_fine_cells=uniform,
        uniform_fine_estimated_s=uniform / rate0,
        level1_uniform_cells=int(multiscale.level_lattices(grid, rcfg.spec)[1].size),
        known_cells_to_simulate=sum(lv["to_simulate"] for lv in levels),
        known_cells_estimated_s=sum(lv["to_simulate"] for lv in levels) / rate0,
    )
    return result


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--objects", nargs="+", default=["cracker_box"])
    p.add_argument("--levels", type=int, default=2)
    p.add_argument("--batch-size", type=int, default=32768)
    p.add_argument("--impl", default="auto")
    p.add_argument("--backend", default="mjx", help="mjx, or native for a CPU check")
    p.add_argument("--budget-s", type=float, default=420.0, help="per object, level 0 included")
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
        "objects": [],
    }
    for name in args.objects:
        out["objects"].append(run_object(name, grid, args))
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(out, indent=1))  # after each object: nothing lost
        o = out["objects"][-1]
        print(
            f"{name}: {o['simulations']} simulations in {o['wall_s']:.1f} s "
            f"({o['env_steps_per_s']:.3g} env-steps/s), stopped: {o['stopped']}; "
            + ", ".join(f"level {lv['level']} {100 * lv['complete']:.0f} %" for lv in o["levels"]),
            flush=True,
        )


if __name__ == "__main__":
    main()
