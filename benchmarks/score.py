"""Times both scorers on JAX's default device and writes the raw numbers as JSON.

- dense `success_probability` at 1e3..1e7 samples (default grasp grid), without and with
  `p_thres`; with `--variants`, every candidate kernel of `score_variants.py` side by side;
- 1,024 estimates x 10 K samples, vmapped;
- the factored `success_probability_rotation_set`, T = 100 translations x R = 191,808 rotations
  (PoseRBPF's codebook size), shared and per-translation probabilities, without and with
  `p_thres`, on the default grasp grid and on a 5-degree rotation grid (as many rotation cells as
  rotations), after a check against the dense scorer on materialised poses;
- plain numpy (the straightforward version) up to `--numpy-max-exp`.

Compile time is reported apart. `call` is the median of `--repeats` calls, each blocked on;
`stream` is the time per call of back-to-back calls (JAX dispatches asynchronously), the median
of five rounds: the device's sustained rate, from which bytes/s are computed, against the
device's nominal memory bandwidth (by name) and the read bandwidth measured here (a sum over
1 GiB). Bytes are those of the inputs that must be streamed (for the dense kernel, samples as
stored, 64 B, and weights, 4 B, per sample; the kernels read 48 B of each pose, but the fourth
row shares the third row's 32-byte memory sector). Prints markdown tables last.

    python benchmarks/score.py [--variants] [--out RESULTS.json] [--repeats 50]
        [--max-exp 7] [--numpy-max-exp 6] [--skip-factored] [--skip-batch]
"""

import argparse
import functools
import json
import math
import os
import platform
import statistics
import sys
import time
import traceback
from pathlib import Path

import jax
import jax.numpy as jp
import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).parent))
import score_variants  # noqa: E402

from taskpose_mjx import (  # noqa: E402
    ErrorGrid,
    success_probability,
    success_probability_rotation_set,
)
from taskpose_mjx.core.distributions import from_rotation_set  # noqa: E402
from taskpose_mjx.core.rotation_set import _kernel as factored_kernel  # noqa: E402

GRASP_GRID = ErrorGrid((0.03,) * 3, 0.01, (math.pi / 3, math.pi / 3, math.pi), math.pi / 12)
# 5 degrees: 72 x 37 x 72 = 191,808 rotation cells, as many as PoseRBPF's codebook has rotations.
FINE_GRID = ErrorGrid((0.01,) * 3, 0.01, (math.pi, math.pi / 2, math.pi), math.pi / 36)
P_THRES = 1e-5
# Nominal memory bandwidth (bytes/s) by device name, first match wins.
NOMINAL_BANDWIDTH = (
    ("H200", 4.8e12),
    ("GH200", 4.0e12),
    ("H100 NVL", 3.9e12),
    ("H100 PCIe", 2.0e12),
    ("H100", 3.35e12),  # SXM, "NVIDIA H100 80GB HBM3"
    ("A100-SXM4-80GB", 2.039e12),
    ("A100 80GB PCIe", 1.935e12),
    ("A100", 1.555e12),
    ("L40S", 0.864e12),
    ("L4", 0.3e12),
)


def nominal_bandwidth(kind: str) -> float | None:
    for name, bw in NOMINAL_BANDWIDTH:
        if name in kind:
            return bw
    return None


def numpy_probability(acceptance, grid, estimate, samples, weights):
    """The straightforward version: inverse, matmul, scipy Euler, rounding, bincount."""
    err = np.linalg.inv(estimate) @ samples
    v = np.concatenate([err[:, :3, 3], Rotation.from_matrix(err[:, :3, :3]).as_euler("xyz")], 1)
    flat, inside = np.zeros(len(v), np.int64), np.ones(len(v), bool)
    for a in range(6):
        k = np.round((v[:, a] - grid.starts[a]) / grid.steps[a]).astype(np.int64)
        if grid.periodic[a]:
            k %= grid.shape[a]
        else:
            inside &= (k >= 0) & (k < grid.shape[a])
            k = np.clip(k, 0, grid.shape[a] - 1)
        flat = flat * grid.shape[a] + k
    hist = np.bincount(flat[inside], weights[inside], minlength=grid.size) / weights.sum()
    return float(hist @ acceptance.reshape(-1))


def random_estimate(rng):
    est = np.eye(4, dtype=np.float32)
    est[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    est[:3, 3] = rng.normal(size=3) * 0.3
    return est


def make_case(n, rng):
    """An estimate and n samples around it (rotations 0.3 rad, translations 1 cm), weights."""
    est = random_estimate(rng)
    samples = np.tile(np.eye(4, dtype=np.float32), (n, 1, 1))
    rot = Rotation.from_rotvec(rng.normal(size=(n, 3)) * 0.3).as_matrix()
    samples[:, :3, :3] = est[:3, :3] @ rot
    samples[:, :3, 3] = est[:3, 3] + rng.normal(size=(n, 3)) * 0.01
    return est, samples, rng.random(n).astype(np.float32)


def make_rotation_set(n_t, n_r, rng):
    """A random codebook, translations around the estimate, peaked shared and per-row probs."""
    est = random_estimate(rng)
    rots = Rotation.random(n_r, random_state=rng).as_matrix().astype(np.float32)
    trans = (est[:3, 3] + rng.normal(size=(n_t, 3)) * 0.01).astype(np.float32)
    # Mass concentrated near the estimate's rotation, as a tracker's posterior is.
    angle = Rotation.from_matrix(np.swapaxes(rots, 1, 2) @ est[:3, :3]).magnitude()
    shared = np.exp(-((angle / 0.3) ** 2)).astype(np.float32)
    per_row = (shared[None, :] * rng.random((n_t, n_r)) ** 2).astype(np.float32)
    return est, rots, shared, per_row, trans, rng.random(n_t).astype(np.float32)


def timed(f, *args, repeats):
    """(compile_s, result, call_s median of `repeats` blocked calls, stream_s per call, cpu_s).

    `cpu_s` is the process's CPU time per blocked call (all threads): on a shared machine it
    says how much work a call is, where wall time also says how busy the machine was.
    """
    t0 = time.perf_counter()
    result = float(jax.block_until_ready(f(*args)))
    compile_s = time.perf_counter() - t0
    calls, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        jax.block_until_ready(f(*args))
        calls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    call_s = statistics.median(calls)
    n_stream = int(min(max(5, 0.3 / max(call_s, 1e-6)), 4 * repeats))
    rounds = []
    for _ in range(5):
        t0 = time.perf_counter()
        out = [f(*args) for _ in range(n_stream)]
        jax.block_until_ready(out)
        rounds.append((time.perf_counter() - t0) / n_stream)
    return compile_s, result, call_s, statistics.median(rounds), statistics.median(cpus)


def read_bandwidth(platform_name: str) -> float:
    """Bytes/s of a jitted sum over a large float32 array (1 GiB on GPUs, 256 MiB on CPUs)."""
    n = (1 << 28) if platform_name == "gpu" else (1 << 26)
    x = jp.ones((n,), jp.float32)
    f = jax.jit(jp.sum)
    stream = timed(f, x, repeats=10)[3]
    del x
    return 4 * n / stream


def row(kind, name, n, cut, t, nbytes, device, extra=None):
    compile_s, p, call_s, stream_s, cpu_s = t
    rate = nbytes / stream_s
    out = {
        "kind": kind,
        "variant": name,
        "n": n,
        "p_thres": P_THRES if cut else 0.0,
        "compile_s": compile_s,
        "call_ms": call_s * 1e3,
        "stream_ms": stream_s * 1e3,
        "cpu_ms": cpu_s * 1e3,
        "bytes": nbytes,
        "bytes_per_s": rate,
        "nominal_fraction": rate / device["nominal_bandwidth"]
        if device["nominal_bandwidth"]
        else None,
        "measured_fraction": rate / device["measured_read_bandwidth"],
        "p": p,
    }
    out.update(extra or {})
    return out


def bench_dense(args, device, variants, rng, results, save):
    """Every variant at every size; variants in turn (XLA first), saving after each, so that a
    candidate that crashes the process (a Triton build, say) leaves the others' numbers."""
    grid = GRASP_GRID
    acc = jp.asarray(rng.random(grid.shape) < 0.5)
    acc_np = np.asarray(acc, np.float64)
    cases = {}
    for e in range(3, args.max_exp + 1):
        est, samples, w = make_case(10**e, rng)
        cases[10**e] = (est, samples, w, *(jax.device_put(x) for x in (est, samples, w)))
    for n, (est, samples, w, *_) in cases.items():
        if n > 10**args.numpy_max_exp:
            break
        times = []
        for _ in range(max(3, min(args.repeats, 10))):
            t0 = time.perf_counter()
            p_np = numpy_probability(acc_np, grid, est, samples, w)
            times.append(time.perf_counter() - t0)
        results["numpy"].append({"n": n, "ms": statistics.median(times) * 1e3, "p": p_np})
        print(f"numpy n={n:>10,} {statistics.median(times) * 1e3:.1f} ms  P={p_np:.5f}")
    first = {}
    for name in variants:
        f = score_variants.VARIANTS[name]
        for n, (_, samples, w, est_d, s_d, w_d) in cases.items():
            for cut in (False, True):
                if cut and name in score_variants.GATHER_ONLY:
                    continue
                try:
                    t = timed(f, acc, grid, est_d, s_d, w_d, P_THRES, cut, repeats=args.repeats)
                except Exception as err:  # a candidate that does not build here is recorded
                    results["errors"].append(
                        {"variant": name, "n": n, "cut": cut, "error": repr(err)[:2000]}
                    )
                    traceback.print_exc()
                    continue
                first.setdefault((n, cut), t[1])
                r = row("dense", name, n, cut, t, samples.nbytes + w.nbytes, device)
                r["diff_to_first"] = abs(t[1] - first[n, cut])
                results["dense"].append(r)
                print(
                    f"dense {name:>14} n={n:>10,} cut={cut!s:5} compile {t[0]:6.2f} s  "
                    f"call {t[2] * 1e3:8.3f} ms  stream {t[3] * 1e3:8.3f} ms  "
                    f"{r['bytes_per_s'] / 1e9:7.1f} GB/s  P={t[1]:.5f}",
                    flush=True,
                )
        save()


def bench_batch(args, device, variants, rng, results, save):
    grid = GRASP_GRID
    acc = jp.asarray(rng.random(grid.shape) < 0.5)
    est, samples, w = make_case(10_000, rng)
    nudge = Rotation.from_rotvec(rng.normal(size=(1024, 3)) * 0.05).as_matrix()
    ests = np.tile(est, (1024, 1, 1))
    ests[:, :3, :3] = est[:3, :3] @ nudge
    ests_d, s_d, w_d = (jax.device_put(x) for x in (ests, samples, w))
    first = None
    for name in variants:
        f = score_variants.VARIANTS[name]

        def score(e, f=f):
            return f(acc, grid, e, s_d, w_d, 0.0, False)

        batched = jax.jit(jax.vmap(score))

        def total(e, batched=batched):
            return jp.mean(batched(e))  # one float back; the vector is what a caller gets

        try:
            t = timed(jax.jit(total), ests_d, repeats=args.repeats)
        except Exception as err:
            results["errors"].append({"variant": name, "batch": True, "error": repr(err)[:2000]})
            traceback.print_exc()
            continue
        first = t[1] if first is None else first
        r = row("batch", name, 1024 * 10_000, False, t, samples.nbytes + w.nbytes, device)
        r.update(estimates=1024, samples=10_000, diff_to_first=abs(t[1] - first))
        results["batch"].append(r)
        print(
            f"batch {name:>14} 1,024 x 10 K: call {t[2] * 1e3:8.3f} ms  "
            f"stream {t[3] * 1e3:8.3f} ms  ({1024e4 / t[3] / 1e9:.1f} G scores/s)",
            flush=True,
        )
        save()


def bench_factored(args, device, rng, results):
    # Agreement with the dense scorer on materialised poses, at a size where they fit.
    est, rots, shared, per_row, trans, tw = make_rotation_set(100, 2000, rng)
    kernel = jax.jit(success_probability, static_argnums=1)
    for grid_name, grid in (("grasp", GRASP_GRID), ("fine", FINE_GRID)):
        acc = jp.asarray(rng.random(grid.shape) < 0.5)
        for probs_name, probs in (("shared", shared), ("per_translation", per_row)):
            samples, weights = from_rotation_set(rots, probs, trans, tw)
            for cut in (False, True):
                p_thres = P_THRES if cut else 0.0
                dense = float(kernel(acc, grid, est, samples, weights, p_thres))
                factored = float(
                    success_probability_rotation_set(
                        acc, grid, est, rots, probs, trans, tw, p_thres
                    )
                )
                results["factored_check"].append(
                    {
                        "grid": grid_name,
                        "probs": probs_name,
                        "p_thres": p_thres,
                        "T": 100,
                        "R": 2000,
                        "dense": dense,
                        "factored": factored,
                        "diff": abs(dense - factored),
                    }
                )
                print(
                    f"check {grid_name:>5} {probs_name:>15} cut={cut!s:5} dense {dense:.6f} "
                    f"factored {factored:.6f} diff {abs(dense - factored):.1e}"
                )
    n_t, n_r = 100, 191_808
    est, rots, shared, per_row, trans, tw = make_rotation_set(n_t, n_r, rng)
    d = [jax.device_put(x) for x in (est, rots, shared, per_row, trans, tw)]
    est_d, rots_d, shared_d, per_d, trans_d, tw_d = d
    # `rows`: the package's (T, R) loops over batches of rows (lax.map); `fused` the same as one
    # vmapped expression, which XLA may fuse with the per-rotation arithmetic (slow on the CPU).
    forms = ("rows", "fused") if args.variants else ("rows",)
    for grid_name, grid in (("grasp", GRASP_GRID), ("fine", FINE_GRID)):
        acc = jp.asarray(rng.random(grid.shape) < 0.5)
        for probs_name, probs in (("shared", shared_d), ("per_translation", per_d)):
            for cut in (False, True):
                for form in forms:
                    if form == "fused" and probs_name == "shared":
                        continue  # shared rows have no (T, R) loop on these grids
                    nbytes = rots.nbytes + probs.nbytes + trans.nbytes + tw.nbytes
                    args_f = (acc, grid, est_d, rots_d, probs, trans_d, tw_d, P_THRES, cut)
                    kernel = functools.partial(factored_kernel, row_loop=form == "rows")
                    try:
                        t = timed(kernel, *args_f, repeats=args.repeats)
                    except Exception as err:
                        results["errors"].append(
                            {
                                "factored": (grid_name, probs_name, cut, form),
                                "error": repr(err)[:2000],
                            }
                        )
                        traceback.print_exc()
                        continue
                    r = row("factored", form, n_t * n_r, cut, t, nbytes, device)
                    r.update(grid=grid_name, probs=probs_name, T=n_t, R=n_r)
                    results["factored"].append(r)
                    print(
                        f"factored {form:>5} {grid_name:>5} {probs_name:>15} cut={cut!s:5} "
                        f"compile {t[0]:6.2f} s  call {t[2] * 1e3:8.3f} ms  "
                        f"stream {t[3] * 1e3:8.3f} ms  P={t[1]:.5f}",
                        flush=True,
                    )


def print_tables(results):
    dev = results["device"]
    print(
        f"\nDevice: {dev['kind']} ({dev['platform']}); jax {dev['jax']}; nominal bandwidth "
        f"{(dev['nominal_bandwidth'] or float('nan')) / 1e12:.2f} TB/s, measured read "
        f"{dev['measured_read_bandwidth'] / 1e12:.3f} TB/s\n"
    )
    print(
        "| kernel | samples | p_thres | compile (s) | call (ms) | stream (ms) | CPU time (ms) "
        "| GB/s | of nominal | P |"
    )
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in results["dense"] + results["batch"]:
        frac = r["nominal_fraction"]
        name = r["variant"] + (" (vmap 1,024 x 10 K)" if r["kind"] == "batch" else "")
        print(
            f"| {name} | {r['n']:,} | {r['p_thres']:g} | {r['compile_s']:.2f} | "
            f"{r['call_ms']:.3f} | {r['stream_ms']:.3f} | {r['cpu_ms']:.3f} | "
            f"{r['bytes_per_s'] / 1e9:.1f} | {'-' if frac is None else f'{frac:.0%}'} | "
            f"{r['p']:.5f} |"
        )
    for r in results["dense"] + results["batch"]:
        if r["diff_to_first"] > 1e-4:  # a candidate that gives another answer is no candidate
            print(f"DISAGREES: {r['variant']} at {r['n']:,} p_thres {r['p_thres']:g}: {r['p']:.6f}")
    if results["numpy"]:
        print("\n| samples | numpy (ms) | P numpy |\n| ---: | ---: | ---: |")
        for r in results["numpy"]:
            print(f"| {r['n']:,} | {r['ms']:.1f} | {r['p']:.5f} |")
    if results["factored"]:
        print(
            "\n| factored (T x R) | form | grid | probabilities | p_thres | compile (s) | call (ms) |"
            " stream (ms) | CPU time (ms) | GB/s | P |"
        )
        print("| --- | --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
        for r in results["factored"]:
            print(
                f"| {r['T']} x {r['R']:,} | {r['variant']} | {r['grid']} | {r['probs']} | "
                f"{r['p_thres']:g} | "
                f"{r['compile_s']:.2f} | {r['call_ms']:.3f} | {r['stream_ms']:.3f} | "
                f"{r['cpu_ms']:.3f} | {r['bytes_per_s'] / 1e9:.1f} | {r['p']:.5f} |"
            )
        worst = max(r["diff"] for r in results["factored_check"])
        print(f"\nFactored against dense on materialised poses (100 x 2,000): max diff {worst:.1e}")
    for e in results["errors"]:
        print(f"\nERROR {e}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-exp", type=int, default=7)
    parser.add_argument("--numpy-max-exp", type=int, default=6)
    parser.add_argument("--repeats", type=int, default=50)
    parser.add_argument("--variants", action="store_true", help="all candidate dense kernels")
    parser.add_argument("--skip-batch", action="store_true")
    parser.add_argument("--skip-factored", action="store_true")
    parser.add_argument("--out", type=Path, help="write the raw results here (JSON)")
    args = parser.parse_args()
    if args.repeats < 50:
        print(f"note: --repeats {args.repeats} is below the 50 the targets are stated for")
    device = jax.devices()[0]
    names = list(score_variants.VARIANTS) if args.variants else ["package"]
    if device.platform != "gpu":
        names = [v for v in names if v not in score_variants.GPU_ONLY]
    rng = np.random.default_rng(0)
    info = {
        "kind": device.device_kind,
        "platform": device.platform,
        "jax": jax.__version__,
        "python": platform.python_version(),
        "host": platform.node(),
        "cpu_count": os.cpu_count(),
        "load_average": list(os.getloadavg()),
        "nominal_bandwidth": nominal_bandwidth(device.device_kind),
        "time": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    info["measured_read_bandwidth"] = read_bandwidth(device.platform)
    results = {
        "device": info,
        "args": vars(args) | {"out": str(args.out)},
        "variants": names,
        "dense": [],
        "numpy": [],
        "batch": [],
        "factored": [],
        "factored_check": [],
        "errors": [],
    }
    print(f"device {info['kind']} ({info['platform']}), load {info['load_average']}", flush=True)

    def save():
        if args.out:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps(results, indent=1))

    bench_dense(args, info, names, rng, results, save)
    if not args.skip_batch:
        bench_batch(args, info, names, rng, results, save)
    if not args.skip_factored:
        bench_factored(args, info, rng, results)
    results["device"]["load_average_end"] = list(os.getloadavg())
    save()
    print_tables(results)


if __name__ == "__main__":
    main()
