"""Ours's executions on the cracker box against the uniform and the adaptive map, from the trials.

For every failed execution of Ours in either run: its true error (from `trials_grasp.csv`), its
outcome, whether the cell it falls in is accepted by the uniform map and by the adaptive one (the
finest level covering it), and that level. Prints a markdown table and the count of failures whose
cell the map accepts.

    python results/adaptive/trace.py --uniform maps/grasp_cpu/cracker_box.zarr \
        --adaptive maps/grasp_cpu_adaptive/cracker_box.zarr
"""

import argparse
import csv
from pathlib import Path

import numpy as np

from taskpose_mjx.core import multiscale

HERE = Path(__file__).parent


def executions(run: str) -> dict[int, tuple[int, np.ndarray]]:
    with open(HERE / run / "trials_grasp.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["method"] == "Ours" and r["true_error"]]
    return {
        int(r["trial"]): (int(r["code"]), np.array(r["true_error"].split(), float)) for r in rows
    }


def accepted(amap: multiscale.MultiscaleMap, errors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Whether the finest cell covering each error is accepted, and that cell's level."""
    acceptance = amap.acceptance()
    value, leaf, inside = acceptance.lookup(errors, np)
    # Leaf ids number level 0's cells first, then each refined level's in turn.
    ends = np.cumsum([amap.grid.size, *(int(v.shape[0]) for v in acceptance.values)])
    level = np.searchsorted(ends, np.asarray(leaf), side="right")
    return np.asarray(value).astype(bool) & inside, level


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--uniform", type=Path, required=True)
    p.add_argument("--adaptive", type=Path, required=True)
    args = p.parse_args()
    uniform, adaptive = (
        multiscale.open_multiscale(args.uniform),
        multiscale.open_multiscale(args.adaptive),
    )
    runs = {"uniform": executions("uniform"), "refined": executions("refined")}
    print(
        "| trial | map | view's true error (mm, deg) | code | uniform accepts | adaptive accepts "
        "| adaptive level |"
    )
    print("|---|---|---|---|---|---|---|")
    for name in ("uniform", "refined"):
        failed_accepted = 0
        for trial, (code, e) in sorted(runs[name].items()):
            if code in (2, 3):
                continue
            a_u = bool(accepted(uniform, e[None])[0][0])
            a_a, level = (x[0] for x in accepted(adaptive, e[None]))
            failed_accepted += a_u if name == "uniform" else bool(a_a)
            shown = ", ".join(f"{v:.1f}" for v in [*(1000 * e[:3]), *np.degrees(e[3:])])
            print(f"| {trial} | {name} | {shown} | {code} | {a_u} | {bool(a_a)} | {level} |")
        print(f"\n{name}: failed executions whose cell the map accepts: {failed_accepted}\n")


if __name__ == "__main__":
    main()
