"""Where the default suite's MJX jax agreement test spends its time: compile against rollout.

The same computation as `test_jax_agrees_with_native_on_small_stratified_sets` (the first 20
native cells of each of failure, success and unstable of an object's stored set, one jitted
`vmap` of `grasp_mjx.measure`), timed in parts: the native reference, tracing and compiling
(`lower().compile()`), and the rollout, each as wall and CPU seconds (CPU: this process, all its
threads). With `--host-devices N` the batch is split over N XLA CPU devices with `shard_map`
(`XLA_FLAGS=--xla_force_host_platform_device_count=N`, set here before JAX starts), as the
sweep's `VmapSimulator` splits it. Writes JSON to --out.

    python benchmarks/jax_agreement_cost.py --objects cracker_box mustard_bottle
    python benchmarks/jax_agreement_cost.py --objects cracker_box --host-devices 2
    python benchmarks/jax_agreement_cost.py --objects cracker_box_real   # the YCB mesh
    python benchmarks/jax_agreement_cost.py --objects mustard_bottle --per-class 8   # fewer cells
    python benchmarks/jax_agreement_cost.py --objects cracker_box --scan-line-search   # MJX's own

`--scan-line-search` traces MJX's own line search (a scan of `ls_iterations` conds) instead of
the rollout's `while_loop` (`taskpose_mjx.sim.linesearch`), to time the two apart.

An object `<name>_real` is the real YCB mesh of `<name>` (../shared/ycb, hulls from
tests/data/coacd) with its stored set `tests/data/agreement/<name>_real.json`.
"""

import argparse
import contextlib
import json
import os
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


class Clock:
    """Wall and CPU seconds of a block."""

    def __enter__(self):
        self.wall, self.cpu = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc):
        self.wall, self.cpu = time.perf_counter() - self.wall, time.process_time() - self.cpu


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--objects", nargs="+", default=["cracker_box"])
    p.add_argument("--per-class", type=int, default=20)
    p.add_argument("--host-devices", type=int, default=1)
    p.add_argument("--scan-line-search", action="store_true")
    p.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "physics")
    args = p.parse_args()
    os.environ.setdefault("TASKPOSE_CACHE", str(ROOT / "tests" / "data" / "coacd"))
    if args.host_devices > 1:
        flags = [f for f in os.environ.get("XLA_FLAGS", "").split() if "device_count" not in f]
        flags.append(f"--xla_force_host_platform_device_count={args.host_devices}")
        os.environ["XLA_FLAGS"] = " ".join(flags)

    import jax
    import jax.numpy as jp
    import mujoco
    import numpy as np
    from jax.sharding import NamedSharding, PartitionSpec
    from jax_agreement import stored_case  # this script's folder: the same stored cells
    from mujoco import mjx

    from taskpose_mjx.outcomes import Outcome
    from taskpose_mjx.sim import boundary, linesearch
    from taskpose_mjx.sim.agreement import agreement
    from taskpose_mjx.sim.tasks import grasp, grasp_mjx, grasp_native

    if args.scan_line_search:  # what grasp_mjx.measure enters around each step, made a no-op
        linesearch.while_loop_line_search = contextlib.nullcontext
    classes = (Outcome.FAILURE, Outcome.SUCCESS, Outcome.UNSTABLE)
    rows = []
    for name in args.objects:
        errors, cfg, obj, m = stored_case(name)
        params = grasp.rollout_params(cfg, m, obj.T_og, "jax", len(errors))
        with Clock() as native_clock:
            native = [
                grasp.classify(x, cfg.task, np)
                for x in grasp_native.measure_cells(m, mujoco.MjData(m), errors, params)
            ]
        codes = np.array(native)
        take = np.concatenate([np.flatnonzero(codes == k)[: args.per_class] for k in classes])
        cells = jax.vmap(grasp_mjx.measure, in_axes=(None, 0, None))
        n = jax.device_count()
        batch = -(-len(take) // n) * n
        errs = np.concatenate([errors[take], np.repeat(errors[take][:1], batch - len(take), 0)])
        model = (
            mjx.put_model(m, impl="jax"),
            jp.asarray(errs, jp.float32),
            grasp_mjx.device_params(params),
        )
        if n > 1:
            mesh, spec = boundary.local_mesh(), PartitionSpec(boundary.BATCH_AXIS)
            cells = jax.shard_map(
                cells,
                mesh=mesh,
                in_specs=(PartitionSpec(), spec, PartitionSpec()),
                out_specs=spec,
                check_vma=False,
            )
            replicated = NamedSharding(mesh, PartitionSpec())
            model = (
                jax.device_put(model[0], replicated),
                jax.device_put(model[1], NamedSharding(mesh, spec)),
                jax.device_put(model[2], replicated),
            )
        with Clock() as compile_clock:
            compiled = jax.jit(cells).lower(*model).compile()
        with Clock() as run_clock:
            ms = compiled(*model)
            got = np.asarray(jax.vmap(lambda x, t=cfg.task: grasp.classify(x, t, jp))(ms))
        got = got[: len(take)]
        a = agreement(codes[take], got)
        row = {
            "object": name,
            "hulls": len(obj.hulls),
            "cells": int(len(take)),
            "host_devices": n,
            "steps_per_cell": len(params.back),
            "native_wall_s": native_clock.wall,
            "native_cells": len(errors),
            "compile_wall_s": compile_clock.wall,
            "compile_cpu_s": compile_clock.cpu,
            "run_wall_s": run_clock.wall,
            "run_cpu_s": run_clock.cpu,
            "recall": a["recall"],
            "kappa": a["kappa"],
            "load_1min": os.getloadavg()[0],
            "xla_flags": os.environ.get("XLA_FLAGS", ""),
            "line_search": "scan" if args.scan_line_search else "while_loop",
        }
        rows.append(row)
        print(
            f"{name} ({row['hulls']} hulls, {n} device(s)): native {native_clock.wall:.1f} s "
            f"({len(errors)} cells); compile {compile_clock.wall:.1f} s wall / "
            f"{compile_clock.cpu:.1f} s CPU; rollout of {len(take)} cells {run_clock.wall:.1f} s "
            f"wall / {run_clock.cpu:.1f} s CPU; kappa {a['kappa']:.3f}; load {row['load_1min']:.1f}",
            flush=True,
        )
    args.out.mkdir(parents=True, exist_ok=True)
    tag = "_".join(args.objects) + (f"_{args.host_devices}dev" if args.host_devices > 1 else "")
    tag += f"_{args.per_class}per_class" if args.per_class != 20 else ""
    tag += "_scan" if args.scan_line_search else ""
    (args.out / f"jax_agreement_cost_{tag}.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
