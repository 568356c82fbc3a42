"""The package scorer on a GPU takes the Pallas kernel and agrees with the XLA kernel.

At 10 M samples without a cut, `success_probability`'s kernel must lower to a Triton call on a
CUDA device (`lax.platform_dependent` in `core/success_probability.py`) and give the XLA
kernel's P. Prints both facts; run on the GPU host (no wheels needed):

    XLA_PYTHON_CLIENT_PREALLOCATE=false python benchmarks/score_dispatch_check.py
"""

import jax.numpy as jp
import numpy as np

from taskpose_mjx.core import success_probability as sp
from taskpose_mjx.core.grid import ErrorGrid


def main(n: int = 10_000_000) -> None:
    grid = ErrorGrid((0.03, 0.03, 0.03), 0.01, (0.5236, 0.5236, 3.14159), 0.2618)
    rng = np.random.default_rng(0)
    acc = jp.asarray(rng.random(grid.shape) < 0.5)
    eye = np.eye(4, dtype=np.float32)
    samples = np.tile(eye, (n, 1, 1))
    samples[:, :3, 3] = rng.normal(size=(n, 3)).astype(np.float32) * 0.01
    samples = jp.asarray(samples)
    args = (acc, grid, eye, samples, None, 0.0, False)
    lowered = sp._kernel.lower(*args).as_text()
    print("lowered has pallas/triton:", "triton" in lowered.lower())
    package = float(sp._kernel(*args))
    xla = float(sp._xla_kernel(acc, eye, samples, None, 0.0, grid=grid, cut=False))
    print("package", package, "xla", xla, "diff", abs(package - xla))


if __name__ == "__main__":
    main()
