"""Adaptive against brute force on a slice: simulations against map error.

The slice (`refine_slice_brute.py`): the cracker box's tx, ty ±3 cm at 1 cm and rz periodic at 10°
(tz = rx = ry = 0), refined at factor 2 down to 2.5 mm / 2.5 mm / 2.5°; the brute-force map holds
the cells of that finest lattice (all 112,896, or the random sample a budget allowed). Each
configuration (`--configs`, `name:levels:samples`) refines the coarse grid into `CACHE/<name>.zarr`
(resumed when there) with the simulator of `--sim` (native MuJoCo by default; `--sim mjx --impl
warp` on a GPU, the brute force's own simulator for a like-for-like comparison); then, for each
level prefix of the map (level 0 alone, levels 0-1, ...), every computed fine cell's centre is
looked up in the map (the finest level covering it) and compared with the brute-force code:

- `error`: fraction of the compared fine cells whose code differs;
- `acceptance_error`: fraction whose acceptance (success or unstable) differs;
- `simulations`: rollouts behind the prefix (cells x samples per cell).

The raw JSON (`--out`) holds everything the figure and the BENCHMARKS.md table are drawn from (the
curve, the wrong cells' breakdown, the image of levels), so `--redraw JSON` redraws both from that
file alone. It is written whether or not the brute force is there yet (then without a curve).

    nice -n 10 python benchmarks/refine_slice.py --cache benchmarks/results/refine_slice_v2 \
        --out benchmarks/results/refine_slice_v2.json --figure docs/refine_slice.png
    python benchmarks/refine_slice.py --sim mjx --impl warp --batch-size 28224 --cache /tmp/slice \
        --configs k1:2:1 --out /tmp/refine_slice_adaptive.json     # refine only
    python benchmarks/refine_slice.py --evaluate-only --cache /tmp/slice --configs k1:2:1 \
        --out /tmp/refine_slice.json                              # no simulator: evaluate stores
    python benchmarks/refine_slice.py --redraw /tmp/refine_slice.json --figure docs/refine_slice.png
"""

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np
from refine_slice_brute import (  # noqa: I001
    SLICE_SPEC,
    add_sim_arguments,
    simulator_facts,
    slice_config,
    slice_grid,
    warm_up,
)

from taskpose_mjx.core import multiscale
from taskpose_mjx.core.grid import ErrorGrid

CODE_NAMES = ("not computed", "failure", "success", "unstable", "invalid")


def fine_index(lattice: multiscale.Lattice) -> np.ndarray:
    """Per-axis indices (cells, 6) of every cell of a lattice, in C order."""
    return np.stack(np.unravel_index(np.arange(lattice.size), lattice.shape), axis=-1)


def prefix_levels(
    amap: multiscale.MultiscaleMap, depth: int, fine: multiscale.Lattice
) -> tuple[np.ndarray, np.ndarray]:
    """The level and the cell key each fine cell's centre takes in the map cut at `depth` levels."""
    index = fine_index(fine)
    level_lattice = amap.lattices[depth]
    scale = [f // k for f, k in zip(fine.shape, level_lattice.shape, strict=True)]
    at_level = index // np.asarray(scale)
    tables = amap.child_tables(complete_only=True)[:depth]
    return multiscale.descend(amap.grid.shape, amap.factors[:depth], tables, at_level, depth, np)


def finest(amap: multiscale.MultiscaleMap) -> multiscale.Lattice:
    """The slice's finest lattice (the brute force's), from the map's level-0 grid."""
    return multiscale.level_lattices(amap.grid, SLICE_SPEC)[-1]


def evaluate(amap: multiscale.MultiscaleMap, fine_codes: np.ndarray, samples: int) -> list[dict]:
    """Per level prefix: simulations, code error and acceptance error against brute force.

    Only the fine cells the brute force computed (code > 0) are compared.
    """
    fine = finest(amap)
    truth = fine_codes.reshape(-1)
    computed = truth > 0
    accepted = np.isin(truth, (2, 3))
    n = int(computed.sum())
    out, simulations = [], 0
    for depth in range(amap.depth + 1):
        simulations += len(amap.codes(depth)) * samples
        level, key = prefix_levels(amap, depth, fine)
        got = amap.code_at(level, key)
        wrong = (got != truth) & computed
        wrong_accept = (np.isin(got, (2, 3)) != accepted) & computed
        out.append(
            {
                "levels": depth,
                "cells": int(len(amap.codes(depth))),
                "simulations": int(simulations),
                "compared": n,
                "error": float(wrong.sum() / n),
                "acceptance_error": float(wrong_accept.sum() / n),
                "wrong_cells": int(wrong.sum()),
                "wrong_acceptance_cells": int(wrong_accept.sum()),
                "wrong_by_level_taken": np.bincount(level[wrong], minlength=depth + 1).tolist(),
                "wrong_by_brute_code": np.bincount(truth[wrong], minlength=5).tolist(),
                "wrong_by_map_code": np.bincount(got[wrong], minlength=5).tolist(),
            }
        )
    return out


def levels_image(amap: multiscale.MultiscaleMap) -> tuple[list, list, float]:
    """The finest level covering each fine cell at the first rz above 0 (tx rows, ty columns)."""
    fine = finest(amap)
    level, _ = prefix_levels(amap, amap.depth, fine)
    rz = fine.shape[5] // 2  # the first cell above rz = 0
    image = level.reshape(fine.shape)[:, :, 0, 0, 0, rz]
    half = 1000 * (fine.steps[0] * fine.shape[0]) / 2
    rz_deg = float(np.degrees(fine.centres(np.array([[0, 0, 0, 0, 0, rz]]))[0, 5]))
    return image.tolist(), [-half, half, -half, half], rz_deg


def refine_runs(args, configs) -> list[dict]:
    """Refines the slice once per configuration with the simulator of the options."""
    from taskpose_mjx.sim import refine, sweep
    from taskpose_mjx.sim.tasks import grasp

    runs = []
    start = time.perf_counter()
    sim = grasp.make_simulator(slice_config(args))
    try:
        facts = simulator_facts(sim)
        compile_s = warm_up(sim) if args.sim == "mjx" else 0.0
        for name, levels, samples in configs:
            rcfg = refine.RefineConfig(
                enabled=True, levels=levels, factor=SLICE_SPEC.factor, samples_per_cell=samples
            )
            left = None if args.budget_s is None else args.budget_s - (time.perf_counter() - start)
            t0 = time.perf_counter()
            try:
                summary = refine.run_refine(
                    args.cache / f"{name}.zarr", slice_grid(args), sim, rcfg, stop_after_s=left
                )
            except (KeyboardInterrupt, sweep.SweepInterrupted):
                # A run cut at level 0 (Ctrl-C, `timeout -s INT`): its store holds what finished.
                print(f"{name}: interrupted; evaluating what the store holds", flush=True)
                runs.append({"name": name, "refine": dataclasses.asdict(rcfg), "stopped": True})
                break
            runs.append(
                {
                    "name": name,
                    "refine": dataclasses.asdict(rcfg),
                    "summary": dataclasses.asdict(summary),
                    "simulator": facts,
                    "compile_s": compile_s,
                    "wall_s_this_run": time.perf_counter() - t0,
                    "env_steps_per_s_this_run": summary.simulations
                    * facts["steps_per_cell"]
                    / max(time.perf_counter() - t0, 1e-9),
                }
            )
            print(summary.line(), flush=True)
    finally:
        sim.close()
    return runs


def stored_runs(cache: Path, configs) -> list[dict]:
    """The runs as their stores describe them (`--evaluate-only`), with any earlier JSON's facts."""
    runs = []
    for name, levels, k in configs:
        amap = multiscale.open_multiscale(cache / f"{name}.zarr")
        summary = dict(amap.attrs.get("summary", {}))
        runs.append(
            {
                "name": name,
                "refine": {"levels": levels, "factor": SLICE_SPEC.factor, "samples_per_cell": k},
                "summary": summary,
            }
        )
    return runs


def add_evaluation(result: dict, cache: Path) -> None:
    """The curves, the level-2 check and the image of levels, when the brute force is there."""
    fine_path = cache / "fine_codes.npy"
    for run in result["runs"]:
        amap = multiscale.open_multiscale(cache / f"{run['name']}.zarr")
        image, extent, rz_deg = levels_image(amap)
        run["levels_image"] = {"image": image, "extent_mm": extent, "rz_deg": rz_deg}
    if not fine_path.exists():
        print(f"{fine_path} missing: run refine_slice_brute.py first; no curve written")
        return
    fine_codes = np.load(fine_path)
    result["brute_force"] = json.loads((cache / "fine.json").read_text())
    for run in result["runs"]:
        amap = multiscale.open_multiscale(cache / f"{run['name']}.zarr")
        fine = finest(amap)
        run["curve"] = evaluate(amap, fine_codes, run["refine"]["samples_per_cell"])
        if run["refine"]["samples_per_cell"] == 1 and amap.depth == 2:
            # Level-2 cells are the brute-force lattice's own: the same simulator, the same rollouts.
            flat = np.ravel_multi_index(tuple(amap.cell_index(2).T), fine.shape)
            truth = fine_codes.reshape(-1)[flat]
            both = truth > 0
            same = (amap.codes(2) == truth) & both
            run["level2_equal_to_brute_force"] = [int(same.sum()), int(both.sum())]


def table(result: dict) -> str:
    """The BENCHMARKS.md table and notes of a result, in markdown."""
    brute = result["brute_force"]
    total = brute["cells"]
    lines = []
    for run in result["runs"]:
        if not run.get("curve"):
            continue
        k = run["refine"]["samples_per_cell"]
        lines.append(f"{run['name']} ({k} sample{'s' if k > 1 else ''} per cell):\n")
        lines.append(
            "| map | simulations | fewer than brute force | fine cells with the brute-force code "
            "| acceptance agrees |"
        )
        lines.append("| --- | ---: | ---: | ---: | ---: |")
        fine = multiscale.level_lattices(ErrorGrid.from_attrs(result["slice"]["grid"]), SLICE_SPEC)
        for p in run["curve"]:
            lat = fine[p["levels"]]
            step = f"{1000 * lat.steps[0]:g} mm, {np.degrees(lat.steps[5]):g}°"
            name = "level 0" if p["levels"] == 0 else f"levels 0-{p['levels']}"
            lines.append(
                f"| {name} ({step}) | {p['simulations']:,} | {total / p['simulations']:.1f}x "
                f"| {100 * (1 - p['error']):.2f} % ({p['wrong_cells']:,} wrong) "
                f"| {100 * (1 - p['acceptance_error']):.2f} % |"
            )
        lines.append(f"| brute force | {total:,} | 1x | 100 % | 100 % |\n")
        last = run["curve"][-1]
        lines.append(
            f"- compared: {last['compared']:,} of the {total:,} fine cells (the brute force's "
            f"computed cells; counts {dict(zip(CODE_NAMES, brute['counts'], strict=True))})"
        )
        lines.append(
            f"- wrong at levels 0-{last['levels']}: by the level they take "
            f"{last['wrong_by_level_taken']}; brute-force codes "
            f"{dict(zip(CODE_NAMES, last['wrong_by_brute_code'], strict=True))}; map codes "
            f"{dict(zip(CODE_NAMES, last['wrong_by_map_code'], strict=True))}"
        )
        if "level2_equal_to_brute_force" in run:
            same, n = run["level2_equal_to_brute_force"]
            lines.append(f"- level-2 cells with the brute force's code: {same:,} of {n:,}")
        s = run.get("summary", {})
        for lv in s.get("levels", []):
            lines.append(
                f"- level {lv['level']}: {lv['cells']:,} cells in {lv['blocks']:,} blocks, "
                f"{lv.get('uncertain', 0):,} uncertain, {100 * lv.get('complete', 1.0):.0f} % "
                "computed"
            )
        sim = run.get("simulator") or brute.get("simulator", {})
        if sim:
            lines.append(
                f"- simulator: {sim.get('backend')} {sim.get('impl')} on {sim.get('device')}, "
                f"{sim.get('steps_per_cell')} steps per cell, batch {sim.get('batch_size')}"
            )
        if run.get("wall_s_this_run") is not None:
            lines.append(
                f"- adaptive wall {run['wall_s_this_run']:.1f} s "
                f"({run.get('env_steps_per_s_this_run', 0):.3g} env-steps/s), compile "
                f"{run.get('compile_s', 0):.1f} s"
            )
    if brute.get("wall_s_this_run") is not None:
        lines.append(
            f"- brute force: {brute.get('computed', brute['cells']):,} cells computed, stopped: {brute.get('stopped')}; "
            f"last run {brute.get('simulate_s_this_run', 0):.1f} s simulating "
            f"({brute.get('env_steps_per_s_this_run') or 0:.3g} env-steps/s), compile "
            f"{brute.get('compile_s_this_run', 0):.1f} s"
        )
    return "\n".join(lines)


def draw(result: dict, figure: Path) -> None:
    """The curve and the image of levels of the first run, from the result alone."""
    from taskpose_mjx.plotting.refine import plot_refinement_curve

    run = result["runs"][0]
    shown = run.get("levels_image")
    image = np.asarray(shown["image"]) if shown else None
    extent = tuple(shown["extent_mm"]) if shown else None
    fig = plot_refinement_curve(result, image, extent)
    figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(figure, dpi=150)


def parse_configs(text: str) -> list[tuple[str, int, int]]:
    out = []
    for item in text.split(","):
        name, levels, samples = item.split(":")
        out.append((name, int(levels), int(samples)))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cache", type=Path)
    parser.add_argument("--out", type=Path)
    parser.add_argument("--figure", type=Path)
    parser.add_argument(
        "--configs",
        default="k1:2:1,k2:2:2",
        help="comma-separated name:levels:samples_per_cell",
    )
    parser.add_argument("--budget-s", type=float, help="stop starting refined chunks after this")
    parser.add_argument("--evaluate-only", action="store_true", help="no simulator: read stores")
    parser.add_argument("--redraw", type=Path, help="a result JSON: redraw the figure, print table")
    add_sim_arguments(parser)
    args = parser.parse_args()
    if args.redraw:
        result = json.loads(args.redraw.read_text())
        if args.figure:
            draw(result, args.figure)
        print(table(result) if "brute_force" in result else "no brute force in the result")
        return
    if args.cache is None or args.out is None:
        parser.error("--cache and --out are required unless --redraw")
    configs = parse_configs(args.configs)
    previous = json.loads(args.out.read_text()) if args.out.exists() else None
    if args.evaluate_only:
        runs = stored_runs(args.cache, configs)
        if previous:  # keep the simulation facts of the run that wrote the stores
            known = {r["name"]: r for r in previous.get("runs", [])}
            runs = [{**known.get(r["name"], {}), **r, **_facts(known, r)} for r in runs]
    else:
        runs = refine_runs(args, configs)
    result = {
        "slice": {"grid": slice_grid(args).to_attrs(), "spec": dataclasses.asdict(SLICE_SPEC)},
        "runs": runs,
        "command": " ".join(sys.argv),
    }
    add_evaluation(result, args.cache)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    if "brute_force" in result:
        print(table(result))
    if args.figure and any(r.get("curve") for r in runs):
        draw(result, args.figure)


def _facts(known: dict, run: dict) -> dict:
    earlier = known.get(run["name"], {})
    keep = ("simulator", "compile_s", "wall_s_this_run", "env_steps_per_s_this_run", "summary")
    return {k: earlier[k] for k in keep if k in earlier and (k != "summary" or not run["summary"])}


if __name__ == "__main__":
    main()
