"""Scene assembly: a table plane, one object resting at the origin, the 2F-85-class gripper.

The gripper and the wrist that carries it are a package asset (`grippers.py` names it and its
elements); the table and the object are added to it with `mujoco.MjSpec`, so no file is written and
no asset is downloaded. Collision bits keep the pairs few: the table (bit 1) touches the object and
the gripper, the object (bit 2) touches the table and the palm (bit 4), and the pads (bit 8) touch
the object only through explicit contact pairs with the rubber's friction (docs/physics.md).
"""

import dataclasses
from dataclasses import dataclass
from typing import Protocol

import mujoco
import numpy as np
from scipy.spatial import ConvexHull

from taskpose_mjx.sim import grippers
from taskpose_mjx.sim.scenes import element_id

OBJECT_BODY = "object"

_TABLE_BITS = (1, 0)
_OBJECT_BITS = (2, 1 | 4)  # touches the table and the palm; the pads only through pairs
_SOLVERS = {"newton": mujoco.mjtSolver.mjSOL_NEWTON, "cg": mujoco.mjtSolver.mjSOL_CG}
_CONES = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL, "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}
_INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}
_BACKENDS = ("auto", "mjx", "native")
_IMPLS = ("auto", "jax", "warp")
# The physics step of every object that names none of its own (`ObjectConfig.timestep`): halving
# it changes at most 1 % of near-grasp cells on the boxes, bottles and bowls (docs/physics.md).
DEFAULT_TIMESTEP = 0.004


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
    """The parallel-jaw gripper and the arm's wrist that carries it.

    The wrist holds the hand (`assets/gripper_2f85.xml`) to the arm's commanded pose (a mocap body)
    with six position servos in the commanded tool frame. Its figures are a UR5e's: the force and torque limits and the
    protective stop follow the UR e-Series safety system and the UR5e's tool force/torque sensor
    (docs/physics.md gives each source); the stiffness is a choice, stiff enough that a 1 kg object
    held 10 cm off the tool axis turns the hand by less than 0.5 degrees.

    Attributes:
        name: which gripper, a key of `grippers.GRIPPERS`.
        grip_force: force each pad presses with once closed (N), the limit of the grip servo. The
            2F-85 grips with 20-235 N; see docs/physics.md for why 60 N.
        grip_kp: position gain of the grip servo (N per m of pad closure); high enough that the
            force limit, not the gain, sets the grip once the pads touch.
        grip_kv: its damping (N s/m), near critical for the fingers, so that they do not
            overshoot the closing speed.
        close_speed: speed (m/s) at which the gap between the pads closes; the 2F-85 closes at
            20-150 mm/s.
        pad_friction: sliding friction of the rubber pads on any object (explicit contact pairs).
        arm_kp: translational stiffness of the wrist servos (N/m).
        arm_kv: translational damping of the wrist servos (N s/m), near critical for `arm_kp` and
            the hand's 2.9 kg (the hand and 2 kg of the arm's reflected mass).
        arm_kp_rot: rotational stiffness of the wrist servos (N m/rad).
        arm_kv_rot: rotational damping (N m s/rad), near critical for the hand's 0.027 kg m^2 about the tool.
        arm_force: force limit of each translational wrist servo (N): what the arm can push with.
        arm_torque: torque limit of each rotational wrist servo (N m).
        stop_force: protective stop: a wrist force above this (N) before the fingers have closed
            stops the arm where it is and ends the cell as a failure.
        stop_torque: the same for the wrist torque (N m).
        stop_filter: time constant (s) of a first-order low-pass filter on the wrist force and
            torque that the stop reads; 0, the default, reads each step's load. Studied and not
            adopted (docs/physics.md): 20 ms did not bring MJX jax and native MuJoCo closer, and
            the later stop let a pad on a box top press 159 N, beyond the arm's 150 N.
    """

    name: str = "2f85"
    grip_force: float = 60.0
    grip_kp: float = 5000.0
    grip_kv: float = 30.0
    close_speed: float = 0.15
    pad_friction: float = 1.0
    arm_kp: float = 30000.0
    arm_kv: float = 600.0
    arm_kp_rot: float = 300.0
    arm_kv_rot: float = 5.0
    arm_force: float = 150.0
    arm_torque: float = 10.0
    stop_force: float = 100.0
    stop_torque: float = 6.0
    stop_filter: float = 0.0

    def __post_init__(self):
        if self.name not in grippers.GRIPPERS:
            raise ValueError(
                f"gripper.name must be one of {list(grippers.GRIPPERS)}, got {self.name!r}"
            )
        for f in dataclasses.fields(self):
            if f.name not in ("name", "stop_filter") and not getattr(self, f.name) > 0:
                raise ValueError(f"gripper.{f.name} must be positive, got {getattr(self, f.name)}")
        if not 20.0 <= self.grip_force <= 235.0:
            raise ValueError(
                f"gripper.grip_force must lie in the 2F-85's 20-235 N, got {self.grip_force}"
            )
        if self.close_speed > 0.15:
            raise ValueError(
                f"gripper.close_speed must be at most the 2F-85's 0.15 m/s, got {self.close_speed}"
            )
        if not self.stop_filter >= 0:
            raise ValueError(f"gripper.stop_filter must be >= 0, got {self.stop_filter}")
        if self.stop_force >= self.arm_force or self.stop_torque >= self.arm_torque:
            raise ValueError("gripper.stop_force/stop_torque must lie below arm_force/arm_torque")


@dataclass(frozen=True)
class SimConfig:
    """Physics options and how to run them.

    Attributes:
        backend: `auto` (MJX warp on an NVIDIA GPU with MuJoCo Warp, else native; MJX whenever
            `impl` names jax or warp), `mjx` (vmapped JAX) or `native` (MuJoCo C over a process
            pool); decided where the simulator is made (`grasp.resolve_config`, `backends.py`).
        impl: MJX implementation: `auto` (warp on an NVIDIA GPU when mujoco_warp imports, else jax),
            `jax` or `warp`.
        batch_size: errors per device call (MJX) or per pool dispatch (native); 0 lets the
            simulator choose (from the GPU's free memory, or the pool size).
        workers: native process pool size; 0 means one per CPU core.
        timestep: physics step (s); None takes the object's own (`object.timestep`, 1 ms for
            the mug), else `DEFAULT_TIMESTEP`, when the task's config is made
            (`grasp.GraspConfig`). A number here wins over the object's.
        iterations: constraint solver iterations.
        ls_iterations: line-search iterations; with elliptic cones, 8 let native Newton steps
            diverge where the arm pushes on an object; at 20 a pad pushed through the mug's 2 mm
            wall where the line search stopped short (docs/physics.md, the timestep study), at
            40 it does not.
        tolerance: the solver's early-exit tolerance (MuJoCo's default 1e-8); 0 runs every
            iteration, in every simulator alike.
        solver: `newton` or `cg`.
        cone: friction cone, `pyramidal` or `elliptic`.
        integrator: `implicitfast` or `euler`.
        table_friction: sliding friction of the table; it governs the table's contacts with the
            object (geom priority), as the pads' rubber governs theirs.
        contact_timeconst: solref time constant of the object's contacts (s), the contact
            softness: the pads' pairs, the table's contacts (which take the table's parameters)
            and the palm's.
        contact_dmin: solimp impedance of the object's contacts at zero penetration ...
        contact_dmax: ... and at 1 mm; closer to 1, stiffer and less creep under a steady load.
        impratio: ratio of frictional to normal contact impedance (MuJoCo `opt.impratio`). Higher,
            the soft friction creeps less under a steady load: with elliptic cones at 10 a held
            object creeps 0.2-0.7 mm over the 1 s hold (the real bowl and mug 1.3 and 1.7 mm).
            Pyramidal cones at 50 creep less natively but MJX jax (float32) then loses the grip
            (docs/physics.md, the creep study).
        naconmax: contacts per environment allocated for impl=warp.
        njmax: constraint rows per environment allocated for impl=warp.
    """

    backend: str = "auto"
    impl: str = "auto"
    batch_size: int = 0
    workers: int = 0
    timestep: float | None = None
    iterations: int = 20
    ls_iterations: int = 40
    tolerance: float = 1e-8
    solver: str = "newton"
    cone: str = "elliptic"
    integrator: str = "implicitfast"
    table_friction: float = 0.5
    contact_timeconst: float = 0.01
    contact_dmin: float = 0.9
    contact_dmax: float = 0.95
    impratio: float = 10.0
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
        for field in ("table_friction", "contact_timeconst", "impratio"):
            if not getattr(self, field) > 0:
                raise ValueError(f"sim.{field} must be positive, got {getattr(self, field)}")
        if not self.tolerance >= 0:
            raise ValueError(f"sim.tolerance must be >= 0, got {self.tolerance}")
        for field in ("iterations", "ls_iterations", "naconmax", "njmax"):
            if int(getattr(self, field)) < 1:
                raise ValueError(f"sim.{field} must be at least 1, got {getattr(self, field)}")
        for field in ("batch_size", "workers"):
            if int(getattr(self, field)) < 0:
                raise ValueError(
                    f"sim.{field} must be >= 0 (0: automatic), got {getattr(self, field)}"
                )
        for field in ("contact_dmin", "contact_dmax"):
            if not 0.0 < getattr(self, field) < 1.0:
                raise ValueError(f"sim.{field} must lie in (0, 1), got {getattr(self, field)}")
        if self.timestep is None:
            return  # the object's, checked once the task's config has taken it
        if not self.timestep > 0:
            raise ValueError(f"sim.timestep must be positive, got {self.timestep}")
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
    grip_actuator: int
    arm_actuators: tuple[int, ...]  # the wrist servos: x, y, z slides, then rx, ry, rz hinges


def build_spec(
    obj: SceneObject, gripper: GripperConfig, sim: SimConfig, visual: bool = False
) -> mujoco.MjSpec:
    """Assembles the grasp scene.

    Args:
        obj: the object; its convex hulls become its collision geoms (one mesh geom each), with the
            mass shared out by hull volume.
        gripper: which gripper, its grip servo, pad friction and wrist servos.
        sim: physics options, with a timestep.
        visual: also add the object's visual mesh, a light and a floor texture (for rendering).

    Returns:
        The spec; `spec.compile()` gives the model.

    Raises:
        ValueError: if `sim.timestep` is None (the object's step is taken by the task's config).
    """
    facts = grippers.gripper(gripper.name)
    spec = mujoco.MjSpec.from_string(facts.xml())
    spec.modelname = f"grasp_{obj.name}"
    if sim.timestep is None:
        raise ValueError(
            "sim.timestep is None: build the scene from a task config (grasp.GraspConfig), which "
            "takes the object's timestep, or name one"
        )
    opt = spec.option
    opt.timestep = sim.timestep
    opt.iterations = sim.iterations
    opt.ls_iterations = sim.ls_iterations
    opt.tolerance = sim.tolerance
    opt.solver = _SOLVERS[sim.solver]
    opt.cone = _CONES[sim.cone]
    opt.integrator = _INTEGRATORS[sim.integrator]
    opt.impratio = sim.impratio

    for act in spec.actuators:
        if act.name == facts.grip_actuator:
            _servo(act, gripper.grip_kp, gripper.grip_kv, gripper.grip_force)
        elif act.name in facts.arm_actuators[:3]:
            _servo(act, gripper.arm_kp, gripper.arm_kv, gripper.arm_force)
        elif act.name in facts.arm_actuators[3:]:
            _servo(act, gripper.arm_kp_rot, gripper.arm_kv_rot, gripper.arm_torque)

    # The gripper's own contacts (palm on the object, any part on the table) get the objects'
    # solref and solimp too. Native MuJoCo takes a contact's parameters from the geom of higher
    # priority (the table, the object); MJX jax ignores priority and mixes the two geoms' solref
    # by solmix (collision_driver.py), so a gripper left at MuJoCo's default 20 ms made its
    # contacts 15 ms in MJX and 10 ms natively.
    for geom in spec.geoms:
        if geom.contype or geom.conaffinity:
            geom.solref = [sim.contact_timeconst, 1.0]
            geom.solimp = _solimp(sim)

    world = spec.worldbody
    table = world.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0.6, 0.6, 0.05],
        rgba=[0.8, 0.8, 0.8, 1],
    )
    table.contype, table.conaffinity = _TABLE_BITS
    table.friction = [sim.table_friction, 0.005, 0.0001]
    table.priority = 2  # the table's own friction governs its contacts with the object
    # ... and so, natively, do its solref and solimp (priority picks all of a contact's
    # parameters; MJX jax mixes them by solmix instead): the objects', so that the table is no
    # softer than every other contact and both simulators use 10 ms. At MuJoCo's default 20 ms
    # (15 ms in MJX's mix) a bottle pressed down by pads on its shoulder sank 2.6 mm into the
    # native table, standing on one native contact and three MJX ones, and the two pressed the
    # wrist 10-25 N apart (docs/physics.md, agreement).
    table.solref = [sim.contact_timeconst, 1.0]
    table.solimp = _solimp(sim)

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
        geom.priority = 1  # the object's friction governs its contacts with the palm
        geom.solref = [sim.contact_timeconst, 1.0]
        geom.solimp = _solimp(sim)
        # The pads meet the object only here (their collision bits exclude the automatic contact,
        # which would otherwise double it): rubber on the object.
        for pad in facts.pad_geoms:
            spec.add_pair(
                name=f"{pad}_{i}",
                geomname1=pad,
                geomname2=f"hull_{i}",
                condim=3,
                friction=[gripper.pad_friction, gripper.pad_friction, 0.005, 0.0001, 0.0001],
                solref=[sim.contact_timeconst, 1.0],
                solreffriction=[sim.contact_timeconst, 1.0],
                solimp=_solimp(sim),
            )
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


def _solimp(sim: SimConfig) -> list[float]:
    return [sim.contact_dmin, sim.contact_dmax, 0.001, 0.5, 2.0]


def _servo(act: mujoco.MjsActuator, kp: float, kv: float, limit: float) -> None:
    act.gainprm[0] = kp
    act.biasprm[1], act.biasprm[2] = -kp, -kv
    act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    act.forcerange = [-limit, limit]


def scene_index(m: mujoco.MjModel, gripper: grippers.Gripper) -> SceneIndex:
    """Looks up the object, hand, tool site, wrist target, touch sensors, grip and wrist servos.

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
        grip_actuator=element_id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, gripper.grip_actuator),
        arm_actuators=tuple(
            element_id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in gripper.arm_actuators
        ),
    )


def gripper_corners(m: mujoco.MjModel, idx: SceneIndex) -> tuple[np.ndarray, np.ndarray]:
    """The gripper's colliding shapes in the tool frame, fingers open, as points and radii.

    Boxes give their eight corners (radius 0), spheres their centre and radius. The pre-grasp
    table check transforms the points by the pre-grasp pose: a box is inside the table exactly
    when one of its corners is below z = 0, a sphere when its centre is less than its radius up.

    Returns:
        Points (n, 3) and radii (n,).

    Raises:
        ValueError: if a colliding gripper geom is neither a box nor a sphere.
    """
    d = mujoco.MjData(m)
    d.qpos[idx.hand_qpos : idx.hand_qpos + 7] = [0, 0, 0, 1, 0, 0, 0]
    mujoco.mj_kinematics(m, d)
    hand = idx.hand_body
    signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1], indexing="ij")).reshape(3, -1).T
    points, radii = [], []
    for g in range(m.ngeom):
        if m.geom_contype[g] == 0 or m.body_rootid[m.geom_bodyid[g]] != hand:
            continue
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            local = signs * m.geom_size[g]
            points.append(d.geom_xpos[g] + local @ d.geom_xmat[g].reshape(3, 3).T)
            radii.append(np.zeros(8))
        elif m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE:
            points.append(d.geom_xpos[g][None])
            radii.append(m.geom_size[g, :1])
        else:
            raise ValueError(f"gripper geom {g} collides but is neither a box nor a sphere")
    return np.concatenate(points), np.concatenate(radii)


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
