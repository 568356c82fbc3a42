"""P(success) from an MJX acceptance map against one from native MuJoCo, on the decision
experiment's own distributions.

Per object: every cell of the experiment's grid (`taskpose-evaluate`'s, 24,300 cells by default)
is simulated by native MuJoCo (on the host's cores) and by MJX (impl auto: warp on an NVIDIA GPU);
then for every view of every trial of the experiment (`trials.make_trial`, its seeds) the success
probability Ours scores (`success_probability`, unstable successes accepted as the experiment
does) is computed against each map. Reports the mean and largest |dP|, how many views cross the
Ours threshold differently, and the maps' cell agreement. JSON of every number to --out.

    python benchmarks/map_difference.py --mesh-dir ../shared/ycb --out $OUT   # the GPU host
    python benchmarks/map_difference.py --objects cracker_box --tiny --trials 2 --other native
"""

import argparse
import dataclasses
import json
import os
import time
from pathlib import Path

import jax
import numpy as np

from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.core.success_probability import success_probability
from taskpose_mjx.evaluation import trials
from taskpose_mjx.evaluation.experiments import grasp as experiment
from taskpose_mjx.evaluation.experiments import trial_seed
from taskpose_mjx.outcomes import Outcome
from taskpose_mjx.sim import boundary, objects
from taskpose_mjx.sim.agreement import agreement
from taskpose_mjx.sim.tasks import grasp

# A 27-cell grid for smoke runs: tx, ty +-1 cm, rz +-10 degrees.
TINY = ErrorGrid((0.01, 0.01, 0.0), 0.01, (0.0, 0.0, np.radians(10)), np.radians(10))


def maps(cfg: grasp.GraspConfig, grid: ErrorGrid, batch: int, other: str = "mjx") -> dict:
    """(name, codes of `grid.shape`) of every grid cell: `native`, and `other` (`mjx`)."""
    errors = grid.errors(np.arange(grid.size))
    out = {}
    for key, backend, b in (("native", "native", max(256, batch // 64)), ("other", other, batch)):
        sim_cfg = dataclasses.replace(cfg.sim, backend=backend, batch_size=min(b, grid.size))
        sim = grasp.make_simulator(dataclasses.replace(cfg, sim=sim_cfg))
        t0 = time.perf_counter()
        codes = boundary.run_batches(sim, errors)
        print(f"  {backend}: {grid.size} cells in {time.perf_counter() - t0:.1f} s", flush=True)
        name = sim.config.sim.impl if backend == "mjx" else backend
        out[key] = (name, codes.reshape(grid.shape))
        sim.close()
    return out


def accepted(codes: np.ndarray, count_unstable: bool) -> np.ndarray:
    ok = [Outcome.SUCCESS, Outcome.UNSTABLE] if count_unstable else [Outcome.SUCCESS]
    return np.isin(codes, ok).astype(np.float32)


def measure_object(name: str, args, config: experiment.ExperimentConfig) -> dict:
    cfg = dataclasses.replace(grasp.default_config(name), sim=config.sim)
    if args.mesh_dir is not None:
        mesh = args.mesh_dir / objects.YCB_IDS[name] / "textured.obj"
        cfg = dataclasses.replace(cfg, object=dataclasses.replace(cfg.object, mesh=str(mesh)))
    grid = TINY if args.tiny else config.grid
    codes = maps(cfg, grid, args.batch_size, args.other)
    native = codes["native"][1]
    impl, other = codes["other"]
    a = agreement(native.ravel(), other.ravel())
    pol = config.policy
    acc_n, acc_o = (accepted(c, pol.count_unstable) for c in (native, other))
    p_n, p_o = [], []
    for k, occlusion in experiment.trial_plan(config)[: args.trials]:
        trial = trials.make_trial(name, occlusion, trial_seed(config.seed, name, k), config.trial)
        for obs in trial.views:
            for acc, out in ((acc_n, p_n), (acc_o, p_o)):
                p = success_probability(
                    acc, grid, obs.estimate, obs.samples, obs.weights, pol.ours_p_thres
                )
                out.append(float(p))
    p_n, p_o = np.array(p_n), np.array(p_o)
    diff = np.abs(p_o - p_n)
    flips = int(np.sum((p_n >= pol.ours_threshold) != (p_o >= pol.ours_threshold)))
    row = {
        "object": name,
        "mesh": cfg.object.mesh,
        "impl": impl,
        "grid_shape": list(grid.shape),
        "native_counts": np.bincount(native.ravel(), minlength=5)[1:].tolist(),
        "mjx_counts": np.bincount(other.ravel(), minlength=5)[1:].tolist(),
        "cell_agree": float(np.mean(native == other)),
        "kappa": a["kappa"],
        "recall": a["recall"],
        "views": len(p_n),
        "p_native": p_n.tolist(),
        "p_mjx": p_o.tolist(),
        "mean_abs_dp": float(diff.mean()) if len(diff) else None,
        "max_abs_dp": float(diff.max()) if len(diff) else None,
        "threshold_flips": flips,
    }
    print(json.dumps({k: v for k, v in row.items() if not k.startswith("p_")}), flush=True)
    return row


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--objects", nargs="+", default=list(objects.PROCEDURAL_OBJECTS))
    p.add_argument("--mesh-dir", type=Path, default=None, help="YCB folder; else procedural")
    p.add_argument("--batch-size", type=int, default=8192, help="MJX batch")
    p.add_argument("--trials", type=int, default=None, help="first N trials per object")
    p.add_argument("--tiny", action="store_true", help="a 27-cell grid (smoke runs)")
    p.add_argument(
        "--other", choices=["mjx", "native"], default="mjx", help="native: a CPU smoke run, dP = 0"
    )
    p.add_argument("--out", type=Path, default=Path(os.environ.get("OUT", ".")))
    args = p.parse_args()
    config = experiment.default_config()
    device = f"{jax.devices()[0].device_kind} ({jax.default_backend()})"
    rows = []
    for name in args.objects:
        print(name, flush=True)
        rows.append(measure_object(name, args, config))
        args.out.mkdir(parents=True, exist_ok=True)
        payload = {"device": device, "host_cores": os.cpu_count(), "rows": rows}
        (args.out / "map_difference.json").write_text(json.dumps(payload))
    lines = [
        f"Device: {device}",
        "",
        "| object | impl | cells agree | kappa | views | mean abs dP | max abs dP | threshold flips |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        lines.append(
            f"| {r['object']} | {r['impl']} | {r['cell_agree']:.4f} | {r['kappa']:.3f} "
            f"| {r['views']} | {r['mean_abs_dp']:.4f} | {r['max_abs_dp']:.4f} "
            f"| {r['threshold_flips']} |"
        )
    (args.out / "map_difference.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
