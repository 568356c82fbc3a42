"""Searches random wide-error cells (native MuJoCo) for the named cases that the tests hold.

Per object: `--cells` random errors within `--t` metres and `--r` radians on tx ... ry and any
rz; prints and writes (JSON to --out) the cells that ended off the table with the gripper (the
centre of mass risen more than 3 cm, its lowest point 1 cm up, no stop) touched by exactly one
pad (a one-pad lift) or by none (caught on a finger), and whether each is robust: the same case
when simulated alone and 0.1 mm off along tx (a chaotic cell is no named case).

    python benchmarks/named_case_search.py --objects mug bowl --cells 1500
"""

import argparse
import json
from pathlib import Path

import mujoco
import numpy as np

from taskpose_mjx.sim import objects
from taskpose_mjx.sim.scenes import grasp as scene
from taskpose_mjx.sim.tasks import grasp, grasp_native

ROOT = Path(__file__).resolve().parents[1]


def _same_case(m, d, params, error, touching) -> bool:
    ms = grasp_native.measure(
        m, d, *(a[0] for a in grasp_native.tool_poses(error[None], params)), params
    )
    held_up = ms.rise > 0.03 and ms.clearance > 0.01 and not ms.stopped and ms.finite
    return bool(held_up and (ms.touch > params.task.touch_min).sum() == touching)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--objects", nargs="+", default=["mug"])
    p.add_argument("--cells", type=int, default=1000)
    p.add_argument("--t", type=float, default=0.04)
    p.add_argument("--r", type=float, default=0.8)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "physics")
    args = p.parse_args()
    rng = np.random.default_rng(args.seed)
    found = {}
    for name in args.objects:
        cfg = grasp.default_config(name)
        obj = objects.load_object(cfg.object)
        m = scene.build_model(obj, cfg.gripper, cfg.sim)
        params = grasp_native.native_params(cfg, m, obj.T_og)
        d = mujoco.MjData(m)
        lo = np.array([-args.t] * 3 + [-args.r] * 2 + [-np.pi])
        errors = rng.uniform(lo, -lo, size=(args.cells, 6))
        poses = grasp_native.tool_poses(errors, params)
        rows = []
        for i in range(len(errors)):
            ms = grasp_native.measure(m, d, *(a[i] for a in poses), params)
            touching = int((ms.touch > cfg.task.touch_min).sum())
            held_up = ms.rise > 0.03 and ms.clearance > 0.01 and not ms.stopped and ms.finite
            if held_up and touching < 2:
                row = {
                    "error": errors[i].tolist(),
                    "pads": touching,
                    "rise": float(ms.rise),
                    "clearance": float(ms.clearance),
                    "code": int(grasp.classify(ms, cfg.task, np)),
                    # The same case alone and 0.1 mm off along tx: a knife edge is no named case.
                    "robust": all(
                        _same_case(m, d, params, errors[i] + [dx, 0, 0, 0, 0, 0], touching)
                        for dx in (0.0, 1e-4, -1e-4)
                    ),
                }
                rows.append(row)
                print(name, row, flush=True)
        found[name] = {"cells": args.cells, "found": rows}
        print(f"{name}: {len(rows)} of {args.cells} cells", flush=True)
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "named_case_search.json").write_text(json.dumps(found))


if __name__ == "__main__":
    main()
