"""Candidate implementations of the dense scorer, timed side by side by `score.py --variants`.

Each candidate has the signature of the package's kernel, `f(acceptance, grid, estimate, samples,
weights, p_thres, cut) -> P`, jitted with `grid` and `cut` static (no eager validation):

- `main`: the kernel as it was before the one-pass rewrite (four arctangents, each with a quotient
  used several times, weights normalised first, a histogram gathered back at every sample).
- `xla`: the package's kernel (`success_probability._kernel`).
- `xla_u8`: the same, gathering the acceptance as bytes and converting after the gather.
- `xla_rows`: the same, summing rows of 1,000 samples first (another reduction tiling).
- `pallas_B_W`: a Pallas kernel (Triton backend, GPU only): one program per block of `B` samples,
  `W` warps; it loads the 12 entries of each sample's 3 x 4 part, computes error, cell and gather
  (or an atomic histogram) in registers and writes two partial sums per block.
"""

import functools
from collections.abc import Callable

import jax
import jax.numpy as jp

from taskpose_mjx.core import se3
from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.core.success_probability import _kernel as package_kernel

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

_register("xla")(package_kernel)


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


def _pallas_nearest(grid: ErrorGrid, e):
    """`ErrorGrid.nearest` with floor(x + 1/2) for round (Pallas' Triton backend has no round)."""
    flat, inside = None, None
    for a in range(6):
        k_max = grid.shape[a]
        x = (e[a] - grid.starts[a]) / grid.steps[a]
        if grid.periodic[a]:
            k = jp.floor(x + 0.5).astype(jp.int32) % k_max
            k = jp.where(k < 0, k + k_max, k)
        else:
            k = jp.floor(jp.clip(x, -1.0, k_max) + 0.5).astype(jp.int32)
            ok = (k >= 0) & (k < k_max)
            inside = ok if inside is None else inside & ok
            k = jp.clip(k, 0, k_max - 1)
        flat = k if flat is None else flat * k_max + k
    if inside is None:
        inside = jp.ones(flat.shape, bool)
    return flat, inside


def pallas_dense(
    acceptance,
    grid,
    estimate,
    samples,
    weights,
    p_thres,
    cut,
    *,
    block: int,
    num_warps: int,
    interpret: bool = False,
):
    """The dense scorer as one Pallas kernel over blocks of samples (plus a grid-space dot)."""
    from jax.experimental import pallas as pl
    from jax.experimental.pallas import triton as plgpu

    n = samples.shape[0]
    n_blocks = pl.cdiv(n, block)
    has_w = weights is not None
    flat_samples = samples.reshape(n * 16)
    est = jp.asarray(estimate, jp.float32).reshape(16)
    table = acceptance.reshape(-1).astype(jp.float32)

    # `hist_in` and `hist_ref` are one buffer (aliased): zeros in, the histogram out.
    def body(est_ref, s_ref, w_ref, tab_ref, hist_in, hist_ref, num_ref, den_ref):
        pid = pl.program_id(0)
        rows = pid * block + jax.lax.broadcasted_iota(jp.int32, (block,), 0)
        valid = rows < n
        rows = jp.where(valid, rows, 0)
        b = {
            (i, j): plgpu.load(s_ref.at[rows * 16 + (4 * i + j)], mask=valid, other=0.0)
            for i in range(3)
            for j in range(4)
        }
        e = [est_ref[k] for k in range(12)]

        def ra(k, i):
            return e[4 * k + i]

        t = [sum(ra(k, i) * (b[k, 3] - e[4 * k + 3]) for k in range(3)) for i in range(3)]
        r = {ij: sum(ra(k, ij[0]) * b[k, ij[1]] for k in range(3)) for ij in se3.EULER_ENTRIES}
        flat, inside = _pallas_nearest(grid, t + list(se3._euler(r)))
        w = plgpu.load(w_ref.at[rows], mask=valid, other=0.0) if has_w else 1.0
        w = jp.where(valid, w, 0.0)
        den_ref[pid] = jp.sum(w)
        w_in = jp.where(inside, w, 0.0)
        if cut:
            # Masked-off lanes add 0 at a valid index (interpret mode has no masked atomics).
            plgpu.atomic_add(hist_ref, flat, w_in)
            num_ref[pid] = 0.0
        else:
            a = plgpu.load(tab_ref.at[flat], mask=inside, other=0.0)
            num_ref[pid] = jp.sum(w_in * a)

    if has_w:
        kernel = body
        operands = [est, flat_samples, weights]
    else:

        def kernel(est_ref, s_ref, tab_ref, hist_in, hist_ref, num_ref, den_ref):
            body(est_ref, s_ref, None, tab_ref, hist_in, hist_ref, num_ref, den_ref)

        operands = [est, flat_samples]
    hist0 = jp.zeros((grid.size if cut else 1,), jp.float32)
    params_cls = getattr(plgpu, "CompilerParams", None) or plgpu.TritonCompilerParams
    hist, num, den = pl.pallas_call(
        kernel,
        out_shape=(
            jax.ShapeDtypeStruct(hist0.shape, jp.float32),
            jax.ShapeDtypeStruct((n_blocks,), jp.float32),
            jax.ShapeDtypeStruct((n_blocks,), jp.float32),
        ),
        grid=(n_blocks,),
        input_output_aliases={len(operands) + 1: 0},
        compiler_params=params_cls(num_warps=num_warps),
        interpret=interpret,
    )(*operands, table, hist0)
    total = jp.sum(den)
    if not cut:
        return jp.sum(num) / total
    cell_p = hist / total
    return jp.sum(jp.where(cell_p > p_thres, cell_p * table, 0.0))


def _pallas_variant(block: int, num_warps: int, interpret: bool = False) -> Callable:
    f = functools.partial(pallas_dense, block=block, num_warps=num_warps, interpret=interpret)
    return jax.jit(f, static_argnames=("grid", "cut"))


# Samples per thread = block / (32 * warps): 2, 4 and 8 (each sample keeps ~40 values live).
for _block, _warps in ((256, 4), (1024, 8), (1024, 4)):
    _register(f"pallas_{_block}_{_warps}", gpu_only=True)(_pallas_variant(_block, _warps))


def interpreted(name: str) -> Callable:
    """A Pallas variant in interpret mode (runs on the CPU; for correctness checks only)."""
    block, warps = (int(x) for x in name.split("_")[1:])
    return _pallas_variant(block, warps, interpret=True)
