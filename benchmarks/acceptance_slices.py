"""Redraws `docs/acceptance_slices.png`: notebook 01's mug map (native MuJoCo, its tiny grid).

The grid and the plot are the notebook's: tx, ty +-1 cm at 1 cm, tz 0, rx, ry +-15 degrees and rz
periodic, at 15 degrees (1,944 cells, about a minute on two cores), swept at 4 ms as the notebook
does (a named `sim.timestep`, which wins over the mug's own 1 ms).

    python benchmarks/acceptance_slices.py --store /tmp/mug.zarr
"""

import argparse
import dataclasses
import math
from pathlib import Path

from taskpose_mjx import ErrorGrid, open_acceptance, plotting
from taskpose_mjx.sim import objects
from taskpose_mjx.sim.sweep import run_sweep
from taskpose_mjx.sim.tasks import grasp

ROOT = Path(__file__).resolve().parents[1]


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--store", type=Path, required=True, help="where the map is swept (resumable)")
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "acceptance_slices.png")
    args = p.parse_args()
    step = math.radians(15)
    grid = ErrorGrid(
        t_limits=(0.01, 0.01, 0.0), t_step=0.01, r_limits=(step, step, math.pi), r_step=step
    )
    cfg = grasp.default_config("mug")
    # The notebook's 4 ms, named (the mug's own step is 1 ms; docs/physics.md).
    sim = dataclasses.replace(cfg.sim, backend="native", batch_size=256, timestep=0.004)
    cfg = dataclasses.replace(cfg, sim=sim)
    summary = run_sweep(str(args.store), grid, grasp.make_simulator(cfg), progress=False)
    print(summary)
    amap = open_acceptance(str(args.store))
    fig = plotting.plot_acceptance_slices(amap, vertices=objects.load_mesh(cfg.object)[0])
    fig.savefig(args.out, dpi=80)


if __name__ == "__main__":
    main()
