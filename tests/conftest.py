"""Suite-wide settings."""

import os

import pytest

# MuJoCo picks its OpenGL backend when it is first imported: without a display, the rendering
# tests (perception scenes) use Mesa's software OSMesa unless the environment names another.
os.environ.setdefault("MUJOCO_GL", "osmesa")
if os.environ["MUJOCO_GL"] in ("egl", "osmesa"):
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

_passed = 0


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    global _passed
    _passed += report.when == "call" and report.passed


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    # A run in which no test passed (nothing collected, everything skipped) must not look green.
    if exitstatus == pytest.ExitCode.OK and _passed == 0:
        session.exitstatus = pytest.ExitCode.NO_TESTS_COLLECTED
