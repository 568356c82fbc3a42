"""MJX jax against native MuJoCo on the same states: contacts and the constraint wrench on the hand.

For each stored agreement cell named, native MuJoCo runs the grasp and keeps its state at every step
of the close phase; at the steps named by `--at` (offsets from the step of native's peak wrist
force), that one state goes to both simulators' `forward`. Per state: each active pad-object
contact of both (geoms, distance, position, normal), the constraint force on the hand's six
degrees of freedom and on the fingers, and the wrist servo force. The state is the same, so a
difference is the collision or the solver, not a trajectory that drifted. Writes JSON to --out.

    python benchmarks/contact_probe.py --object mustard_bottle --cells 27 30 36 48
"""

import argparse
import json
from pathlib import Path

import jax
import mujoco
import numpy as np
from mujoco import mjx

from taskpose_mjx.sim import objects
from taskpose_mjx.sim.scenes import grasp as scene
from taskpose_mjx.sim.tasks import grasp, grasp_native

ROOT = Path(__file__).resolve().parents[1]
_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS


def _native_contacts(m, d):
    rows = []
    for c in d.contact[: d.ncon]:
        rows.append(
            {
                "geoms": [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, int(g)) for g in c.geom],
                "dist": float(c.dist),
                "pos": c.pos.tolist(),
                "normal": c.frame[:3].tolist(),
            }
        )
    return rows


def _mjx_contacts(m, dx):
    c = dx._impl.contact
    dist = np.asarray(c.dist)
    active = dist < np.asarray(c.includemargin)
    rows = []
    for i in np.flatnonzero(active):
        rows.append(
            {
                "geoms": [
                    mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, int(g))
                    for g in np.asarray(c.geom)[i]
                ],
                "dist": float(dist[i]),
                "pos": np.asarray(c.pos)[i].tolist(),
                "normal": np.asarray(c.frame)[i, 0].tolist(),
            }
        )
    return rows


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--object", default="mustard_bottle")
    p.add_argument("--cells", type=int, nargs="+", default=[27, 30, 36, 48])
    p.add_argument("--at", type=int, nargs="+", default=[-20, 0], help="steps from native's peak")
    p.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "physics")
    args = p.parse_args()
    stored = json.loads((ROOT / "tests" / "data" / "agreement" / f"{args.object}.json").read_text())
    errors = np.asarray(stored["errors"], float)[args.cells]
    cfg = grasp.default_config(args.object)
    obj = objects.load_object(cfg.object)
    m = scene.build_model(obj, cfg.gripper, cfg.sim)
    params = grasp_native.native_params(cfg, m, obj.T_og)
    idx = params.index
    hand_dof = int(m.jnt_dofadr[m.body_jntadr[idx.hand_body]])
    d = mujoco.MjData(m)
    mx = mjx.put_model(m, impl="jax")
    forward = jax.jit(mjx.forward)
    poses = grasp_native.tool_poses(errors, params)
    out = []
    for n, cell in enumerate(args.cells):
        states, loads = [], []

        def keep(k, d, states=states, loads=loads):
            if k <= params.closed_step:
                state = np.zeros(mujoco.mj_stateSize(m, _STATE))
                mujoco.mj_getState(m, d, state, _STATE)
                states.append(state)
                loads.append(grasp.wrist_load(d.actuator_force, idx, np)[0])

        ms = grasp_native.measure(m, d, *(a[n] for a in poses), params, on_step=keep)
        peak = int(np.argmax(loads))
        for off in args.at:
            k = int(np.clip(peak + off, 0, len(states) - 1))
            mujoco.mj_setState(m, d, states[k], _STATE)
            mujoco.mj_forward(m, d)
            dx = forward(mx, mjx.put_data(m, d, impl="jax"))
            row = {
                "cell": cell,
                "step": k,
                "native_load_at_step": float(loads[k]),
                "native_peak": float(ms.peak_force),
                "native": {
                    "contacts": _native_contacts(m, d),
                    "hand_qfrc_constraint": d.qfrc_constraint[hand_dof : hand_dof + 6].tolist(),
                    "qfrc_constraint": d.qfrc_constraint.tolist(),
                    "qacc": d.qacc.tolist(),
                },
                "mjx": {
                    "contacts": _mjx_contacts(m, dx),
                    "hand_qfrc_constraint": np.asarray(dx.qfrc_constraint)[
                        hand_dof : hand_dof + 6
                    ].tolist(),
                    "qfrc_constraint": np.asarray(dx.qfrc_constraint).tolist(),
                    "qacc": np.asarray(dx.qacc).tolist(),
                },
            }
            out.append(row)
            nc, jc = row["native"]["contacts"], row["mjx"]["contacts"]
            print(
                f"cell {cell} step {k} (peak {peak}): native {len(nc)} contacts, mjx {len(jc)}; "
                f"hand force native {np.round(row['native']['hand_qfrc_constraint'][:3], 1)} "
                f"mjx {np.round(row['mjx']['hand_qfrc_constraint'][:3], 1)}",
                flush=True,
            )
            for c in nc:
                print("  N", c["geoms"], f"{c['dist']:.5f}", np.round(c["normal"], 3))
            for c in jc:
                print("  J", c["geoms"], f"{c['dist']:.5f}", np.round(c["normal"], 3))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"contact_probe_{args.object}.json").write_text(json.dumps(out))


if __name__ == "__main__":
    main()
