"""A top-down picture of the acceptable base poses around the selected one (the paper's Fig. 3)."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Polygon, Rectangle  # noqa: E402
from scipy.spatial import ConvexHull  # noqa: E402

from taskpose_mjx.outcomes import Outcome  # noqa: E402
from taskpose_mjx.sim import (
    objects,  # noqa: E402
    tasks,  # noqa: E402
)
from taskpose_mjx.sim.scenes import ik as robot  # noqa: E402
from taskpose_mjx.sim.tasks import ik  # noqa: E402

_LABELS = {
    Outcome.SUCCESS: "acceptable",
    Outcome.FAILURE: "IK fails",
    Outcome.INVALID: "base in the table",
}


def planar_errors(t_limit: float = 0.6, t_step: float = 0.05, n_yaw: int = 16) -> np.ndarray:
    """Errors (n, 6) with tz = rx = ry = 0: a (tx, ty) square at `t_step`, `n_yaw` values of rz.

    The default square, +-0.6 m, is twice the IK grid's translation range, so that the picture shows
    where reach ends (inside +-0.3 m of the selected pose every base that clears the table reaches).
    """
    t = np.arange(-t_limit, t_limit + 1e-9, t_step)
    rz = -np.pi + 2 * np.pi * np.arange(n_yaw) / n_yaw
    tx, ty, r = np.meshgrid(t, t, rz, indexing="ij")
    zero = np.zeros(tx.size)
    return np.stack([tx.ravel(), ty.ravel(), zero, zero, zero, r.ravel()], axis=1)


def _footprint(ax, base: np.ndarray, params: ik.IkParams, **kw) -> None:
    hx, hy = np.asarray(params.base_half[:2], float)
    corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    c, s = np.cos(base[2]), np.sin(base[2])
    ax.add_patch(Polygon(base[:2] + corners @ np.array([[c, s], [-s, c]]), fill=False, **kw))


def plot_base_poses(
    cfg: ik.IkConfig, path: str | Path, errors: np.ndarray | None = None
) -> dict[int, int]:
    """Draws the base poses of planar error cells, coloured by outcome, over the table.

    Left: rz = 0 only (the base shifted, still facing the object's estimate); right: every rz.
    Each arrow is one base pose (position and heading); the dashed box is the selected base
    footprint, the table and the object's outline are drawn to scale.

    Args:
        cfg: the IK config.
        path: where to write the PNG.
        errors: (n, 6) error cells; by default `planar_errors()`.

    Returns:
        How many cells got each outcome code.
    """
    errors = planar_errors() if errors is None else np.asarray(errors, float)
    codes = tasks.simulate(cfg, errors)
    params = ik.rollout_params(cfg, robot.build_model())
    bases = np.asarray(ik.base_pose(errors, params.T_wo, params.T_ob), float)
    selected = np.asarray(ik.base_pose(np.zeros(6), params.T_wo, params.T_ob), float)
    vertices, _, _ = objects.load_mesh(cfg.object)
    outline = vertices[ConvexHull(vertices[:, :2]).vertices, :2] + np.asarray(params.T_wo)[:2, 3]

    fig, axes = plt.subplots(1, 2, figsize=(12, 6), constrained_layout=True)
    yaw0 = np.isclose(errors[:, 5], 0.0)
    for ax, keep, title in ((axes[0], yaw0, "rz = 0"), (axes[1], np.ones_like(yaw0), "all rz")):
        tc, th = np.asarray(params.table_pos[:2], float), np.asarray(params.table_half[:2], float)
        ax.add_patch(Rectangle(tc - th, *(2 * th), color="burlywood", alpha=0.5, label="table"))
        ax.add_patch(Polygon(outline, color="tab:orange", zorder=5, label=cfg.object.name))
        _footprint(
            ax, selected, params, ls="--", color="k", lw=1.5, zorder=5, label="selected base"
        )
        for code in _LABELS:
            sel = keep & (codes == code)
            if sel.any():
                b = bases[sel]
                ax.quiver(
                    b[:, 0], b[:, 1], np.cos(b[:, 2]), np.sin(b[:, 2]), color=code.colour,
                    angles="xy", scale_units="xy", scale=14 if title == "rz = 0" else 22,
                    width=0.004 if title == "rz = 0" else 0.0025,
                    alpha=0.35 if code == Outcome.INVALID else 1.0,
                    label=f"{_LABELS[code]} ({sel.sum()})",
                )  # fmt: skip
        ax.set_xlim(-2.0, 0.9)
        ax.set_ylim(-1.5, 1.5)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(f"base poses for errors with tz = rx = ry = 0, {title}")
        ax.legend(loc="upper right", fontsize=8)
    fig.suptitle(
        f"IK availability: {cfg.object.name}, base at {cfg.task.base_pos} m from the object "
        "(arrow: base position and heading)"
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return {c: int(np.sum(codes == c)) for c in _LABELS}
