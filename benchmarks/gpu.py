"""The sweep and scorer on one device, measured against native MuJoCo in the same run.

Installs nothing; runs on any device (on a CPU it is slow, so pass small sizes). Per object:
native MuJoCo on all host cores over a sample of default-grid cells, MJX (impl auto: warp on an
NVIDIA GPU) at several batch sizes with compile time apart, the confusion matrix of MJX against
native on the same cells, and optionally the whole default grid swept into a store, end to end.
Prints a markdown table last and writes it (and a JSON of every number) to --out.

    python benchmarks/gpu.py --mesh-dir ../shared/ycb --batch-sizes 8192 32768 --full-grid
"""

import argparse
import dataclasses
import importlib.resources
import json
import math
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import jax
import numpy as np
import yaml

from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.sim import boundary, objects
from taskpose_mjx.sim.sweep import run_sweep
from taskpose_mjx.sim.tasks import grasp


def default_grid() -> ErrorGrid:
    conf = importlib.resources.files("taskpose_mjx.conf") / "grid" / "grasp.yaml"
    return ErrorGrid(**yaml.safe_load(conf.read_text()))


def object_config(name: str, mesh_dir: Path | None) -> objects.ObjectConfig:
    cfg = objects.default_config(name)
    if mesh_dir is not None:
        cfg = dataclasses.replace(cfg, mesh=str(mesh_dir / objects.YCB_IDS[name] / "textured.obj"))
    return cfg


def gpu_memory_used_mib() -> float | None:
    try:
        out = subprocess.run(
            ["nvidia-smi", "--query-gpu=memory.used", "--format=csv,noheader,nounits"],
            capture_output=True,
            text=True,
            check=True,
        )
        return float(out.stdout.split()[0])
    except (OSError, subprocess.CalledProcessError, ValueError, IndexError):
        return None


def run_batches(sim, errors: np.ndarray) -> tuple[np.ndarray, float]:
    """Codes of `errors` (`boundary.run_batches`) and the wall time."""
    t0 = time.perf_counter()
    codes = boundary.run_batches(sim, errors)
    return codes, time.perf_counter() - t0


def confusion(a: np.ndarray, b: np.ndarray) -> list[list[int]]:
    """4x4 counts: rows codes of `a` (1..4), columns codes of `b`."""
    m = np.zeros((4, 4), int)
    np.add.at(m, (a.astype(int) - 1, b.astype(int) - 1), 1)
    return m.tolist()


def measure_object(name: str, args, grid: ErrorGrid, rng: np.random.Generator) -> dict:
    cfg = grasp.default_config(name)
    cfg = dataclasses.replace(cfg, object=object_config(name, args.mesh_dir))
    t0 = time.perf_counter()
    obj = objects.load_object(cfg.object)
    row = {"object": name, "hulls": len(obj.hulls), "load_s": time.perf_counter() - t0}
    cells = rng.choice(grid.size, size=args.native_cells, replace=False)
    errors = grid.errors(cells)

    native_cfg = dataclasses.replace(
        cfg, sim=dataclasses.replace(cfg.sim, backend="native", batch_size=len(errors))
    )
    native = grasp.make_simulator(native_cfg, obj)
    run_batches(native, errors)  # the first run starts the workers and builds their models
    native_codes, native_s = run_batches(native, errors)
    native.close()
    steps = native.steps_per_cell
    row.update(
        workers=native.workers,
        steps_per_cell=steps,
        native_env_steps_s=len(errors) * steps / native_s,
    )

    row["mjx"] = []
    for b in args.batch_sizes:
        mjx_cfg = dataclasses.replace(
            cfg, sim=dataclasses.replace(cfg.sim, backend="mjx", batch_size=b)
        )
        sim = grasp.make_simulator(mjx_cfg, obj)
        reps = max(1, math.ceil(len(errors) / b))
        padded = np.resize(errors, (reps * b, 6))
        t0 = time.perf_counter()
        first, _ = run_batches(sim, padded[:b])
        compile_s = time.perf_counter() - t0
        codes, run_s = run_batches(sim, np.resize(errors, (max(2, reps) * b, 6)))
        rate = len(codes) * steps / run_s
        entry = {
            "impl": sim.config.sim.impl,
            "batch": b,
            "compile_s": compile_s,
            "env_steps_s": rate,
            "gpu_mem_mib": gpu_memory_used_mib(),
        }
        agree = codes[: len(errors)] == native_codes
        entry["agree"] = float(agree.mean())
        entry["confusion_mjx_vs_native"] = confusion(codes[: len(errors)], native_codes)
        row["mjx"].append(entry)
        print(json.dumps({"object": name, **entry}), flush=True)
        sim.close()

    best = max(row["mjx"], key=lambda e: e["env_steps_s"])
    row["speedup"] = best["env_steps_s"] / row["native_env_steps_s"]
    if args.full_grid:
        full_cfg = dataclasses.replace(
            cfg, sim=dataclasses.replace(cfg.sim, backend="mjx", batch_size=best["batch"])
        )
        store = Path(args.store_dir) / f"{name}.zarr"
        shutil.rmtree(store, ignore_errors=True)
        sim = grasp.make_simulator(full_cfg, obj)
        summary = run_sweep(store, grid, sim, progress=False)
        row["full_grid"] = dataclasses.asdict(summary)
        print(json.dumps({"object": name, "full_grid": row["full_grid"]}), flush=True)
    return row


def table(rows: list[dict], device: str) -> str:
    lines = [
        f"Device: {device}; jax {jax.__version__}; host cores {os.cpu_count()}",
        "",
        "| object | hulls | native env-steps/s | impl | batch | compile (s) | env-steps/s | x native "
        "| agree | full grid wall (s) | full grid env-steps/s |",
        "| --- | ---: | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        full = r.get("full_grid")
        for e in r["mjx"]:
            fw = f"{full['wall_s']:.1f}" if full else "-"
            fr = f"{full['env_steps_per_s']:.3g}" if full else "-"
            lines.append(
                f"| {r['object']} | {r['hulls']} | {r['native_env_steps_s']:.3g} | {e['impl']} "
                f"| {e['batch']} | {e['compile_s']:.1f} | {e['env_steps_s']:.3g} "
                f"| {e['env_steps_s'] / r['native_env_steps_s']:.1f} | {e['agree']:.3f} | {fw} | {fr} |"
            )
    return "\n".join(lines)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--objects", nargs="+", default=list(objects.PROCEDURAL_OBJECTS))
    p.add_argument("--mesh-dir", type=Path, default=None, help="YCB folder; else procedural")
    p.add_argument("--batch-sizes", type=int, nargs="+", default=[4096, 16384, 32768])
    p.add_argument("--native-cells", type=int, default=2048)
    p.add_argument("--full-grid", action="store_true", help="sweep the default grid per object")
    p.add_argument("--store-dir", default=tempfile.gettempdir())
    p.add_argument("--out", type=Path, default=Path(os.environ.get("OUT", ".")))
    args = p.parse_args()
    grid = default_grid()
    rng = np.random.default_rng(0)
    device = f"{jax.devices()[0].device_kind} ({jax.default_backend()})"
    rows = []
    for name in args.objects:
        rows.append(measure_object(name, args, grid, rng))
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "gpu_benchmark.json").write_text(json.dumps({"device": device, "rows": rows}))
    text = table(rows, device)
    (args.out / "gpu_benchmark.md").write_text(text + "\n")
    print("\n" + text)


if __name__ == "__main__":
    main()
