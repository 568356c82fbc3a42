"""The mug hung by its handle from one finger: the one-pad lift of docs/physics.md's named cases.

Native MuJoCo, in this process, the mug at its own 1 ms step (any object: `--object`). Modes:

- `search`: random cells of the default grasp grid's range (translations within `--t`, tx ... ry
  within `--r`, any rz), one `rng.uniform` draw per cell from `--seed`; every cell's measures go
  to `one_pad_search_<object>_s<seed>.jsonl.gz`, and it prints the cells that ended off the table
  (centre of mass 3 cm up, lowest point 5 mm clear, no stop) with fewer than two pads touching.
- `around`: `--cells` random cells within `--span-mm` / `--span-deg` of the cell, how many end
  hung from the fingers and how they are classified (`one_pad_around_<object>_<tag>.jsonl.gz`).
- `near`: around each one-pad cell of a search file (`--hits`), the cell and `--cells` - 1
  random cells within the spans, on this object (`one_pad_near_<object>.jsonl.gz`): the stand-in's
  cases tried on the real mesh.
- `cell`: one cell and its neighbours `--sizes` (0.001, 0.5 and 1) mm / degree off along each
  error axis (36), with the contacts of the object at the end of the hold, and the centre's pad
  readings through its rollout; a markdown table and JSON
  (`one_pad_mug_<object>_<tag>.{md,json}`).

    python benchmarks/one_pad_mug.py search --cells 3000 --seed 1
    python benchmarks/one_pad_mug.py search --real --cells 3000 --seed 3
    python benchmarks/one_pad_mug.py cell                # the test's cell, -18 4 2 7 -39 -69
    python benchmarks/one_pad_mug.py cell --real --error -18 2 4 4.5 -38.5 -68.5
    python benchmarks/one_pad_mug.py cell --error -25 -25 0 -25 -25 85 --tag hook_rz85
    python benchmarks/one_pad_mug.py cell --error -30 -20 0 -30 -30 90 --tag grid_cell
    python benchmarks/one_pad_mug.py around --cells 200 --seed 0
    python benchmarks/one_pad_mug.py near --real --cells 30 --seed 5 \\
        --hits benchmarks/results/physics/one_pad_search_mug_s1.jsonl.gz
    python benchmarks/one_pad_mug.py summary   # the searches' counts from their files
"""

import argparse
import collections
import dataclasses
import gzip
import itertools
import json
import os
import shutil
import tempfile
from pathlib import Path

import mujoco
import numpy as np

from taskpose_mjx.sim import objects
from taskpose_mjx.sim.scenes import grasp as scene
from taskpose_mjx.sim.tasks import grasp, grasp_native

ROOT = Path(__file__).resolve().parents[1]
YCB = ROOT.parent / "shared" / "ycb"


def setup(name: str, real: bool) -> tuple:
    """The config, model, data and rollout parameters of an object (its real mesh if `real`)."""
    cfg = grasp.default_config(name)
    if real:
        mesh = YCB / objects.YCB_IDS[name] / "textured.obj"
        cfg = dataclasses.replace(cfg, object=dataclasses.replace(cfg.object, mesh=str(mesh)))
    obj = objects.load_object(cfg.object)
    m = scene.build_model(obj, cfg.gripper, cfg.sim)
    return cfg, m, mujoco.MjData(m), grasp_native.native_params(cfg, m, obj.T_og)


def contacts(m: mujoco.MjModel, d: mujoco.MjData, body: int) -> list[tuple[str, str, float]]:
    """(other geom, object geom, normal force N) of every contact of the object body."""
    out = []
    for i in range(d.ncon):
        a, b = d.contact.geom[i]
        if body in (m.geom_bodyid[a], m.geom_bodyid[b]):
            f = np.zeros(6)
            mujoco.mj_contactForce(m, d, i, f)
            own, other = (a, b) if m.geom_bodyid[a] == body else (b, a)
            out.append((m.geom(int(other)).name, m.geom(int(own)).name, float(f[0])))
    return out


def measure(cfg, m, d, params, error: np.ndarray, on_step=None) -> dict:
    poses = grasp_native.tool_poses(np.asarray(error, float)[None], params)
    ms = grasp_native.measure(m, d, *(a[0] for a in poses), params, on_step)
    return {
        "error": [float(x) for x in error],
        "code": int(grasp.classify(ms, cfg.task, np)),
        "rise": float(ms.rise),
        "clear": float(ms.clearance),
        "touch": [float(x) for x in ms.touch],
        "stopped": bool(ms.stopped),
        "peak": float(ms.peak_force),
        "slip": float(ms.slip_t),
        "turn": float(np.degrees(np.arccos(np.clip(ms.slip_cos, -1.0, 1.0)))),
        "geoms": sorted({a for a, _, _ in contacts(m, d, params.index.object_body)}),
    }


def held_up(r: dict) -> bool:
    """Off the table with the gripper (the search's filter, looser than `lifted`)."""
    return r["rise"] > 0.03 and r["clear"] > 0.005 and not r["stopped"]


def pads(r: dict, touch_min: float) -> int:
    return sum(t > touch_min for t in r["touch"])


def summary(rows: list[dict], touch_min: float) -> str:
    """Codes, and the cells off the table with the gripper by how many pads touch them."""
    up = [r for r in rows if held_up(r)]
    counts = collections.Counter(pads(r, touch_min) for r in up)
    codes = collections.Counter(r["code"] for r in rows)
    return (
        f"{len(rows)} cells, codes {dict(sorted(codes.items()))}; off the table with the gripper "
        f"{len(up)}: touched by 2 / 1 / 0 pads {counts[2]} / {counts[1]} / {counts[0]}"
    )


def summarise(args, cfg, m, d, params) -> None:
    for path in sorted(args.out.glob("one_pad_search_*.jsonl.gz")):
        with gzip.open(path, "rt") as f:
            rows = [json.loads(line) for line in f]
        print(f"{path.name}: {summary(rows, cfg.task.touch_min)}")
        for r in rows:
            if held_up(r) and pads(r, cfg.task.touch_min) < 2:
                e = np.concatenate([np.array(r["error"][:3]) * 1e3, np.degrees(r["error"][3:])])
                print(
                    f"  ({', '.join(f'{x:.1f}' for x in e)}) mm / deg: code {r['code']}, rise "
                    f"{1e3 * r['rise']:.0f} mm, touch {r['touch'][0]:.2f} / {r['touch'][1]:.2f}"
                    f" N, {', '.join(r['geoms']) or 'nothing'}"
                )


def search(args, cfg, m, d, params) -> None:
    rng = np.random.default_rng(args.seed)
    lo = np.array([-args.t] * 3 + [-args.r] * 2 + [-np.pi])
    hi = -lo
    name = f"{args.object}{'_real' if args.real else ''}"
    path = args.out / f"one_pad_search_{name}_s{args.seed}.jsonl.gz"
    rows = []
    with gzip.open(path, "wt") as f:
        for i in range(args.cells):
            r = measure(cfg, m, d, params, rng.uniform(lo, hi))
            rows.append(r)
            f.write(json.dumps(r) + "\n")
            if held_up(r) and pads(r, cfg.task.touch_min) < 2:
                print("cell", i, r, flush=True)
    print(f"{name}: {summary(rows, cfg.task.touch_min)}")
    print(f"wrote {path}")


def _centre(args) -> np.ndarray:
    return np.concatenate([np.array(args.error[:3]) * 1e-3, np.radians(args.error[3:])])


def around(args, cfg, m, d, params) -> None:
    """Random cells within --span-mm / --span-deg of the cell: how often the mug ends hung from the
    fingers, by how many pads touch it, and the codes of those cells."""
    rng = np.random.default_rng(args.seed)
    span = np.array([args.span_mm * 1e-3] * 3 + [np.radians(args.span_deg)] * 3)
    centre = _centre(args)
    name = f"{args.object}{'_real' if args.real else ''}_{args.tag}"
    rows = [
        measure(cfg, m, d, params, centre + rng.uniform(-span, span)) for _ in range(args.cells)
    ]
    with gzip.open(args.out / f"one_pad_around_{name}.jsonl.gz", "wt") as f:
        f.writelines(json.dumps(r) + "\n" for r in rows)
    print(
        f"{name}, within {args.span_mm} mm / {args.span_deg} deg: "
        f"{summary(rows, cfg.task.touch_min)}"
    )
    # Hung from the fingertips rather than squeezed: both pads above touch_min but one of them
    # under a twelfth of the grip force (the mug weighs 1.2 N, the grip is 60 N per pad).
    hung = [
        r for r in rows if r["code"] in (2, 3) and min(r["touch"]) < cfg.gripper.grip_force / 12
    ]
    codes = collections.Counter(r["code"] for r in hung)
    print(
        f"lifted (success or unstable) with one pad under {cfg.gripper.grip_force / 12:.0f} N: "
        f"{len(hung)}, codes {dict(sorted(codes.items()))}, touch "
        f"{[[round(t, 2) for t in r['touch']] for r in hung]}"
    )


def _phases(cfg, m, d, params, error: np.ndarray) -> list[str]:
    """What the pads read and how high the object is, through the rollout of one cell."""
    track = []

    def on_step(k, d):
        rise = d.xipos[params.index.object_body, 2] - params.com_z
        track.append((rise, *d.sensordata[list(params.index.pad_sensors)]))

    measure(cfg, m, d, params, error, on_step)
    t = np.array(track)
    hold = t[params.hold_step :]
    one = (hold[:, 1:] > cfg.task.touch_min).sum(axis=1) == 1
    return [
        f"end of closing (step {params.closed_step}): touch L / R {t[params.closed_step, 1]:.1f} / "
        f"{t[params.closed_step, 2]:.1f} N",
        *(
            f"lift, step {k}: rise {1e3 * t[k, 0]:.1f} mm, touch L / R {t[k, 1]:.2f} / "
            f"{t[k, 2]:.2f} N"
            for k in range(params.closed_step + 150, params.hold_step, 150)
        ),
        f"hold (steps {params.hold_step}-{len(t) - 1}): rise {1e3 * hold[:, 0].min():.1f}-"
        f"{1e3 * hold[:, 0].max():.1f} mm, "
        f"touch L {hold[:, 1].min():.2f}-{hold[:, 1].max():.2f} N, "
        f"R {hold[:, 2].min():.2f}-{hold[:, 2].max():.2f} N; one pad alone in "
        f"{100 * one.mean():.1f} % of its steps",
    ]


def near(args, cfg, m, d, params) -> None:
    """Around every one-pad cell of a search file (`--hits`, e.g. the stand-in's): the cell itself
    and `--cells` - 1 random cells within --span-mm / --span-deg, on this object (e.g. --real)."""
    with gzip.open(args.hits, "rt") as f:
        found = [json.loads(line) for line in f]
    hits = [r["error"] for r in found if held_up(r) and pads(r, cfg.task.touch_min) == 1]
    rng = np.random.default_rng(args.seed)
    span = np.array([args.span_mm * 1e-3] * 3 + [np.radians(args.span_deg)] * 3)
    rows = []
    for hit in hits:
        for i in range(args.cells):
            e = np.array(hit) + (rng.uniform(-span, span) if i else 0.0)
            rows.append({**measure(cfg, m, d, params, e), "hit": hit})
            if held_up(rows[-1]) and pads(rows[-1], cfg.task.touch_min) == 1:
                print("cell", len(rows) - 1, rows[-1], flush=True)
    name = f"{args.object}{'_real' if args.real else ''}"
    with gzip.open(args.out / f"one_pad_near_{name}.jsonl.gz", "wt") as f:
        f.writelines(json.dumps(r) + "\n" for r in rows)
    print(
        f"{name}, around the {len(hits)} one-pad cells of {args.hits.name}: "
        f"{summary(rows, cfg.task.touch_min)}"
    )


def neighbourhood(args, cfg, m, d, params) -> None:
    centre = _centre(args)
    cells = [("centre", centre)]
    for size, axis, sign in itertools.product(args.sizes, range(6), (-1, 1)):
        e = centre.copy()
        e[axis] += sign * (size * 1e-3 if axis < 3 else np.radians(size))
        unit = "mm" if axis < 3 else "deg"
        cells.append((f"{('tx', 'ty', 'tz', 'rx', 'ry', 'rz')[axis]} {sign * size:+g} {unit}", e))
    rows = []
    for label, e in cells:
        r = measure(cfg, m, d, params, e)
        rows.append({"cell": label, **r, "contacts": contacts(m, d, params.index.object_body)})
    lines = [
        "| cell | code | rise (mm) | clearance (mm) | touch L / R (N) | turn (deg) "
        "| pads touching | touching at the end (gripper geom: object geom, N) |",
        "| --- | ---: | ---: | ---: | --- | ---: | ---: | --- |",
    ]
    for r in rows:
        touching = ", ".join(f"{a}: {b} {f:.2f}" for a, b, f in r["contacts"])
        lines.append(
            f"| {r['cell']} | {r['code']} | {1e3 * r['rise']:.1f} | {1e3 * r['clear']:.1f} "
            f"| {r['touch'][0]:.2f} / {r['touch'][1]:.2f} | {r['turn']:.0f} "
            f"| {pads(r, cfg.task.touch_min)} | {touching} |"
        )
    one = sum(held_up(r) and pads(r, cfg.task.touch_min) == 1 for r in rows)
    codes = collections.Counter(r["code"] for r in rows)
    lines.append("")
    lines.append(
        f"{one} of {len(rows)} cells off the table touched by one pad; "
        f"codes {dict(sorted(codes.items()))}"
    )
    lines += ["", "The centre cell through its rollout:", ""]
    lines += [f"- {line}" for line in _phases(cfg, m, d, params, centre)]
    name = f"{args.object}{'_real' if args.real else ''}_{args.tag}"
    (args.out / f"one_pad_mug_{name}.json").write_text(json.dumps(rows, indent=1))
    (args.out / f"one_pad_mug_{name}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("mode", choices=["search", "cell", "around", "near", "summary"])
    p.add_argument("--object", default="mug")
    p.add_argument("--real", action="store_true", help="the real YCB mesh (../shared/ycb)")
    p.add_argument("--cells", type=int, default=3000)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--t", type=float, default=0.03, help="translation limit (m)")
    p.add_argument("--r", type=float, default=np.pi / 3, help="rx, ry limit (rad)")
    p.add_argument(
        "--error",
        type=float,
        nargs=6,
        default=[-18, 4, 2, 7, -39, -69],
        help="the cell: tx ty tz (mm), rx ry rz (deg)",
    )
    p.add_argument("--span-mm", type=float, default=5.0, help="around: translation span")
    p.add_argument("--span-deg", type=float, default=5.0, help="around: rotation span")
    p.add_argument(
        "--sizes",
        type=float,
        nargs="+",
        default=[0.001, 0.5, 1.0],
        help="cell: the neighbours' offsets (mm and degrees)",
    )
    p.add_argument("--hits", type=Path, help="near: a search's .jsonl.gz")
    p.add_argument("--tag", default="hook", help="names the cell's files")
    p.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "physics")
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        # The CoACD hulls the tests use, copied so that nothing writes into tests/data.
        shutil.copytree(ROOT / "tests" / "data" / "coacd", Path(tmp) / "coacd")
        os.environ["TASKPOSE_CACHE"] = str(Path(tmp) / "coacd")
        state = setup(args.object, args.real)
        {
            "search": search,
            "cell": neighbourhood,
            "around": around,
            "near": near,
            "summary": summarise,
        }[args.mode](args, *state)


if __name__ == "__main__":
    main()
