"""What decides the cells that the timestep study saw change: their measures at both timesteps.

Reads `timestep_<which>.json` (`physics.py timestep`) and, for one object, simulates natively the
cells whose code changed at half the timestep, at the timestep and at half of it, printing the
code, the stop and its peak wrist force, the slide and turn in the hand, the rise and the pads.

    python benchmarks/timestep_changes.py --object mug
"""

import argparse
import dataclasses
import json
from pathlib import Path

import mujoco
import numpy as np

from taskpose_mjx.sim import objects
from taskpose_mjx.sim.scenes import grasp as scene
from taskpose_mjx.sim.tasks import grasp, grasp_native

ROOT = Path(__file__).resolve().parents[1]


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--object", default="mug", help="a label of the study, e.g. 'mug (real)'")
    p.add_argument(
        "--study", type=Path, default=ROOT / "benchmarks/results/physics/timestep_both.json"
    )
    p.add_argument("--mesh-dir", type=Path, default=ROOT.parent / "shared" / "ycb")
    args = p.parse_args()
    study = json.loads(args.study.read_text())
    runs = study["objects"][args.object]
    base = np.array(runs["base"])
    half = next(np.array(v) for k, v in runs.items() if k.startswith("timestep"))
    cells = np.flatnonzero(base != half)
    errors = np.asarray(study["errors"], float)[cells]
    name = args.object.replace(" (real)", "")
    cfg = grasp.default_config(name)
    if args.object.endswith("(real)"):
        mesh = args.mesh_dir / objects.YCB_IDS[name] / "textured.obj"
        cfg = dataclasses.replace(cfg, object=dataclasses.replace(cfg.object, mesh=str(mesh)))
    for dt in (cfg.sim.timestep, cfg.sim.timestep / 2):
        c = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, timestep=dt))
        obj = objects.load_object(c.object)
        m = scene.build_model(obj, c.gripper, c.sim)
        params = grasp_native.native_params(c, m, obj.T_og)
        d = mujoco.MjData(m)
        poses = grasp_native.tool_poses(errors, params)
        for n, cell in enumerate(cells):
            ms = grasp_native.measure(m, d, *(a[n] for a in poses), params)
            turn = np.degrees(np.arccos(ms.slip_cos))
            print(
                f"dt {dt:g} cell {cell}: code {int(grasp.classify(ms, c.task, np))} "
                f"stop {bool(ms.stopped)} peak {ms.peak_force:.0f} N slide {1e3 * ms.slip_t:.1f} mm "
                f"turn {turn:.1f} deg rise {ms.rise:.3f} m pads {np.round(ms.touch, 1).tolist()}"
            )


if __name__ == "__main__":
    main()
