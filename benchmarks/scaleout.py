"""Scale-out: one sweep over 1..N local devices, and over 1..N Ray workers; raw results as JSON.

Every measurement sweeps the same grid into a fresh store through `run_sweep` (Zarr writes
included) and records the store's digest (sha256 over every file but the group's metadata), so
that a table row says both how fast and whether the bytes equal the one-device run's.

    # local devices: each count in its own process (XLA reads its device count once). On the CPU
    # the devices are XLA's fake host devices (they share the machine's cores); on GPUs the
    # first k of CUDA_VISIBLE_DEVICES.
    python benchmarks/scaleout.py devices --platform cpu --counts 1,2,3,4 --out cpu.json
    python benchmarks/scaleout.py devices --platform gpu --counts 1,2,4,8 --impl warp \\
        --grid default --batch-size 32768 --batch-per-device --out gpu_multi.json
    # one GPU: the sharded path (a mesh of one device) against the unsharded jit(vmap)
    python benchmarks/scaleout.py one-gpu --impl warp --grid default --batch-size 32768 --out one.json
    # Ray: a local cluster of 1..N CPU workers (the native backend), against the process pool
    python benchmarks/scaleout.py ray --workers 1,2 --out ray.json
    # the host's share: the runner and the store with an instant simulator (no physics), the
    # ceiling of one sweep process however many devices feed it
    python benchmarks/scaleout.py host --grid default --batch-size 32768 --out host.json

Grids: `tiny` (27 cells around the grasp), `slice` (the default grid's tx in ±2 cm, ty = tz = 0,
rx and ry in ±15°, all rz: 1,080 cells, 5 shards), `near` (the default grid's rotations, translations
within ±1 cm: 52,488 cells), `default` (666,792 cells).
"""

import argparse
import dataclasses
import hashlib
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from taskpose_mjx.core.grid import ErrorGrid

STEP = np.pi / 12
GRIDS = {
    "tiny": ErrorGrid((0.01, 0.01, 0.0), 0.01, (0.0, 0.0, 0.2618), 0.2618),
    "slice": ErrorGrid((0.02, 0.0, 0.0), 0.01, (STEP, STEP, np.pi), STEP),
    "default": ErrorGrid((0.03,) * 3, 0.01, (np.pi / 3, np.pi / 3, np.pi), STEP),
    # The default grid's rotations with translations within ±1 cm: 52,488 cells, two GPU batches.
    "near": ErrorGrid((0.01,) * 3, 0.01, (np.pi / 3, np.pi / 3, np.pi), STEP),
}


def store_digest(store: Path) -> str:
    """sha256 over the store's files (path and bytes) but the group's `zarr.json`."""
    h = hashlib.sha256()
    for p in sorted(q for q in store.rglob("*") if q.is_file() and q != store / "zarr.json"):
        h.update(str(p.relative_to(store)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def grasp_config(obj: str, backend: str, impl: str, batch_size: int, workers: int = 0):
    from taskpose_mjx.sim.tasks import grasp

    cfg = grasp.default_config(obj)
    sim = dataclasses.replace(
        cfg.sim, backend=backend, impl=impl, batch_size=batch_size, workers=workers
    )
    return grasp.resolve_config(dataclasses.replace(cfg, sim=sim))


class Unsharded:
    """The vmapped simulator as it was before the mesh: `jit(vmap(cell))` on the default device."""

    def __init__(self, sim, cell):
        import jax

        from taskpose_mjx.sim import boundary

        self._sim = sim
        self._cells = boundary._batched(cell, sim.slices, sim.slice_size, sim.batch_size)
        self._model = jax.device_put(sim._models[0], jax.devices()[0])
        self.batch_size, self.steps_per_cell, self.config = (
            sim.batch_size,
            sim.steps_per_cell,
            sim.config,
        )

    def dispatch(self, errors):
        import jax.numpy as jp

        codes = self._cells(self._model, jp.asarray(errors, jp.float32))
        return lambda: np.asarray(codes, np.uint8)

    def metadata(self):
        return self._sim.metadata()

    def close(self):
        pass


def child(args) -> dict:
    """One sweep in this process over its devices (`--path`: mesh, per_device or unsharded)."""
    import jax

    from taskpose_mjx.sim import boundary, objects
    from taskpose_mjx.sim.sweep import run_sweep
    from taskpose_mjx.sim.tasks import grasp_mjx

    cfg = grasp_config(args.object, "mjx", args.impl, args.batch_size)
    t0 = time.perf_counter()
    sim = grasp_mjx.make_simulator(cfg, objects.load_object(cfg.object))
    if args.path == "per_device":
        sim = boundary.VmapSimulator(
            grasp_mjx._cell,
            sim._models[0],
            batch_size=cfg.sim.batch_size,
            steps_per_cell=sim.steps_per_cell,
            config=cfg,
            metadata=sim.metadata(),
            placement="per_device",
        )
    elif args.path == "unsharded":
        sim = Unsharded(sim, grasp_mjx._cell)
    t1 = time.perf_counter()
    sim.dispatch(np.zeros((sim.batch_size, 6)))()  # compilation
    t2 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        store = Path(tmp) / "m.zarr"
        summary = run_sweep(store, GRIDS[args.grid], sim, progress=False)
        digest = store_digest(store)
    return {
        "path": args.path,
        "devices": jax.device_count(),
        "device_kind": jax.devices()[0].device_kind,
        "impl": cfg.sim.impl,
        "batch_size": sim.batch_size,
        "setup_s": t1 - t0,
        "compile_s": t2 - t1,
        "cells": summary.computed,
        "wall_s": summary.wall_s,
        "cells_per_s": summary.cells_per_s,
        "env_steps_per_s": summary.env_steps_per_s,
        "success": summary.success,
        "digest": digest,
    }


def run_child(args, devices: int, path: str) -> dict:
    env = dict(os.environ)
    batch = args.batch_size * (devices if args.batch_per_device else 1)
    if args.platform == "cpu":
        flags = [f for f in env.get("XLA_FLAGS", "").split() if "device_count" not in f]
        env["XLA_FLAGS"] = " ".join([*flags, f"--xla_force_host_platform_device_count={devices}"])
        env["JAX_PLATFORMS"] = "cpu"
    else:
        env["CUDA_VISIBLE_DEVICES"] = ",".join(str(i) for i in range(devices))
    command = [sys.executable, __file__, "_child", "--path", path]
    for key in ("object", "impl", "grid"):
        command += [f"--{key}", str(getattr(args, key))]
    command += ["--batch-size", str(batch)]
    out = subprocess.run(command, env=env, capture_output=True, text=True)
    if out.returncode:
        return {"path": path, "devices": devices, "error": out.stderr[-2000:]}
    row = json.loads(out.stdout.strip().splitlines()[-1])
    print(json.dumps(row), flush=True)
    return row


class Instant:
    """A simulator without physics: codes from the errors at once (the host's share alone)."""

    def __init__(self, batch_size: int):
        self.batch_size, self.steps_per_cell, self.config = batch_size, 1, {"task": "instant"}

    def dispatch(self, errors):
        codes = np.where(np.abs(errors[:, 5]) < 0.5, 2, 1).astype(np.uint8)
        return lambda: codes

    def metadata(self):
        return {"task": {"name": "instant"}}

    def close(self):
        pass


def host_rows(args) -> list[dict]:
    """`run_sweep` with the instant simulator: wall and CPU time of the runner and the store."""
    from taskpose_mjx.sim.sweep import run_sweep

    with tempfile.TemporaryDirectory() as tmp:
        cpu = time.process_time()
        summary = run_sweep(
            Path(tmp) / "m.zarr", GRIDS[args.grid], Instant(args.batch_size), progress=False
        )
        row = _row("host", 1, 0.0, summary, Path(tmp) / "m.zarr")
    return [{**row, "cpu_s": time.process_time() - cpu}]


def ray_rows(args) -> list[dict]:
    """Ray with 1..N local CPU workers (native, one core each) against the process pool."""
    import ray

    from taskpose_mjx.sim import tasks
    from taskpose_mjx.sim.launchers import ray as ray_launcher
    from taskpose_mjx.sim.sweep import run_sweep

    grid, rows = GRIDS[args.grid], []
    for workers in (int(w) for w in args.workers.split(",")):
        cfg = grasp_config(args.object, "native", "auto", args.batch_size, workers)
        with tempfile.TemporaryDirectory() as tmp:
            sim = tasks.get("grasp").make_simulator(cfg)
            t0 = time.perf_counter()
            sim.dispatch(np.zeros((sim.batch_size, 6)))()  # the pool's start
            warm = time.perf_counter() - t0
            summary = run_sweep(Path(tmp) / "pool.zarr", grid, sim, progress=False)
            sim.close()
            rows.append(_row("pool", workers, warm, summary, Path(tmp) / "pool.zarr"))
            t0 = time.perf_counter()
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
            warm = time.perf_counter() - t0
            try:
                summary = ray_launcher.run(
                    Path(tmp) / "ray.zarr",
                    grid,
                    tasks.get("grasp"),
                    [cfg],
                    launcher=ray_launcher.RayConfig(cpus_per_unit=1),
                    progress=False,
                )
            finally:
                ray.shutdown()
            rows.append(_row("ray", workers, warm, summary, Path(tmp) / "ray.zarr"))
    return rows


def _row(path: str, workers: int, warm: float, summary, store: Path) -> dict:
    row = {
        "path": path,
        "workers": workers,
        "warmup_s": warm,
        "cells": summary.computed,
        "wall_s": summary.wall_s,
        "cells_per_s": summary.cells_per_s,
        "env_steps_per_s": summary.env_steps_per_s,
        "success": summary.success,
        "digest": store_digest(store),
    }
    print(json.dumps(row), flush=True)
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", choices=["devices", "one-gpu", "ray", "host", "_child"])
    parser.add_argument("--out", type=Path)
    parser.add_argument("--platform", choices=["cpu", "gpu"], default="cpu")
    parser.add_argument("--counts", default="1,2,4", help="device counts (devices mode)")
    parser.add_argument("--workers", default="1,2", help="Ray worker counts (ray mode)")
    parser.add_argument("--object", default="cracker_box")
    parser.add_argument("--impl", default="jax", help="jax, warp or auto (MJX modes)")
    parser.add_argument("--grid", choices=sorted(GRIDS), default=None)
    parser.add_argument("--batch-size", type=int, default=None)
    parser.add_argument(
        "--batch-per-device",
        action="store_true",
        help="--batch-size is per device: k devices sweep batches of k times it (weak scaling)",
    )
    parser.add_argument("--path", default="mesh", choices=["mesh", "per_device", "unsharded"])
    args = parser.parse_args()
    if args.mode == "_child":
        print(json.dumps(child(args)))
        return
    load = os.getloadavg()[0]
    if args.mode == "ray":
        args.grid, args.batch_size = args.grid or "slice", args.batch_size or 24
        rows = ray_rows(args)
    elif args.mode == "host":
        args.grid, args.batch_size = args.grid or "default", args.batch_size or 32768
        rows = host_rows(args)
    else:
        args.grid, args.batch_size = args.grid or "tiny", args.batch_size or 8
        if args.mode == "one-gpu":
            args.platform = "gpu"
            rows = [run_child(args, 1, p) for p in ("unsharded", "mesh")]
        else:
            counts = [int(c) for c in args.counts.split(",")]
            rows = [run_child(args, k, "mesh") for k in counts]
            rows.append(run_child(args, counts[-1], "per_device"))
    digests = {r.get("digest") for r in rows}
    result = {
        "mode": args.mode,
        "grid": args.grid,
        "grid_shape": list(GRIDS[args.grid].shape),
        "object": args.object,
        "batch_size": args.batch_size,
        "batch_per_device": args.batch_per_device,
        "host": platform.node(),
        "cpus": os.cpu_count(),
        "load_start": load,
        "load_end": os.getloadavg()[0],
        "same_store_bytes": len(digests) == 1 and None not in digests,
        "rows": rows,
    }
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps({k: v for k, v in result.items() if k != "rows"}))


if __name__ == "__main__":
    main()
