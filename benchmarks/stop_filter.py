"""The protective stop: MJX jax against native MuJoCo on the same cells, per stop filter.

One MJX compilation serves every filter time constant (the filter's gain is a traced parameter);
`--tolerance` sets the solver's early exit in both simulators. Per cell and filter: both codes,
both peak (filtered) wrist forces before closing and whether each stopped. Writes JSON to --out.

    python benchmarks/stop_filter.py --object mustard_bottle --filters 0 0.02
    python benchmarks/stop_filter.py --object mustard_bottle --filters 0 --tolerance 0
"""

import argparse
import dataclasses
import json
import time
from pathlib import Path

import jax
import jax.numpy as jp
import mujoco
import numpy as np
from mujoco import mjx

from taskpose_mjx.sim import objects
from taskpose_mjx.sim.agreement import agreement
from taskpose_mjx.sim.scenes import grasp as scene
from taskpose_mjx.sim.tasks import grasp, grasp_mjx, grasp_native

ROOT = Path(__file__).resolve().parents[1]


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--object", default="mustard_bottle")
    p.add_argument("--cells", type=int, nargs="+", default=None, help="indices into the stored set")
    p.add_argument("--filters", type=float, nargs="+", default=[0.0, 0.02])
    p.add_argument(
        "--tolerance", type=float, default=None, help="sim.tolerance (default: the config's)"
    )
    p.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "physics")
    args = p.parse_args()
    stored = json.loads((ROOT / "tests" / "data" / "agreement" / f"{args.object}.json").read_text())
    errors = np.asarray(stored["errors"], float)
    cells = args.cells if args.cells is not None else list(range(len(errors)))
    errors = errors[cells]
    cfg = grasp.default_config(args.object)
    if args.tolerance is not None:
        cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, tolerance=args.tolerance))
    obj = objects.load_object(cfg.object)
    m = scene.build_model(obj, cfg.gripper, cfg.sim)
    base = grasp.rollout_params(cfg, m, obj.T_og, "jax", len(errors))
    run = jax.jit(jax.vmap(grasp_mjx.measure, in_axes=(None, 0, None)))
    mx = mjx.put_model(m, impl="jax")
    d = mujoco.MjData(m)
    rows = []
    for tau in args.filters:
        gain = np.asarray(cfg.sim.timestep / (tau + cfg.sim.timestep))
        params = dataclasses.replace(base, stop_gain=gain)
        poses = grasp_native.tool_poses(errors, params)
        native = [
            grasp_native.measure(m, d, *(a[i] for a in poses), params) for i in range(len(errors))
        ]
        t0 = time.perf_counter()
        ms = run(mx, jp.asarray(errors, jp.float32), grasp_mjx.device_params(params))
        jax_codes = np.asarray(jax.vmap(lambda x: grasp.classify(x, cfg.task, jp))(ms))
        wall = time.perf_counter() - t0
        native_codes = np.array([grasp.classify(x, cfg.task, np) for x in native])
        a = agreement(native_codes, jax_codes)
        row = {
            "filter_s": tau,
            "tolerance": cfg.sim.tolerance,
            "cells": cells,
            "native": native_codes.tolist(),
            "jax": jax_codes.tolist(),
            "native_peak": [float(x.peak_force) for x in native],
            "jax_peak": np.asarray(ms.peak_force).tolist(),
            "native_stopped": [bool(x.stopped) for x in native],
            "jax_stopped": np.asarray(ms.stopped).tolist(),
            "agree": float(np.mean(native_codes == jax_codes)),
            "kappa": a["kappa"],
            "recall": a["recall"],
            "jax_wall_s": wall,
        }
        rows.append(row)
        print(
            f"filter {tau:g} s: agree {row['agree']:.3f} kappa {a['kappa']:.3f} recall {a['recall']} "
            f"native {np.bincount(native_codes, minlength=5)[1:].tolist()} "
            f"jax {np.bincount(jax_codes, minlength=5)[1:].tolist()} ({wall:.0f} s)",
            flush=True,
        )
        args.out.mkdir(parents=True, exist_ok=True)
        name = f"stop_filter_{args.object}_tol{cfg.sim.tolerance:g}.json"
        (args.out / name).write_text(json.dumps({"object": args.object, "rows": rows}))


if __name__ == "__main__":
    main()
