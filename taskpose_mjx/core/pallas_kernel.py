"""The dense scorer as one Pallas kernel (Triton backend): the fast path on NVIDIA GPUs.

One program per block of samples loads the 12 entries of each sample's 3 x 4 part, computes the
error, the cell and the gather of the acceptance in registers, and writes two partial sums per
block: no per-sample array reaches memory. On an H100 it streams 10 M samples at about 55 % of the
card's bandwidth, where the XLA kernel reaches about 25 % (BENCHMARKS.md).

`success_probability` selects it on CUDA devices for large sample sets without a `p_thres` cut;
elsewhere, and with a cut (a histogram, where an atomic-add version gained little over XLA's
scatter), the XLA kernel runs. `interpret=True` runs it on the CPU, for tests.
"""

import jax
import jax.numpy as jp

from taskpose_mjx.core import se3
from taskpose_mjx.core.grid import ErrorGrid

# 256 samples per program with 4 warps (2 samples per thread, each keeping ~40 values live): the
# fastest of the tilings timed by `benchmarks/score.py --variants` on an H100.
BLOCK = 256
NUM_WARPS = 4


def nearest(grid: ErrorGrid, e: list) -> tuple[jax.Array, jax.Array]:
    """`ErrorGrid.nearest` of per-axis error values, with floor(x + 1/2) as the rounding.

    Triton has no round-half-to-even; the two differ only for an error exactly halfway between
    two cell centres.
    """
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


def dense(
    acceptance,
    estimate,
    samples,
    weights,
    *,
    grid,
    block=BLOCK,
    num_warps=NUM_WARPS,
    interpret=False,
):
    """P(success) of `samples` (N, 4, 4) against `acceptance` without a cut, in float32.

    Args:
      acceptance: array of `grid.shape`.
      grid: the error grid (static).
      estimate: (4, 4) pose estimate.
      samples: (N, 4, 4) float32 samples.
      weights: (N,) weights or None (uniform).
      block: samples per program.
      num_warps: warps per program.
      interpret: run the kernel in Pallas' interpreter (CPU).

    Returns:
      A float32 scalar.
    """
    from jax.experimental import pallas as pl
    from jax.experimental.pallas import triton as plgpu

    n = samples.shape[0]
    n_blocks = pl.cdiv(n, block)
    has_w = weights is not None
    flat_samples = jp.asarray(samples, jp.float32).reshape(n * 16)
    est = jp.asarray(estimate, jp.float32).reshape(16)
    table = acceptance.reshape(-1).astype(jp.float32)

    def body(est_ref, s_ref, w_ref, tab_ref, num_ref, den_ref):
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
        # The error inv(X̂)·x: R̂ᵀ(t − t̂) and the rotation entries of R̂ᵀR that the angles need.
        t = [sum(e[4 * k + i] * (b[k, 3] - e[4 * k + 3]) for k in range(3)) for i in range(3)]
        r = {ij: sum(e[4 * k + ij[0]] * b[k, ij[1]] for k in range(3)) for ij in se3.EULER_ENTRIES}
        flat, inside = nearest(grid, t + list(se3._euler(r)))
        w = plgpu.load(w_ref.at[rows], mask=valid, other=0.0) if has_w else 1.0
        w = jp.where(valid, w, 0.0)
        den_ref[pid] = jp.sum(w)
        a = plgpu.load(tab_ref.at[flat], mask=inside, other=0.0)
        num_ref[pid] = jp.sum(jp.where(inside, w, 0.0) * a)

    if has_w:
        kernel = body
        operands = [est, flat_samples, jp.asarray(weights, jp.float32)]
    else:

        def kernel(est_ref, s_ref, tab_ref, num_ref, den_ref):
            body(est_ref, s_ref, None, tab_ref, num_ref, den_ref)

        operands = [est, flat_samples]
    params_cls = getattr(plgpu, "CompilerParams", None) or plgpu.TritonCompilerParams
    num, den = pl.pallas_call(
        kernel,
        out_shape=(
            jax.ShapeDtypeStruct((n_blocks,), jp.float32),
            jax.ShapeDtypeStruct((n_blocks,), jp.float32),
        ),
        grid=(n_blocks,),
        compiler_params=params_cls(num_warps=num_warps),
        interpret=interpret,
    )(*operands, table)
    return jp.sum(num) / jp.sum(den)
