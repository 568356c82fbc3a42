"""Scene assembly: a table plane, one object resting at the origin, the 2F-85-class gripper.

The gripper is a package asset (`grippers.py` names it and its elements); the table and the object
are added to it with `mujoco.MjSpec`, so no file is written and no asset is downloaded. Collision bits keep the pairs
few: the table (bit 1) touches the object and the gripper, the object (bit 2) touches the table and the
gripper, the gripper (bit 4) never touches itself.
"""

from dataclasses import dataclass
from typing import Protocol

import mujoco
import numpy as np
from scipy.spatial import ConvexHull

from taskpose_mjx.sim import grippers
from taskpose_mjx.sim.scenes import element_id

OBJECT_BODY = "object"

_TABLE_BITS = (1, 0)
_OBJECT_BITS = (2, 1 | 4)
_SOLVERS = {"newton": mujoco.mjtSolver.mjSOL_NEWTON, "cg": mujoco.mjtSolver.mjSOL_CG}
_CONES = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL, "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}
_INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}
_BACKENDS = ("mjx", "native")
_IMPLS = ("auto", "jax", "warp")


class SceneObject(Protocol):
    """The fields of `objects.ObjectModel` that the scene needs."""

    name: str
    mass: float
    friction: float
    hulls: tuple[np.ndarray, ...]
    visual_vertices: np.ndarray
    visual_faces: np.ndarray


@dataclass(frozen=True)
class GripperConfig:
    """The parallel-jaw gripper.

    Attributes:
        name: which gripper, a key of `grippers.GRIPPERS`.
        grip_force: force limit of each finger's servo (N). The 2F-85 grips with 20-235 N; 40 N
            holds the heaviest default object (0.41 kg) with a safety factor of about 5 at friction
            0.5 while keeping the pads' penetration, and so the solver's work, small.
        kp: position gain of the finger servos (N/m); high enough that the force limit, not the gain,
            sets the grip once a pad touches.
        weld_timeconst: time constant (s) of the weld that pulls the hand to the wrist target.
    """

    name: str = "2f85"
    grip_force: float = 40.0
    kp: float = 2000.0
    weld_timeconst: float = 0.02

    def __post_init__(self):
        if self.name not in grippers.GRIPPERS:
            raise ValueError(
                f"gripper.name must be one of {list(grippers.GRIPPERS)}, got {self.name!r}"
            )
        for field in ("grip_force", "kp", "weld_timeconst"):
            if not getattr(self, field) > 0:
                raise ValueError(f"gripper.{field} must be positive, got {getattr(self, field)}")


@dataclass(frozen=True)
class SimConfig:
    """Physics options and how to run them.

    Attributes:
        backend: `mjx` (vmapped JAX) or `native` (MuJoCo C over a process pool).
        impl: MJX implementation: `auto` (warp on an NVIDIA GPU when mujoco_warp imports, else jax,
            decided where the simulator is made: `grasp.resolve_config`), `jax` or `warp`.
        batch_size: errors per device call (MJX) or per pool dispatch (native).
        workers: native process pool size; 0 means one per CPU core.
        timestep: physics step (s).
        iterations: constraint solver iterations.
        ls_iterations: line-search iterations.
        solver: `newton` or `cg`.
        cone: friction cone, `pyramidal` or `elliptic`.
        integrator: `implicitfast` or `euler`.
        table_friction: sliding friction of the table (the object's own friction wins on its
            contacts, through geom priority).
        contact_timeconst: solref time constant of the object's contacts (s), the contact softness.
        impratio: ratio of frictional to normal contact impedance (MuJoCo `opt.impratio`). Above 1
            the soft friction creeps less under a steady load, so a held object does not slide
            out of the pads at the friction it has: at 1 the real bleach bottle (1.1 kg) slid
            13 mm in 0.45 s of lift and hold, at 3 it slides 6 mm. With pyramidal cones, 5 and
            more made some grasps of the mug and bowl fail, so the default stays at 3.
        naconmax: contacts per environment allocated for impl=warp.
        njmax: constraint rows per environment allocated for impl=warp.
    """

    backend: str = "mjx"
    impl: str = "auto"
    batch_size: int = 1024
    workers: int = 0
    timestep: float = 0.004
    iterations: int = 8
    ls_iterations: int = 8
    solver: str = "newton"
    cone: str = "pyramidal"
    integrator: str = "implicitfast"
    table_friction: float = 0.5
    contact_timeconst: float = 0.02
    impratio: float = 3.0
    naconmax: int = 48
    njmax: int = 256

    def __post_init__(self):
        choices = {
            "backend": _BACKENDS,
            "impl": _IMPLS,
            "solver": tuple(_SOLVERS),
            "cone": tuple(_CONES),
            "integrator": tuple(_INTEGRATORS),
        }
        for field, allowed in choices.items():
            if getattr(self, field) not in allowed:
                raise ValueError(
                    f"sim.{field} must be one of {allowed}, got {getattr(self, field)!r}"
                )
        for field in ("timestep", "table_friction", "contact_timeconst", "impratio"):
            if not getattr(self, field) > 0:
                raise ValueError(f"sim.{field} must be positive, got {getattr(self, field)}")
        for field in ("batch_size", "iterations", "ls_iterations", "naconmax", "njmax"):
            if int(getattr(self, field)) < 1:
                raise ValueError(f"sim.{field} must be at least 1, got {getattr(self, field)}")
        if self.workers < 0:
            raise ValueError(f"sim.workers must be >= 0, got {self.workers}")
        if self.contact_timeconst < 2 * self.timestep:
            # MuJoCo silently raises a solref time constant below two steps to two steps.
            raise ValueError("sim.contact_timeconst must be at least twice sim.timestep")


@dataclass(frozen=True)
class SceneIndex:
    """Addresses into a built scene, shared by the MJX and the native rollouts."""

    object_body: int
    object_qpos: int  # first of the object's 7 free-joint coordinates
    hand_body: int
    hand_qpos: int  # first of the hand's 7 free-joint coordinates
    tcp_site: int
    wrist_mocap: int
    pad_sensors: tuple[int, int]  # sensordata addresses of the two touch sensors
    finger_actuators: tuple[int, int]


def build_spec(
    obj: SceneObject, gripper: GripperConfig, sim: SimConfig, visual: bool = False
) -> mujoco.MjSpec:
    """Assembles the grasp scene.

    Args:
        obj: the object; its convex hulls become its collision geoms (one mesh geom each), with the
            mass shared out by hull volume.
        gripper: which gripper, its finger force, gain and weld softness.
        sim: physics options.
        visual: also add the object's visual mesh, a light and a floor texture (for rendering).

    Returns:
        The spec; `spec.compile()` gives the model.
    """
    facts = grippers.gripper(gripper.name)
    spec = mujoco.MjSpec.from_string(facts.xml())
    spec.modelname = f"grasp_{obj.name}"
    opt = spec.option
    opt.timestep = sim.timestep
    opt.iterations = sim.iterations
    opt.ls_iterations = sim.ls_iterations
    opt.solver = _SOLVERS[sim.solver]
    opt.cone = _CONES[sim.cone]
    opt.integrator = _INTEGRATORS[sim.integrator]
    opt.impratio = sim.impratio

    for name in facts.finger_actuators:
        act = spec.actuator(name)
        act.gainprm[0] = gripper.kp
        act.biasprm[1] = -gripper.kp
        act.forcerange = [-gripper.grip_force, gripper.grip_force]
    spec.equality(facts.weld).solref = [gripper.weld_timeconst, 1.0]

    world = spec.worldbody
    table = world.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0.6, 0.6, 0.05],
        rgba=[0.8, 0.8, 0.8, 1],
    )
    table.contype, table.conaffinity = _TABLE_BITS
    table.friction = [sim.table_friction, 0.005, 0.0001]

    body = world.add_body(name=OBJECT_BODY)
    body.add_freejoint(name=OBJECT_BODY)
    volumes = np.array([ConvexHull(h).volume for h in obj.hulls])
    for i, (hull, volume) in enumerate(zip(obj.hulls, volumes, strict=True)):
        spec.add_mesh(name=f"hull_{i}", uservert=np.asarray(hull, np.float64).ravel().tolist())
        geom = body.add_geom(
            name=f"hull_{i}",
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=f"hull_{i}",
            mass=obj.mass * volume / volumes.sum(),
            rgba=[0.85, 0.55, 0.2, 1.0],
            group=3 if visual else 0,  # rendering shows the visual mesh instead
        )
        geom.contype, geom.conaffinity = _OBJECT_BITS
        geom.friction = [obj.friction, 0.005, 0.0001]
        geom.priority = 1  # the object's friction governs its contacts
        geom.solref = [sim.contact_timeconst, 1.0]
    if visual:
        _add_visuals(spec, body, obj)
    return spec


def _add_visuals(spec: mujoco.MjSpec, body: mujoco.MjsBody, obj: SceneObject) -> None:
    spec.add_mesh(
        name="visual",
        uservert=np.asarray(obj.visual_vertices, np.float64).ravel().tolist(),
        userface=np.asarray(obj.visual_faces, np.int32).ravel().tolist(),
        inertia=mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL,
    )
    geom = body.add_geom(
        name="visual", type=mujoco.mjtGeom.mjGEOM_MESH, meshname="visual", rgba=[0.9, 0.6, 0.25, 1]
    )
    geom.contype = geom.conaffinity = 0
    geom.mass = 0.0
    geom.group = 2
    spec.worldbody.add_light(pos=[0.3, -0.3, 1.2], dir=[-0.25, 0.25, -1], castshadow=False)
    spec.worldbody.add_light(pos=[-0.4, 0.2, 1.0], dir=[0.4, -0.2, -1], castshadow=False)
    spec.worldbody.add_camera(name="front", pos=[0.55, -0.55, 0.45], xyaxes=[1, 1, 0, -0.3, 0.3, 1])
    spec.visual.headlight.ambient = [0.3, 0.3, 0.3]


def build_model(
    obj: SceneObject, gripper: GripperConfig, sim: SimConfig, visual: bool = False
) -> mujoco.MjModel:
    """Compiles `build_spec(...)`; see there for the arguments."""
    return build_spec(obj, gripper, sim, visual).compile()


def scene_index(m: mujoco.MjModel, gripper: grippers.Gripper) -> SceneIndex:
    """Looks up the object, hand, tool site, wrist target, touch sensors and finger actuators.

    Args:
        m: a scene of `build_model`.
        gripper: the facts of the scene's gripper (`grippers.gripper(cfg.gripper.name)`).

    Raises:
        ValueError: naming an element the scene lacks.
    """

    obj_body = element_id(m, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY)
    hand_body = element_id(m, mujoco.mjtObj.mjOBJ_BODY, gripper.hand_body)
    return SceneIndex(
        object_body=obj_body,
        object_qpos=int(m.jnt_qposadr[m.body_jntadr[obj_body]]),
        hand_body=hand_body,
        hand_qpos=int(m.jnt_qposadr[m.body_jntadr[hand_body]]),
        tcp_site=element_id(m, mujoco.mjtObj.mjOBJ_SITE, gripper.tcp_site),
        wrist_mocap=int(
            m.body_mocapid[element_id(m, mujoco.mjtObj.mjOBJ_BODY, gripper.wrist_body)]
        ),
        pad_sensors=tuple(
            int(m.sensor_adr[element_id(m, mujoco.mjtObj.mjOBJ_SENSOR, s)])
            for s in gripper.pad_sensors
        ),
        finger_actuators=tuple(
            element_id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in gripper.finger_actuators
        ),
    )


def gripper_corners(m: mujoco.MjModel, idx: SceneIndex) -> np.ndarray:
    """Corners (n, 3) of the gripper's colliding boxes in the tool frame, fingers open.

    The pre-grasp table check transforms these points by the pre-grasp pose: a box is inside the
    table exactly when one of its corners is below z = 0.

    Raises:
        ValueError: if a colliding gripper geom is not a box.
    """
    d = mujoco.MjData(m)
    d.qpos[idx.hand_qpos : idx.hand_qpos + 7] = [0, 0, 0, 1, 0, 0, 0]
    mujoco.mj_kinematics(m, d)
    hand = idx.hand_body
    signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1], indexing="ij")).reshape(3, -1).T
    corners = []
    for g in range(m.ngeom):
        if m.geom_contype[g] == 0 or m.body_rootid[m.geom_bodyid[g]] != hand:
            continue
        if m.geom_type[g] != mujoco.mjtGeom.mjGEOM_BOX:
            raise ValueError(f"gripper geom {g} collides but is not a box")
        local = signs * m.geom_size[g]
        corners.append(d.geom_xpos[g] + local @ d.geom_xmat[g].reshape(3, 3).T)
    return np.concatenate(corners)


def settle(m: mujoco.MjModel, idx: SceneIndex, duration: float = 0.5) -> np.ndarray:
    """The object's free-joint coordinates (7,) after resting alone on the table for `duration` s.

    A decomposed real mesh need not stand exactly flat at z = 0 (its hulls' lowest vertices are not
    coplanar); the rollout starts it where it comes to rest so that it does not rock mid-grasp. The
    hand is parked out of reach, 0.8 m up.
    """
    d = mujoco.MjData(m)
    d.qpos[idx.hand_qpos : idx.hand_qpos + 3] = [0, 0, 0.8]
    d.mocap_pos[idx.wrist_mocap] = [0, 0, 0.8]
    for _ in range(round(duration / m.opt.timestep)):
        mujoco.mj_step(m, d)
    return d.qpos[idx.object_qpos : idx.object_qpos + 7].copy()


def settle_drift(m: mujoco.MjModel, idx: SceneIndex, duration: float = 0.5) -> float:
    """How far (m) the object's origin moves from where it was built when left alone (`settle`)."""
    o = idx.object_qpos
    return float(np.linalg.norm(settle(m, idx, duration)[:3] - m.qpos0[o : o + 3]))
