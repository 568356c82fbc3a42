"""The brute-force reference of the refinement benchmark: every cell of the finest lattice.

The slice is the cracker box's tx, ty (±3 cm at 1 cm) and rz (periodic at 10°) grid, tz = rx = ry =
0, refined two levels at factor 2: its finest lattice is 28 x 28 x 1 x 1 x 1 x 144 = 112,896 cells at
2.5 mm / 2.5 mm / 2.5°. The simulator is native MuJoCo by default, or MJX (`--sim mjx --impl warp`
on a GPU). The cells run in a fixed random order (seed 0) in chunks of `--chunk` cells, each
written to `CACHE/chunks/<i>.npy` as it completes (rename into place), so a run resumes where it
stopped, and a run cut short by `--budget-s` (or Ctrl-C, or `timeout -s INT`) has simulated a
uniform random sample of the lattice. `CACHE/fine_codes.npy` holds the map (uint8 of the lattice's
shape, 0 where not computed) and `CACHE/fine.json` what produced it; both are rewritten at the end
of every run.

    nice -n 10 python benchmarks/refine_slice_brute.py --cache benchmarks/results/refine_slice_v2
    python benchmarks/refine_slice_brute.py --sim mjx --impl warp --batch-size 28224 \
        --cache /tmp/slice --budget-s 90
"""

import argparse
import dataclasses
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from taskpose_mjx.core.acceptance_map import versions
from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.core.multiscale import RefineSpec, level_lattices
from taskpose_mjx.sim import boundary
from taskpose_mjx.sim.scenes.grasp import SimConfig
from taskpose_mjx.sim.tasks import grasp

SLICE_GRID = ErrorGrid((0.03, 0.03, 0.0), 0.01, (0.0, 0.0, np.pi), np.pi / 18)
SLICE_SPEC = RefineSpec(levels=2, factor=2)
# A check of the scripts at small size: tx ±1 cm at 1 cm, rz at 60° (18 cells; 288 at the finest).
TINY_GRID = ErrorGrid((0.01, 0.0, 0.0), 0.01, (0.0, 0.0, np.pi), np.pi / 3)
ORDER_SEED = 0


def add_sim_arguments(parser: argparse.ArgumentParser) -> None:
    """The simulator options both slice scripts share."""
    parser.add_argument("--sim", choices=("native", "mjx"), default="native")
    parser.add_argument("--impl", choices=("auto", "jax", "warp"), default="auto")
    parser.add_argument(
        "--batch-size", type=int, default=0, help="errors per device call (mjx); native 256"
    )
    parser.add_argument("--workers", type=int, default=0, help="native pool size; 0: the cores")
    parser.add_argument("--object", default="cracker_box")
    parser.add_argument("--tiny", action="store_true", help="the small grid of a check")


def slice_grid(args: argparse.Namespace) -> ErrorGrid:
    """The slice's coarse grid (the tiny one of a check with `--tiny`)."""
    return TINY_GRID if args.tiny else SLICE_GRID


def slice_config(args: argparse.Namespace) -> grasp.GraspConfig:
    """The object's default grasp on the simulator the options name."""
    cfg = grasp.default_config(args.object)
    if args.sim == "native":
        sim = SimConfig(backend="native", batch_size=args.batch_size or 256, workers=args.workers)
    else:
        sim = dataclasses.replace(
            cfg.sim, backend="mjx", impl=args.impl, batch_size=args.batch_size
        )
    return dataclasses.replace(cfg, sim=sim)


def warm_up(sim) -> float:
    """Seconds of one batch of zero errors, so that compilation stays out of the rates."""
    t0 = time.perf_counter()
    sim.dispatch(np.zeros((sim.batch_size, 6)))()
    return time.perf_counter() - t0


def simulator_facts(sim) -> dict:
    """What a result must say about the simulator that produced it."""
    return {
        "backend": sim.config.sim.backend,
        "impl": sim.config.sim.impl if sim.config.sim.backend == "mjx" else "native",
        "device": str(getattr(sim, "device", "")),
        "batch_size": int(sim.batch_size),
        "steps_per_cell": int(sim.steps_per_cell),
        "sim_config": dataclasses.asdict(sim.config.sim),
        "object": sim.config.object.name,
        "host": platform.node(),
        "versions": versions(),
    }


def cell_order(size: int) -> np.ndarray:
    """The fixed random order the lattice's cells are simulated in."""
    return np.random.default_rng(ORDER_SEED).permutation(size)


def collect(cache: Path, size: int, chunk: int) -> np.ndarray:
    """The lattice's codes (flat, C order) from the chunks on disk; 0 where not computed."""
    order = cell_order(size)
    codes = np.zeros(size, np.uint8)
    for i, lo in enumerate(range(0, size, chunk)):
        path = cache / "chunks" / f"{i:05d}.npy"
        if path.exists():
            codes[order[lo : lo + chunk]] = np.load(path)
    return codes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cache", type=Path, required=True)
    parser.add_argument(
        "--chunk",
        type=int,
        default=0,
        help="cells per chunk; 0: the batch size (mjx), 2048 (native)",
    )
    parser.add_argument("--budget-s", type=float, help="start no chunk after this many seconds")
    parser.add_argument("--cells", type=int, help="simulate at most this many cells (a check)")
    add_sim_arguments(parser)
    args = parser.parse_args()
    start = time.perf_counter()
    grid = slice_grid(args)
    fine = level_lattices(grid, SLICE_SPEC)[-1]
    cfg = slice_config(args)
    sim = grasp.make_simulator(cfg)
    chunk = args.chunk or (sim.batch_size if args.sim == "mjx" else 2048)
    meta = args.cache / "order.json"
    args.cache.mkdir(parents=True, exist_ok=True)
    if meta.exists() and json.loads(meta.read_text())["chunk"] != chunk:
        raise SystemExit(f"{args.cache} holds chunks of another size: pass --chunk to match")
    meta.write_text(json.dumps({"seed": ORDER_SEED, "chunk": chunk}))
    (args.cache / "chunks").mkdir(exist_ok=True)
    order = cell_order(fine.size)
    index = np.stack(np.unravel_index(order, fine.shape), axis=-1)
    errors = fine.centres(index)
    limit = fine.size if args.cells is None else min(args.cells, fine.size)
    done, stopped, compile_s, sim_s = 0, None, 0.0, 0.0
    facts = simulator_facts(sim)
    try:
        compile_s = warm_up(sim) if args.sim == "mjx" else 0.0
        t0 = time.perf_counter()
        for i, lo in enumerate(range(0, limit, chunk)):
            path = args.cache / "chunks" / f"{i:05d}.npy"
            if path.exists():
                continue
            if args.budget_s is not None and time.perf_counter() - start > args.budget_s:
                stopped = "budget"
                break
            codes = boundary.run_batches(sim, errors[lo : min(lo + chunk, limit)])
            tmp = path.with_suffix(".partial.npy")
            np.save(tmp, codes)
            os.replace(tmp, path)
            done += len(codes)
            sim_s = time.perf_counter() - t0
            print(
                f"chunk {i}: {min(lo + chunk, limit)}/{fine.size} cells, "
                f"{done / sim_s:.1f} cells/s, {done * sim.steps_per_cell / sim_s:.3g} env-steps/s",
                flush=True,
            )
    except KeyboardInterrupt:
        stopped = "interrupted"
    finally:
        sim.close()
    codes = collect(args.cache, fine.size, chunk)
    np.save(args.cache / "fine_codes.npy", codes.reshape(fine.shape))
    computed = int((codes > 0).sum())
    info = {
        "grid": grid.to_attrs(),
        "spec": dataclasses.asdict(SLICE_SPEC),
        "lattice": fine.to_attrs(),
        "cells": fine.size,
        "computed": computed,
        "simulations": fine.size,  # what the whole brute force costs ("computed": done so far)
        "order": f"numpy default_rng({ORDER_SEED}).permutation, chunks of {chunk}",
        "stopped": stopped,
        "simulator": facts,
        "counts": np.bincount(codes, minlength=5).tolist(),
        "computed_this_run": done,
        "compile_s_this_run": compile_s,
        "simulate_s_this_run": sim_s,
        "cells_per_s_this_run": done / sim_s if sim_s else None,
        "env_steps_per_s_this_run": done * facts["steps_per_cell"] / sim_s if sim_s else None,
        "wall_s_this_run": time.perf_counter() - start,
    }
    (args.cache / "fine.json").write_text(json.dumps(info, indent=1))
    print(json.dumps({k: v for k, v in info.items() if k != "simulator"}))


if __name__ == "__main__":
    main()
