"""Hard and soft acceptance of the slice's adaptive maps against its brute force, as P(success).

The maps of `refine_slice_call.sh` (1, 2 and 4 draws per cell) score Gaussian pose distributions
on the slice (tx, ty, rz; the others 0): N estimates, each a centre drawn uniformly in the slice
(|tx|, |ty| <= 25 mm, any rz) with M samples of standard deviation `--sigma-mm` and `--sigma-deg`
around it. Each map gives P(success) with `success_probability` hard (a cell is accepted or not)
and, where it has success rates, soft (`acceptance(soft=True)`: a cell's rate over its draws).
The reference is the brute force: the mean acceptance of the fine cells (2.5 mm, 2.5 mm, 2.5°)
the samples fall in, those outside the grid counted as failures, as the scorer counts them.

    JAX_PLATFORMS=cpu python benchmarks/refine_slice_soft.py --stores STORES \\
        --out benchmarks/results/gpu_h100_cd5ba0f_slice/refine_slice_soft.json

STORES holds `k1.zarr`, `k2.zarr`, `k4.zarr` and the brute force's `fine_codes.npy` (the
`slice/` folder of that call's `stores.tar.gz`).
"""

import argparse
import json
import math
from pathlib import Path

import jax
import numpy as np
from refine_slice_brute import SLICE_SPEC

from taskpose_mjx.core import multiscale, se3
from taskpose_mjx.core.success_probability import success_probability
from taskpose_mjx.outcomes import SUCCEEDED


def brute_probability(fine: multiscale.Lattice, accepted: np.ndarray, errors: np.ndarray):
    """Per estimate, the mean brute-force acceptance of the fine cells its samples fall in.

    Plain numpy rounding, apart from the scorer's own lookup (`multiscale.finest_index`), so that
    the reference does not share its code with what it checks.
    """
    k = np.round((errors - np.asarray(fine.starts)) / np.asarray(fine.steps)).astype(np.int64)
    k[..., 5] %= fine.shape[5]  # rz is periodic
    inside = np.all((k >= 0) & (k < np.asarray(fine.shape)), axis=-1)
    k = np.clip(k, 0, np.asarray(fine.shape) - 1)
    return np.where(inside, accepted[tuple(np.moveaxis(k, -1, 0))], False).mean(-1)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--stores", type=Path, required=True)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--configs", default="k1,k2,k4")
    p.add_argument("--estimates", type=int, default=256)
    p.add_argument("--samples", type=int, default=4096)
    p.add_argument("--sigma-mm", type=float, default=5.0)
    p.add_argument("--sigma-deg", type=float, default=5.0)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    rng = np.random.default_rng(args.seed)
    centres = np.zeros((args.estimates, 6))
    centres[:, :2] = rng.uniform(-0.025, 0.025, (args.estimates, 2))
    centres[:, 5] = rng.uniform(-math.pi, math.pi, args.estimates)
    sigma = np.array([args.sigma_mm / 1000, args.sigma_mm / 1000, math.radians(args.sigma_deg)])
    errors = np.zeros((args.estimates, args.samples, 6))
    noise = rng.normal(size=(args.estimates, args.samples, 3)) * sigma
    errors[..., [0, 1, 5]] = centres[:, None, [0, 1, 5]] + noise
    errors[..., 5] = np.angle(np.exp(1j * errors[..., 5]))
    samples = np.asarray(se3.pose_from_error(errors))

    maps = {
        name: multiscale.open_multiscale(args.stores / f"{name}.zarr")
        for name in args.configs.split(",")
    }
    grid = next(iter(maps.values())).grid
    fine = multiscale.level_lattices(grid, SLICE_SPEC)[-1]
    codes = np.load(args.stores / "fine_codes.npy").reshape(fine.shape)
    if (codes == 0).any():
        raise SystemExit("the brute force is not complete")
    reference = brute_probability(fine, np.isin(codes, SUCCEEDED), errors)

    score = jax.jit(
        jax.vmap(lambda acc, x: success_probability(acc, grid, np.eye(4), x), in_axes=(None, 0))
    )
    rows = []
    for name, amap in maps.items():
        for soft in (False, True) if amap.has_success_rate else (False,):
            got = np.asarray(score(amap.acceptance(soft=soft), samples))
            err = got - reference
            rows.append(
                {
                    "map": name,
                    "acceptance": "soft" if soft else "hard",
                    "simulations": int(amap.attrs.get("summary", {}).get("simulations", 0)),
                    "mean_abs_error": float(np.abs(err).mean()),
                    "max_abs_error": float(np.abs(err).max()),
                    "mean_error": float(err.mean()),
                    "within_0.01": float((np.abs(err) <= 0.01).mean()),
                }
            )
            print(
                f"{name} {rows[-1]['acceptance']}: mean |error| {rows[-1]['mean_abs_error']:.4f}, "
                f"max {rows[-1]['max_abs_error']:.4f}, bias {rows[-1]['mean_error']:+.4f}",
                flush=True,
            )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps(
            {
                "estimates": args.estimates,
                "samples": args.samples,
                "sigma_mm": args.sigma_mm,
                "sigma_deg": args.sigma_deg,
                "seed": args.seed,
                "reference_mean": float(reference.mean()),
                "reference_nonzero": int((reference > 0).sum()),
                "rows": rows,
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
