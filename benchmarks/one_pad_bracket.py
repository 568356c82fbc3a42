"""The one-pad lift of docs/physics.md's named cases: the slotted bracket of tests/test_grasp.py.

Native MuJoCo, in this process: the bracket at the nominal grasp and 0.5 and 1 mm / degree off
along each error axis, and, as the control, the same bracket without its post (nothing then
holds it against the palm: it slides into the other pad). Per cell: the code, the rise of its
centre of mass, its clearance above the table, the pads' touch readings, its tilt from upright,
the slide and turn in the hand, the peak wrist force before closing, and the gripper geoms that
touch it at the end of the hold. Prints a markdown table and writes JSON to --out.

    python benchmarks/one_pad_bracket.py
"""

import argparse
import itertools
import json
import os
import sys
import tempfile
from pathlib import Path

import mujoco
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import test_grasp  # noqa: E402 - the bracket's geometry lives beside its test

from taskpose_mjx.sim import objects  # noqa: E402
from taskpose_mjx.sim.scenes import grasp as scene  # noqa: E402
from taskpose_mjx.sim.tasks import grasp, grasp_native  # noqa: E402


def errors() -> list[tuple[str, np.ndarray]]:
    out = [("zero", np.zeros(6))]
    for size, axis, sign in itertools.product((0.5, 1.0), range(6), (-1, 1)):
        e = np.zeros(6)
        e[axis] = sign * (size * 1e-3 if axis < 3 else np.radians(size))
        unit = "mm" if axis < 3 else "deg"
        out.append((f"{('tx', 'ty', 'tz', 'rx', 'ry', 'rz')[axis]} {sign * size:+g} {unit}", e))
    return out


def run(cfg: grasp.GraspConfig, cells: list[tuple[str, np.ndarray]]) -> list[dict]:
    obj = objects.load_object(cfg.object)
    m = scene.build_model(obj, cfg.gripper, cfg.sim)
    params = grasp_native.native_params(cfg, m, obj.T_og)
    d = mujoco.MjData(m)
    body = params.index.object_body
    poses = grasp_native.tool_poses(np.array([e for _, e in cells]), params)
    rows = []
    for i, (label, e) in enumerate(cells):
        ms = grasp_native.measure(m, d, *(a[i] for a in poses), params)
        up = d.xmat[body].reshape(3, 3)[:, 2] @ params.T_wo[:3, 2]
        touching = sorted(
            {
                m.geom(int(b if m.geom_bodyid[a] == body else a)).name
                for a, b in d.contact.geom[: d.ncon]
                if body in (m.geom_bodyid[a], m.geom_bodyid[b])
            }
        )
        rows.append(
            {
                "cell": label,
                "error": e.tolist(),
                "code": int(grasp.classify(ms, cfg.task, np)),
                "rise_mm": 1e3 * float(ms.rise),
                "clearance_mm": 1e3 * float(ms.clearance),
                "touch_n": [float(t) for t in ms.touch],
                "tilt_deg": float(np.degrees(np.arccos(np.clip(up, -1.0, 1.0)))),
                "slip_mm": 1e3 * float(ms.slip_t),
                "turn_deg": float(np.degrees(np.arccos(np.clip(ms.slip_cos, -1.0, 1.0)))),
                "peak_force_n": float(ms.peak_force),
                "stopped": bool(ms.stopped),
                "touching": touching,
            }
        )
    return rows


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "physics")
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["TASKPOSE_CACHE"] = str(Path(tmp) / "coacd")
        results = {
            "bracket": run(test_grasp.bracket_config(Path(tmp) / "bracket.obj"), errors()),
            "bracket without its post": run(
                test_grasp.bracket_config(Path(tmp) / "no_post.obj", test_grasp.BRACKET_NO_POST),
                errors()[:1],
            ),
        }
    lines = [
        "| object | cell | code | rise (mm) | clearance (mm) | touch L / R (N) | tilt (deg) "
        "| slide (mm) | turn (deg) | peak wrist force (N) | touching at the end |",
        "| --- | --- | ---: | ---: | ---: | --- | ---: | ---: | ---: | ---: | --- |",
    ]
    for name, rows in results.items():
        for r in rows:
            lines.append(
                f"| {name} | {r['cell']} | {r['code']} | {r['rise_mm']:.1f} "
                f"| {r['clearance_mm']:.1f} | {r['touch_n'][0]:.1f} / {r['touch_n'][1]:.1f} "
                f"| {r['tilt_deg']:.1f} | {r['slip_mm']:.1f} | {r['turn_deg']:.1f} "
                f"| {r['peak_force_n']:.1f} | {', '.join(r['touching'])} |"
            )
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "one_pad_bracket.json").write_text(json.dumps(results, indent=1))
    (args.out / "one_pad_bracket.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
