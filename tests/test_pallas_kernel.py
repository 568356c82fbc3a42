"""The Pallas kernel (the CUDA fast path) against the numpy reference, run in Pallas' interpreter."""

import jax.numpy as jp
import numpy as np
import pytest
from test_success_probability import random_case, reference_probability

from taskpose_mjx import success_probability
from taskpose_mjx.core import pallas_kernel
from taskpose_mjx.core import success_probability as dense_module


@pytest.mark.parametrize("seed", [0, 1, 2, 5, 7, 10])
@pytest.mark.parametrize("use_weights", [True, False])
def test_interpreted_kernel_matches_numpy_reference(seed, use_weights):
    grid, acc, est, samples, w, p_thres, limits, steps = random_case(seed)
    samples = samples[:700]  # not a multiple of the block: the last block is masked
    w = w[:700] if use_weights else None
    got = pallas_kernel.dense(jp.asarray(acc), est, samples, w, grid=grid, interpret=True)
    ref_w = np.ones(len(samples), np.float32) if w is None else w
    want = reference_probability(acc, limits, steps, est, samples, ref_w, 0.0)
    assert float(got) == pytest.approx(want, abs=1e-5)


def test_large_sets_lower_and_run_off_cuda(monkeypatch):
    # Above the threshold the kernel is chosen per platform; off CUDA the XLA branch must lower.
    monkeypatch.setattr(dense_module, "PALLAS_MIN_SAMPLES", 512)
    dense_module._kernel.clear_cache()
    grid, acc, est, samples, w, _, limits, steps = random_case(4)
    got = float(success_probability(acc, grid, est, samples, w))
    want = reference_probability(acc, limits, steps, est, samples, w, 0.0)
    dense_module._kernel.clear_cache()
    assert got == pytest.approx(want, abs=1e-5)
