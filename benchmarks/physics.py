"""The grasp physics studies of docs/physics.md, in native MuJoCo on the CPU cores.

Subcommands (each writes its raw results as JSON under --out and prints a markdown table):

    python benchmarks/physics.py creep        # creep over the hold at zero error, per setting
    python benchmarks/physics.py scan         # near-grasp cells: every measure, per object
    python benchmarks/physics.py thresholds   # slip / turn distributions of the lifted scan cells
    python benchmarks/physics.py timestep     # outcomes at the timestep and at half of it
    python benchmarks/physics.py timestep --timestep 0.002 --objects mug   # from 2 ms against 1 ms
    python benchmarks/physics.py select       # stratified agreement cells -> tests/data/agreement
    python benchmarks/physics.py recode --objects mug   # their native codes again, on today's physics
    python benchmarks/physics.py rim          # a rim grasp (bowl, mug): tilt, radius, height

Objects are the five procedural stand-ins and, with --mesh-dir (default ../shared/ycb when it
exists), the five real YCB meshes, whose CoACD hulls come from tests/data/coacd.
"""

import argparse
import concurrent.futures
import dataclasses
import itertools
import json
import multiprocessing
import os
import time
from pathlib import Path

import mujoco
import numpy as np

from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.sim import objects
from taskpose_mjx.sim.scenes import grasp as scene
from taskpose_mjx.sim.tasks import grasp, grasp_native

ROOT = Path(__file__).resolve().parents[1]
CODES = {1: "failure", 2: "success", 3: "unstable", 4: "invalid"}
# Near-grasp cells: where outcomes mix. Translations within 2 cm, rotations within 30 degrees.
NEAR_GRID = dict(
    t_limits=[0.02] * 3, t_step=0.01, r_limits=[np.radians(30)] * 3, r_step=np.radians(7.5)
)
# Where a class is short near the grasp (unstable cells are rare): the default grid's own range.
WIDE_GRID = dict(
    t_limits=[0.03] * 3, t_step=0.01, r_limits=[np.radians(45)] * 3, r_step=np.radians(15)
)


def object_configs(mesh_dir: Path | None, which: str = "both") -> dict[str, grasp.GraspConfig]:
    """Grasp configs keyed `name` (stand-in) and `name (real)` (YCB mesh)."""
    out = {}
    for name in objects.PROCEDURAL_OBJECTS:
        cfg = grasp.default_config(name)
        if which in ("both", "standin"):
            out[name] = cfg
        mesh = mesh_dir / objects.YCB_IDS[name] / "textured.obj" if mesh_dir else None
        if which in ("both", "real") and mesh is not None and mesh.exists():
            real = dataclasses.replace(cfg.object, mesh=str(mesh))
            out[f"{name} (real)"] = dataclasses.replace(cfg, object=real)
    return out


def with_sim(cfg: grasp.GraspConfig, **sim) -> grasp.GraspConfig:
    return dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, **sim))


_WORKER: dict = {}


def _measure_cells(cfg: grasp.GraspConfig, errors: np.ndarray) -> list[dict]:
    """Native measures of each error, as plain dicts (with the outcome code)."""
    key = json.dumps(dataclasses.asdict(cfg), sort_keys=True, default=str)
    if key not in _WORKER:
        obj = objects.load_object(cfg.object)
        m = scene.build_model(obj, cfg.gripper, cfg.sim)
        params = grasp_native.native_params(cfg, m, obj.T_og)
        _WORKER.clear()
        _WORKER[key] = (m, mujoco.MjData(m), params)
    m, d, p = _WORKER[key]
    out = []
    for ms in grasp_native.measure_cells(m, d, errors, p):
        row = {k: np.asarray(v, float).tolist() for k, v in ms._asdict().items()}
        row["code"] = int(grasp.classify(ms, cfg.task, np))
        out.append(row)
    return out


def measure_all(
    cfg: grasp.GraspConfig, errors: np.ndarray, pool: concurrent.futures.Executor | None
) -> list[dict]:
    """`_measure_cells` over a pool, in chunks, keeping the order."""
    errors = np.asarray(errors, float)
    if pool is None:
        return _measure_cells(cfg, errors)
    size = max(1, int(np.ceil(len(errors) / 16)))
    chunks = [errors[i : i + size] for i in range(0, len(errors), size)]
    return list(itertools.chain(*pool.map(_measure_cells, [cfg] * len(chunks), chunks)))


def make_pool(workers: int):
    if workers <= 1:
        return None
    ctx = multiprocessing.get_context("spawn")
    return concurrent.futures.ProcessPoolExecutor(workers, mp_context=ctx)


def near_cells(n: int, seed: int, wide: bool = False) -> np.ndarray:
    grid = ErrorGrid(**(WIDE_GRID if wide else NEAR_GRID))
    cells = np.random.default_rng(seed).choice(grid.size, min(n, grid.size), replace=False)
    return grid.errors(np.sort(cells))


def write(out: Path, name: str, payload: dict, table: str) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{name}.json").write_text(json.dumps(payload))
    (out / f"{name}.md").write_text(table + "\n")
    print(table)


def cmd_creep(args, pool):
    """Creep over the hold at zero error, for each cone x impratio x solver x iterations."""
    cfgs = object_configs(args.mesh_dir)
    settings = list(
        itertools.product(
            args.cones,
            args.impratios,
            args.solvers,
            args.iterations,
            args.timeconsts,
            args.impedances,
        )
    )
    rows = []
    for cone, impratio, solver, iters, tc, imp in settings:
        dmin, dmax = (float(x) for x in imp.split(":"))
        sim = dict(
            cone=cone,
            impratio=impratio,
            solver=solver,
            iterations=iters,
            ls_iterations=args.ls_iterations or iters,
            contact_timeconst=tc,
            contact_dmin=dmin,
            contact_dmax=dmax,
        )
        futures = {
            label: pool.submit(_measure_cells, with_sim(cfg, **sim), np.zeros((1, 6)))
            if pool
            else None
            for label, cfg in cfgs.items()
        }
        for label, cfg in cfgs.items():
            f = futures[label]
            (r,) = f.result() if f else _measure_cells(with_sim(cfg, **sim), np.zeros((1, 6)))
            rows.append({**sim, "object": label, **r})
    labels = list(cfgs)
    lines = [
        "creep over the hold (mm) at zero error; outcome code in brackets",
        "",
        "| cone | impratio | solver | iterations | timeconst | dmin:dmax | "
        + " | ".join(labels)
        + " | max |",
        "| --- | ---: | --- | ---: | ---: | --- | "
        + " | ".join("---:" for _ in labels)
        + " | ---: |",
    ]
    keys = ("cone", "impratio", "solver", "iterations", "contact_timeconst", "imp")
    for r in rows:
        r["imp"] = f"{r['contact_dmin']:g}:{r['contact_dmax']:g}"
    for setting in settings:
        sel = [r for r in rows if tuple(r[k] for k in keys) == setting]
        cone, impratio, solver, iters, tc, imp = setting
        cells = [f"{1e3 * r['creep']:.2f} ({r['code']})" for r in sel]
        worst = max(1e3 * r["creep"] for r in sel)
        lines.append(
            f"| {cone} | {impratio:g} | {solver} | {iters} | {tc:g} | {imp} | "
            + " | ".join(cells)
            + f" | {worst:.2f} |"
        )
    write(args.out, "creep", {"rows": rows}, "\n".join(lines))


def cmd_scan(args, pool):
    """Every measure of `--cells` random near-grasp cells per object (the other studies' input)."""
    cfgs = object_configs(args.mesh_dir, args.which)
    if args.objects:
        cfgs = {k: v for k, v in cfgs.items() if k in args.objects}
    # A top-up scan (more near-grasp cells, or the wide grid) feeds `select` where a class is
    # short; it draws other cells than the main scan.
    topup = args.wide or args.topup
    errors = near_cells(args.cells, args.seed + 7 * topup, args.wide)
    grid = WIDE_GRID if args.wide else NEAR_GRID
    payload = {"grid": grid, "seed": args.seed, "errors": errors.tolist(), "objects": {}}
    lines = [
        "| object | cells | failure | success | unstable | invalid | stopped | s/cell |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for label, cfg in cfgs.items():
        t = time.perf_counter()
        rows = measure_all(cfg, errors, pool)
        wall = time.perf_counter() - t
        payload["objects"][label] = rows
        codes = np.array([r["code"] for r in rows])
        stopped = int(sum(r["stopped"] for r in rows))
        counts = " | ".join(str(int((codes == c).sum())) for c in CODES)
        lines.append(f"| {label} | {len(rows)} | {counts} | {stopped} | {wall / len(rows):.3f} |")
        print(lines[-1], flush=True)
        # `select` reads the top-up cells from `topup_*.json` and `wide_*.json`, beside the
        # main scan's `scan_*.json`.
        name = "wide" if args.wide else "topup" if args.topup else "scan"
        seed = f"_s{args.seed}" if topup and args.seed else ""  # more top-ups, other cells
        write(args.out, f"{name}_{args.which}{seed}", payload, "\n".join(lines))


def _reclassify(rows: list[dict]) -> list[dict]:
    """The rows' codes under the current thresholds (the scan stores every measure)."""
    task = grasp.TaskConfig()
    fields = grasp.Measures._fields
    for r in rows:
        ms = grasp.Measures(**{f: np.asarray(r[f]) for f in fields})
        r["code"] = int(grasp.classify(ms, task, np))
    return rows


def _load_scans(out: Path, prefix: str = "scan") -> tuple[dict, dict]:
    """Errors and rows per object label, from every `<prefix>_*.json` under `out`."""
    errors, objs = {}, {}
    for which in ("standin", "real", "both"):
        for p in sorted(out.glob(f"{prefix}_{which}*.json")):  # top-ups: one file per seed
            d = json.loads(p.read_text())
            for label, rows in d["objects"].items():
                e = np.array(d["errors"])[: len(rows)]
                if prefix != "scan" and label in objs:
                    e = np.concatenate([errors[label], e])
                    rows = objs[label] + rows
                errors[label] = e
                objs[label] = _reclassify(rows)
    if not objs and prefix == "scan":
        raise SystemExit(f"no scan_*.json under {out}: run the scan subcommand first")
    return errors, objs


def cmd_thresholds(args, pool):
    """Slip and in-hand turn of the cells lifted between both pads (before the thresholds)."""
    _, objs = _load_scans(args.out)
    task = grasp.TaskConfig()
    edges_t = np.array([0, 1, 2, 3, 5, 7.5, 10, 15, 20, 30, 50, 1e9])
    edges_r = np.array([0, 1, 2, 3, 5, 7.5, 10, 15, 20, 30, 45, 1e9])
    hist = {}
    for label, rows in objs.items():
        lifted = [r for r in rows if r["code"] in (2, 3)]
        t = np.array([1e3 * r["slip_t"] for r in lifted])
        rot = np.array([np.degrees(np.arccos(np.clip(r["slip_cos"], -1, 1))) for r in lifted])
        hist[label] = {
            "lifted": len(lifted),
            "slip_mm": np.histogram(t, edges_t)[0].tolist(),
            "turn_deg": np.histogram(rot, edges_r)[0].tolist(),
            "slip_mm_values": t.tolist(),
            "turn_deg_values": rot.tolist(),
        }

    def fmt(edges):
        return [f"{a:g}-{b:g}" if b < 1e8 else f">{a:g}" for a, b in itertools.pairwise(edges)]

    lines = [
        f"lifted cells (both pads, off the table) by slip of the grasp point (mm); thresholds now "
        f"{1e3 * task.slip_translation:g} mm and {np.degrees(task.slip_rotation):g} deg",
        "",
        "| object | lifted | " + " | ".join(fmt(edges_t)) + " |",
        "| --- | ---: | " + " | ".join("---:" for _ in edges_t[1:]) + " |",
    ]
    for label, h in hist.items():
        lines.append(f"| {label} | {h['lifted']} | " + " | ".join(map(str, h["slip_mm"])) + " |")
    lines += [
        "",
        "the same cells by in-hand turn (deg)",
        "",
        "| object | lifted | " + " | ".join(fmt(edges_r)) + " |",
        "| --- | ---: | " + " | ".join("---:" for _ in edges_r[1:]) + " |",
    ]
    for label, h in hist.items():
        lines.append(f"| {label} | {h['lifted']} | " + " | ".join(map(str, h["turn_deg"])) + " |")
    write(args.out, "thresholds", hist, "\n".join(lines))


def cmd_timestep(args, pool):
    """Outcomes of the same near-grasp cells at the timestep and at half of it (and iterations).

    The base timestep is the config's, or `--timestep` (a study of another setting: the default
    stays as it is); the results go to `timestep_<which>.json`, or `timestep_<which>_<dt>.json`.
    """
    cfgs = object_configs(args.mesh_dir, args.which)
    if args.objects:
        cfgs = {k: v for k, v in cfgs.items() if k in args.objects}
    if args.timestep is not None:
        cfgs = {k: with_sim(v, timestep=args.timestep) for k, v in cfgs.items()}
    out_name = f"timestep_{args.which}" + (f"_{args.timestep:g}" if args.timestep else "")
    errors = near_cells(args.cells, args.seed + 1)
    payload = {"errors": errors.tolist(), "objects": {}}
    lines = [
        "| object | cells | base outcomes (F/S/U/I) | variant | changed | changed % "
        "| variant outcomes | CPU s per cell (base / variant) |",
        "| --- | ---: | --- | --- | ---: | ---: | --- | --- |",
    ]

    def timed(c: grasp.GraspConfig) -> tuple[np.ndarray, float | None]:
        # CPU time per cell, in this process only (a pool's workers are not counted).
        t0 = time.process_time()
        codes = np.array([r["code"] for r in measure_all(c, errors, pool)])
        return codes, (time.process_time() - t0) / len(errors) if pool is None else None

    for label, cfg in cfgs.items():
        base, base_cpu = timed(cfg)
        payload["objects"][label] = {"base": base.tolist(), "cpu_s_per_cell": {"base": base_cpu}}
        variants = {
            f"timestep {cfg.sim.timestep / 2:g}": with_sim(
                cfg,
                timestep=cfg.sim.timestep / 2,
            ),
            f"iterations {2 * cfg.sim.iterations}": with_sim(
                cfg, iterations=2 * cfg.sim.iterations, ls_iterations=2 * cfg.sim.ls_iterations
            ),
        }
        for name, vcfg in variants.items():
            if args.only_timestep and not name.startswith("timestep"):
                continue
            codes, cpu = timed(vcfg)
            payload["objects"][label][name] = codes.tolist()
            payload["objects"][label]["cpu_s_per_cell"][name] = cpu
            changed = int((codes != base).sum())
            cnt = lambda c: "/".join(str(int((c == k).sum())) for k in CODES)  # noqa: E731
            cost = f"{base_cpu:.3f} / {cpu:.3f}" if cpu is not None else "(pool)"
            lines.append(
                f"| {label} | {len(errors)} | {cnt(base)} | {name} | {changed} "
                f"| {100 * changed / len(errors):.2f} | {cnt(codes)} | {cost} |"
            )
            print(lines[-1], flush=True)
        write(args.out, out_name, payload, "\n".join(lines))


def cmd_select(args, pool):
    """Stratified agreement cells: `--per-class` native cells of each of failure, success and
    unstable per object, drawn from the scan, topped up from the top-up scans (`scan --topup`,
    `scan --wide`) where a class is short, and a few invalid ones when there are any."""
    errors, objs = _load_scans(args.out)
    wide_errors, wide = _load_scans(args.out, "topup")
    more_errors, more = _load_scans(args.out, "wide")
    for label, rows in more.items():
        if label in wide:
            wide_errors[label] = np.concatenate([wide_errors[label], more_errors[label]])
            wide[label] = wide[label] + rows
        else:
            wide_errors[label], wide[label] = more_errors[label], rows
    rng = np.random.default_rng(args.seed)
    dest = ROOT / "tests" / "data" / "agreement"
    dest.mkdir(parents=True, exist_ok=True)
    lines = [
        "| object | failure | success | unstable | invalid | cells | from the top-up scan |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for label, rows in objs.items():
        if args.objects and label not in args.objects:
            continue
        pool_e = [errors[label]]
        codes = [np.array([r["code"] for r in rows])]
        if label in wide:
            # A top-up scan draws its own random cells; leave out those the main scan holds.
            seen = {tuple(e) for e in np.round(errors[label], 9).tolist()}
            new = []
            for e in map(tuple, np.round(wide_errors[label], 9).tolist()):
                new.append(e not in seen)
                seen.add(e)
            pool_e.append(wide_errors[label][new])
            codes.append(np.array([r["code"] for r in wide[label]])[new])
        chosen_e, chosen_c, topped = [], [], 0
        for c in (1, 2, 3, 4):
            want = args.per_class if c != 4 else args.per_class // 4
            for i, (e, k) in enumerate(zip(pool_e, codes, strict=True)):
                idx = np.flatnonzero(k == c)
                take = sorted(rng.choice(idx, min(want, len(idx)), replace=False).tolist())
                chosen_e += e[take].tolist()
                chosen_c += k[take].tolist()
                topped += len(take) if i else 0
                want -= len(take)
        name = label.replace(" (real)", "_real")
        data = {
            "object": label,
            "source": "benchmarks/physics.py scan (+ scan --wide) and select, native MuJoCo",
            "errors": chosen_e,
            "native": chosen_c,
        }
        (dest / f"{name}.json").write_text(json.dumps(data))
        cnt = [chosen_c.count(c) for c in (1, 2, 3, 4)]
        lines.append(
            f"| {label} | " + " | ".join(map(str, cnt)) + f" | {len(chosen_c)} | {topped} |"
        )
    write(args.out, "select", {}, "\n".join(lines))


def cmd_recode(args, pool):
    """The stored agreement cells of `--objects` simulated natively again on today's defaults
    (after a physics change that concerns them alone, such as the mug's own timestep): the cells
    stay, their stored native codes are rewritten, and the table says how many changed and
    whether each class still holds the tests' 20 cells (`recode.md`; the mug's run is kept as
    `recode_mug.*`)."""
    cfgs = object_configs(args.mesh_dir, args.which)
    dest = ROOT / "tests" / "data" / "agreement"
    lines = [
        "| object | timestep | cells | changed | failure | success | unstable | invalid |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    payload = {}
    for label in args.objects or cfgs:
        cfg = cfgs[label]
        path = dest / f"{label.replace(' (real)', '_real')}.json"
        data = json.loads(path.read_text())
        rows = measure_all(cfg, np.asarray(data["errors"], float), pool)
        codes = [r["code"] for r in rows]
        changed = sum(a != b for a, b in zip(data["native"], codes, strict=True))
        payload[label] = {"timestep": cfg.sim.timestep, "before": data["native"], "after": codes}
        data["native"] = codes
        data["source"] += f"; codes recomputed at timestep {cfg.sim.timestep:g} (physics.py recode)"
        path.write_text(json.dumps(data))
        cnt = [codes.count(c) for c in (1, 2, 3, 4)]
        lines.append(
            f"| {label} | {cfg.sim.timestep:g} | {len(codes)} | {changed} | "
            + " | ".join(map(str, cnt))
            + " |"
        )
    write(args.out, "recode", payload, "\n".join(lines))


def neighbour_errors() -> np.ndarray:
    """Zero error and its ten neighbours: +-5 mm along tx, ty, tz and +-5 degrees about rx, ry."""
    errors = np.zeros((11, 6))
    for k, (axis, v) in enumerate([(a, 0.005) for a in range(3)] + [(3, 0.0873), (4, 0.0873)]):
        errors[1 + 2 * k, axis], errors[2 + 2 * k, axis] = v, -v
    return errors


# Rim grasps: the body axis (object x of the axis) and the side of it the TCP sits on.
RIM_AXIS = {"bowl": (0.0, 1.0), "mug": (-0.0123, -1.0)}


def cmd_rim(args, pool):
    """A rim grasp of the bowl or the mug: tool z down, fingers closing radially, tilted about the
    rim's tangent; for each tilt x TCP radius (from the body axis) x TCP height, the outcomes of
    zero error and its ten neighbours (`neighbour_errors`) on the stand-in and the real mesh, and
    the creep over the hold at zero error."""
    name = args.rim_object
    axis_x, side = RIM_AXIS[name]
    cfgs = object_configs(args.mesh_dir)
    cfgs = {k: v for k, v in cfgs.items() if k.split(" ")[0] == name}
    errors = neighbour_errors()
    rows = []
    lines = [
        "outcomes of zero error, then +-5 mm tx, ty, tz and +-5 deg rx, ry (2 success, 3 unstable, "
        "1 failure); turn in the hand at zero error",
        "",
        "| tilt (deg) | r (m) | z (m) | object | zero error | neighbours | successes | turn (deg) "
        "| creep (mm) |",
        "| ---: | ---: | ---: | --- | ---: | --- | ---: | ---: | ---: |",
    ]
    for tilt, r, z in itertools.product(args.tilts, args.radii, args.heights):
        euler = (-(np.pi - np.radians(tilt)), 0.0, np.pi / 2)
        for label, cfg in cfgs.items():
            pos = (axis_x + side * r, 0.0, z)
            g = dataclasses.replace(cfg.object.grasp, pos=pos, euler=euler)
            c = dataclasses.replace(cfg, object=dataclasses.replace(cfg.object, grasp=g))
            res = measure_all(c, errors, pool)
            codes = [x["code"] for x in res]
            turn = np.degrees(np.arccos(np.clip(res[0]["slip_cos"], -1, 1)))
            rows.append({"tilt_deg": tilt, "r": r, "z": z, "object": label, "rows": res})
            lines.append(
                f"| {tilt:g} | {r:g} | {z:g} | {label} | {codes[0]} | "
                f"{' '.join(map(str, codes[1:]))} | {codes.count(2)}/11 | {turn:.1f} "
                f"| {1e3 * res[0]['creep']:.2f} |"
            )
            print(lines[-1], flush=True)
    write(args.out, f"rim_{name}", {"errors": errors.tolist(), "rows": rows}, "\n".join(lines))


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "command", choices=["creep", "scan", "thresholds", "timestep", "select", "recode", "rim"]
    )
    default_mesh = ROOT.parent / "shared" / "ycb"
    p.add_argument("--mesh-dir", type=Path, default=default_mesh if default_mesh.exists() else None)
    p.add_argument("--which", choices=["both", "standin", "real"], default="both")
    p.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "physics")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument("--cells", type=int, default=600)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--per-class", type=int, default=24)
    p.add_argument("--only-timestep", action="store_true")
    p.add_argument(
        "--timestep", type=float, default=None, help="timestep: the base step (default: config's)"
    )
    p.add_argument("--wide", action="store_true", help="scan: the wide grid, to top classes up")
    p.add_argument("--topup", action="store_true", help="scan: more near cells, to top up")
    p.add_argument(
        "--objects", nargs="+", default=None, help="scan, select, timestep, recode: these labels"
    )
    p.add_argument("--cones", nargs="+", default=["pyramidal", "elliptic"])
    p.add_argument("--impratios", type=float, nargs="+", default=[1, 3, 10, 30, 100])
    p.add_argument("--solvers", nargs="+", default=["newton"])
    p.add_argument("--iterations", type=int, nargs="+", default=[8])
    p.add_argument(
        "--ls-iterations", type=int, default=None, help="creep: line search (default: --iterations)"
    )
    p.add_argument("--timeconsts", type=float, nargs="+", default=[0.02])
    p.add_argument("--impedances", nargs="+", default=["0.9:0.95"], help="dmin:dmax")
    p.add_argument("--rim-object", choices=sorted(RIM_AXIS), default="bowl", help="rim")
    p.add_argument("--tilts", type=float, nargs="+", default=[5, 15, 20, 25, 30], help="rim")
    p.add_argument("--radii", type=float, nargs="+", default=[0.071, 0.0748], help="rim")
    p.add_argument("--heights", type=float, nargs="+", default=[0.035, 0.040, 0.043], help="rim")
    args = p.parse_args()
    os.environ.setdefault("TASKPOSE_CACHE", str(ROOT / "tests" / "data" / "coacd"))
    pool = make_pool(args.workers)
    try:
        globals()[f"cmd_{args.command}"](args, pool)
    finally:
        if pool is not None:
            pool.shutdown()


if __name__ == "__main__":
    main()
