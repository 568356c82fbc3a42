"""Figures of the method and its evaluation, each a `matplotlib.figure.Figure` built without `pyplot`.

Nothing here touches a global figure manager or a GUI backend: `fig.savefig(path)` works under any
backend, and a notebook shows a figure as the last expression of a cell. Outcomes are drawn in the
colours of `taskpose_mjx.outcomes.Outcome`.

- `maps.py`: acceptance maps (the seed paper's Fig. 4 and 6), estimated error spaces, images;
- `decisions.py`: success probability against the cell threshold, one trial's decisions;
- `trials.py`: a synthetic trial's distributions, view by view;
- `experiments.py`: a decision experiment's outcome per method, beside the paper's;
- `ik.py`: the IK task's base poses from above (the paper's Fig. 3), inverse-reachability maps;
- `perception.py`: the grasp experiment on the perception loop: its counts with intervals,
  successes against failures as each method's threshold varies, and the scores of every view by
  its outcome in the world.
"""

from taskpose_mjx.plotting.decisions import plot_decisions, plot_success_curves
from taskpose_mjx.plotting.experiments import plot_decision_counts
from taskpose_mjx.plotting.ik import plot_base_poses, plot_reachability
from taskpose_mjx.plotting.maps import (
    OUTCOME_CMAP,
    OUTCOME_COLOURS,
    OUTCOME_NORM,
    draw_grippers,
    outcome_legend,
    plot_acceptance_slices,
    plot_error_space,
    plot_images,
    tool_poses,
)
from taskpose_mjx.plotting.perception import (
    plot_perception_counts,
    plot_scores_against_outcomes,
    plot_threshold_curves,
)
from taskpose_mjx.plotting.trials import plot_trial

__all__ = [
    "OUTCOME_CMAP",
    "OUTCOME_COLOURS",
    "OUTCOME_NORM",
    "draw_grippers",
    "outcome_legend",
    "plot_acceptance_slices",
    "plot_base_poses",
    "plot_decision_counts",
    "plot_decisions",
    "plot_error_space",
    "plot_images",
    "plot_reachability",
    "plot_perception_counts",
    "plot_scores_against_outcomes",
    "plot_success_curves",
    "plot_threshold_curves",
    "plot_trial",
    "tool_poses",
]
