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
from pathlib import Path

import jax
import numpy as np
from jax_agreement import native_against_jax, stored_errors  # this script's folder
from mujoco import mjx

from taskpose_mjx.sim import objects
from taskpose_mjx.sim.scenes import grasp as scene
from taskpose_mjx.sim.tasks import grasp, grasp_mjx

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
    errors = stored_errors(args.object)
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
    rows = []
    for tau in args.filters:
        gain = np.asarray(cfg.sim.timestep / (tau + cfg.sim.timestep))
        params = dataclasses.replace(base, stop_gain=gain)
        native, ms, both = native_against_jax(cfg, m, mx, run, errors, params)
        row = {
            "filter_s": tau,
            "tolerance": cfg.sim.tolerance,
            "cells": cells,
            **both,
            "native_stopped": [bool(x.stopped) for x in native],
            "jax_stopped": np.asarray(ms.stopped).tolist(),
        }
        rows.append(row)
        print(
            f"filter {tau:g} s: agree {row['agree']:.3f} kappa {row['kappa']:.3f} "
            f"recall {row['recall']} native {np.bincount(row['native'], minlength=5)[1:].tolist()} "
            f"jax {np.bincount(row['jax'], minlength=5)[1:].tolist()} ({row['jax_wall_s']:.0f} s)",
            flush=True,
        )
        args.out.mkdir(parents=True, exist_ok=True)
        name = f"stop_filter_{args.object}_tol{cfg.sim.tolerance:g}.json"
        (args.out / name).write_text(json.dumps({"object": args.object, "rows": rows}))


if __name__ == "__main__":
    main()
