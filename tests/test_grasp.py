"""The grasp task: configs, tool pose, schedule, classification, and outcomes against analytic facts.

Outcomes here come from the native rollout (the reference physics, fast on CPU); MJX is compared
with it in test_grasp_mjx_vs_native.py.
"""

import dataclasses
import importlib.resources
import itertools
import json
import shutil
import subprocess
import sys
from pathlib import Path

import jax.numpy as jp
import mujoco
import numpy as np
import pytest
import trimesh
import yaml
from scipy.spatial.transform import Rotation

from taskpose_mjx.outcomes import Outcome
from taskpose_mjx.sim import grippers, objects, tasks
from taskpose_mjx.sim.scenes import grasp as scene
from taskpose_mjx.sim.tasks import grasp, grasp_mjx, grasp_native
from taskpose_mjx.sim.tasks.grasp import Measures

OBJECTS = objects.PROCEDURAL_OBJECTS
GRIPPER = grippers.gripper("2f85")
YCB = Path(__file__).resolve().parents[2] / "shared" / "ycb"
# CoACD hulls of the five YCB meshes at their default parameters (a cache, keyed by mesh bytes and
# parameters as objects.py makes it), so the real-mesh grasps run in the default suite; a changed
# mesh or parameter misses the cache and decomposes again. test_objects.py checks CoACD itself.
COACD_CACHE = Path(__file__).resolve().parent / "data" / "coacd"


def native_codes(cfg: grasp.GraspConfig, errors) -> np.ndarray:
    """Native outcome codes in this process (the pool is tested once, below)."""
    obj = objects.load_object(cfg.object)
    m = scene.build_model(obj, cfg.gripper, cfg.sim)
    params = grasp_native.native_params(cfg, m, obj.T_og)
    poses = grasp_native.tool_poses(np.asarray(errors, float), params)
    return grasp_native.run_cells(m, mujoco.MjData(m), poses, params)


def _yaml(group: str, name: str) -> dict:
    path = importlib.resources.files("taskpose_mjx.conf") / group / f"{name}.yaml"
    return yaml.safe_load(path.read_text())


def test_yaml_defaults_equal_python_defaults():
    d = {
        "task": _yaml("task", "grasp"),
        "object": _yaml("object", "cracker_box"),
        "gripper": _yaml("gripper", "2f85"),
        "sim": _yaml("sim", "auto"),
    }
    assert grasp.config_from_dict(d) == grasp.default_config("cracker_box")
    mjx = grasp.config_from_dict({**d, "sim": _yaml("sim", "mjx")})
    assert (mjx.sim.backend, mjx.sim.batch_size) == ("mjx", 0)
    native = grasp.config_from_dict({**d, "sim": _yaml("sim", "native")})
    assert native.sim.backend == "native"


@pytest.mark.parametrize(
    "d,match",
    [
        ({"object": {}, "simulation": {}}, "simulation"),
        ({"object": None, "task": {"lift_hieght": 0.1}}, "lift_hieght"),
        ({"object": None, "sim": {"timestep": -0.004}}, "timestep"),
        ({"object": None, "gripper": {"grip_force": -1.0}}, "grip_force"),
        ({"object": None, "task": {"lift_height": 0.05}}, "lift_height"),
        ({"object": None, "task": {"hold_time": 0.5}}, "hold_time"),
        ({"object": None, "task": {"approach_time": 0.3}}, "approach_time"),
        ({"object": None, "gripper": {"grip_force": 300.0}}, "grip_force"),
        ({"task": {}}, "object"),
    ],
)
def test_config_from_dict_is_strict(d, match):
    obj = _yaml("object", "cracker_box")
    d = {k: (obj if k == "object" and v is None else v) for k, v in d.items()}
    with pytest.raises(ValueError, match=match):
        grasp.config_from_dict(d)


@pytest.mark.parametrize("backend", ["mjx", "native"])
def test_tool_pose_is_inverse_error_times_grasp(backend):
    """Both tool poses (float32 JAX for MJX, float64 numpy for native) against numpy matrices."""
    cfg = grasp.default_config("cracker_box")
    obj = objects.load_object(cfg.object)
    m = scene.build_model(obj, cfg.gripper, cfg.sim)
    t_og = np.eye(4)
    t_og[:3, :3] = Rotation.from_euler("xyz", [np.pi, 0.2, np.pi / 2]).as_matrix()
    t_og[:3, 3] = [0.01, -0.02, 0.19]
    params = grasp.rollout_params(cfg, m, t_og, "jax")
    t_wo = np.asarray(params.T_wo, float)
    np.testing.assert_allclose(t_wo, np.eye(4), atol=1e-3)  # the box rests where it was built
    rng = np.random.default_rng(1)
    errors = np.concatenate([rng.uniform(-0.05, 0.05, (20, 3)), rng.uniform(-3, 3, (20, 3))], 1)
    if backend == "mjx":
        poses, atol = grasp_mjx.tool_pose(errors, grasp_mjx.device_params(params)), 1e-5
    else:
        poses, atol = grasp_native.tool_poses(errors, params), 1e-12
    pos, quat, rot = (np.asarray(a, float) for a in poses)
    for e, p, q, r in zip(errors, pos, quat, rot, strict=True):
        eps = np.eye(4)
        eps[:3, :3] = Rotation.from_euler("xyz", e[3:]).as_matrix()
        eps[:3, 3] = e[:3]
        want = t_wo @ np.linalg.inv(eps) @ t_og
        np.testing.assert_allclose(p, want[:3, 3], atol=atol / 10)
        np.testing.assert_allclose(r, want[:3, :3], atol=atol)
        from_quat = np.zeros(9)
        mujoco.mju_quat2Mat(from_quat, q / np.linalg.norm(q))
        np.testing.assert_allclose(from_quat.reshape(3, 3), want[:3, :3], atol=atol)


def test_native_pool_runs_without_jax():
    """The native reference path imports no JAX: neither the parent that dispatches (tool poses,
    params in numpy) nor a pool worker that simulates."""
    code = """
import sys
sys.path.insert(0, sys.argv[1])
import dataclasses
import numpy as np
import pool_probe
from taskpose_mjx.sim.tasks import grasp
cfg = grasp.default_config("cracker_box")
cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, backend="native", workers=1, batch_size=2))
sim = grasp.make_simulator(cfg)
errors = np.array([[0.0] * 6, [0.02, 0, 0, 0, 0, 0]])
print(sim.dispatch(errors)().tolist(), "jax" in sys.modules, sim.submit(pool_probe.jax_imported).result())
sim.close()
"""
    here = str(Path(__file__).parent)
    proc = subprocess.run([sys.executable, "-c", code, here], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    # Codes of the boundary test below; then: JAX in the parent, JAX in the worker.
    assert proc.stdout.split() == ["[2,", "1]", "False", "False"], proc.stdout


def test_schedule_approaches_closes_lifts_and_holds():
    task, gripper = grasp.TaskConfig(), scene.GripperConfig()
    dt = 0.004
    s = grasp.schedule(task, gripper, dt)
    assert s.steps == 738
    assert s.back[0] < task.pregrasp_offset and s.back[0] > 0.99 * task.pregrasp_offset
    k_app = round(task.approach_time / dt)
    assert s.back[k_app - 1] == 0.0 and np.all(s.back[k_app:] == 0)
    assert (
        np.all(np.diff(s.back) <= 0)
        and np.all(np.diff(s.lift) >= 0)
        and np.all(np.diff(s.grip) >= 0)
    )
    assert np.all(s.grip[:k_app] == 0) and np.all(s.lift[: s.closed_step + 1] == 0)
    closed = GRIPPER.stroke + gripper.grip_force / gripper.grip_kp
    assert s.grip[s.closed_step] == pytest.approx(closed) and s.lift[-1] == task.lift_height >= 0.1
    # The arm accelerates at most max_accel (2 m/s^2), the pads close at most at close_speed.
    for motion in (s.back, s.lift):
        assert np.abs(np.diff(motion, 2)).max() / dt**2 <= task.max_accel * 1.01
    assert np.diff(s.grip).max() / dt <= gripper.close_speed * (1 + 1e-9)
    assert (s.steps - s.hold_step) * dt >= 1.0  # a hold of at least a second


def _measures(**kw) -> Measures:
    base = dict(
        in_table=False,
        finite=True,
        speed=0.1,
        stopped=False,
        peak_force=10.0,
        rise=0.1,
        clearance=0.09,
        touch=np.array([60.0, 60.0]),
        slip_t=0.002,
        slip_cos=1.0,
        creep=0.0002,
    )
    return Measures(**{**base, **kw})


def test_the_mug_steps_at_1_ms_and_every_other_object_at_4_ms():
    """The mug's own timestep (conf/object/mug.yaml; docs/physics.md, the timestep study) in the
    Python defaults and from the yaml files; a named `sim.timestep` wins; the steps of a cell
    follow from the phase durations and the step, never a fixed count."""
    for name in OBJECTS:
        want = 0.001 if name == "mug" else scene.DEFAULT_TIMESTEP
        yaml_cfg = grasp.config_from_dict(
            {"object": _yaml("object", name), "sim": _yaml("sim", "auto")}
        )
        assert grasp.default_config(name).sim.timestep == yaml_cfg.sim.timestep == want, name
    mug = grasp.default_config("mug")
    # The experiments' way: their own sim (its timestep None) replaces the task's.
    assert dataclasses.replace(mug, sim=scene.SimConfig(backend="native")).sim.timestep == 0.001
    for sim, want in (({"timestep": 0.004}, 0.004), ({"timestep": None}, 0.001), ({}, 0.001)):
        named = grasp.config_from_dict({"object": _yaml("object", "mug"), "sim": sim})
        assert named.sim.timestep == want, sim
    task = mug.task
    phases = (task.approach_time, task.close_time, task.lift_time, task.hold_time)
    assert grasp.schedule(task, mug.gripper, 0.001).steps == sum(round(t / 0.001) for t in phases)
    longer = dataclasses.replace(task, hold_time=2.0)
    assert grasp.schedule(longer, mug.gripper, 0.001).steps == 2950 + 1000
    obj = objects.load_object(mug.object)
    m = scene.build_model(obj, mug.gripper, mug.sim)
    assert m.opt.timestep == 0.001
    assert len(grasp_native.native_params(mug, m, obj.T_og).back) == 2950


@pytest.mark.parametrize(
    "kw,code",
    [
        ({}, Outcome.SUCCESS),
        ({"rise": 0.01}, Outcome.FAILURE),  # e.g. knocked over: its centre of mass did not rise
        ({"touch": np.array([60.0, 0.0])}, Outcome.FAILURE),  # a one-pad lift
        ({"clearance": 0.0}, Outcome.FAILURE),  # still on the table
        ({"stopped": True}, Outcome.FAILURE),  # the protective stop fired
        ({"slip_t": 0.05}, Outcome.UNSTABLE),
        ({"slip_cos": np.cos(0.6)}, Outcome.UNSTABLE),
        ({"in_table": True}, Outcome.INVALID),
        ({"finite": False}, Outcome.INVALID),
        ({"speed": 1e3, "rise": 0.01}, Outcome.INVALID),
    ],
)
def test_classify_numpy_and_jax_agree(kw, code):
    task = grasp.TaskConfig()
    ms = _measures(**kw)
    assert grasp.classify(ms, task, np) == code
    as_jax = Measures(*(jp.asarray(v) for v in ms))
    assert int(grasp.classify(as_jax, task, jp)) == code


@pytest.mark.parametrize("name", OBJECTS)
def test_zero_error_succeeds_on_procedural_objects(name):
    assert native_codes(grasp.default_config(name), np.zeros((1, 6)))[0] == Outcome.SUCCESS


@pytest.mark.parametrize("name", OBJECTS)
def test_zero_error_succeeds_on_real_meshes(name, tmp_path, monkeypatch):
    mesh = YCB / objects.YCB_IDS[name] / "textured.obj"
    if not mesh.exists():
        pytest.skip(f"{mesh} is missing (the real YCB meshes live in ../shared/ycb/)")
    shutil.copytree(COACD_CACHE, tmp_path / "coacd")
    monkeypatch.setenv("TASKPOSE_CACHE", str(tmp_path / "coacd"))
    cfg = grasp.default_config(name)
    cfg = dataclasses.replace(cfg, object=dataclasses.replace(cfg.object, mesh=str(mesh)))
    assert native_codes(cfg, np.zeros((1, 6)))[0] == Outcome.SUCCESS


def test_cracker_box_boundary_along_closing_axis():
    """A lateral error beyond the finger clearance lands a pad on the box; along the box's long
    side the same error still grasps. Run through `tasks.simulate` (the native process pool)."""
    cfg = grasp.default_config("cracker_box")
    obj = objects.load_object(cfg.object)
    closing = obj.T_og[:3, 1]  # tool y in the object frame
    axis = int(np.argmax(np.abs(closing)))
    long_axis = int(
        np.argmax(np.where(np.arange(3) == 2, 0.0, obj.extents) * (np.arange(3) != axis))
    )
    clearance = (
        grippers.gripper(cfg.gripper.name).stroke - obj.extents[axis]
    ) / 2  # open gap each side
    assert obj.extents[long_axis] > obj.extents[axis] and clearance == pytest.approx(0.0125)
    step = clearance + 0.0075  # 2 cm: past the clearance by more than half a pad's thickness
    errors = np.zeros((4, 6))
    errors[0, axis], errors[1, axis] = step, -step
    errors[2, long_axis], errors[3, long_axis] = step, -step
    sim = dataclasses.replace(cfg.sim, backend="native", workers=2)
    codes = tasks.simulate(dataclasses.replace(cfg, sim=sim), errors)
    np.testing.assert_array_equal(
        codes, [Outcome.FAILURE, Outcome.FAILURE, Outcome.SUCCESS, Outcome.SUCCESS]
    )


def test_bowl_outcome_is_symmetric_in_rz():
    cfg = grasp.default_config("bowl")
    errors = np.zeros((8, 6))
    errors[:, 5] = np.linspace(-np.pi, np.pi, 8, endpoint=False)
    codes = native_codes(cfg, errors)
    assert np.bincount(codes).max() >= 7, codes


def test_pregrasp_in_table_is_invalid_never_success():
    """A positive tz moves the tool down (it sits at inv(eps) @ T_og); far enough, the pre-grasp
    gripper starts inside the table."""
    cfg = grasp.default_config("cracker_box")
    obj = objects.load_object(cfg.object)
    m = scene.build_model(obj, cfg.gripper, cfg.sim)
    corners, radii = scene.gripper_corners(m, scene.scene_index(m, GRIPPER))
    pad_tip = (corners[:, 2] + radii).max()  # deepest point along the approach axis
    # The pre-grasp tool sits pregrasp_offset above the grasp pose; tz lowers it.
    reach = obj.T_og[2, 3] + cfg.task.pregrasp_offset - pad_tip
    errors = np.zeros((3, 6))
    errors[:, 2] = [reach + 0.01, reach + 0.05, reach - 0.01]
    codes = native_codes(cfg, errors)
    assert list(codes[:2]) == [Outcome.INVALID, Outcome.INVALID]
    assert codes[2] not in (
        Outcome.INVALID,
        Outcome.SUCCESS,
    )  # it starts clear, then drives into the table


def test_metadata_is_json_safe_and_complete():
    cfg = grasp.default_config("mug")
    obj = objects.load_object(cfg.object)
    attrs = grasp.metadata(cfg, obj)
    assert set(attrs) == {"task", "object", "gripper", "T_ot", "sim"}
    assert attrs["object"]["name"] == "mug" and attrs["object"]["mesh_hash"] == obj.mesh_hash
    assert attrs["object"]["mass"] == cfg.object.mass
    np.testing.assert_allclose(attrs["T_ot"], obj.T_og)
    assert attrs["sim"]["timestep"] == cfg.sim.timestep
    assert json.loads(json.dumps(attrs)) == attrs


# Named physical cases (docs/physics.md), through the native simulator on stand-ins and meshes.


def _maybe_real(name: str, real: bool, tmp_path, monkeypatch) -> grasp.GraspConfig:
    cfg = grasp.default_config(name)
    if not real:
        return cfg
    mesh = YCB / objects.YCB_IDS[name] / "textured.obj"
    if not mesh.exists():
        pytest.skip(f"{mesh} is missing (the real YCB meshes live in ../shared/ycb/)")
    shutil.copytree(COACD_CACHE, tmp_path / "coacd")
    monkeypatch.setenv("TASKPOSE_CACHE", str(tmp_path / "coacd"))
    return dataclasses.replace(cfg, object=dataclasses.replace(cfg.object, mesh=str(mesh)))


@pytest.mark.parametrize("real", [False, True], ids=["standin", "real"])
def test_pads_over_a_side_wider_than_the_stroke_are_never_accepted(real, tmp_path, monkeypatch):
    """Turned 90 degrees about the approach axis, the fingers close across the cracker box's
    158 mm side (the stroke is 85 mm): the pads land on its top, the arm stops, and no such cell
    is a success or an unstable success, whatever the small shift or tilt. (The bottles, turned,
    are held by their narrower shoulders at the pads' height: not such a case.)"""
    cfg = _maybe_real("cracker_box", real, tmp_path, monkeypatch)
    obj = objects.load_object(cfg.object)
    closing = obj.T_og[:3, 1]
    # The grasp's own side fits.
    assert obj.extents[int(np.argmax(np.abs(closing)))] < GRIPPER.stroke
    errors = np.array(
        [
            [tx, ty, tz, rx, 0.0, rz]
            for rz in (np.pi / 2, -np.pi / 2)
            for tx, ty in ((0.0, 0.0), (0.01, -0.01), (-0.01, 0.01))
            for tz in (-0.01, 0.0, 0.01)
            for rx in (0.0, 0.13)
        ]
    )
    codes = native_codes(cfg, errors)
    assert not np.isin(codes, [Outcome.SUCCESS, Outcome.UNSTABLE]).any(), errors[
        np.isin(codes, [Outcome.SUCCESS, Outcome.UNSTABLE])
    ]


@pytest.mark.parametrize("real", [False, True], ids=["standin", "real"])
def test_a_pad_landing_on_the_top_never_pushes_harder_than_the_arm_can(real, tmp_path, monkeypatch):
    """A closing-axis error of 2 cm lands a pad on the cracker box's top face: the protective stop
    fires, the cell fails, and the force between gripper and box never exceeds the arm's limit."""
    cfg = _maybe_real("cracker_box", real, tmp_path, monkeypatch)
    obj = objects.load_object(cfg.object)
    m = scene.build_model(obj, cfg.gripper, cfg.sim)
    params = grasp.rollout_params(cfg, m, obj.T_og, "jax")
    axis = int(np.argmax(np.abs(obj.T_og[:3, 1])))  # the closing axis in the object frame
    error = np.zeros((1, 6))
    error[0, axis] = 0.02
    body = params.index.object_body
    peak = []

    def gripper_on_object(k, d):
        total = 0.0
        force = np.zeros(6)
        for i in range(d.ncon):
            bodies = m.geom_bodyid[d.contact.geom[i]]
            if (body in bodies) and (0 not in bodies):  # gripper-object, not the table's
                mujoco.mj_contactForce(m, d, i, force)
                total += force[0]
        peak.append(total)

    poses = grasp_native.tool_poses(error, params)
    ms = grasp_native.measure(
        m,
        mujoco.MjData(m),
        *(a[0] for a in poses),
        params,
        gripper_on_object,
    )
    assert ms.stopped and grasp.classify(ms, cfg.task, np) == Outcome.FAILURE
    assert max(peak) > 0.5 * cfg.gripper.stop_force  # it did push, ...
    assert max(peak) <= cfg.gripper.arm_force  # ... never past what the arm can


def _through_the_simulator(cfg: grasp.GraspConfig, errors: np.ndarray):
    """Codes from the task's public simulator (native, one worker), and per cell the native
    measures with the object's final tilt from upright (degrees) and final pad forces."""
    errors = np.asarray(errors, float)
    sim = dataclasses.replace(cfg.sim, backend="native", workers=1, batch_size=len(errors))
    codes = tasks.simulate(dataclasses.replace(cfg, sim=sim), errors)
    obj = objects.load_object(cfg.object)
    m = scene.build_model(obj, cfg.gripper, cfg.sim)
    params = grasp_native.native_params(cfg, m, obj.T_og)
    poses = grasp_native.tool_poses(errors, params)
    d = mujoco.MjData(m)
    up = params.T_wo[:3, 2]
    out = []
    for i in range(len(errors)):
        ms = grasp_native.measure(m, d, *(a[i] for a in poses), params)
        axis = d.xmat[params.index.object_body].reshape(3, 3)[:, 2]
        out.append((ms, float(np.degrees(np.arccos(np.clip(axis @ up, -1.0, 1.0))))))
    return codes, out


# Wide errors (3-4 cm, up to 30 degrees) that knock the mustard bottle onto its side during the
# approach or the closing, without the protective stop firing: found by a native search of random
# cells within 4 cm, 0.8 rad and any rz (docs/physics.md, named cases).
KNOCKED_OVER = {
    False: [
        [-0.0178, 0.004, 0.0034, -0.0016, -0.1209, 0.4754],
        [0.016, -0.0354, 0.0246, 0.1867, -0.4901, -0.9563],
    ],
    True: [
        [0.0173, -0.0037, -0.0131, 0.3075, -0.0514, -1.1837],
        [-0.0318, -0.0067, 0.0055, 0.0753, 0.0569, 3.0961],
        [0.0018, -0.0109, 0.0112, -0.1787, -0.1382, -1.4467],
    ],
}


@pytest.mark.parametrize("real", [False, True], ids=["standin", "real"])
def test_a_knocked_over_object_is_a_failure(real, tmp_path, monkeypatch):
    """The bottle ends on its side (its axis more than 45 degrees from upright, with no stop to
    explain the failure): the cell is a failure, whatever its origin's or centre's height."""
    cfg = _maybe_real("mustard_bottle", real, tmp_path, monkeypatch)
    codes, cells = _through_the_simulator(cfg, KNOCKED_OVER[real])
    for ms, tilt in cells:
        assert tilt > 45.0 and not ms.stopped, (tilt, ms)
    np.testing.assert_array_equal(codes, Outcome.FAILURE)


def union_of_boxes(boxes) -> trimesh.Trimesh:
    """A watertight mesh of a union of axis-aligned boxes ((lo, hi) corner pairs, metres): the
    cells of the grid their faces cut, and the faces between a filled cell and an empty one."""
    edges = [np.unique([corner[a] for box in boxes for corner in box]) for a in range(3)]
    mids = [(e[1:] + e[:-1]) / 2 for e in edges]
    filled = np.zeros([len(e) - 1 for e in edges], bool)
    for lo, hi in boxes:
        x, y, z = ((m > lo[a]) & (m < hi[a]) for a, m in enumerate(mids))
        filled |= x[:, None, None] & y[None, :, None] & z[None, None, :]
    padded = np.pad(filled, 1)
    corners, faces = {}, []
    for cell in zip(*np.nonzero(filled), strict=True):
        for axis, side in itertools.product(range(3), (0, 1)):
            neighbour = np.array(cell) + 1
            neighbour[axis] += 2 * side - 1
            if padded[tuple(neighbour)]:
                continue
            u, v = (axis + 1) % 3, (axis + 2) % 3
            quad = []
            for du, dv in ((0, 0), (1, 0), (1, 1), (0, 1)):  # counter-clockwise about +axis
                k = list(cell)
                k[axis] += side
                k[u] += du
                k[v] += dv
                quad.append(corners.setdefault(tuple(k), len(corners)))
            quad = quad if side else quad[::-1]
            faces += [quad[:3], [quad[0], quad[2], quad[3]]]
    grid = np.array(list(corners))
    vertices = np.stack([edges[a][grid[:, a]] for a in range(3)], axis=1)
    return trimesh.Trimesh(vertices, np.array(faces), process=True)


def box_mm(x, y, z):
    """A box from its three (lo, hi) extents in millimetres."""
    return tuple(np.array(c) * 1e-3 for c in zip(x, y, z, strict=True))


# A slotted bracket (a test-only object, passed as a mesh the way a user passes one): a frame
# lying on the table, a front bar and a back bar joined by two side bars around an 11 mm slot, and
# a post on the back bar reaching up to the palm's height. The top-down grasp puts the left
# finger (8 mm thick) into the slot, 1.5 mm from either bar, and the right finger 73.5 mm beyond the
# bracket's front, in the air. Closing, the left finger pushes the front bar; the bracket slides
# until its post meets the end of the palm (the palm reaches 50 mm along the closing axis), the
# couple of the pad's push and the palm's tips it until the back bar jams the finger from behind,
# and it is lifted wedged on one finger against the palm, the right pad never touching it.
BRACKET = [
    box_mm((-20, 20), (5.5, 15.5), (0, 44)),  # front bar
    box_mm((-20, -14), (-15.5, 15.5), (0, 44)),  # side bars, beside the finger (its bumps: +-11 mm)
    box_mm((14, 20), (-15.5, 15.5), (0, 44)),
    box_mm((-20, 20), (-15.5, -5.5), (0, 85)),  # back bar and post
]
# The control: without its post nothing stops the bracket's slide before the right pad, and both
# pads hold it.
BRACKET_NO_POST = BRACKET[:3] + [box_mm((-20, 20), (-15.5, -5.5), (0, 44))]
# The tool 46.5 mm from the bracket's centre along the closing axis (tool y = -object y), its
# fingertips 4 mm above the table.
BRACKET_GRASP = objects.GraspPose((0.0, 0.0465, 0.023), (np.pi, 0.0, 0.0))


def bracket_config(mesh: Path, boxes=BRACKET) -> grasp.GraspConfig:
    """The grasp of the bracket (or of another union of boxes) written to `mesh` as an OBJ, the
    object given as a user gives a real mesh (`object.mesh`); 0.25 kg, friction 0.5."""
    union_of_boxes(boxes).export(mesh)
    bracket = objects.ObjectConfig(
        name="bracket", mass=0.25, friction=0.5, grasp=BRACKET_GRASP, mesh=str(mesh)
    )
    return dataclasses.replace(grasp.default_config("cracker_box"), object=bracket)


def test_a_one_pad_lift_is_a_failure(tmp_path, monkeypatch):
    """The bracket, lifted wedged between the left pad and the palm, rises 10 cm with the gripper,
    clear of the table, and neither slides nor turns in the hand beyond the thresholds: with both
    pads on it the cell would be a success; with one pad it is a failure. The same at the nominal
    grasp and 0.5 mm / 0.5 degrees off along each error axis (no knife edge)."""
    monkeypatch.setenv("TASKPOSE_CACHE", str(tmp_path / "coacd"))  # CoACD: 4 hulls, seconds
    cfg = bracket_config(tmp_path / "bracket.obj")
    errors = [np.zeros(6)]
    for axis, sign in itertools.product(range(6), (-1, 1)):
        errors.append(np.zeros(6))
        errors[-1][axis] = sign * (0.0005 if axis < 3 else np.radians(0.5))
    codes, cells = _through_the_simulator(cfg, np.array(errors))
    np.testing.assert_array_equal(codes, Outcome.FAILURE)
    task = cfg.task
    for ms, tilt in cells:
        assert not ms.stopped and ms.finite, ms
        assert 0.09 <= ms.rise <= 0.11 and ms.clearance > 0.09, ms  # it rose with the gripper
        assert ms.touch[0] > 10 * task.touch_min and ms.touch[1] == 0.0, ms  # the left pad alone
        assert 10.0 < tilt < 30.0, tilt  # tipped onto the finger
        both = ms._replace(touch=np.full(2, ms.touch[0]))
        assert grasp.classify(both, task, np) == Outcome.SUCCESS  # the one-pad rule decides
    # At the end of the hold: the left pad's bumps and the palm hold the bracket, nothing else.
    obj = objects.load_object(cfg.object)
    m = scene.build_model(obj, cfg.gripper, cfg.sim)
    params = grasp_native.native_params(cfg, m, obj.T_og)
    d = mujoco.MjData(m)
    pose = (a[0] for a in grasp_native.tool_poses(np.zeros((1, 6)), params))
    grasp_native.measure(m, d, *pose, params)
    body = params.index.object_body
    touching = {
        m.geom(int(b if m.geom_bodyid[a] == body else a)).name
        for a, b in d.contact.geom[: d.ncon]
        if body in (m.geom_bodyid[a], m.geom_bodyid[b])
    }
    assert touching == {f"left_bump_{i}" for i in range(4)} | {"palm"}, touching


def test_the_bracket_without_its_post_is_held_by_both_pads(tmp_path, monkeypatch):
    """The one-pad case's control: the same grasp of the bracket without its post slides it into
    the right pad, both pads hold it and the cell is a success (the simulator tells the two apart)."""
    monkeypatch.setenv("TASKPOSE_CACHE", str(tmp_path / "coacd"))
    cfg = bracket_config(tmp_path / "no_post.obj", BRACKET_NO_POST)
    codes, [(ms, _)] = _through_the_simulator(cfg, np.zeros((1, 6)))
    assert codes.tolist() == [Outcome.SUCCESS], (codes, ms)
    assert np.all(ms.touch > 10 * cfg.task.touch_min), ms


# Cells where a finger goes through the mug's handle (docs/physics.md, named cases), found by a
# native search of random cells of the default grid's range on the stand-in and then around its
# cases on the real mesh (`benchmarks/one_pad_mug.py`): the tool turned about 70 degrees from the
# nominal grasp and tilted 39 degrees, beside the handle, so that closing sweeps the fingers through
# its opening. On the stand-in they close through it without holding the mug and the lift catches
# the handle on their tips; on the real mesh they pinch it, and it slips out of the pinch at the top
# of the lift onto the fingertips. The mug ends hanging by the handle from the right pad's tip.
MUG_HOOK = {
    False: np.array([-0.018, 0.004, 0.002, *np.radians([7.0, -39.0, -69.0])]),
    True: np.array([-0.018, 0.002, 0.004, *np.radians([4.5, -38.5, -68.5])]),
}


@pytest.mark.parametrize("real", [False, True], ids=["standin", "real"])
def test_a_mug_hanging_by_its_handle_from_one_finger_is_a_failure(real, tmp_path, monkeypatch):
    """The mug rises with the gripper hanging from the right pad by its handle, the left pad off
    it: a failure, where the same measures with both pads on it would count as a (turned) lift.
    The control, its nominal grasp, is a success. Codes through `tasks.simulate`; the final state
    from a native replay of the hook cell."""
    cfg = _maybe_real("mug", real, tmp_path, monkeypatch)
    hook = MUG_HOOK[real]
    sim = dataclasses.replace(cfg.sim, backend="native", workers=1, batch_size=2)
    codes = tasks.simulate(dataclasses.replace(cfg, sim=sim), np.stack([hook, np.zeros(6)]))
    assert codes.tolist() == [Outcome.FAILURE, Outcome.SUCCESS], codes
    obj = objects.load_object(cfg.object)
    m = scene.build_model(obj, cfg.gripper, cfg.sim)
    params = grasp_native.native_params(cfg, m, obj.T_og)
    d = mujoco.MjData(m)
    ms = grasp_native.measure(
        m, d, *(a[0] for a in grasp_native.tool_poses(hook[None], params)), params
    )
    body, task = params.index.object_body, cfg.task
    # It rose with the gripper: its centre of mass 5 cm up (below: only the right pad touches it).
    assert d.xipos[body, 2] - params.com_z > task.lifted_min and not ms.stopped, ms
    # The handle's hulls: those reaching 50 mm beyond the body's axis towards +x (the rim's outer
    # radius is 46.5 mm).
    axis_x = cfg.object.symmetry.axis_xy[0]
    handle = {f"hull_{i}" for i, h in enumerate(obj.hulls) if np.max(h[:, 0]) > axis_x + 0.05}
    assert 0 < len(handle) <= 4, handle
    weight_on_pad = np.zeros(3)
    for i in range(d.ncon):
        a, b = d.contact.geom[i]
        if body not in (m.geom_bodyid[a], m.geom_bodyid[b]):
            continue
        other, own = (a, b) if m.geom_bodyid[b] == body else (b, a)
        # Only the right pad's bumps touch it, and only on the handle.
        assert m.geom(int(other)).name.startswith("right_bump"), m.geom(int(other)).name
        assert m.geom(int(own)).name in handle, m.geom(int(own)).name
        f = np.zeros(6)
        mujoco.mj_contactForce(m, d, i, f)
        # The contact force acts on the second geom along the frame's normal (first row).
        sign = 1.0 if own == b else -1.0
        weight_on_pad += sign * d.contact.frame[i].reshape(3, 3).T @ f[:3]
    # ... and they carry its weight: it hangs from that pad, neither thrown nor falling.
    np.testing.assert_allclose(weight_on_pad[2], obj.mass * 9.81, rtol=0.25)
    assert ms.touch[0] == 0.0 and ms.touch[1] > task.touch_min, ms.touch
    # The one-pad rule decides: with both pads on it, it would be lifted (and turned in the hand).
    both = ms._replace(touch=np.full(2, ms.touch[1]))
    assert grasp.classify(both, task, np) == Outcome.UNSTABLE
