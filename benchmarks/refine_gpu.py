"""The default 6-D grasp grid refined two levels on the GPU: time and simulations against uniform.

For each object: the default grasp grid (7, 7, 7, 9, 9, 24) = 666,792 cells is level 0; two levels
at factor 2 bring it to 2.5 mm and 3.75° (a uniform grid at that step would have 4,096 times as many
cells, 2.7 G). The refinement runs with MJX (`--impl warp` on an NVIDIA GPU) into a store under
`--store-dir` (default `maps/refine_gpu`, ignored by git; resumed when there, so a later call that
brings the store back continues a run the budget stopped).

`--budget-s` bounds the whole object, level 0 included: refined chunks stop being started at the
budget, and a level-0 sweep still running at the budget is interrupted as Ctrl-C would (its
completed chunks are in the store). Whatever happened, the JSON (`--out`) is written: the
simulator, its compile time, per level its cells, blocks, completeness and simulations, the
level-0 sweep's rate (a uniform sweep's), the cost of the cells already chosen (level 1's blocks
once level 0 is complete) and the uniform fine grid's estimated cost, both at that rate. It is
rewritten after each object.

    XLA_PYTHON_CLIENT_PREALLOCATE=false python benchmarks/refine_gpu.py --objects cracker_box \
        --impl warp --batch-size 32768 --budget-s 240 --out $OUT/refine_gpu.json

`--tiny --backend native --batch-size 64` runs a small grid natively (the CPU check of the script).

The summary reads counts from the store's done flags and stored chunks, not a value per cell (a
partly computed level 2 has 53 M cells): seconds and a few hundred MB. The JSON is written before
it (without the levels) and again after it, also when it is interrupted. `--summarize-only STORE`
writes the same JSON from an existing store without simulating (its grid and levels are the
store's): what only the run measured (the device, compile time, the run's wall time) is null unless `--given
FILE` supplies it, a JSON object of such fields whose names the output lists under `given`, with
the object's `given_source` saying where they come from (e.g. the call's log):

    JAX_PLATFORMS=cpu python benchmarks/refine_gpu.py --summarize-only /tmp/stores/cracker_box.zarr \
        --given benchmarks/results/refine_gpu_h100/given.json \
        --out benchmarks/results/refine_gpu_h100/refine_gpu.json
"""

import _thread
import argparse
import dataclasses
import json
import math
import platform
import threading
import time
from pathlib import Path

import numpy as np

from taskpose_mjx.core import multiscale
from taskpose_mjx.core.acceptance_map import open_acceptance, versions
from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.evaluation.statistics import proportion_interval
from taskpose_mjx.outcomes import SUCCEEDED
from taskpose_mjx.sim import boundary, refine, sweep
from taskpose_mjx.sim.tasks import grasp

DEFAULT_GRID = ErrorGrid(
    (0.03, 0.03, 0.03), 0.01, (math.pi / 3, math.pi / 3, math.pi), math.pi / 12
)
TINY_GRID = ErrorGrid((0.01, 0.01, 0.0), 0.01, (0.0, math.pi / 12, math.pi), math.pi / 12)
# Past the budget, the level-0 sweep is interrupted after this grace (a refined level stops by
# itself at the budget; the grace lets its batches in flight land).
GRACE_S = 20.0


def device() -> str:
    import jax

    d = jax.devices()[0]
    return f"{d.platform}: {getattr(d, 'device_kind', d)}"


def store_levels(store: Path, draws: int) -> list[dict]:
    """Per stored level: cells, blocks, computed fraction, simulations and codes, from the store."""
    amap = multiscale.open_multiscale(store)
    out = []
    for m in range(amap.depth + 1):
        counts = amap.level_counts(m)
        out.append(
            {
                "level": m,
                "step_mm": 1000 * amap.lattices[m].steps[0],
                "step_deg": math.degrees(amap.lattices[m].steps[5]),
                "blocks": 1 if m == 0 else amap.blocks(m),
                "cells": counts.cells,
                "complete": counts.computed / counts.cells if counts.cells else 1.0,
                "simulations": counts.reachable_computed * draws,
                "to_simulate": counts.reachable * draws,
                "codes": amap.code_counts(m).tolist(),
                "refined_next": amap.blocks(m + 1) if m < amap.depth else None,
            }
        )
    return out


def simulate(name: str, grid: ErrorGrid, rcfg: refine.RefineConfig, args, result: dict, write):
    """Refines one object's store within the budget, recording the run's facts in `result`.

    `write` is called once they are all there, before the (separate) summary.
    """
    cfg = grasp.default_config(name)
    cfg = dataclasses.replace(
        cfg,
        sim=dataclasses.replace(
            cfg.sim, backend=args.backend, impl=args.impl, batch_size=args.batch_size
        ),
    )
    store = Path(args.store_dir) / f"{name}.zarr"
    result.update(object=name, store=str(store), budget_s=args.budget_s)
    result["simulations_before"] = (
        sum(lv["simulations"] for lv in store_levels(store, rcfg.samples_per_cell))
        if store.exists()
        else 0
    )
    t0 = time.perf_counter()
    sim = grasp.make_simulator(cfg)
    stopped, timer = None, None
    try:
        t1 = time.perf_counter()
        sim.dispatch(np.zeros((sim.batch_size, 6)))()  # compile outside the timed levels
        t2 = time.perf_counter()
        result.update(
            impl=sim.config.sim.impl if args.backend == "mjx" else "native",
            sim_device=str(getattr(sim, "device", "")),
            batch_size=int(sim.batch_size),
            steps_per_cell=int(sim.steps_per_cell),
            sim_config=dataclasses.asdict(sim.config.sim),
            setup_s=t1 - t0,
            compile_s=t2 - t1,
        )
        left = args.budget_s - (t2 - t0)
        # The level-0 sweep has no budget of its own: past the budget, interrupt it as Ctrl-C.
        timer = threading.Timer(max(left, 0.0) + GRACE_S, _thread.interrupt_main)
        timer.daemon = True
        timer.start()
        try:
            summary = refine.run_refine(store, grid, sim, rcfg, stop_after_s=max(left, 0.0))
            result["refine_summary_line"] = summary.line()
        except (sweep.SweepInterrupted, KeyboardInterrupt) as e:
            stopped = f"interrupted at the budget: {type(e).__name__}"
        finally:
            timer.cancel()
        result["wall_s"] = time.perf_counter() - t2
        # The check needs every level: the budget may have stopped a level without an exception.
        if args.check_cells and stopped is None and multiscale.open_multiscale(store).complete == 1:
            t3 = time.perf_counter()
            result["check"] = check_sample(store, sim, args.check_cells, args.check_seed, args.out)
            result["check"]["wall_s"] = time.perf_counter() - t3
    finally:
        if timer is not None:
            timer.cancel()
        sim.close()
    result["stopped"] = stopped
    write()  # the run's facts on disk before the summary


def check_sample(store: Path, sim, n: int, seed: int, out: Path) -> dict:
    """The map's labels against the simulator's at the centres of n random finest cells.

    A uniform fine map is out of reach (2.7 G cells at 2.5 mm and 3.75 degrees); a uniform random
    sample of its reachable cells, simulated at their centres as a brute force would, estimates
    how many of its labels the adaptive map has, per depth (level 0 alone, levels 0-1, ...). The
    sample's cells and codes are saved beside `out` (`*.check.npz`).
    """
    amap = multiscale.open_multiscale(store)
    fine = amap.lattices[-1]
    rng = np.random.default_rng(seed)
    reach = multiscale.reachable_ry(fine)
    index = np.zeros((0, 6), np.int64)
    while len(index) < n:  # uniform over the reachable cells: draw, drop the unreachable ry
        draw = np.stack([rng.integers(0, k, 2 * n) for k in fine.shape], axis=-1)
        index = np.concatenate([index, draw[reach[draw[:, 4]]]])[:n]
    truth = boundary.run_batches(sim, fine.centres(index))
    np.savez_compressed(out.with_suffix(".check.npz"), index=index.astype(np.int16), truth=truth)
    return {
        "cells": n,
        "seed": seed,
        "lattice_shape": list(fine.shape),
        "truth_codes": np.bincount(truth, minlength=5).tolist(),
        "depths": score_sample(amap, index, truth),
    }


def score_sample(amap: multiscale.MultiscaleMap, index: np.ndarray, truth: np.ndarray) -> list:
    """Per depth (level 0 alone, levels 0-1, ...), the map's labels against a sample's truth.

    Args:
      amap: the map (its levels may be partly computed: such cells count as `not_computed`).
      index: (n, 6) per-axis indices of the sample's cells on the map's finest lattice.
      truth: (n,) the codes simulated at their centres.

    Besides the agreement of codes and of acceptance (with Wilson intervals), the accepted cells'
    recall and the map's precision, and `accepted_reached`: how many of the truly accepted cells
    lie in a cell of that depth's finest level (a block chosen there, computed or not), the
    most that refining from those blocks can find.
    """
    n, accepted = len(truth), np.isin(truth, SUCCEEDED)
    depths = []
    for d in range(amap.depth + 1):
        # The sample's cells on level d's lattice: divided by the children of the levels above.
        scale = [math.prod(f[a] for f in amap.factors[d:]) for a in range(6)]
        at, codes = amap.codes_of_cells(index // np.array(scale), d)
        said = np.isin(codes, SUCCEEDED)
        same, same_acc = int((codes == truth).sum()), int((said == accepted).sum())
        hits = int((said & accepted).sum())
        depths.append(
            {
                "levels": f"0-{d}" if d else "0",
                "codes_agree": same / n,
                "codes_agree_95": proportion_interval(same, n),
                "acceptance_agrees": same_acc / n,
                "acceptance_agrees_95": proportion_interval(same_acc, n),
                "accepted": int(accepted.sum()),
                "accepted_found": hits,
                "recall": hits / max(int(accepted.sum()), 1),
                "map_accepts": int(said.sum()),
                "precision": hits / max(int(said.sum()), 1),
                "accepted_reached": int((accepted & (at == d)).sum()),
                "not_computed": int((codes == 0).sum()),
            }
        )
    return depths


def summarize(store: Path, grid: ErrorGrid, rcfg: refine.RefineConfig, result: dict) -> dict:
    """Adds the store's levels and the rates and estimates derived from them to `result`."""
    level0 = open_acceptance(store).attrs.get("summary", {})
    levels = store_levels(store, draws=rcfg.samples_per_cell)
    sims = sum(lv["simulations"] for lv in levels)
    before = result.get("simulations_before", 0)
    lattices = multiscale.level_lattices(grid, rcfg.spec)
    uniform = int(refine._reachable_cells(lattices[-1]))
    known = sum(lv["to_simulate"] for lv in levels)
    # This run's cells per second over all its levels (compilation excluded; the work in flight
    # when the budget stopped it is lost), and the level-0 sweep's alone: a uniform sweep's rate.
    wall = result.get("wall_s")
    # None: no wall time (--summarize-only), or nothing simulated (a resumed complete map).
    rate = (sims - before) / wall if wall and sims > before else None
    # The level-0 sweep's simulations per second (its cells per second times the draws per cell):
    # a uniform brute force simulates each fine centre once.
    rate0 = (level0.get("cells_per_s") or float("nan")) * rcfg.samples_per_cell
    steps = result.get("steps_per_cell")
    # The refined levels' rate: this run's time less its level-0 sweep's, when it ran one (a
    # resumed run whose level 0 was already complete spent all its time on refined levels).
    level0_sims = levels[0]["simulations"]
    if before >= level0_sims:
        refined_s, refined = wall, sims - before
    elif before == 0:
        refined_s = wall - (level0.get("wall_s") or 0.0) if wall else None
        refined = sims - level0_sims
    else:  # level 0 resumed part-way: its share of this run's time is not known
        refined_s, refined = None, None
    result.update(
        stopped=result.get("stopped")
        or ("budget" if any(lv["complete"] < 1 for lv in levels) else None),
        levels=levels,
        level0_sweep=level0,
        simulations=sims,
        simulations_this_run=sims - before,
        cells_per_s=rate,
        env_steps_per_s=rate * steps if rate is not None and steps else None,
        level0_cells_per_s=level0.get("cells_per_s"),
        level0_simulations_per_s=rate0,
        level0_env_steps_per_s=rate0 * steps if steps else None,
        refined_wall_s=refined_s,
        refined_cells_per_s=refined / refined_s if refined and refined_s else None,
        uniform_fine_cells=uniform,
        uniform_fine_estimated_s=uniform / rate0,
        level1_uniform_cells=int(lattices[1].size),
        known_cells_to_simulate=known,
        known_cells_estimated_s=known / rate0,
    )
    return result


def summarize_safely(store, grid, rcfg, result: dict) -> dict:
    """`summarize`, noting in `result` an interruption (Ctrl-C, `timeout -s INT`) instead of it."""
    try:
        t = time.perf_counter()
        summarize(store, grid, rcfg, result)
        result["summary_s"] = time.perf_counter() - t
    except KeyboardInterrupt:
        result["summary_interrupted"] = True
    return result


def load_sample(path: Path, finest: multiscale.Lattice) -> tuple[np.ndarray, np.ndarray]:
    """A saved check sample (`check_sample`'s npz): its cells on `finest` and their codes.

    Args:
      path: the npz.
      finest: the lattice of the map's last level once complete (its refine settings'), which
        the sample's cells must lie on.
    """
    saved = np.load(path)
    index, truth = saved["index"].astype(np.int64), saved["truth"]
    if index.shape[1:] != (6,) or (index.max(axis=0) >= np.asarray(finest.shape)).any():
        raise SystemExit(f"{path}: its cells are not on this map's finest lattice {finest.shape}")
    return index, truth


def scored_sample(
    amap: multiscale.MultiscaleMap, finest: multiscale.Lattice, index: np.ndarray, truth
) -> dict:
    """A saved sample (`load_sample`) scored against a map, perhaps a partial one.

    A map whose levels stop above `finest` is scored on its own finest stored level.
    """
    stored = np.asarray(amap.lattices[-1].shape)
    index = index // (np.asarray(finest.shape) // stored)  # onto the finest level stored so far
    return {
        "cells": len(truth),
        "lattice_shape": list(finest.shape),
        "scored_on": stored.tolist(),
        "truth_codes": np.bincount(truth, minlength=5).tolist(),
        "depths": score_sample(amap, index, truth),
    }


def level1_now(amap: multiscale.MultiscaleMap, rcfg: refine.RefineConfig, index, truth) -> dict:
    """Level 1's blocks as this version's rule chooses them from the store's level 0.

    The store's own blocks were chosen by the rule of the run that wrote it; these are what a run
    of this version would simulate next, and how many of the sample's accepted cells (`index`
    on the finest lattice, `truth` their codes) they hold (the most that refining them can find).
    """
    factors = multiscale.level_factors(amap.grid, rcfg.spec)[0]
    blocks = refine.uncertain_cells(amap, 0, factors)
    # The sample's level-0 cells: its finest indices divided by every level's children.
    scale = np.prod(multiscale.level_factors(amap.grid, rcfg.spec), axis=0)
    keys = np.ravel_multi_index((index // scale).T, amap.grid.shape)
    accepted = np.isin(truth, SUCCEEDED)
    return {
        "blocks": int(len(blocks)),
        "cells": int(len(blocks) * math.prod(factors)),
        "accepted": int(accepted.sum()),
        "accepted_reached": int((accepted & np.isin(keys, blocks)).sum()),
    }


# Fields of `--given` that belong to the JSON's top level rather than to the object's entry.
TOP_LEVEL = ("device", "host")


def stored_facts(store: Path, given: dict) -> dict:
    """What a run would have recorded, from a store (and `given`) rather than a simulator."""
    root = open_acceptance(store)
    level0 = root.attrs.get("summary", {})
    sim = root.attrs.get("sim", {})
    result = {
        "object": root.attrs.get("object", {}).get("name"),
        "store": str(store),
        "budget_s": None,
        "simulations_before": 0,
        "impl": sim.get("impl") if sim.get("backend") == "mjx" else "native",
        "sim_device": None,
        "batch_size": sim.get("batch_size"),
        # The level-0 sweep stored both rates: their ratio is the steps per cell.
        "steps_per_cell": round(level0["env_steps_per_s"] / level0["cells_per_s"])
        if level0.get("cells_per_s")
        else None,
        "sim_config": sim,
        "setup_s": None,
        "compile_s": None,
        "wall_s": None,
        "stopped": None,
    }
    result.update({k: v for k, v in given.items() if k not in TOP_LEVEL})
    return result


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--objects", nargs="+", default=["cracker_box"])
    p.add_argument("--levels", type=int, default=2)
    p.add_argument("--batch-size", type=int, default=32768)
    p.add_argument("--impl", default="auto")
    p.add_argument("--backend", default="mjx", help="mjx, or native for a CPU check")
    p.add_argument("--budget-s", type=float, default=420.0, help="per object, level 0 included")
    p.add_argument("--store-dir", default="maps/refine_gpu")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--tiny", action="store_true")
    p.add_argument("--samples-per-cell", type=int, default=1, help="refine.samples_per_cell")
    p.add_argument("--t-target-mm", type=float, default=0.0, help="refine.t_target, in mm")
    p.add_argument("--r-target-deg", type=float, default=0.0, help="refine.r_target, in degrees")
    p.add_argument(
        "--check-cells", type=int, default=0, help="random finest cells simulated once complete"
    )
    p.add_argument("--check-seed", type=int, default=0)
    p.add_argument("--summarize-only", type=Path, metavar="STORE", help="no simulator: a store")
    p.add_argument("--given", type=Path, help="with --summarize-only: a JSON of measured fields")
    p.add_argument(
        "--check-from",
        type=Path,
        metavar="NPZ",
        help="with --summarize-only: score a saved check sample (*.check.npz) against the store",
    )
    args = p.parse_args()
    grid = TINY_GRID if args.tiny else DEFAULT_GRID
    rcfg = refine.RefineConfig(
        enabled=True,
        levels=args.levels,
        factor=2,
        t_target=args.t_target_mm / 1000,
        r_target=math.radians(args.r_target_deg),
        samples_per_cell=args.samples_per_cell,
    )
    given = json.loads(args.given.read_text()) if args.given else {}
    out = {
        "device": device() if not args.summarize_only else given.get("device"),
        "host": platform.node() if not args.summarize_only else given.get("host"),
        "versions": versions(),
        "grid": grid.to_attrs(),
        "objects": [],
    }

    def write() -> None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(out, indent=1))

    if args.summarize_only:
        store = args.summarize_only
        amap = multiscale.open_multiscale(store)
        grid = amap.grid
        settings = amap.attrs.get("refine", {})
        rcfg = refine.RefineConfig(
            enabled=True,
            levels=settings.get("levels", 0),
            factor=settings.get("factor", 2),
            t_target=settings.get("t_target", 0.0),
            r_target=settings.get("r_target", 0.0),
            samples_per_cell=settings.get("samples_per_cell", 1),
        )
        # The run's versions are the store's; this process only summarised it.
        out.update(
            versions=amap.root.attrs.get("versions"),
            summarized_by=versions(),
            grid=grid.to_attrs(),
        )
        out["objects"].append(stored_facts(store, given))
        if given:
            out["objects"][-1]["given"] = sorted(given)
        if args.check_from:
            finest = multiscale.level_lattices(grid, rcfg.spec)[-1]
            index, truth = load_sample(args.check_from, finest)
            check = {"from": str(args.check_from), **scored_sample(amap, finest, index, truth)}
            check["level1_now"] = level1_now(amap, rcfg, index, truth)
            out["objects"][-1]["check"] = check
        summarize_safely(store, grid, rcfg, out["objects"][-1])
        write()
        return
    for name in args.objects:
        result = {}
        out["objects"].append(result)
        try:
            simulate(name, grid, rcfg, args, result, write)
        except KeyboardInterrupt:  # before the budget's own stop (e.g. while compiling)
            result["stopped"] = "interrupted: KeyboardInterrupt outside the refinement's budget"
            write()
        if Path(result["store"]).exists():
            summarize_safely(Path(result["store"]), grid, rcfg, result)
        write()  # after each object: nothing lost
        if "levels" not in result:
            print(f"{name}: interrupted during the summary; {args.out} has the run's facts")
            break
        wall, rate = result.get("wall_s"), result["env_steps_per_s"]
        print(
            f"{name}: {result['simulations']} simulations in {wall or float('nan'):.1f} s "
            f"({rate or float('nan'):.3g} env-steps/s), stopped: {result['stopped']}; "
            + ", ".join(
                f"level {lv['level']} {100 * lv['complete']:.0f} %" for lv in result["levels"]
            ),
            flush=True,
        )


if __name__ == "__main__":
    main()
