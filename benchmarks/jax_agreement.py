"""MJX jax against native MuJoCo on the default suite's small stratified sets, as raw numbers.

The same cells as `tests/test_grasp_mjx_vs_native.py::test_jax_agrees_with_native_on_small_stratified_sets`
(the first 20 native cells of each of failure, success and unstable of the stored set, as native
MuJoCo simulates them now): per cell both codes, the object's rise, the pads' touch readings, the
peak wrist force and whether the stop fired; agreement (per-class recall, kappa). Writes JSON to
--out.

    python benchmarks/jax_agreement.py --objects cracker_box mustard_bottle
    python benchmarks/jax_agreement.py --objects cracker_box_real   # the YCB mesh

An object `<name>_real` is the real YCB mesh of `<name>` (../shared/ycb, hulls from
tests/data/coacd) with its stored set `tests/data/agreement/<name>_real.json`.
"""

import argparse
import dataclasses
import json
import os
import time
from pathlib import Path

import jax
import jax.numpy as jp
import mujoco
import numpy as np
from mujoco import mjx

from taskpose_mjx.outcomes import Outcome
from taskpose_mjx.sim import objects
from taskpose_mjx.sim.agreement import agreement
from taskpose_mjx.sim.scenes import grasp as scene
from taskpose_mjx.sim.tasks import grasp, grasp_mjx, grasp_native

ROOT = Path(__file__).resolve().parents[1]
CLASSES = (Outcome.FAILURE, Outcome.SUCCESS, Outcome.UNSTABLE)


def stored_errors(name: str) -> np.ndarray:
    """The errors (N, 6) of an object's stored agreement cells (`tests/data/agreement`)."""
    stored = json.loads((ROOT / "tests" / "data" / "agreement" / f"{name}.json").read_text())
    return np.asarray(stored["errors"], float)


def stored_case(name: str):
    """An object's stored agreement cells and what simulates them.

    Args:
        name: an object's name, or `<name>_real` for its real YCB mesh.

    Returns:
        (errors (N, 6), the object's default grasp config, the loaded object, its native model).
    """
    cfg = grasp.default_config(name.removesuffix("_real"))
    if name.endswith("_real"):
        mesh = ROOT.parent / "shared" / "ycb" / objects.YCB_IDS[name[:-5]] / "textured.obj"
        cfg = dataclasses.replace(cfg, object=dataclasses.replace(cfg.object, mesh=str(mesh)))
    obj = objects.load_object(cfg.object)
    return (
        stored_errors(name),
        cfg,
        obj,
        scene.build_model(obj, cfg.gripper, cfg.sim),
    )


def native_against_jax(cfg: grasp.GraspConfig, m, mx, run, errors: np.ndarray, params):
    """Native MuJoCo and a jitted MJX jax batch (`run(mx, errors, params)`) on the same cells.

    Returns:
        (native measures, jax measures, the comparison the one-off studies record: both codes,
        both peak wrist forces, agreement, recall, kappa and the jax batch's wall time).
    """
    native = grasp_native.measure_cells(m, mujoco.MjData(m), errors, params)
    t0 = time.perf_counter()
    ms = run(mx, jp.asarray(errors, jp.float32), grasp_mjx.device_params(params))
    jax_codes = np.asarray(jax.vmap(lambda x: grasp.classify(x, cfg.task, jp))(ms))
    wall = time.perf_counter() - t0
    native_codes = np.array([grasp.classify(x, cfg.task, np) for x in native])
    a = agreement(native_codes, jax_codes)
    return (
        native,
        ms,
        {
            "native": native_codes.tolist(),
            "jax": jax_codes.tolist(),
            "native_peak": [float(x.peak_force) for x in native],
            "jax_peak": np.asarray(ms.peak_force).tolist(),
            "agree": float(np.mean(native_codes == jax_codes)),
            "kappa": a["kappa"],
            "recall": a["recall"],
            "jax_wall_s": wall,
        },
    )


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--objects", nargs="+", default=["cracker_box", "mustard_bottle"])
    p.add_argument("--per-class", type=int, default=20)
    p.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "physics")
    args = p.parse_args()
    os.environ.setdefault("TASKPOSE_CACHE", str(ROOT / "tests" / "data" / "coacd"))
    for name in args.objects:
        errors, cfg, obj, m = stored_case(name)
        params = grasp.rollout_params(cfg, m, obj.T_og, "jax", len(errors))
        native = grasp_native.measure_cells(m, mujoco.MjData(m), errors, params)
        codes = np.array([grasp.classify(x, cfg.task, np) for x in native])
        take = np.concatenate([np.flatnonzero(codes == k)[: args.per_class] for k in CLASSES])
        t0 = time.perf_counter()
        ms = jax.jit(jax.vmap(grasp_mjx.measure, in_axes=(None, 0, None)))(
            mjx.put_model(m, impl="jax"),
            jp.asarray(errors[take], jp.float32),
            grasp_mjx.device_params(params),
        )
        got = np.asarray(jax.vmap(lambda x, t=cfg.task: grasp.classify(x, t, jp))(ms))
        wall = time.perf_counter() - t0
        a = agreement(codes[take], got)
        row = {
            "object": name,
            "cells": take.tolist(),
            "native": codes[take].tolist(),
            "jax": got.tolist(),
            "native_rise": [float(native[i].rise) for i in take],
            "jax_rise": np.asarray(ms.rise).tolist(),
            "native_touch": [np.asarray(native[i].touch).tolist() for i in take],
            "jax_touch": np.asarray(ms.touch).tolist(),
            "native_peak": [float(native[i].peak_force) for i in take],
            "jax_peak": np.asarray(ms.peak_force).tolist(),
            "recall": a["recall"],
            "kappa": a["kappa"],
            "confusion": np.asarray(a["confusion"]).tolist(),
            "jax_wall_s": wall,
        }
        print(f"{name}: recall {a['recall']} kappa {a['kappa']:.3f} ({wall:.0f} s)", flush=True)
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / f"jax_agreement_small_{name}.json").write_text(json.dumps(row))


if __name__ == "__main__":
    main()
