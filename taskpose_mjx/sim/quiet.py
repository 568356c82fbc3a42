"""Quiet imports of the optional backends: their import-time noise off, real warnings kept.

MJX prints "Failed to import warp: No module named 'warp'" and the same for mujoco_warp on stdout,
once per process, whenever MuJoCo Warp is simply not installed (the case on every machine without
an NVIDIA GPU); JAX logs "Unable to initialize backend 'tpu'" while probing for devices. Neither
says anything a user can act on. `import_mjx` drops exactly those lines and passes every other
line MJX prints (e.g. warp installed but failing to load) on to stderr; `silence_jax_probing`
filters JAX's probing messages for backends that are not installed, and nothing else.

Where warp is installed, it logs at its INFO level a line per kernel module loaded ("Module ...
load on device 'cuda:0' took 0.66 ms (cached)"): dozens of lines on stdout at the start of
every MJX warp sweep. `import_mjx` raises warp's log threshold to its WARNING level, so its
warnings and errors still show.
"""

import contextlib
import io
import logging
import re
import sys
from types import ModuleType

# What MJX prints when the optional package is not installed at all.
_MISSING_WARP = re.compile(r"^Failed to import (warp|mujoco_warp): No module named '[\w.]+'$")
# What JAX logs while probing for a backend whose plugin is not installed.
_PROBING = re.compile(r"^Unable to initialize backend '(tpu|cuda|rocm|METAL)'")


class _ProbingFilter(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return not _PROBING.match(record.getMessage())


_FILTER = _ProbingFilter()


def silence_jax_probing() -> None:
    """Drops JAX's "Unable to initialize backend ..." probing messages (idempotent)."""
    logger = logging.getLogger("jax._src.xla_bridge")
    if _FILTER not in logger.filters:
        logger.addFilter(_FILTER)


def import_mjx() -> ModuleType:
    """`mujoco.mjx`, imported without the "Failed to import warp" lines of a machine without warp.

    Any other line printed during the import goes to stderr unchanged.
    """
    silence_jax_probing()
    if "mujoco.mjx" in sys.modules:
        return sys.modules["mujoco.mjx"]
    captured = io.StringIO()
    try:
        with contextlib.redirect_stdout(captured):
            from mujoco import mjx
    finally:
        for line in captured.getvalue().splitlines():
            if line.strip() and not _MISSING_WARP.match(line.strip()):
                print(line, file=sys.stderr)
    quiet_warp()
    return mjx


def quiet_warp() -> None:
    """Warp's per-module load lines off, its warnings and errors kept (no-op without warp).

    Only raises the threshold: a caller who asked warp for less (WARNING or ERROR) keeps it.
    """
    warp = sys.modules.get("warp")
    if warp is None:
        return
    warp.config.log_level = max(warp.config.log_level, warp.LOG_WARNING)
