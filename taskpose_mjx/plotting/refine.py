"""Figures of adaptive maps: simulations against map error, and where the levels lie."""

from collections.abc import Mapping

import numpy as np
from matplotlib.figure import Figure

_RUN_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd")


def plot_refinement_curve(
    result: Mapping, levels_image: np.ndarray | None = None, extent: tuple | None = None
) -> Figure:
    """Simulations against the fraction of fine cells whose code the map gets wrong.

    Args:
      result: the JSON of `benchmarks/refine_slice.py`: `runs`, each with a `curve` of points
        (`simulations`, `error`, `acceptance_error`, `levels`) and its `refine` settings, and
        `brute_force` with its `simulations`.
      levels_image: optional (ny, nx) array of the level each fine cell's value comes from, on
        one slice, drawn beside the curve.
      extent: `(left, right, bottom, top)` of the image, in its axes' units (mm).

    Returns:
      The figure, 11 x 4 in with the image, 6.5 x 4 in without.

    Raises:
      ValueError: when `result` holds no run with a curve.
    """
    runs = [r for r in result.get("runs", []) if r.get("curve")]
    if not runs:
        raise ValueError("result holds no run with a curve")
    fig = Figure(figsize=(11.0 if levels_image is not None else 6.5, 4.0))
    fig.set_layout_engine("constrained")
    ax = fig.add_subplot(1, 2 if levels_image is not None else 1, 1)
    brute = result["brute_force"]["simulations"]
    for colour, run in zip(_RUN_COLOURS, runs, strict=False):
        sims = [p["simulations"] for p in run["curve"]]
        k = run["refine"]["samples_per_cell"]
        label = f"adaptive, {k} sample{'s' if k > 1 else ''} per cell"
        ax.plot(sims, [100 * p["error"] for p in run["curve"]], "o-", color=colour, label=label)
        ax.plot(
            sims, [100 * p["acceptance_error"] for p in run["curve"]], "o--", color=colour,
            alpha=0.5, label=f"{label}: acceptance",
        )  # fmt: skip
        for p in run["curve"]:
            ax.annotate(f"L{p['levels']}", (p["simulations"], 100 * p["error"]), fontsize=7,
                        xytext=(3, 3), textcoords="offset points")  # fmt: skip
    ax.plot([brute], [0.0], "k*", markersize=10, label="brute force (uniform fine)")
    ax.axhline(1.0, color="grey", lw=0.8, ls=":", label="1 % of fine cells")
    ax.axvline(brute / 5, color="grey", lw=0.8, ls="-.", label="5x fewer than brute force")
    ax.set_xscale("log")
    ax.set_xlabel("simulations")
    ax.set_ylabel("fine cells wrong (%)")
    ax.set_title("Adaptive map against the uniform fine map")
    ax.legend(fontsize=7)
    if levels_image is not None:
        ax2 = fig.add_subplot(1, 2, 2)
        image = np.asarray(levels_image)
        levels = int(image.max()) + 1
        shown = ax2.imshow(
            image, origin="lower", extent=extent, cmap="viridis", vmin=-0.5,
            vmax=levels - 0.5, interpolation="nearest",
        )  # fmt: skip
        bar = fig.colorbar(shown, ax=ax2, ticks=range(levels))
        bar.set_label("finest level covering the cell")
        ax2.set_xlabel("ty error (mm)")
        ax2.set_ylabel("tx error (mm)")
        ax2.set_title("Levels of the adaptive map at rz = 1.25°")
    return fig
