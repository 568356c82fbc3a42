"""The timestep study's cells of one object at 20 line-search iterations instead of the default.

Native MuJoCo on the 200 cells of `timestep_both.json`: the codes at 20 line-search iterations,
at half the timestep with 20, and with twice the iterations (40 and 40), against the study's own
base run (the default 40 line-search iterations). Prints one line.

    python benchmarks/ls_iterations_mug.py mug
"""

import dataclasses
import json
import sys
from pathlib import Path

import mujoco
import numpy as np

from taskpose_mjx.sim import objects
from taskpose_mjx.sim.scenes import grasp as scene
from taskpose_mjx.sim.tasks import grasp, grasp_native

ROOT = Path(__file__).resolve().parents[1]


def codes(cfg: grasp.GraspConfig, errors: np.ndarray, **sim) -> np.ndarray:
    c = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, **sim))
    obj = objects.load_object(c.object)
    m = scene.build_model(obj, c.gripper, c.sim)
    p = grasp_native.native_params(c, m, obj.T_og)
    ms = grasp_native.measure_cells(m, mujoco.MjData(m), errors, p)
    return np.array([grasp.classify(x, c.task, np) for x in ms])


def main():
    name = sys.argv[1] if len(sys.argv) > 1 else "mug"
    study = json.loads((ROOT / "benchmarks/results/physics/timestep_both.json").read_text())
    errors = np.asarray(study["errors"], float)
    cfg = grasp.default_config(name)
    a = codes(cfg, errors, ls_iterations=20)
    half = codes(cfg, errors, ls_iterations=20, timestep=cfg.sim.timestep / 2)
    twice = codes(cfg, errors, ls_iterations=40, iterations=2 * cfg.sim.iterations)
    ref = np.array(study["objects"][name]["base"])
    print(
        f"{name} ls20: F/S/U/I {np.bincount(a, minlength=5)[1:].tolist()}, half the timestep "
        f"changes {int((a != half).sum())}, twice the iterations {int((a != twice).sum())}, "
        f"differs from the default's base in {int((a != ref).sum())} of {len(a)}"
    )


if __name__ == "__main__":
    main()
