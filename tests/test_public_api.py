"""Every name in taskpose_mjx.__all__ imports, and the docstring of each says something."""

import subprocess
import sys

import taskpose_mjx


def test_all_names_import():
    assert taskpose_mjx.__all__ == [
        "AcceptanceMap",
        "ErrorGrid",
        "open_acceptance",
        "success_probability",
        "success_probability_rotation_set",
    ]
    for name in taskpose_mjx.__all__:
        obj = getattr(taskpose_mjx, name)
        assert obj.__doc__ and len(obj.__doc__) > 20, name
    assert set(dir(taskpose_mjx)) >= set(taskpose_mjx.__all__)


def test_importing_a_submodule_starts_no_jax():
    """The public names load on first use: the native path's modules run without JAX."""
    code = (
        "import sys; from taskpose_mjx.sim.tasks import grasp, grasp_native; "
        "assert 'jax' not in sys.modules, 'jax imported'; "
        "from taskpose_mjx import ErrorGrid; assert 'jax' in sys.modules"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
