"""Pictures of one cell for a person to look at: a grasp's rollout frames, an IK cell's base pose.

The frames come from the native rollout (the same scene, schedule and outcome as the sweep) run on a
copy of the scene with the object's visual mesh, lights and a camera added; visual geoms do not
collide and carry no mass, so the physics is unchanged. MuJoCo picks its OpenGL backend when it is
imported: without a display set `MUJOCO_GL=egl` (GPU or Mesa EGL) or `MUJOCO_GL=osmesa` (software,
Debian package `libosmesa6`) before starting Python.

An IK cell has no motion worth filming: `render_base_poses` draws its base pose, from above, among
the base poses of the planar cells around it (`taskpose-render task=ik`).
"""

from pathlib import Path

import matplotlib.image
import mujoco
import numpy as np
from jax.typing import ArrayLike
from scipy.spatial import ConvexHull

from taskpose_mjx.outcomes import Outcome
from taskpose_mjx.sim import objects, tasks
from taskpose_mjx.sim.scenes import ik as robot
from taskpose_mjx.sim.scenes.grasp import build_model
from taskpose_mjx.sim.tasks import grasp_native, ik
from taskpose_mjx.sim.tasks.grasp import GraspConfig
from taskpose_mjx.sim.tasks.ik import IkConfig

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


def planar_errors(t_limit: float = 0.6, t_step: float = 0.1, n_yaw: int = 16) -> np.ndarray:
    """Errors (n, 6) with tz = rx = ry = 0: a (tx, ty) square at `t_step`, `n_yaw` values of rz.

    The default square, +-0.6 m, is twice the IK grid's translation range, so that the picture shows
    where reach ends (inside +-0.3 m of the selected pose every base that clears the table reaches).
    """
    t = np.arange(-t_limit, t_limit + 1e-9, t_step)
    rz = -np.pi + 2 * np.pi * np.arange(n_yaw) / n_yaw
    tx, ty, r = np.meshgrid(t, t, rz, indexing="ij")
    zero = np.zeros(tx.size)
    return np.stack([tx.ravel(), ty.ravel(), zero, zero, zero, r.ravel()], axis=1)


def render_base_poses(
    cfg: IkConfig,
    error: ArrayLike,
    out_dir: str | Path,
    width: int = 1200,
    height: int = 600,
    errors: np.ndarray | None = None,
) -> list[Path]:
    """Draws one IK cell's base pose among the planar cells around it, by outcome.

    Args:
        cfg: the IK config.
        error: (6,) error of the cell, drawn with its footprint.
        out_dir: folder for `base_poses.png` and `outcome.txt` (created).
        width: image width in pixels.
        height: image height in pixels.
        errors: the cells drawn around it; by default `planar_errors()`.

    Returns:
        The PNG's path, in a list.

    Raises:
        ValueError: if `error` is not six numbers.
    """
    from taskpose_mjx.plotting.ik import plot_base_poses

    error = np.asarray(error, np.float64)
    if error.shape != (6,):
        raise ValueError(f"error must have shape (6,), got {error.shape}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cells = np.concatenate([planar_errors() if errors is None else errors, error[None]])
    codes = tasks.simulate(cfg, cells)
    params = ik.rollout_params(cfg, robot.build_model())
    vertices = objects.load_mesh(cfg.object)[0]
    outline = vertices[ConvexHull(vertices[:, :2]).vertices, :2] + np.asarray(params.T_wo)[:2, 3]
    title = (
        f"IK availability, {cfg.object.name}: base poses of errors with tz = rx = ry = 0\n"
        f"(arrow: position and heading; selected base at {cfg.task.base_pos} m from the object)"
    )
    figure = plot_base_poses(
        cells, codes, params, outline, title, highlight=len(cells) - 1,
        figsize=(width / 100, height / 100),
    )  # fmt: skip
    path = out / "base_poses.png"
    figure.savefig(path, dpi=100)
    code = Outcome(int(codes[-1]))
    (out / "outcome.txt").write_text(f"error {error.tolist()}\noutcome {int(code)} ({code.key})\n")
    return [path]
