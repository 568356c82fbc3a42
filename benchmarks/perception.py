"""Times the perception experiment stage by stage: sweeps, renders, tracker updates, confidences,
scores and world executions, per trial and per view; writes the raw numbers as JSON.

One command runs the whole experiment (any config of `evaluation.perception.experiment`) and
reports, besides the results it writes to `--results`, CPU and wall seconds of each stage, so that
the budget of a full run can be planned from a reduced one:

    MUJOCO_GL=osmesa python benchmarks/perception.py --out timings.json --seeds 0 --tuning-seeds 100 \
        --trials 1,2,2 --ycb ../shared/ycb --grid tiny       # 5 trials per object and seed
    MUJOCO_GL=egl python benchmarks/perception.py --out gpu.json --gpu   # the full run on a GPU

`--gpu` selects the full-size run: MJX (warp) physics, the default 5 + 1 seeds, 20 trials per
object and seed, and the tracker at GPU size (`--translations 128`, every likelihood chunk at once).

A host without point-cloud-utils can run it from a filled SDF cache: `--prefill-sdf DIR` computes
the tracker models' fields of the run's objects into DIR (here) and exits; pass `--sdf-cache DIR`
there. The run's journal (`RESULTS/grasp_perception.journal.jsonl`) lets a cut-off run resume.
"""

import argparse
import dataclasses
import json
import os
import platform
import resource
import shutil
import time

import jax

from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.evaluation.experiments import grasp_perception as ex
from taskpose_mjx.evaluation.experiments.grasp import CPU_GRID
from taskpose_mjx.sim.scenes.grasp import SimConfig

GRIDS = {
    "cpu": CPU_GRID,
    "reduced": ex.REDUCED_GRID,
    "tiny": ErrorGrid((0.01, 0.0, 0.0), 0.01, (0.0, 0.0, 0.0), 0.1),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="JSON file of the raw timings")
    parser.add_argument("--results", default=None, help="results folder (default: beside --out)")
    parser.add_argument("--objects", default=",".join(ex.default_config().objects))
    parser.add_argument("--seeds", default="0,1,2,3,4")
    parser.add_argument("--tuning-seeds", default="100")
    parser.add_argument("--trials", default="4,8,8", help="trials at 0 %%, 30 %%, 50 %% occlusion")
    parser.add_argument("--ycb", default=None, help="folder of the real YCB meshes (world)")
    parser.add_argument("--coacd-cache", default=None)
    parser.add_argument(
        "--sdf-cache",
        default=None,
        help="the tracker models' SDF cache; a filled one spares a host without point-cloud-utils",
    )
    parser.add_argument("--maps", default="maps/grasp_cpu")
    parser.add_argument(
        "--draws",
        type=int,
        default=None,
        help="world physics draws (default: 8 with --gpu, else the experiment's default, 4)",
    )
    parser.add_argument(
        "--minutes",
        type=float,
        default=None,
        help="track no new trial after this many minutes: summarise what is done (a rerun with "
        "the same --results resumes from its journal)",
    )
    parser.add_argument(
        "--prefill-sdf", default=None, help="compute the models' SDFs into this folder, then exit"
    )
    parser.add_argument("--translations", type=int, default=None)
    parser.add_argument(
        "--timestep",
        type=float,
        default=None,
        help="one timestep for every object (default: each object's own, the mug's 1 ms); 0.004 "
        "is the physics of RESULTS.md's reported run, whose journal it resumes",
    )
    parser.add_argument(
        "--grid",
        choices=tuple(GRIDS),
        default="cpu",
        help="the maps' grid: cpu (the synthetic mode's default, 24,300 cells), reduced (4,050: "
        "tz fixed, 20 deg rotation steps; taskpose-evaluate's default) or tiny (3 cells: times "
        "the trials, not the sweeps)",
    )
    parser.add_argument("--gpu", action="store_true", help="MJX physics, tracker at GPU size")
    parser.add_argument(
        "--batch-size", type=int, default=4096, help="MJX batch of --gpu (small for a CPU check)"
    )
    args = parser.parse_args()

    base = ex.default_config()
    counts = [int(n) for n in args.trials.split(",")]
    perception = base.perception
    sim = base.sim
    if args.gpu:
        # Every physics draw builds its own simulator; they compile the same program, which the
        # persistent cache then compiles once.
        cache = os.path.join(os.path.dirname(os.path.abspath(args.out)), "jax_cache")
        jax.config.update("jax_compilation_cache_dir", cache)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        sim = SimConfig(backend="mjx", impl="auto", batch_size=args.batch_size)
        tracker = dataclasses.replace(
            perception.tracker,
            translations=args.translations or 128,
            points=256,
            model_points=256,
            likelihood=dataclasses.replace(perception.tracker.likelihood, chunk=128),
        )
        perception = dataclasses.replace(perception, tracker=tracker)
    elif args.translations:
        tracker = dataclasses.replace(perception.tracker, translations=args.translations)
        perception = dataclasses.replace(perception, tracker=tracker)
    if args.timestep:
        sim = dataclasses.replace(sim, timestep=args.timestep)
    results_dir = args.results or os.path.join(
        os.path.dirname(os.path.abspath(args.out)), "results"
    )
    config = dataclasses.replace(
        base,
        objects=tuple(args.objects.split(",")),
        occlusions=tuple(zip((0.0, 0.3, 0.5), counts, strict=True)),
        seeds=tuple(int(s) for s in args.seeds.split(",")),
        tuning_seeds=tuple(int(s) for s in args.tuning_seeds.split(",") if s),
        perception=perception,
        sim=sim,
        world=dataclasses.replace(
            base.world,
            ycb_dir=args.ycb,
            coacd_cache=args.coacd_cache,
            draws=args.draws or (8 if args.gpu else base.world.draws),
        ),
        maps_dir=args.maps,
        sdf_cache=args.sdf_cache,
        grid=GRIDS[args.grid],
        results_dir=results_dir,
    )
    if args.prefill_sdf:
        prefill(config, args.prefill_sdf)
        return
    cpu0 = time.process_time()
    wall0 = time.perf_counter()
    deadline = time.time() + 60 * args.minutes if args.minutes else None
    results = ex.run(config, deadline=deadline)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    trials = len(config.objects) * (len(config.seeds) + len(config.tuning_seeds)) * sum(counts)
    done = len({(v.seed, v.object, v.trial) for v in results.views})
    stages: dict[str, float] = {}
    for key, value in results.timings.items():
        stage = key.split("/")[0]
        stages[stage] = stages.get(stage, 0.0) + value
    out = {
        "host": platform.node(),
        "devices": [str(d) for d in jax.devices()],
        "config": {
            "objects": config.objects,
            "occlusions": config.occlusions,
            "seeds": config.seeds,
            "tuning_seeds": config.tuning_seeds,
            "translations": config.perception.tracker.translations,
            "sim": dataclasses.asdict(config.sim),
            "world": dataclasses.asdict(config.world),
        },
        "trials": trials,
        "complete": results.complete,
        "trials_done": done,
        "views": done * config.perception.scene.viewpoints.views,
        "wall_s": time.perf_counter() - wall0,
        "cpu_s_main": time.process_time() - cpu0,
        "cpu_s_children": children.ru_utime + children.ru_stime,
        "stages_wall_s": stages,
        "timings": results.timings,
        # Per trial done (resumed trials cost nothing, so a resumed run's figures are upper bounds).
        "per_trial_s": {
            k: v / max(done, 1) for k, v in stages.items() if k not in ("sweep", "total")
        },
    }
    with open(args.out, "w") as f:
        json.dump(out, f, indent=1)
    print(json.dumps({k: out[k] for k in ("trials", "wall_s", "cpu_s_main", "cpu_s_children")}))
    print(json.dumps(out["per_trial_s"], indent=1))


def prefill(config: ex.ExperimentConfig, folder: str) -> None:
    """Computes the SDF of every object's tracker model into `folder` (what `--sdf-cache` reads)."""
    from taskpose_mjx.evaluation.perception import model, sdf
    from taskpose_mjx.sim import objects

    os.makedirs(folder, exist_ok=True)
    for name in config.objects:
        vertices, faces, _ = objects.load_mesh(ex.world_object(config, name))
        mv, mf = model.scan_model(vertices, faces, config.perception.model, name)
        key = sdf.cache_key(mv, mf, config.perception.sdf)
        cached = sdf.default_cache_dir() / f"{key}.npz"
        if cached.is_file():  # computed here before: copied, not computed again
            shutil.copy(cached, os.path.join(folder, f"{key}.npz"))
        else:
            sdf.load_or_compute(mv, mf, config.perception.sdf, folder)
        print(f"{name}: {folder}/{key}.npz")


if __name__ == "__main__":
    main()
