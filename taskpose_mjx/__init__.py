"""taskpose_mjx: task success probability under multi-modal object pose uncertainty."""

from taskpose_mjx.core.acceptance_map import AcceptanceMap, open_acceptance
from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.core.success_probability import success_probability

__version__ = "0.1.0"

__all__ = ["AcceptanceMap", "ErrorGrid", "open_acceptance", "success_probability"]
