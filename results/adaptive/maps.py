"""What the uniform and the adaptive cracker-box maps hold: cells per code and level, simulations.

Writes `maps.json` beside this file (the counts RESULTS.md quotes in "With an adaptive map") and
prints it:

    python results/adaptive/maps.py --uniform maps/grasp_cpu/cracker_box.zarr \
        --adaptive maps/grasp_cpu_adaptive/cracker_box.zarr
"""

import argparse
import json
from pathlib import Path

import numpy as np

from taskpose_mjx.core import multiscale
from taskpose_mjx.outcomes import Outcome
from taskpose_mjx.sim.refine import uncertain_cells

HERE = Path(__file__).parent


def codes(values: np.ndarray) -> dict[str, int]:
    """Cells per outcome code, by the code's name (codes no cell holds left out)."""
    return {c.name.lower(): int(np.sum(values == c)) for c in Outcome if np.any(values == c)}


def describe(amap: multiscale.MultiscaleMap) -> dict:
    """Per level: cells, cells per code, completeness; uncertain cells at the finest level."""
    levels = []
    for level in range(amap.depth + 1):
        entry = {"level": level, "cells": len(amap.codes(level)), "codes": codes(amap.codes(level))}
        entry["complete"] = float(amap.done_cells(level).mean())
        if level < amap.depth:
            entry["uncertain"] = amap.blocks(level + 1)  # each uncertain cell is one block above
        levels.append(entry)
    out = {"path": str(amap.path), "levels": levels}
    if amap.depth:
        finest = amap.depth
        # Uncertain at the finest level along the axes it refined, and along every axis (what the
        # summary counts): how ragged the boundary still is at the finest steps.
        out["finest_uncertain_refined_axes"] = len(uncertain_cells(amap, finest, amap.factors[-1]))
        out["finest_uncertain_all_axes"] = len(uncertain_cells(amap, finest))
        out["summary"] = amap.attrs.get("summary")
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--uniform", type=Path, required=True)
    p.add_argument("--adaptive", type=Path, required=True)
    args = p.parse_args()
    uniform = multiscale.open_multiscale(args.uniform)
    adaptive = multiscale.open_multiscale(args.adaptive)
    same = bool(np.array_equal(uniform.codes(0), adaptive.codes(0)))
    result = {
        "uniform": describe(uniform),
        "adaptive": describe(adaptive),
        "level0_identical": same,
    }
    text = json.dumps(result, indent=1)
    (HERE / "maps.json").write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
