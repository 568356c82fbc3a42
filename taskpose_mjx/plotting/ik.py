"""A top-down picture of the base poses around the selected one, by outcome (the paper's Fig. 3)."""

from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Polygon, Rectangle

from taskpose_mjx.outcomes import Outcome
from taskpose_mjx.sim.tasks import ik

_LABELS = {
    Outcome.SUCCESS: "acceptable",
    Outcome.FAILURE: "IK fails",
    Outcome.INVALID: "base in the table",
}


def _footprint(ax, base: np.ndarray, params: ik.IkParams, **kw) -> None:
    hx, hy = np.asarray(params.base_half[:2], float)
    corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    c, s = np.cos(base[2]), np.sin(base[2])
    ax.add_patch(Polygon(base[:2] + corners @ np.array([[c, s], [-s, c]]), fill=False, **kw))


def plot_base_poses(
    errors: np.ndarray,
    codes: np.ndarray,
    params: ik.IkParams,
    outline: np.ndarray,
    title: str | None = None,
    highlight: int | None = None,
    figsize: Sequence[float] = (12, 6),
) -> Figure:
    """The base poses of error cells with tz = rx = ry = 0, coloured by outcome, over the table.

    Left: the cells with rz = 0 (the base shifted, still facing the object's estimate); right: every
    rz. Each arrow is one base pose (position and heading); the dashed box is the selected base's
    footprint, the table and the object's outline are drawn to scale.

    Args:
      errors: (n, 6) error cells.
      codes: (n,) their outcome codes.
      params: the IK rollout params (`ik.rollout_params`): table, base box, `T_wo`, `T_ob`.
      outline: (k, 2) the object's outline in the world (floor) frame.
      title: the figure's title.
      highlight: the index of a cell whose base is drawn with its footprint, in both panels.
      figsize: the figure's size (in).

    Returns:
      The figure.

    Raises:
      ValueError: when `codes` does not match `errors`.
    """
    errors, codes = np.asarray(errors, float), np.asarray(codes)
    if codes.shape != (len(errors),):
        raise ValueError(f"codes must have shape ({len(errors)},), got {codes.shape}")
    bases = np.asarray(ik.base_pose(errors, params.T_wo, params.T_ob), float)
    selected = np.asarray(ik.base_pose(np.zeros(6), params.T_wo, params.T_ob), float)
    fig = Figure(figsize=tuple(figsize))
    fig.set_layout_engine("constrained")
    axes = fig.subplots(1, 2)
    yaw0 = np.isclose(errors[:, 5], 0.0)
    for ax, keep, panel in ((axes[0], yaw0, "rz = 0"), (axes[1], np.ones_like(yaw0), "all rz")):
        tc, th = np.asarray(params.table_pos[:2], float), np.asarray(params.table_half[:2], float)
        ax.add_patch(Rectangle(tc - th, *(2 * th), color="burlywood", alpha=0.5, label="table"))
        ax.add_patch(Polygon(outline, color="tab:orange", zorder=5, label="object"))
        _footprint(
            ax, selected, params, ls="--", color="k", lw=1.5, zorder=5, label="selected base"
        )
        for code, label in _LABELS.items():
            sel = keep & (codes == code)
            if sel.any():
                b = bases[sel]
                ax.quiver(
                    b[:, 0], b[:, 1], np.cos(b[:, 2]), np.sin(b[:, 2]), color=code.colour,
                    angles="xy", scale_units="xy", scale=14 if panel == "rz = 0" else 22,
                    width=0.004 if panel == "rz = 0" else 0.0025,
                    alpha=0.35 if code == Outcome.INVALID else 1.0,
                    label=f"{label} ({sel.sum()})",
                )  # fmt: skip
        if highlight is not None:
            code = Outcome(int(codes[highlight]))
            _footprint(
                ax, bases[highlight], params, color=code.colour, lw=2.5, zorder=6,
                label=f"this cell: {code.key}",
            )  # fmt: skip
        ax.set_xlim(-2.0, 0.9)
        ax.set_ylim(-1.5, 1.5)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(panel, fontsize=9)
        ax.legend(loc="upper right", fontsize=7)
    if title:
        fig.suptitle(title, fontsize=9)
    return fig
