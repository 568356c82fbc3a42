"""MuJoCo scenes of the tasks: `grasp.py` (table, object, gripper), `ik.py` (robot beside a table)."""

import mujoco


def element_id(m: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    """The id of a named element of a compiled scene.

    Raises:
        ValueError: naming the missing element and its kind.
    """
    i = mujoco.mj_name2id(m, kind, name)
    if i < 0:
        raise ValueError(f"the scene has no {kind.name} named {name!r}")
    return i
