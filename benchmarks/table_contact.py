"""The table's contact with the object: MJX jax against native MuJoCo per table solref / solimp.

The table's contacts with the object take the table's parameters (its geom priority). Native
MuJoCo's plane-mesh collision returns the deepest hull vertex and at most three more that are
joined to it in the hull's graph and at least 0.3 bounding radii from it; MJX's returns the four
deepest points of a manifold. A bottle tipped onto its rim by pads on its shoulder then stands on
one native contact and four MJX ones (`contact_probe.py`), and the softer the table, the more the two
sink apart. This script runs the stored agreement cells named with the table's solref time
constant and solimp dmax set per variant, in both simulators (one MJX compilation: the model's
numbers are traced). Per variant: both codes, peak wrist forces, agreement. Writes JSON to --out.

    python benchmarks/table_contact.py --object mustard_bottle --timeconsts 0.02 0.008
"""

import argparse
import json
from pathlib import Path

import jax
import mujoco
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
    p.add_argument("--timeconsts", type=float, nargs="+", default=[0.02, 0.008])
    p.add_argument("--dmax", type=float, nargs="+", default=None, help="one per time constant")
    p.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "physics")
    args = p.parse_args()
    errors = stored_errors(args.object)
    cells = args.cells if args.cells is not None else list(range(len(errors)))
    errors = errors[cells]
    dmaxes = args.dmax or [None] * len(args.timeconsts)
    cfg = grasp.default_config(args.object)
    obj = objects.load_object(cfg.object)
    m = scene.build_model(obj, cfg.gripper, cfg.sim)
    table = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "table")
    run = jax.jit(jax.vmap(grasp_mjx.measure, in_axes=(None, 0, None)))
    rows = []
    for tc, dmax in zip(args.timeconsts, dmaxes, strict=True):
        m.geom_solref[table, 0] = tc
        if dmax is not None:
            m.geom_solimp[table, 1] = dmax
        params = grasp.rollout_params(cfg, m, obj.T_og, "jax", len(errors))  # rests anew
        mx = mjx.put_model(m, impl="jax")  # the jax wall time: the batch, not this transfer
        _, _, both = native_against_jax(cfg, m, mx, run, errors, params)
        row = {
            "table_timeconst": tc,
            "table_solimp": m.geom_solimp[table].tolist(),
            "cells": cells,
            **both,
        }
        rows.append(row)
        print(
            f"table timeconst {tc:g} solimp {row['table_solimp'][:2]}: agree {row['agree']:.3f} "
            f"kappa {row['kappa']:.3f} recall {row['recall']} "
            f"native {np.bincount(row['native'], minlength=5)[1:].tolist()} "
            f"jax {np.bincount(row['jax'], minlength=5)[1:].tolist()} ({row['jax_wall_s']:.0f} s)",
            flush=True,
        )
        for c, n, j, pn, pj in zip(
            cells, row["native"], row["jax"], row["native_peak"], row["jax_peak"], strict=True
        ):
            if n != j:
                print(f"  cell {c}: native {n} jax {j}, peak {pn:.0f} / {pj:.0f} N")
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / f"table_contact_{args.object}.json").write_text(
            json.dumps({"object": args.object, "rows": rows})
        )


if __name__ == "__main__":
    main()
