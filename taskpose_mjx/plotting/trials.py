"""A synthetic trial's pose distributions, view by view, as the policies see them."""

import numpy as np
from matplotlib.figure import Figure

from taskpose_mjx.core.error_space import sample_errors
from taskpose_mjx.evaluation.trials import Trial


def plot_trial(trial: Trial) -> Figure:
    """Draws a trial's distributions, one column per view, as the policies see them.

    Row one: rotation error about the object's z (deg) against x translation error (mm) of every
    sample with respect to the estimate, the marker area proportional to its weight; the star is
    the estimate's true error. Row two: y against x translation error (mm).

    Args:
      trial: the trial.

    Returns:
      The figure, 2.3 in wide per view and 5 in high.
    """
    k = len(trial.views)
    fig = Figure(figsize=(2.3 * k, 5.0))
    axes = fig.subplots(2, k, sharex=True, sharey="row", squeeze=False)
    for v, view in enumerate(trial.views):
        e = np.asarray(sample_errors(view.estimate, view.samples), np.float64)
        true = trial.true_error(v)
        size = 4.0 * view.weights / view.weights.mean()
        top, bottom = axes[0, v], axes[1, v]
        top.scatter(1e3 * e[:, 0], np.degrees(e[:, 5]), s=size, alpha=0.3, lw=0, c="tab:blue")
        top.scatter(1e3 * true[0], np.degrees(true[5]), marker="*", s=120, c="tab:red")
        bottom.scatter(1e3 * e[:, 0], 1e3 * e[:, 1], s=size, alpha=0.3, lw=0, c="tab:blue")
        bottom.scatter(1e3 * true[0], 1e3 * true[1], marker="*", s=120, c="tab:red")
        state = "resolved" if view.resolved else "ambiguous"
        top.set_title(
            f"view {v + 1}\nvisible {view.visible_fraction:.0%}, {state}"
            + (", spurious" if view.spurious else ""),
            fontsize=8,
        )
        top.set_ylim(-185, 185)
        bottom.set_xlabel("tx error (mm)", fontsize=8)
    axes[0, 0].set_ylabel("rz error (deg)")
    axes[1, 0].set_ylabel("ty error (mm)")
    fig.suptitle(
        f"{trial.object_name}, occlusion {trial.occlusion:.0%}: samples' errors w.r.t. the "
        "estimate (blue, area ∝ weight) and the estimate's true error (red star)",
        fontsize=10,
    )
    fig.tight_layout()
    return fig
