"""Adaptive against brute force on a slice the CPU can afford: simulations against map error.

The slice (`refine_slice_brute.py`): the cracker box's tx, ty ±3 cm at 1 cm and rz periodic at 10°
(tz = rx = ry = 0), refined at factor 2 down to 2.5 mm / 2.5 mm / 2.5°; the brute-force map holds
all 112,896 cells of that finest lattice. Each configuration (`--configs`, `name:levels:samples`)
refines the coarse grid natively into `CACHE/<name>.zarr` (resumed when there); then, for each
level prefix of the map (level 0 alone, levels 0-1, ...), every fine cell's centre is looked up in
the map (the finest level covering it) and compared with the brute-force code:

- `error`: fraction of fine cells whose code differs;
- `acceptance_error`: fraction whose acceptance (success or unstable) differs;
- `simulations`: rollouts behind the prefix (cells x samples per cell).

Writes the raw JSON to `--out` and the curve to `--figure`.

    nice -n 10 python benchmarks/refine_slice.py --cache benchmarks/results/refine_slice \
        --out benchmarks/results/refine_slice.json --figure docs/refine_slice.png
"""

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np
from refine_slice_brute import SLICE_GRID, SLICE_SPEC, native_config  # noqa: I001

from taskpose_mjx.core import multiscale
from taskpose_mjx.sim import refine
from taskpose_mjx.sim.tasks import grasp


def fine_index(lattice: multiscale.Lattice) -> np.ndarray:
    """Per-axis indices (cells, 6) of every cell of a lattice, in C order."""
    return np.stack(np.unravel_index(np.arange(lattice.size), lattice.shape), axis=-1)


def prefix_codes(
    amap: multiscale.MultiscaleMap, depth: int, fine: multiscale.Lattice
) -> np.ndarray:
    """The code each fine cell's centre takes in the map cut at `depth` levels."""
    index = fine_index(fine)
    level_lattice = amap.lattices[depth]
    scale = [f // k for f, k in zip(fine.shape, level_lattice.shape, strict=True)]
    at_level = index // np.asarray(scale)
    tables = amap.child_tables(complete_only=True)[:depth]
    level, key = multiscale.descend(
        amap.grid.shape, amap.factors[:depth], tables, at_level, depth, np
    )
    return amap.code_at(level, key)


def evaluate(amap: multiscale.MultiscaleMap, fine_codes: np.ndarray, samples: int) -> list[dict]:
    """Per level prefix: simulations, code error and acceptance error against brute force."""
    fine = multiscale.level_lattices(SLICE_GRID, SLICE_SPEC)[-1]
    truth = fine_codes.reshape(-1)
    accepted = np.isin(truth, (2, 3))
    out, simulations = [], 0
    for depth in range(amap.depth + 1):
        simulations += len(amap.codes(depth)) * samples
        got = prefix_codes(amap, depth, fine)
        out.append(
            {
                "levels": depth,
                "cells": int(len(amap.codes(depth))),
                "simulations": int(simulations),
                "error": float(np.mean(got != truth)),
                "acceptance_error": float(np.mean(np.isin(got, (2, 3)) != accepted)),
                "wrong_cells": int(np.sum(got != truth)),
            }
        )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cache", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--figure", type=Path)
    parser.add_argument(
        "--configs",
        default="k1:2:1,k2:2:2",
        help="comma-separated name:levels:samples_per_cell",
    )
    parser.add_argument("--workers", type=int, default=0)
    args = parser.parse_args()
    fine_path = args.cache / "fine_codes.npy"
    cfg = native_config(workers=args.workers)
    runs = []
    sim = grasp.make_simulator(cfg)
    try:
        for item in args.configs.split(","):
            name, levels, samples = item.split(":")
            rcfg = refine.RefineConfig(
                enabled=True,
                levels=int(levels),
                factor=SLICE_SPEC.factor,
                samples_per_cell=int(samples),
            )
            t0 = time.perf_counter()
            summary = refine.run_refine(args.cache / f"{name}.zarr", SLICE_GRID, sim, rcfg)
            runs.append(
                {
                    "name": name,
                    "refine": dataclasses.asdict(rcfg),
                    "summary": dataclasses.asdict(summary),
                    "wall_s_this_run": time.perf_counter() - t0,
                }
            )
            print(summary.line(), flush=True)
    finally:
        sim.close()
    if not fine_path.exists():
        print(f"{fine_path} missing: run refine_slice_brute.py first; no evaluation written")
        return
    fine_codes = np.load(fine_path)
    brute = json.loads((args.cache / "fine.json").read_text())
    for run in runs:
        amap = multiscale.open_multiscale(args.cache / f"{run['name']}.zarr")
        run["curve"] = evaluate(amap, fine_codes, run["refine"]["samples_per_cell"])
        if run["refine"]["samples_per_cell"] == 1 and amap.depth == 2:
            # Level-2 cells are the brute-force lattice's own: the same rollouts, the same codes.
            fine = multiscale.level_lattices(SLICE_GRID, SLICE_SPEC)[-1]
            flat = np.ravel_multi_index(tuple(amap.cell_index(2).T), fine.shape)
            same = amap.codes(2) == fine_codes.reshape(-1)[flat]
            run["level2_equal_to_brute_force"] = [int(same.sum()), int(same.size)]
    result = {
        "slice": {"grid": SLICE_GRID.to_attrs(), "spec": dataclasses.asdict(SLICE_SPEC)},
        "brute_force": brute,
        "runs": runs,
        "physics": "native MuJoCo, default grasp config (sim.impratio 3), the physics of this commit",
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    for run in runs:
        for point in run["curve"]:
            print(
                f"{run['name']} levels 0-{point['levels']}: {point['simulations']} simulations "
                f"({brute['simulations'] / point['simulations']:.1f}x fewer), "
                f"{100 * (1 - point['error']):.2f} % of fine cells' codes, "
                f"{100 * (1 - point['acceptance_error']):.2f} % acceptance"
            )
    if args.figure:
        from taskpose_mjx.plotting.refine import plot_refinement_curve

        amap = multiscale.open_multiscale(args.cache / f"{runs[0]['name']}.zarr")
        fine = multiscale.level_lattices(SLICE_GRID, SLICE_SPEC)[-1]
        index = fine_index(fine)
        tables = amap.child_tables(complete_only=True)
        level, _ = multiscale.descend(amap.grid.shape, amap.factors, tables, index, amap.depth, np)
        rz = fine.shape[5] // 2  # the first cell above rz = 0
        image = level.reshape(fine.shape)[:, :, 0, 0, 0, rz]
        half = 1000 * (fine.steps[0] * fine.shape[0]) / 2
        fig = plot_refinement_curve(result, image, (-half, half, -half, half))
        fig.savefig(args.figure, dpi=150)


if __name__ == "__main__":
    main()
