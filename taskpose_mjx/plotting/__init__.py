"""Figures of acceptance maps, estimated error spaces and decisions, built without `pyplot`."""

from taskpose_mjx.plotting.maps import (
    OUTCOME_CMAP,
    OUTCOME_COLOURS,
    OUTCOME_NORM,
    draw_grippers,
    first_execution,
    outcome_legend,
    plot_acceptance_slices,
    plot_decisions,
    plot_error_space,
    plot_images,
    plot_success_curves,
    tool_poses,
)

__all__ = [
    "OUTCOME_CMAP",
    "OUTCOME_COLOURS",
    "OUTCOME_NORM",
    "draw_grippers",
    "first_execution",
    "outcome_legend",
    "plot_acceptance_slices",
    "plot_decisions",
    "plot_error_space",
    "plot_images",
    "plot_success_curves",
    "tool_poses",
]
