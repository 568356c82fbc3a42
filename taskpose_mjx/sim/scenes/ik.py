"""The IK task's scene: a UR5e-class arm on a box-shaped mobile base beside a table (`assets/ur5e_base.xml`)."""

import importlib.resources
from dataclasses import dataclass

import mujoco
import numpy as np

from taskpose_mjx.sim.scenes import element_id

ASSET = "ur5e_base.xml"
BASE_JOINTS = ("base_x", "base_y", "base_yaw")
ARM_JOINTS = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
# Links checked against the table and the base box; the shoulder sits on the base by design.
LINK_GEOMS = ("upper_arm", "forearm", "wrist_1", "wrist_2", "gripper")


@dataclass(frozen=True)
class IkIndex:
    """Addresses into the compiled asset."""

    base_qpos: int  # first of the 3 planar base coordinates
    arm_qpos: int  # first of the 6 arm joint coordinates
    arm_joints: tuple[int, ...]
    tcp_site: int
    link_geoms: tuple[int, ...]
    base_geom: int


def robot_xml() -> str:
    """The mobile manipulator's MJCF text, read from the package's assets."""
    return importlib.resources.files("taskpose_mjx.assets").joinpath(ASSET).read_text()


def build_model() -> mujoco.MjModel:
    """Compiles the mobile manipulator and table scene."""
    return mujoco.MjModel.from_xml_string(robot_xml())


def ik_index(m: mujoco.MjModel) -> IkIndex:
    """Looks up the base and arm joints, the TCP site and the collision geoms.

    Raises:
        ValueError: if a named element is missing.
    """

    joints = tuple(element_id(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in ARM_JOINTS)
    return IkIndex(
        base_qpos=int(m.jnt_qposadr[element_id(m, mujoco.mjtObj.mjOBJ_JOINT, BASE_JOINTS[0])]),
        arm_qpos=int(m.jnt_qposadr[joints[0]]),
        arm_joints=joints,
        tcp_site=element_id(m, mujoco.mjtObj.mjOBJ_SITE, "tcp"),
        link_geoms=tuple(element_id(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in LINK_GEOMS),
        base_geom=element_id(m, mujoco.mjtObj.mjOBJ_GEOM, "base"),
    )


def site_pose(m: mujoco.MjModel, name: str) -> np.ndarray:
    """World pose (4, 4) of a site at the model's reference configuration."""
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    i = m.site(name).id
    T = np.eye(4)
    T[:3, :3] = d.site_xmat[i].reshape(3, 3)
    T[:3, 3] = d.site_xpos[i]
    return T
