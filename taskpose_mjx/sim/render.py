"""Offscreen PNG frames of one grasp rollout, so that a person can look at a grasp.

The frames come from the native rollout (the same scene, schedule and outcome as the sweep) run on a
copy of the scene with the object's visual mesh, lights and a camera added; visual geoms do not
collide and carry no mass, so the physics is unchanged. MuJoCo picks its OpenGL backend when it is
imported: without a display set `MUJOCO_GL=egl` (GPU or Mesa EGL) or `MUJOCO_GL=osmesa` (software,
Debian package `libosmesa6`) before starting Python.
"""

from pathlib import Path

import matplotlib.image
import mujoco
import numpy as np
from jax.typing import ArrayLike

from taskpose_mjx.outcomes import Outcome
from taskpose_mjx.sim import objects
from taskpose_mjx.sim.scenes.grasp import build_model
from taskpose_mjx.sim.tasks import grasp_native
from taskpose_mjx.sim.tasks.grasp import GraspConfig

CAMERA = "front"


def render_rollout(
    cfg: GraspConfig,
    error: ArrayLike,
    out_dir: str | Path,
    width: int = 640,
    height: int = 480,
    every: int = 25,
) -> list[Path]:
    """Simulates one cell and writes PNG frames of it.

    Args:
        cfg: the grasp config.
        error: (6,) error (tx, ty, tz, rx, ry, rz) of the cell.
        out_dir: folder for the frames (created); files `frame_<step>.png`, plus `outcome.txt`.
        width: image width in pixels.
        height: image height in pixels.
        every: one frame every this many physics steps (the last step always gets one).

    Returns:
        The PNG paths, in time order.

    Raises:
        ValueError: if `error` is not six numbers or `every` is not positive.
    """
    error = np.asarray(error, np.float64)
    if error.shape != (6,):
        raise ValueError(f"error must have shape (6,), got {error.shape}")
    if every < 1:
        raise ValueError(f"every must be positive, got {every}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    obj = objects.load_object(cfg.object)
    m = build_model(obj, cfg.gripper, cfg.sim, visual=True)
    m.vis.global_.offwidth = max(m.vis.global_.offwidth, width)
    m.vis.global_.offheight = max(m.vis.global_.offheight, height)
    params = grasp_native.native_params(cfg, m, obj.T_og)
    pos, quat, rot = (a[0] for a in grasp_native.tool_poses(error[None], params))
    last = params.back.shape[0] - 1
    frames: list[Path] = []
    option = mujoco.MjvOption()
    option.geomgroup[:] = [1, 1, 1, 0, 0, 0]  # table, gripper, object mesh; not its hulls (3)
    with mujoco.Renderer(m, height=height, width=width) as renderer:

        def on_step(k: int, d: mujoco.MjData) -> None:
            if k % every and k != last:
                return
            renderer.update_scene(d, camera=CAMERA, scene_option=option)
            path = out / f"frame_{k:04d}.png"
            matplotlib.image.imsave(path, renderer.render())
            frames.append(path)

        code = grasp_native.rollout(m, mujoco.MjData(m), pos, quat, rot, params, on_step)
    (out / "outcome.txt").write_text(
        f"error {error.tolist()}\noutcome {code} ({Outcome(code).key})\n"
    )
    return frames
