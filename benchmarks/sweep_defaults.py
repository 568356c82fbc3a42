"""`taskpose-sweep` with its default settings against native MuJoCo on the same host, in one call.

Per object (the real YCB mesh, CoACD hulls from the repository's cache `tests/data/coacd`):

1. `taskpose-sweep object=NAME object.mesh=MESH grid=GRID store=...` as a user runs it, every
   setting at its default (`sim=auto`: MJX warp on an NVIDIA GPU; the batch size from the free
   memory), end to end with the Zarr writes: its start line, the store's summary (wall,
   env-steps/s, batch size) and the wall time of the whole command.
2. Native MuJoCo on all of this host's cores, in this same call, on a uniform random sample of
   the same grid's cells: env-steps/s (second dispatch; the first starts the workers), and its
   codes against the sweep's on those cells.
3. The same-run ratio: the sweep's env-steps/s over native's.

Once (first object): the native pool at 1, 4 and all workers, started from this process (which
holds JAX's CUDA client and warp by then) and from a fresh interpreter that imports nothing but
the native path, on the same cells: aggregate and per-worker env-steps/s (each worker times its
own chunks), and in each worker the heavy modules it imported, its thread count, its CPU
affinity and its thread-count environment. The earlier GPU runs saw the pool at 1.0e4 env-steps/s
inside this script against 3.3e5 in a separate probe; these numbers say whether any of it is left.

Writes raw JSON to --out after every object (a timeout keeps what was measured).

    python benchmarks/sweep_defaults.py --out gpu_auto.json                       # all five, default grid
    python benchmarks/sweep_defaults.py --out tiny.json --objects cracker_box --grid quickstart \\
        --native-cells 64 --pool-workers 1 2 --pool-cells 16           # a CPU smoke test

This module imports nothing heavy at the top: the native pool's spawned workers re-import it.
"""

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HEAVY_MODULES = ("jax", "jaxlib", "jax_plugins", "mujoco.mjx", "warp", "mujoco_warp", "torch")
THREAD_ENV = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "XLA_FLAGS")
REPO = Path(__file__).resolve().parent.parent


def _ycb_default() -> Path | None:
    for p in (REPO / "shared" / "ycb", REPO.parent / "shared" / "ycb"):
        if p.is_dir():
            return p
    return None


def object_config(name: str, ycb: Path | None):
    import dataclasses

    from taskpose_mjx.sim import objects

    cfg = objects.default_config(name)
    if ycb is None:
        return cfg
    mesh = ycb / objects.YCB_IDS[name] / "textured.obj"
    if not mesh.is_file():
        mesh = ycb / objects.YCB_IDS[name] / "google_16k" / "textured.obj"
    return dataclasses.replace(cfg, mesh=str(mesh))


def grid_of(name: str, overrides: list[str] = ()):
    """The grid of `conf/grid/<name>.yaml` with `grid.KEY=VALUE` overrides, as the CLI builds it."""
    import importlib.resources

    import yaml

    from taskpose_mjx.core.grid import ErrorGrid

    conf = importlib.resources.files("taskpose_mjx.conf") / "grid" / f"{name}.yaml"
    values = yaml.safe_load(conf.read_text())
    for item in overrides:
        key, _, value = item.removeprefix("grid.").partition("=")
        values[key] = yaml.safe_load(value)
    return ErrorGrid(**values)


# --- what a pool worker reports about itself -----------------------------------------------------

_STATS: Path | None = None  # the folder this worker appends its chunk timings to


def _threads() -> int | None:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Threads:"):
                return int(line.split()[1])
    except OSError:
        pass
    return None


def _self_report() -> dict:
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:
        affinity = None
    return {
        "pid": os.getpid(),
        "heavy_modules": [m for m in HEAVY_MODULES if m in sys.modules],
        "modules_loaded": len(sys.modules),
        "threads": _threads(),
        "affinity_cpus": affinity,
        "env": {k: os.environ[k] for k in THREAD_ENV if k in os.environ},
    }


def _probe_init(stats: str, cfg, obj):
    """Pool initializer: the native grasp worker's own init, then a report of this process."""
    global _STATS
    from taskpose_mjx.sim.tasks import grasp_native

    _STATS = Path(stats)
    state = grasp_native._start_worker(cfg, obj)
    with (_STATS / f"{os.getpid()}.init.json").open("w") as f:
        json.dump(_self_report(), f)
    return state


def _probe_chunk(state, poses) -> np.ndarray:
    """The native grasp's chunk, timed (wall and CPU) and appended to this worker's file."""
    from taskpose_mjx.sim.tasks import grasp_native

    t0, c0 = time.perf_counter(), time.process_time()
    codes = grasp_native._run_chunk(state, poses)
    record = {
        "cells": len(codes),
        "wall_s": time.perf_counter() - t0,
        "cpu_s": time.process_time() - c0,
        **_self_report(),
    }
    with (_STATS / f"{os.getpid()}.chunks.jsonl").open("a") as f:
        f.write(json.dumps(record) + "\n")
    return codes


def pool_probe(name: str, ycb: Path | None, errors: np.ndarray, workers: int) -> dict:
    """Native pool of `workers` on `errors`: aggregate and per-worker env-steps/s, worker facts."""
    import dataclasses

    from taskpose_mjx.sim import boundary, objects
    from taskpose_mjx.sim.scenes.grasp import build_model
    from taskpose_mjx.sim.tasks import grasp, grasp_native

    cfg = grasp.default_config(name)
    sim_cfg = dataclasses.replace(cfg.sim, backend="native", workers=workers)
    cfg = dataclasses.replace(cfg, object=object_config(name, ycb), sim=sim_cfg)
    obj = objects.load_object(cfg.object)
    params = grasp_native.native_params(cfg, build_model(obj, cfg.gripper, cfg.sim), obj.T_og)
    with tempfile.TemporaryDirectory() as stats:
        pool = boundary.PoolSimulator(
            _probe_init,
            (stats, cfg, obj),
            _probe_chunk,
            prepare=lambda e: grasp_native.tool_poses(e, params),
            workers=workers,
            batch_size=len(errors),
            steps_per_cell=len(params.back),
            config=cfg,
            metadata={},
        )
        try:
            boundary.run_batches(pool, errors)  # starts the workers, builds their scenes
            for p in Path(stats).glob("*.chunks.jsonl"):
                p.unlink()  # keep the timed run's chunks only
            t0 = time.perf_counter()
            codes = boundary.run_batches(pool, errors)
            wall = time.perf_counter() - t0
        finally:
            pool.close()
        per_worker = []
        for p in sorted(Path(stats).glob("*.chunks.jsonl")):
            chunks = [json.loads(line) for line in p.read_text().splitlines()]
            cells = sum(c["cells"] for c in chunks)
            busy = sum(c["wall_s"] for c in chunks)
            cpu = sum(c["cpu_s"] for c in chunks)
            per_worker.append(
                {
                    "pid": chunks[0]["pid"],
                    "chunks": len(chunks),
                    "cells": cells,
                    "busy_s": busy,
                    "cpu_s": cpu,
                    "env_steps_s_busy": cells * len(params.back) / busy,
                    "cpu_share_while_busy": cpu / busy,
                    "at_run": {k: chunks[-1][k] for k in ("heavy_modules", "threads")},
                }
            )
        inits = [json.loads(p.read_text()) for p in sorted(Path(stats).glob("*.init.json"))]
    steps = len(errors) * len(params.back)
    return {
        "workers": workers,
        "cells": len(errors),
        "steps_per_cell": len(params.back),
        "wall_s": wall,
        "env_steps_s": steps / wall,
        "codes": np.bincount(codes, minlength=5).tolist(),
        "per_worker": per_worker,
        "worker_init": inits,
        "parent": _self_report(),
        "loadavg": os.getloadavg(),
    }


def pool_probe_clean(name: str, ycb: Path | None, errors: np.ndarray, workers: int) -> dict:
    """`pool_probe` from a fresh interpreter that imports only the native path."""
    code = (
        "import json, sys, numpy as np; sys.path.insert(0, sys.argv[1]); import sweep_defaults as gpu; "
        "e = np.array(json.loads(sys.argv[3])); "
        "ycb = None if sys.argv[4] == '-' else gpu.Path(sys.argv[4]); "
        "print(json.dumps(gpu.pool_probe(sys.argv[2], ycb, e, int(sys.argv[5]))))"
    )
    here = str(Path(__file__).parent)
    argv = [here, name, json.dumps(errors.tolist()), str(ycb or "-"), str(workers)]
    out = subprocess.run(
        [sys.executable, "-c", code, *argv], capture_output=True, text=True, timeout=900
    )
    if out.returncode != 0:
        return {"workers": workers, "error": out.stderr[-2000:]}
    return json.loads(out.stdout.strip().splitlines()[-1])


# --- the sweep as a user runs it, and native on the same host ------------------------------------


def cli_sweep(name: str, ycb: Path | None, grid: str, store: Path, extra: list[str]) -> dict:
    """`taskpose-sweep` with default settings (plus `extra`), timed; the store's summary."""
    from taskpose_mjx.core import acceptance_map

    command = [sys.executable, "-c", "from taskpose_mjx.cli import sweep_main; sweep_main()"]
    args = [f"object={name}", f"grid={grid}", f"store={store}", "progress=false", *extra]
    cfg = object_config(name, ycb)
    if cfg.mesh:
        args.append(f"object.mesh={cfg.mesh}")
    # As a user's shell would run it: without the setting this process gave itself.
    env = {k: v for k, v in os.environ.items() if k != "XLA_PYTHON_CLIENT_PREALLOCATE"}
    t0 = time.perf_counter()
    proc = subprocess.run([*command, *args], capture_output=True, text=True, timeout=3600, env=env)
    wall = time.perf_counter() - t0
    out = {
        "command": "taskpose-sweep " + " ".join(args),
        "returncode": proc.returncode,
        "command_wall_s": wall,
        "start_line": next(
            (ln for ln in proc.stderr.splitlines() if ln.startswith("taskpose-sweep: ")), None
        ),
        "stdout": proc.stdout.strip()[-2000:],
        # What a user sees: the summary line on stdout, the start line and the bar on stderr.
        "stdout_lines": len(proc.stdout.splitlines()),
        "stderr_lines": len(proc.stderr.splitlines()),
    }
    if proc.returncode != 0:
        out["stderr_tail"] = proc.stderr[-4000:]
        return out
    attrs = acceptance_map.open_acceptance(store).attrs
    out["summary"] = attrs.get("summary")
    out["sim"] = {k: attrs["sim"][k] for k in ("backend", "impl", "batch_size", "workers")}
    return out


def native_same_run(name: str, ycb: Path | None, errors: np.ndarray) -> tuple[dict, np.ndarray]:
    """Native MuJoCo on all host cores, this process, on `errors`: env-steps/s and codes."""
    import dataclasses

    from taskpose_mjx.sim import boundary, objects
    from taskpose_mjx.sim.tasks import grasp

    cfg = grasp.default_config(name)
    sim_cfg = dataclasses.replace(cfg.sim, backend="native")
    cfg = dataclasses.replace(cfg, object=object_config(name, ycb), sim=sim_cfg)
    sim = grasp.make_simulator(cfg, objects.load_object(cfg.object))
    try:
        boundary.run_batches(sim, errors)  # starts the workers and builds their scenes
        t0 = time.perf_counter()
        codes = boundary.run_batches(sim, errors)
        wall = time.perf_counter() - t0
    finally:
        sim.close()
    steps = len(errors) * sim.steps_per_cell
    return {
        "workers": sim.workers,
        "batch_size": sim.batch_size,
        "cells": len(errors),
        "steps_per_cell": sim.steps_per_cell,
        "wall_s": wall,
        "env_steps_s": steps / wall,
        "loadavg": os.getloadavg(),
    }, codes


def confusion(a: np.ndarray, b: np.ndarray) -> list[list[int]]:
    """4x4 counts: rows codes of `a` (1..4), columns codes of `b`."""
    m = np.zeros((4, 4), int)
    np.add.at(m, (a.astype(int) - 1, b.astype(int) - 1), 1)
    return m.tolist()


def device() -> dict:
    from taskpose_mjx.sim import backends

    gpu = backends.query_gpu()
    return {
        "gpu": None if gpu is None else {"name": gpu.name, "free_bytes": gpu.free_bytes},
        "warp_available": backends.warp_available(),
        "host_cpus": os.cpu_count(),
        "affinity_cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "python": platform.python_version(),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, required=True, help="raw JSON results")
    p.add_argument("--objects", nargs="+", default=None, help="default: all five")
    p.add_argument("--ycb", type=Path, default=_ycb_default(), help="YCB folder (real meshes)")
    p.add_argument("--procedural", action="store_true", help="the stand-ins, not the meshes")
    p.add_argument("--grid", default="grasp", help="grid config of the sweep (conf/grid)")
    p.add_argument("--grid-args", nargs="*", default=[], help="grid.KEY=VALUE overrides")
    p.add_argument("--native-cells", type=int, default=2048)
    p.add_argument("--pool-workers", type=int, nargs="+", default=[1, 4, 16])
    p.add_argument("--pool-cells", type=int, default=512)
    p.add_argument("--cache-dir", type=Path, default=REPO / "tests" / "data" / "coacd")
    p.add_argument("--store-dir", type=Path, default=Path(tempfile.gettempdir()) / "taskpose_gpu")
    args = p.parse_args()
    # The sweeps (subprocesses) and this process read CoACD hulls from the same cache.
    os.environ["TASKPOSE_CACHE"] = str(args.cache_dir)
    # This process asks JAX about the GPU and, like the earlier runs of this script, holds a CUDA
    # client and warp while its native pool runs; it must not take the sweeps' GPU memory.
    os.environ["XLA_PYTHON_CLIENT_PREALLOCATE"] = "false"
    from taskpose_mjx.sim import objects

    ycb = None if args.procedural else args.ycb
    if not args.procedural and (ycb is None or not ycb.is_dir()):
        p.error(f"no YCB folder at {ycb} (give --ycb PATH, or --procedural for the stand-ins)")
    names = args.objects or list(objects.PROCEDURAL_OBJECTS)
    grid = grid_of(args.grid, args.grid_args)
    results = {
        "device": device(),  # imports warp where it is installed, as the earlier runs did
        "grid": [args.grid, *args.grid_args],
        "grid_cells": grid.size,
        "command": sys.argv,
        "rows": [],
    }
    rng = np.random.default_rng(0)
    for i, name in enumerate(names):
        row: dict = {"object": name, "mesh": object_config(name, ycb).mesh}
        store = args.store_dir / f"{name}-{args.grid}.zarr"
        if store.exists():
            import shutil

            shutil.rmtree(store)
        row["sweep"] = cli_sweep(name, ycb, args.grid, store, args.grid_args)
        print(json.dumps({"object": name, "sweep": row["sweep"]}), flush=True)
        cells = np.sort(rng.choice(grid.size, min(args.native_cells, grid.size), replace=False))
        native, codes = native_same_run(name, ycb, grid.errors(cells))
        row["native"] = native
        summary = (row["sweep"].get("summary") or {}) if row["sweep"]["returncode"] == 0 else {}
        if summary:
            from taskpose_mjx.core import acceptance_map

            swept = acceptance_map.open_acceptance(store).outcome[...].reshape(-1)[cells]
            row["agree_sweep_vs_native"] = float(np.mean(swept == codes))
            row["confusion_native_x_sweep"] = confusion(codes, swept)
            row["x_native"] = summary["env_steps_per_s"] / native["env_steps_s"]
        print(json.dumps({"object": name, "native": native, "x": row.get("x_native")}), flush=True)
        if i == 0:
            errors = grid.errors(cells[: args.pool_cells])
            top = min(max(args.pool_workers), os.cpu_count() or 1)
            counts = sorted({min(w, top) for w in args.pool_workers})
            row["pool"] = {
                "from_this_process": [pool_probe(name, ycb, errors, w) for w in counts],
                "from_a_fresh_interpreter": [
                    pool_probe_clean(name, ycb, errors, w) for w in counts
                ],
            }
            for where, entries in row["pool"].items():
                for e in entries:
                    brief = {k: e.get(k) for k in ("workers", "env_steps_s", "error")}
                    print(json.dumps({"pool": where, **brief}), flush=True)
        results["rows"].append(row)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(results, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
