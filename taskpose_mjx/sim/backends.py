"""Which backend runs a sweep, on which device, with how many cells per batch (`sim=auto`).

`sim.backend: auto` (the grasp task's default) resolves to MJX `impl=warp` when JAX sees an NVIDIA
GPU and MuJoCo Warp imports, and to native MuJoCo on every CPU core otherwise; MJX `impl=jax` runs
only when asked for (`sim=mjx sim.impl=jax`). The choice is made once, where the config is
resolved (so a store's hash names the backend that wrote it). `sim.batch_size: 0` leaves the batch
size to the simulator: from the GPU's free memory for MJX, from the pool size for native. The batch
size is an execution setting: no outcome depends on it, and a store's hash does not cover it.

The device query (`query_gpu`) is the one place that asks JAX about GPUs; tests replace it.
"""

import dataclasses
import importlib.util
import os

from taskpose_mjx.sim import quiet

AUTO = 0  # `sim.batch_size` (and `sim.workers`) value meaning "choose for this machine"

# MJX warp: the fastest batch measured on one H100 (BENCHMARKS.md: 9.85 M env-steps/s at 32,768
# against 5.5 M at 8,192); larger batches were not faster there.
GPU_MAX_BATCH = 32_768
GPU_MIN_BATCH = 1_024
# Device memory one warp environment of the grasp scene takes, all buffers of a batch included:
# (13,563 - 4,217) MiB over (32,768 - 8,192) environments on one H100 (nvidia-smi, BENCHMARKS.md),
# at sim.njmax = 256. It grows with the constraint rows allocated per environment.
GPU_BYTES_PER_ENV = 400 * 2**10
GPU_MEMORY_SHARE = 0.8  # of the free memory: XLA's own workspace needs the rest
# MJX jax on the CPU (only when asked): a batch is slow (tens of ms of CPU per cell), so a small
# one keeps the progress bar moving; it runs as slices jaxlib can factorise (boundary.py).
CPU_MJX_BATCH = 256
# Native: cells per worker per dispatch. The pool splits a batch into four chunks per worker, so
# each chunk holds eight cells: enough to amortise a chunk's pickling, few enough to balance.
NATIVE_CELLS_PER_WORKER = 32


@dataclasses.dataclass(frozen=True)
class Gpu:
    """An NVIDIA GPU that JAX sees.

    Attributes:
      name: its device kind, e.g. "NVIDIA H100 80GB HBM3".
      free_bytes: memory JAX can still allocate on it (None when the device does not say).
    """

    name: str
    free_bytes: int | None


def query_gpu() -> Gpu | None:
    """The first CUDA device JAX sees, with its free memory; None on a machine without one."""
    quiet.silence_jax_probing()
    import jax

    device = None
    for platform in ("cuda", "gpu"):  # "gpu" also names ROCm: kept only for an NVIDIA device
        try:
            device = jax.devices(platform)[0]
        except RuntimeError:  # no such backend: no GPU, no CUDA jaxlib, or no driver
            continue
        if platform == "cuda" or "nvidia" in device.device_kind.lower():
            break
        device = None
    if device is None:
        return None
    stats = device.memory_stats() or {}
    free = None
    if "bytes_limit" in stats:
        free = int(stats["bytes_limit"]) - int(stats.get("bytes_in_use", 0))
    return Gpu(device.device_kind, free)


def warp_available() -> bool:
    """Whether MJX's warp implementation can run here (warp-lang and mujoco_warp import)."""
    if importlib.util.find_spec("warp") is None:
        return False
    try:
        import mujoco_warp  # noqa: F401
    except ImportError:
        return False
    return True


def resolve(backend: str, impl: str) -> tuple[str, str]:
    """The backend and MJX implementation that run, `auto` decided.

    Args:
      backend: `auto`, `mjx` or `native`.
      impl: the MJX implementation, `auto`, `jax` or `warp` (unchanged for native).

    Returns:
      `(backend, impl)`: `auto` with impl `auto` becomes (`mjx`, `warp`) on an NVIDIA GPU with
      MuJoCo Warp, else (`native`, `auto`); `auto` with impl jax or warp becomes MJX with it; `mjx`
      with impl `auto` becomes warp on such a GPU, else jax.
    """
    if backend == "auto":
        if impl != "auto":  # an MJX implementation named: MJX, as asked
            return "mjx", impl
        if query_gpu() is not None and warp_available():
            return "mjx", "warp"
        return "native", impl
    if backend == "mjx" and impl == "auto":
        return "mjx", "warp" if query_gpu() is not None and warp_available() else "jax"
    return backend, impl


def mjx_batch_size(impl: str, njmax: int) -> int:
    """The batch size of an MJX simulator whose config leaves it to the machine.

    On a GPU, the largest power of two whose environments fit `GPU_MEMORY_SHARE` of the free
    memory, between `GPU_MIN_BATCH` and `GPU_MAX_BATCH`; on the CPU, `CPU_MJX_BATCH`.

    Args:
      impl: `jax` or `warp`.
      njmax: constraint rows allocated per environment (`sim.njmax`).
    """
    gpu = query_gpu()
    if gpu is None:
        return CPU_MJX_BATCH
    if gpu.free_bytes is None:
        return GPU_MAX_BATCH if impl == "warp" else GPU_MIN_BATCH
    per_env = GPU_BYTES_PER_ENV * max(1.0, njmax / 256)
    fits = int(GPU_MEMORY_SHARE * gpu.free_bytes // per_env)
    batch = 1 << max(fits, 1).bit_length() - 1
    return max(GPU_MIN_BATCH, min(GPU_MAX_BATCH, batch))


def workers(requested: int) -> int:
    """Pool size: `requested`, or every core this process may run on when it is `AUTO`."""
    if requested:
        return int(requested)
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def native_batch_size(pool_workers: int) -> int:
    """The batch size of a native pool of `pool_workers` whose config leaves it to the machine."""
    return NATIVE_CELLS_PER_WORKER * pool_workers


def describe(backend: str, impl: str) -> str:
    """How a resolved backend reads in the start line, e.g. "MJX warp" or "native MuJoCo"."""
    if backend == "mjx":
        return f"MJX {impl}"
    if backend == "native":
        return "native MuJoCo"
    return {"jax": "JAX"}.get(backend, backend)
