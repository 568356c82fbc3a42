"""Generates the bundled example pose distributions (seeded; rerun to reproduce the npz bit for bit).

`cracker_box.npz` stands for the output of a multi-hypothesis pose estimator looking at the cracker
box from 70 cm: 1,000 weighted samples `x` (camera -> object) around the estimate `X̂`, in three modes
of the error `ε = inv(X̂) · x` (object frame):

- 60 % of the mass: the estimate is right up to noise (σ 4 mm in x and y, 1.5 mm in z, 2° in rx and
  ry, 5° in rz);
- 30 %: the box turned by π about its vertical axis, the ambiguity of a box seen from above;
- 10 %: the estimate slid 2 cm along the box's long side (a wrong match of its texture).

Usage: `python make_examples.py` (writes beside this file).
"""

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

SEED = 0
N_SAMPLES = 1000
# (mass, mean error (tx, ty, tz, rx, ry, rz)); the per-mode noise is shared.
MODES = (
    (0.6, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)),
    (0.3, (0.0, 0.0, 0.0, 0.0, 0.0, np.pi)),
    (0.1, (0.02, 0.0, 0.0, 0.0, 0.0, 0.0)),
)
NOISE = np.array([0.004, 0.004, 0.0015, np.radians(2.0), np.radians(2.0), np.radians(5.0)])


def _pose(v: np.ndarray) -> np.ndarray:
    t = np.tile(np.eye(4), (*v.shape[:-1], 1, 1))
    t[..., :3, :3] = Rotation.from_euler("xyz", v[..., 3:]).as_matrix()
    t[..., :3, 3] = v[..., :3]
    return t


def cracker_box_example(seed: int = SEED) -> dict[str, np.ndarray]:
    """The cracker-box example distribution.

    Args:
      seed: seed of the numpy generator.

    Returns:
      `estimate (4, 4)`, `samples (N, 4, 4)` and `weights (N,)` (summing to 1), float64.
    """
    rng = np.random.default_rng(seed)
    # Camera 70 cm above the table looking down (camera z towards the table), box slightly off-axis.
    cam_to_obj = np.array([0.05, -0.03, 0.7, np.pi, 0.0, 0.4])
    estimate = _pose(cam_to_obj)
    counts = [round(mass * N_SAMPLES) for mass, _ in MODES]
    errors, weights = [], []
    for (mass, mean), n in zip(MODES, counts, strict=True):
        errors.append(np.asarray(mean) + NOISE * rng.standard_normal((n, 6)))
        # Non-uniform weights within a mode, as a particle filter would give.
        w = rng.uniform(0.5, 1.5, n)
        weights.append(mass * w / w.sum())
    samples = estimate @ _pose(np.concatenate(errors))
    weights = np.concatenate(weights)
    return {"estimate": estimate, "samples": samples, "weights": weights / weights.sum()}


def main() -> None:
    out = Path(__file__).with_name("cracker_box.npz")
    np.savez_compressed(out, **cracker_box_example())
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
