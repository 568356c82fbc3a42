"""The jax agreement test's computation timed in parts, by line search and XLA compiler options.

    python benchmarks/results/linesearch/bench.py OBJECT N '{"xla_option": value}' [scan]

The first N of the object's 60 small-set cells (every 60 // N-th), one `lower()`, one
`compile()` and one rollout of the vmapped `grasp_mjx.measure`, each in wall and CPU seconds of
this process; `scan` traces MJX's own line search (before `taskpose_mjx.sim.linesearch`),
otherwise the rollout's `while_loop`. Appends one JSON line to bench.jsonl beside it. The rows
of bench.jsonl ran as an ad-hoc script with the same lines in /tmp while the `while_loop` was
made (their `patch` "1" is today's default, null MJX's scan), from the repository root.
"""

import contextlib
import json
import resource
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jp
import numpy as np
from mujoco import mjx

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "tests"))
import test_grasp_mjx_vs_native as T  # noqa: E402

from taskpose_mjx.sim import linesearch, objects  # noqa: E402
from taskpose_mjx.sim.scenes import grasp as scene  # noqa: E402
from taskpose_mjx.sim.tasks import grasp, grasp_mjx  # noqa: E402


def cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def main() -> None:
    name, n, opts = sys.argv[1], int(sys.argv[2]), json.loads(sys.argv[3])
    scan = sys.argv[4:] == ["scan"]
    if scan:  # what grasp_mjx.measure enters around each step, made a no-op
        linesearch.while_loop_line_search = contextlib.nullcontext
    cfg = T._cfg(name, impl="jax")
    obj = objects.load_object(cfg.object)
    m = scene.build_model(obj, cfg.gripper, cfg.sim)
    errors, want, _ = T._small_set(name)
    errors, want = errors[:: 60 // n], want[:: 60 // n]
    params = grasp_mjx.device_params(grasp.rollout_params(cfg, m, obj.T_og, "jax", len(errors)))
    f = jax.jit(jax.vmap(grasp_mjx.measure, in_axes=(None, 0, None)), compiler_options=opts or None)
    mx = mjx.put_model(m, impl="jax")
    e = jp.asarray(errors, jp.float32)
    out = {"patch": None if scan else "1", "object": name, "n": len(errors), "opts": opts}
    t, c = time.time(), cpu()
    low = f.lower(mx, e, params)
    out["lower"] = (time.time() - t, cpu() - c)
    t, c = time.time(), cpu()
    comp = low.compile()
    out["compile"] = (time.time() - t, cpu() - c)
    t, c = time.time(), cpu()
    got = jax.block_until_ready(comp(mx, e, params))
    out["run"] = (time.time() - t, cpu() - c)
    codes = np.asarray(jax.vmap(lambda x: grasp.classify(x, cfg.task, jp))(got))
    out["codes"] = "".join(map(str, codes))
    out["rise"] = float(np.asarray(got.rise).sum())
    out["kappa"] = T.agreement(want, codes)["kappa"]
    print(json.dumps(out), flush=True)
    with open(Path(__file__).with_name("bench.jsonl"), "a") as fh:
        fh.write(json.dumps(out) + "\n")


if __name__ == "__main__":
    main()
