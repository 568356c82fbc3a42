"""Candidate implementations of the dense scorer, timed side by side by `score.py --variants`.

Each candidate has the signature of the package's kernel, `f(acceptance, grid, estimate, samples,
weights, p_thres, cut) -> P`, jitted with `grid` and `cut` static (no eager validation):

- `main`: the kernel as it was before the one-pass rewrite (four arctangents, each with a quotient
  used several times, weights normalised first, a histogram gathered back at every sample).
- `package`: the package's kernel (`success_probability._kernel`): `xla`, or `pallas_256_4` on
  CUDA devices for 128 K samples or more without a cut.
- `xla`: the package's XLA kernel (`success_probability._xla_kernel`).
- `xla_u8`: the same, gathering the acceptance as bytes and converting after the gather.
- `xla_rows`: the same, summing rows of 1,000 samples first (another reduction tiling).
- `pallas_B_W`: the package's Pallas kernel (`pallas_kernel.dense`, Triton backend, GPU only) with
  `B` samples per program and `W` warps: it loads the 12 entries of each sample's 3 x 4 part and
  computes error, cell and gather in registers. Its `p_thres` path is the package's; an
  atomic-add histogram version was timed too (`benchmarks/results/score_h100.json`) and gained
  little over XLA's scatter.
"""

import functools
from collections.abc import Callable

import jax
import jax.numpy as jp

from taskpose_mjx.core import pallas_kernel, se3
from taskpose_mjx.core.success_probability import _kernel as package_kernel
from taskpose_mjx.core.success_probability import _xla_kernel

VARIANTS: dict[str, Callable] = {}
# Variants that need a GPU (Pallas' Triton backend); `interpret=True` runs them on the CPU, slowly.
GPU_ONLY: set[str] = set()
# Variants whose `p_thres` path is the package's (only the gather path differs): not timed twice.
GATHER_ONLY: set[str] = {"xla_u8", "xla_rows"}


def _register(name: str, gpu_only: bool = False):
    def wrap(f):
        VARIANTS[name] = f
        if gpu_only:
            GPU_ONLY.add(name)
        return f

    return wrap


# --- main: the kernel before the one-pass rewrite ---------------------------------------------


def _main_atan2(y, x):
    ax, ay = jp.abs(x), jp.abs(y)
    hi, lo = jp.maximum(ax, ay), jp.minimum(ax, ay)
    a = lo / jp.where(hi == 0, 1.0, hi)
    upper = a > 0.41421356
    a = jp.where(upper, (a - 1.0) / (a + 1.0), a)
    z = a * a
    poly = ((8.05374449538e-2 * z - 1.38776856032e-1) * z + 1.99777106478e-1) * z - 3.33329491539e-1
    r = poly * z * a + a
    r = jp.where(upper, r + jp.pi / 4, r)
    r = jp.where(ay > ax, jp.pi / 2 - r, r)
    r = jp.where(x < 0, jp.pi - r, r)
    return jp.where(y < 0, -r, r)


def _main_relative_error(a, b):
    ra, ta = a[..., :3, :3], a[..., :3, 3]

    def rel(i, j):
        return sum(ra[..., k, i] * b[..., k, j] for k in range(3))

    t = [sum(ra[..., k, i] * (b[..., k, 3] - ta[..., k]) for k in range(3)) for i in range(3)]
    r = {ij: rel(*ij) for ij in ((0, 0), (0, 1), (1, 0), (1, 1), (2, 0), (2, 1), (2, 2))}
    cy = jp.sqrt(r[0, 0] ** 2 + r[1, 0] ** 2)
    ry = _main_atan2(-r[2, 0], cy)
    locked = cy < 1e-6
    rx_locked = _main_atan2(jp.where(ry > 0, r[0, 1], -r[0, 1]), r[1, 1])
    rx = jp.where(locked, rx_locked, _main_atan2(r[2, 1], r[2, 2]))
    rz = jp.where(locked, 0.0, _main_atan2(r[1, 0], r[0, 0]))
    return jp.stack(t + [rx, ry, rz], axis=-1)


@_register("main")
@functools.partial(jax.jit, static_argnames=("grid", "cut"))
def _main(acceptance, grid, estimate, samples, weights, p_thres, cut):
    flat, inside = grid.nearest(_main_relative_error(estimate, samples))
    n = flat.shape[0]
    w = (jp.full((n,), 1.0 / n) if weights is None else weights / jp.sum(weights)) * inside
    acc = acceptance.reshape(-1).astype(w.dtype)[flat]
    if cut:
        cell_p = jax.ops.segment_sum(w, flat, num_segments=grid.size)
        acc = jp.where(cell_p[flat] > p_thres, acc, 0.0)
    return jp.sum(w * acc)


# --- XLA ----------------------------------------------------------------------------------------

_register("package")(package_kernel)


@_register("xla")
@functools.partial(jax.jit, static_argnames=("grid", "cut"))
def _xla(acceptance, grid, estimate, samples, weights, p_thres, cut):
    return _xla_kernel(acceptance, estimate, samples, weights, p_thres, grid=grid, cut=cut)


@_register("xla_u8")
@functools.partial(jax.jit, static_argnames=("grid", "cut"))
def _xla_u8(acceptance, grid, estimate, samples, weights, p_thres, cut):
    if cut or acceptance.dtype != jp.bool_:
        return package_kernel(acceptance, grid, estimate, samples, weights, p_thres, cut)
    flat, inside = grid.nearest(se3.relative_error(estimate, samples))
    table = acceptance.reshape(-1).astype(jp.uint8)
    a = table[flat].astype(jp.float32)
    w = jp.ones(()) if weights is None else weights
    total = flat.shape[0] if weights is None else jp.sum(weights)
    return jp.sum(jp.where(inside, w * a, 0.0)) / total


@_register("xla_rows")
@functools.partial(jax.jit, static_argnames=("grid", "cut"))
def _xla_rows(acceptance, grid, estimate, samples, weights, p_thres, cut):
    n = samples.shape[0]
    if cut or n % 1000:
        return package_kernel(acceptance, grid, estimate, samples, weights, p_thres, cut)
    flat, inside = grid.nearest(se3.relative_error(estimate, samples))
    a = acceptance.reshape(-1).astype(jp.float32)[flat]
    w = jp.ones((n,)) if weights is None else weights
    part = jp.where(inside, w * a, 0.0).reshape(n // 1000, 1000)
    return jp.sum(jp.sum(part, axis=1)) / jp.sum(w.reshape(n // 1000, 1000).sum(axis=1))


# --- Pallas (Triton) ----------------------------------------------------------------------------


def _pallas_variant(block: int, num_warps: int, interpret: bool = False) -> Callable:
    @functools.partial(jax.jit, static_argnames=("grid", "cut"))
    def f(acceptance, grid, estimate, samples, weights, p_thres, cut):
        if cut:
            return package_kernel(acceptance, grid, estimate, samples, weights, p_thres, cut)
        return pallas_kernel.dense(
            acceptance,
            estimate,
            samples,
            weights,
            grid=grid,
            block=block,
            num_warps=num_warps,
            interpret=interpret,
        )

    return f


# Samples per thread = block / (32 * warps): 2, 4 and 8 (each sample keeps ~40 values live).
for _block, _warps in ((256, 4), (1024, 8), (1024, 4)):
    _register(f"pallas_{_block}_{_warps}", gpu_only=True)(_pallas_variant(_block, _warps))
    GATHER_ONLY.add(f"pallas_{_block}_{_warps}")


def interpreted(name: str) -> Callable:
    """A Pallas variant in interpret mode (runs on the CPU; for correctness checks only)."""
    block, warps = (int(x) for x in name.split("_")[1:])
    return _pallas_variant(block, warps, interpret=True)
