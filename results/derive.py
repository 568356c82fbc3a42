"""Recomputes RESULTS.md's derived numbers from the decision experiments' CSVs (and their maps).

`taskpose-evaluate mode=synthetic results_dir=results/synthetic` writes
`results/synthetic/trials_grasp.csv` (`taskpose-evaluate task=ik`: `results/trials_ik.csv`): per
method and trial the view it executed at, the outcome code, its score at every view and the true
error it executed with. From it:

- calibration: Ours's mean predicted success probability at execution against the observed rate;
- the probability at view 1 against BE's outcomes (BE grasps at view 1 of every trial, so Ours's
  first score predicts exactly the grasp BE made; in the IK experiment only the trials where BE's
  first planned base was clear of the table), its Brier score and BE's base rate;
- the trace of every failed Ours grasp: its true error, whether it lies inside the grid and, when
  the experiment's maps are there (`maps/grasp_cpu/`, swept by the same command), the code of
  the cell it snaps to: an accepted cell means the grid's discretisation misjudged it.

    python results/derive.py [--task grasp] [--results results/synthetic] [--maps maps/grasp_cpu]
        [--also results/synthetic/ours_threshold_0.9]
    python results/derive.py --task ik --maps maps/ik_canonical

Prints markdown; `--also` adds the calibration line of a second run (e.g. Ours at 0.9). The
perception experiment's tables (`results/table_grasp.csv`) are the tally of its own
`results/trials_grasp.csv` (`tests/test_results.py` recounts them).
"""

import argparse
import csv
import importlib.resources
import sys
from pathlib import Path

import numpy as np
import yaml

from taskpose_mjx import ErrorGrid, open_acceptance
from taskpose_mjx.outcomes import SUCCEEDED, Outcome


def read_trials(results: Path, task: str = "grasp") -> list[dict]:
    """The rows of `trials_<task>.csv`, numbers parsed."""
    with open(results / f"trials_{task}.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        r["trial"], r["view"], r["code"] = int(r["trial"]), int(r["view"]), int(r["code"])
        r["scores"] = [float(s) for s in r["scores"].split()]
        r["true_error"] = np.array([float(e) for e in r.get("true_error", "").split()])
    return rows


def calibration(rows: list[dict]) -> str:
    """Ours's mean predicted probability at execution against the share that succeeded."""
    ours = [r for r in rows if r["method"] == "Ours" and r["view"]]
    predicted = np.mean([r["scores"][-1] for r in ours])
    observed = np.mean([r["code"] in SUCCEEDED for r in ours])
    return (
        f"Ours executed {len(ours)} times with a mean predicted success probability of "
        f"{predicted:.3f}; {observed:.3f} of those executions succeeded."
    )


def _trial(row: dict) -> tuple:
    """A trial's key: (seed, object, trial); the grasp experiment's rows have no seed."""
    return row.get("seed", ""), row["object"], row["trial"]


def view_one_table(rows: list[dict]) -> str:
    """Ours's success probability at view 1, binned, against BE's success rate in those trials."""
    # BE executes at view 1 unless its planned base stood in the table (the IK protocol waits).
    be = {_trial(r): r["code"] in SUCCEEDED for r in rows if r["method"] == "BE" and r["view"] == 1}
    p1 = {_trial(r): r["scores"][0] for r in rows if r["method"] == "Ours"}
    keys = sorted(be)
    p = np.array([p1[k] for k in keys])
    ok = np.array([be[k] for k in keys], float)
    lines = [
        "| Ours's P at view 1 | trials | mean P | BE's success rate |",
        "|---|---|---|---|",
    ]
    for label, lo, hi in (
        ("below 0.6", 0, 0.6),
        ("0.6 to 0.9", 0.6, 0.9),
        ("0.9 and above", 0.9, 2),
    ):
        sel = (p >= lo) & (p < hi)
        if sel.any():
            lines.append(f"| {label} | {sel.sum()} | {p[sel].mean():.2f} | {ok[sel].mean():.2f} |")
        else:
            lines.append(f"| {label} | 0 | - | - |")
    brier = np.mean((p - ok) ** 2)
    return (
        "\n".join(lines) + f"\n\n(Brier score {brier:.3f} against a base rate of {ok.mean():.2f}.)"
    )


def grid_of(maps: Path | None, task: str) -> ErrorGrid:
    """The experiment's grid: from a map's attributes, else from `conf/experiment/<task>.yaml`."""
    if maps is not None and any(maps.glob("*.zarr")):
        return open_acceptance(next(maps.glob("*.zarr"))).grid
    conf = importlib.resources.files("taskpose_mjx.conf") / "experiment" / f"{task}.yaml"
    return ErrorGrid(**yaml.safe_load(conf.read_text())["grid"])


def failure_traces(rows: list[dict], maps: Path | None, task: str) -> str:
    """One line per failed execution of Ours: object, trial, P, true error, grid membership, map code."""
    grid = grid_of(maps, task)
    failed = [r for r in rows if r["method"] == "Ours" and r["view"] and r["code"] not in SUCCEEDED]
    if failed and failed[0]["true_error"].size != 6:
        return f"(trials_{task}.csv has no true_error column: rerun taskpose-evaluate)"
    lines = [
        "| object | trial | view | P | true error (mm, deg) | in the grid | map's code there |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in failed:
        e = r["true_error"]
        flat, inside = (int(x) for x in grid.nearest(e))
        code = "-"
        if inside and maps is not None and (maps / f"{r['object']}.zarr").exists():
            amap = open_acceptance(maps / f"{r['object']}.zarr")
            code = Outcome(int(amap.outcome[np.unravel_index(flat, grid.shape)])).key
        trial = f"{r['trial']} (seed {r['seed']})" if "seed" in r else r["trial"]
        shown = " ".join(f"{1000 * v:+.1f}" for v in e[:3]) + " / "
        shown += " ".join(f"{np.degrees(v):+.1f}" for v in e[3:])
        lines.append(
            f"| {r['object']} | {trial} | {r['view']} | {r['scores'][-1]:.2f} | {shown} | "
            f"{'yes' if inside else 'no'} | {code} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", choices=("grasp", "ik"), default="grasp")
    parser.add_argument(
        "--results",
        type=Path,
        help="the CSVs (default results/synthetic for the grasp, results for ik)",
    )
    parser.add_argument("--maps", type=Path, help="the maps (default maps/grasp_cpu for the grasp)")
    parser.add_argument("--also", type=Path, action="append", default=[], help="another run")
    args = parser.parse_args(argv)
    results = args.results or Path({"grasp": "results/synthetic", "ik": "results"}[args.task])
    rows = read_trials(results, args.task)
    default_maps = {"grasp": "maps/grasp_cpu", "ik": "maps/ik_canonical"}[args.task]
    maps = args.maps or Path(default_maps)
    maps = maps if maps.is_dir() else None
    out = ["## Calibration", "", calibration(rows)]
    for other in args.also:
        out.append(f"{other}: {calibration(read_trials(other, args.task))}")
    out += ["", "## The probability at view 1 against BE's outcomes", "", view_one_table(rows)]
    out += ["", "## Ours's failed executions", ""]
    if maps is None:
        out.append(f"({args.maps or default_maps} not found: the map's codes are left out)")
    out.append(failure_traces(rows, maps, args.task))
    sys.stdout.write("\n".join(out) + "\n")


if __name__ == "__main__":
    main()
