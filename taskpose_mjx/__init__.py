"""taskpose_mjx: task success probability under multi-modal object pose uncertainty.

The public names are imported on first use, so that importing a submodule (as a native pool
worker does) does not start JAX.
"""

import importlib
from typing import TYPE_CHECKING

__version__ = "0.1.0"

_PUBLIC = {
    "AcceptanceMap": "taskpose_mjx.core.acceptance_map",
    "ErrorGrid": "taskpose_mjx.core.grid",
    "open_acceptance": "taskpose_mjx.core.acceptance_map",
    "success_probability": "taskpose_mjx.core.success_probability",
    "success_probability_rotation_set": "taskpose_mjx.core.rotation_set",
}
__all__ = [
    "AcceptanceMap",
    "ErrorGrid",
    "open_acceptance",
    "success_probability",
    "success_probability_rotation_set",
]

if TYPE_CHECKING:
    from taskpose_mjx.core.acceptance_map import AcceptanceMap, open_acceptance
    from taskpose_mjx.core.grid import ErrorGrid
    from taskpose_mjx.core.rotation_set import success_probability_rotation_set
    from taskpose_mjx.core.success_probability import success_probability


def __getattr__(name: str):
    if name not in _PUBLIC:
        raise AttributeError(f"module 'taskpose_mjx' has no attribute {name!r}")
    value = getattr(importlib.import_module(_PUBLIC[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
