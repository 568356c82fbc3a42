"""Figures of acceptance maps and estimated error spaces, in the seed paper's style (Fig. 4, 6).

Every function takes arrays (or an `AcceptanceMap`, which is read once) and returns a
`matplotlib.figure.Figure` built without `pyplot`, so that nothing here touches a global figure
manager or a GUI backend: `fig.savefig(path)` works under any backend, and a notebook shows the
figure as the last expression of a cell.

Outcome colours follow the store's codes: 0 not computed, 1 failure, 2 success, 3 unstable success,
4 invalid.
"""

from collections.abc import Mapping, Sequence

import numpy as np
from jax.typing import ArrayLike
from matplotlib.colors import BoundaryNorm, ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator

from taskpose_mjx.core.acceptance_map import AcceptanceMap
from taskpose_mjx.core.grid import AXIS_NAMES, ErrorGrid
from taskpose_mjx.outcomes import SUCCEEDED, Outcome

OUTCOME_COLOURS = {int(code): code.colour for code in Outcome}
OUTCOME_CMAP = ListedColormap([code.colour for code in Outcome])
OUTCOME_NORM = BoundaryNorm(np.arange(-0.5, len(Outcome) + 0.5), OUTCOME_CMAP.N)
_ACCEPTED, _REJECTED = Outcome.SUCCESS.colour, Outcome.FAILURE.colour


def outcome_legend(codes: Sequence[int] = (1, 2, 3, 4, 0)) -> list[Patch]:
    """Legend handles naming each outcome code and its colour."""
    return [
        Patch(color=Outcome(c).colour, label=f"{c} {Outcome(c).key.replace('_', ' ')}")
        for c in codes
    ]


def _codes_and_grid(
    acceptance: AcceptanceMap | ArrayLike, grid: ErrorGrid | None
) -> tuple[np.ndarray, ErrorGrid]:
    if isinstance(acceptance, AcceptanceMap):
        return np.asarray(acceptance.outcome[...], np.uint8), acceptance.grid
    if grid is None:
        raise ValueError("grid is required when outcome codes are given as an array")
    codes = np.asarray(acceptance)
    if codes.shape != grid.shape:
        raise ValueError(f"codes have shape {codes.shape}, but grid.shape is {grid.shape}")
    return codes.astype(np.uint8), grid


def _nearest_index(grid: ErrorGrid, axis: int, value: float) -> int:
    values = grid.axes[axis]
    diff = values - value
    if grid.periodic[axis]:
        diff = (diff + np.pi) % (2 * np.pi) - np.pi
    return int(np.argmin(np.abs(diff)))


def _translation_index(grid: ErrorGrid, t: Sequence[float]) -> tuple[int, int, int]:
    if len(t) != 3:
        raise ValueError(f"a translation must have three values (tx, ty, tz), got {t!r}")
    return tuple(_nearest_index(grid, a, v) for a, v in enumerate(t))  # type: ignore[return-value]


def _default_translations(grid: ErrorGrid) -> list[tuple[float, float, float]]:
    """The grid's centre, then one step along +tx and along +ty where the grid has them."""
    centre = tuple(float(grid.axes[a][_nearest_index(grid, a, 0.0)]) for a in range(3))
    out = [centre]
    for a in (0, 1):
        i = _nearest_index(grid, a, 0.0)
        if i + 1 < grid.shape[a]:
            t = list(centre)
            t[a] = float(grid.axes[a][i + 1])
            out.append(tuple(t))
    return out


def _polar_ring(ax, angles: np.ndarray, step: float, values, radius: float, colours) -> None:
    """One ring of cells on a polar axis, `values` picking each cell's colour."""
    ax.bar(
        angles,
        np.full(len(angles), 0.8),
        width=step,
        bottom=radius,
        color=[colours(v) for v in values],
        edgecolor="white",
        linewidth=0.5,
        align="center",
    )


def tool_poses(grid: ErrorGrid, T_ot: ArrayLike, flat_indices: ArrayLike) -> np.ndarray:
    """Tool poses (n, 4, 4) in the true object frame for error cells: `inv(ε_n) · T_ot`.

    Args:
      grid: the error grid.
      T_ot: (4, 4) the nominal tool (grasp) pose in the object frame.
      flat_indices: (n,) flat indices of the cells.

    Returns:
      The perturbed tool poses, where the gripper is placed when the estimate is off by `ε_n`.
    """
    eps = grid.poses(flat_indices)
    return np.linalg.inv(eps) @ np.asarray(T_ot, np.float64)


def draw_grippers(
    ax,
    grid: ErrorGrid,
    codes: np.ndarray,
    T_ot: ArrayLike,
    flat_indices: ArrayLike,
    length: float = 0.05,
    vertices: ArrayLike | None = None,
) -> None:
    """Draws each cell's gripper as an arrow along its approach axis on a 3-D axis (object frame).

    The arrow starts `length` back along the tool's `+z` (approach) axis and ends at the tool centre
    point, so that its head is where the fingers close; its colour is the cell's outcome.

    Args:
      ax: a matplotlib 3-D axis.
      grid: the error grid.
      codes: outcome codes of `grid.shape`.
      T_ot: (4, 4) nominal tool pose in the object frame.
      flat_indices: (n,) flat indices of the cells to draw.
      length: arrow length (m).
      vertices: (v, 3) object vertices (object frame), drawn as faint points for reference.
    """
    flat = np.asarray(flat_indices, np.int64).reshape(-1)
    poses = tool_poses(grid, T_ot, flat)
    tip, approach = poses[:, :3, 3], poses[:, :3, 2]
    start = tip - length * approach
    cell_codes = codes.reshape(-1)[flat]
    if vertices is not None:
        v = np.asarray(vertices, np.float64)
        v = v[:: max(1, len(v) // 800)]
        ax.scatter(v[:, 0], v[:, 1], v[:, 2], s=1, color="0.55", alpha=0.35, depthshade=False)
    for code in np.unique(cell_codes):
        sel = cell_codes == code
        d = approach[sel] * length
        s = start[sel]
        ax.quiver(
            s[:, 0], s[:, 1], s[:, 2], d[:, 0], d[:, 1], d[:, 2],
            color=OUTCOME_COLOURS[int(code)], linewidth=0.8, arrow_length_ratio=0.25,
        )  # fmt: skip
    ax.set_xlabel("x (m)", fontsize=7, labelpad=-6)
    ax.set_ylabel("y (m)", fontsize=7, labelpad=-6)
    ax.set_zlabel("z (m)", fontsize=7, labelpad=-6)
    ax.tick_params(labelsize=6, pad=-2)
    points = np.concatenate([start, tip] + ([] if vertices is None else [v]))
    centre = (points.max(0) + points.min(0)) / 2
    half = (points.max(0) - points.min(0)).max() / 2 + 1e-3
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)


def plot_acceptance_slices(
    acceptance: AcceptanceMap | ArrayLike,
    grid: ErrorGrid | None = None,
    translations: Sequence[Sequence[float]] | None = None,
    rz: float = 0.0,
    T_ot: ArrayLike | None = None,
    vertices: ArrayLike | None = None,
    title: str | None = None,
) -> Figure:
    """The acceptable error space as slices for fixed translations (the seed paper's Fig. 4 / 6).

    One row per translation: the outcome over rx-ry at the rz cell nearest `rz`; a polar "rz ring"
    (outer ring: the outcome over the rz axis at rx = ry = 0; inner ring: the share of the rx-ry cells
    accepted at each rz, from red 0 to green 1); and, when the tool pose is known, the grippers of
    every rotation cell of that translation drawn as arrows in the object frame.

    Args:
      acceptance: an opened map, or outcome codes (uint8 of `grid.shape`).
      grid: the grid, required with an array.
      translations: `(tx, ty, tz)` values (m), each snapped to its nearest cell; by default the
        grid's centre and one step along +tx and +ty.
      rz: the rz value (rad) of the rx-ry slices.
      T_ot: (4, 4) nominal tool pose in the object frame; by default the map's `T_ot` attribute.
        The gripper column is left out when neither is there.
      vertices: (v, 3) object vertices for the gripper column.
      title: the figure's title; by default the object's name and grid shape when known.

    Returns:
      The figure (width 12.5 in with grippers, 8.5 in without; 3.6 in per row).

    Raises:
      ValueError: when the codes do not match the grid, or no grid is given with an array.
    """
    codes, grid = _codes_and_grid(acceptance, grid)
    attrs = acceptance.attrs if isinstance(acceptance, AcceptanceMap) else {}
    if T_ot is None and "T_ot" in attrs:
        T_ot = np.asarray(attrs["T_ot"], np.float64)
    rows = [
        _translation_index(grid, t)
        for t in (_default_translations(grid) if translations is None else translations)
    ]
    if not rows:
        raise ValueError("translations must name at least one translation")
    columns = 3 if T_ot is not None else 2
    fig = Figure(figsize=(12.5 if T_ot is not None else 8.5, 3.6 * len(rows) + 0.6))
    fig.set_layout_engine("constrained")
    k_rz = _nearest_index(grid, 5, rz)
    i0, j0 = _nearest_index(grid, 3, 0.0), _nearest_index(grid, 4, 0.0)
    rx, ry, rzs = (np.degrees(grid.axes[a]) for a in (3, 4, 5))
    accepted = np.isin(codes, SUCCEEDED)
    ring_cmap = ListedColormap(["#d62728", "#e8842c", "#f2c12e", "#9bc53d", "#2ca02c"])
    for r, (a, b, c) in enumerate(rows):
        t_label = ", ".join(
            f"{n} {1000 * grid.axes[k][i]:+.0f} mm" for k, (n, i) in enumerate(zip(AXIS_NAMES[:3], (a, b, c), strict=True))
        )  # fmt: skip
        block = codes[a, b, c]  # (rx, ry, rz)
        ax = fig.add_subplot(len(rows), columns, r * columns + 1)
        ax.imshow(
            block[:, :, k_rz].T,
            origin="lower",
            cmap=OUTCOME_CMAP,
            norm=OUTCOME_NORM,
            extent=_extent(rx, ry),
            aspect="auto",
            interpolation="nearest",
        )
        ax.set_xlabel("rx (deg)")
        ax.set_ylabel("ry (deg)")
        ax.set_title(f"{t_label}\nrx-ry at rz {rzs[k_rz]:+.0f} deg", fontsize=9)

        ax = fig.add_subplot(len(rows), columns, r * columns + 2, projection="polar")
        theta, step = grid.axes[5], grid.steps[5]
        share = accepted[a, b, c].mean(axis=(0, 1))
        _polar_ring(ax, theta, step, share, 1.0, lambda s: ring_cmap(min(int(s * 5), 4)))
        _polar_ring(ax, theta, step, block[i0, j0], 2.0, lambda k: OUTCOME_COLOURS[int(k)])
        ax.set_ylim(0, 2.9)
        ax.set_yticks([])
        ax.set_theta_zero_location("E")
        ax.tick_params(labelsize=7)
        ax.set_title(
            "rz ring (outer: rx = ry = 0; inner:\naccepted share of rx-ry, red 0 to green 1)",
            fontsize=9,
        )

        if T_ot is not None:
            ax = fig.add_subplot(len(rows), columns, r * columns + 3, projection="3d")
            # The cells of the two plots to its left: the rx-ry slice and the rz ring.
            ring = [(a, b, c, i0, j0, k) for k in range(grid.shape[5])]
            square = [
                (a, b, c, i, j, k_rz) for i in range(grid.shape[3]) for j in range(grid.shape[4])
            ]
            cells = np.unique(np.ravel_multi_index(np.array(ring + square).T, grid.shape))
            draw_grippers(ax, grid, codes, T_ot, cells, vertices=vertices)
            ax.view_init(elev=40, azim=-60)
            ax.set_title("grippers of the slice and ring cells\n(object frame)", fontsize=9)
    fig.legend(
        handles=outcome_legend(), loc="outside lower center", ncol=5, fontsize=8, frameon=False
    )
    if title is None and attrs:
        title = f"{attrs.get('object', {}).get('name', '')} acceptance map, grid {grid.shape}"
    if title:
        fig.suptitle(title)
    return fig


def _extent(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float, float]:
    dx = (x[1] - x[0]) if len(x) > 1 else 1.0
    dy = (y[1] - y[0]) if len(y) > 1 else 1.0
    return (x[0] - dx / 2, x[-1] + dx / 2, y[0] - dy / 2, y[-1] + dy / 2)


def plot_error_space(
    p_cells: ArrayLike,
    grid: ErrorGrid,
    acceptance: ArrayLike | None = None,
    title: str | None = None,
) -> Figure:
    """The estimated error space `P(ε_n | ô)`: its marginals over rz and over tx-ty, split by acceptance.

    Left, a polar bar plot of the marginal over rz, each bar split into its accepted mass (green,
    `Σ 1_acc P` over the other axes) and the rest (red). Middle, the marginal over tx-ty; right, its
    accepted part, on the same colour scale, so that the difference is the mass the map rejects.
    The title gives `P(success) = Σ 1_acc P` and the mass the cells hold: what lies on the grid and
    above the `p_thres` cut; the rest (outside the grid or cut) counts as failure.

    Args:
      p_cells: the estimated error space, an array of `grid.shape` (`error_space.cell_probabilities`).
      grid: the error grid.
      acceptance: `1_acc` (bool or float in [0, 1]) of `grid.shape`; without it nothing is split.
      title: a first title line.

    Returns:
      The figure, 13 x 4.2 in.

    Raises:
      ValueError: when an array's shape is not `grid.shape`.
    """
    p = np.asarray(p_cells, np.float64)
    if p.shape != grid.shape:
        raise ValueError(f"p_cells has shape {p.shape}, but grid.shape is {grid.shape}")
    if acceptance is None:
        acc = None
        good = np.zeros_like(p)
    else:
        acc = np.asarray(acceptance, np.float64)
        if acc.shape != grid.shape:
            raise ValueError(f"acceptance has shape {acc.shape}, but grid.shape is {grid.shape}")
        good = p * acc
    fig = Figure(figsize=(13, 4.2))
    fig.set_layout_engine("constrained")

    ax = fig.add_subplot(1, 3, 1, projection="polar")
    theta, step = grid.axes[5], grid.steps[5]
    p_rz, good_rz = p.sum(axis=(0, 1, 2, 3, 4)), good.sum(axis=(0, 1, 2, 3, 4))
    top = p_rz.max() if p_rz.max() > 0 else 1.0  # an empty space (all cut) keeps a sane scale
    if acc is None:
        ax.bar(theta, p_rz, width=step, color="0.4", edgecolor="white", linewidth=0.5)
    else:
        ax.bar(theta, good_rz, width=step, color=_ACCEPTED, edgecolor="white", linewidth=0.5)
        ax.bar(
            theta, p_rz - good_rz, width=step, bottom=good_rz, color=_REJECTED,
            edgecolor="white", linewidth=0.5,
        )  # fmt: skip
    ax.set_ylim(0, top * 1.05)
    ax.yaxis.set_major_locator(MaxNLocator(3))
    ax.set_rlabel_position(100)
    ax.set_theta_zero_location("E")
    ax.tick_params(labelsize=7)
    ax.set_title("P over rz (green: accepted, red: rejected)", fontsize=9)

    tx, ty = (1000 * grid.axes[a] for a in (0, 1))
    p_xy, good_xy = p.sum(axis=(2, 3, 4, 5)), good.sum(axis=(2, 3, 4, 5))
    vmax = p_xy.max() if p_xy.max() > 0 else 1.0
    for k, (values, label) in enumerate(
        ((p_xy, "P over tx-ty"), (good_xy, "accepted P over tx-ty"))
    ):
        ax = fig.add_subplot(1, 3, 2 + k)
        image = ax.imshow(
            values.T, origin="lower", extent=_extent(tx, ty), cmap="viridis", vmin=0, vmax=vmax,
            aspect="auto", interpolation="nearest",
        )  # fmt: skip
        ax.set_xlabel("tx (mm)")
        ax.set_ylabel("ty (mm)")
        ax.set_title(label, fontsize=9)
        if k == 1:
            fig.colorbar(image, ax=ax, shrink=0.85, label="probability")
    lines = [title] if title else []
    summary = f"mass in the cells {p.sum():.3f}"
    if acc is not None:
        summary = f"P(success) = {good.sum():.3f}, " + summary
    fig.suptitle("\n".join([*lines, summary]), fontsize=11)
    return fig


def plot_images(images: Mapping[str, ArrayLike], title: str | None = None) -> Figure:
    """Images (e.g. rendered frames of rollouts) side by side, each titled by its key.

    Args:
      images: title -> (h, w, 3 or 4) image array (floats in [0, 1] or uint8).
      title: the figure's title.

    Returns:
      The figure, 4.5 in wide per image and 3.8 in high.

    Raises:
      ValueError: when there is no image or an array is not an image.
    """
    if not images:
        raise ValueError("images must hold at least one image")
    fig = Figure(figsize=(4.5 * len(images), 3.8))
    fig.set_layout_engine("constrained")
    for k, (label, image) in enumerate(images.items()):
        im = np.asarray(image)
        if im.ndim != 3 or im.shape[2] not in (3, 4):
            raise ValueError(f"image {label!r} must be (h, w, 3 or 4), got {im.shape}")
        ax = fig.add_subplot(1, len(images), k + 1)
        ax.imshow(im)
        ax.set_axis_off()
        ax.set_title(label, fontsize=9)
    if title:
        fig.suptitle(title)
    return fig
