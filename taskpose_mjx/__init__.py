"""taskpose_mjx: task success probability under multi-modal object pose uncertainty."""

from taskpose_mjx.acceptance_map import AcceptanceMap, open_acceptance
from taskpose_mjx.grid import ErrorGrid
from taskpose_mjx.rotation_set import success_probability_rotation_set
from taskpose_mjx.success_probability import success_probability

__version__ = "0.1.0"

__all__ = [
    "AcceptanceMap",
    "ErrorGrid",
    "open_acceptance",
    "success_probability",
    "success_probability_rotation_set",
]
