"""Tests of sim=auto (backend, batch size) with the device query mocked, and of the quiet imports."""

import dataclasses
import subprocess
import sys

import pytest

from taskpose_mjx.sim import backends
from taskpose_mjx.sim.tasks import grasp

H100 = backends.Gpu("NVIDIA H100 80GB HBM3", 70 * 2**30)


@pytest.fixture
def gpu(monkeypatch):
    """A machine with an NVIDIA GPU and MuJoCo Warp, as far as the backend choice can tell."""
    monkeypatch.setattr(backends, "query_gpu", lambda: H100)
    monkeypatch.setattr(backends, "warp_available", lambda: True)


@pytest.fixture
def cpu_only(monkeypatch):
    monkeypatch.setattr(backends, "query_gpu", lambda: None)


def test_auto_is_warp_on_an_nvidia_gpu(gpu):
    assert backends.resolve("auto", "auto") == ("mjx", "warp")
    assert backends.resolve("mjx", "auto") == ("mjx", "warp")
    cfg = grasp.resolve_config(grasp.default_config("mug"))
    assert (cfg.sim.backend, cfg.sim.impl) == ("mjx", "warp")


def test_auto_is_native_without_a_gpu(cpu_only):
    assert backends.resolve("auto", "auto") == ("native", "auto")
    cfg = grasp.resolve_config(grasp.default_config("mug"))
    assert (cfg.sim.backend, cfg.sim.impl) == ("native", "auto")
    # MJX jax only when asked: by naming the implementation, or sim=mjx.
    assert backends.resolve("auto", "jax") == ("mjx", "jax")
    assert backends.resolve("mjx", "auto") == ("mjx", "jax")


def test_auto_is_native_on_a_gpu_without_mujoco_warp(monkeypatch):
    monkeypatch.setattr(backends, "query_gpu", lambda: H100)
    monkeypatch.setattr(backends, "warp_available", lambda: False)
    assert backends.resolve("auto", "auto") == ("native", "auto")


def test_explicit_backends_are_kept(gpu):
    assert backends.resolve("native", "auto") == ("native", "auto")
    assert backends.resolve("mjx", "jax") == ("mjx", "jax")
    assert backends.resolve("auto", "warp") == ("mjx", "warp")


def test_the_backend_chosen_is_in_the_hash_and_the_batch_size_is_not(gpu, monkeypatch):
    from taskpose_mjx.core.grid import ErrorGrid
    from taskpose_mjx.core.store_config import config_hash
    from taskpose_mjx.sim.sweep import outcome_config

    grid = ErrorGrid((0.01, 0.0, 0.0), 0.01, (0.0, 0.0, 3.141592653589793), 0.5235987755982988)
    on_gpu = outcome_config(grid, grasp.resolve_config(grasp.default_config("mug")))
    monkeypatch.setattr(backends, "query_gpu", lambda: None)
    on_cpu = outcome_config(grid, grasp.resolve_config(grasp.default_config("mug")))
    assert config_hash(on_gpu) != config_hash(on_cpu)
    cfg = grasp.resolve_config(grasp.default_config("mug"))
    other = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, batch_size=8, workers=3))
    assert config_hash(outcome_config(grid, cfg)) == config_hash(outcome_config(grid, other))


@pytest.mark.parametrize(
    ("free", "batch"),
    [
        (70 * 2**30, backends.GPU_MAX_BATCH),  # an idle H100: the measured fastest batch
        (4 * 2**30, 8192),  # 0.8 * 4 GiB / 400 KiB = 8388 environments: 8192
        (100 * 2**20, backends.GPU_MIN_BATCH),  # nearly full: the floor
        (None, backends.GPU_MAX_BATCH),  # a device that does not say
    ],
)
def test_mjx_batch_size_follows_the_free_gpu_memory(monkeypatch, free, batch):
    monkeypatch.setattr(backends, "query_gpu", lambda: backends.Gpu("NVIDIA H100", free))
    assert backends.mjx_batch_size("warp", njmax=256) == batch


def test_mjx_batch_size_shrinks_with_more_constraint_rows(monkeypatch):
    monkeypatch.setattr(backends, "query_gpu", lambda: backends.Gpu("NVIDIA H100", 4 * 2**30))
    assert backends.mjx_batch_size("warp", njmax=512) == 4096


def test_mjx_batch_size_on_the_cpu_is_small_and_sliced(cpu_only):
    from taskpose_mjx.sim import boundary

    batch = backends.mjx_batch_size("jax", njmax=256)
    assert batch == backends.CPU_MJX_BATCH
    # Larger than jaxlib's inline Cholesky limit for the grasp scene (nv = 14): it runs sliced.
    count, size = boundary.slices(batch, boundary.lapack_inline_batch(14))
    assert count == 2 and size == 128


def test_native_batch_size_and_workers():
    assert backends.native_batch_size(16) == 16 * backends.NATIVE_CELLS_PER_WORKER
    assert backends.workers(3) == 3
    assert backends.workers(0) >= 1


def test_query_gpu_on_this_machine_matches_jax():
    import jax

    gpu = backends.query_gpu()
    assert (gpu is None) == (jax.default_backend() != "gpu")


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True
    )


def test_importing_mjx_without_warp_is_quiet():
    import importlib.util

    if importlib.util.find_spec("warp") is not None:
        pytest.skip("warp is installed here: MJX has nothing to complain about")
    loud = _run("from mujoco import mjx")
    assert "Failed to import warp" in loud.stdout  # what MJX itself prints
    quiet = _run("from taskpose_mjx.sim.tasks import grasp_mjx")
    assert "Failed to import" not in quiet.stdout + quiet.stderr


def test_jax_probing_is_filtered_and_real_warnings_kept():
    code = (
        "import logging; logging.basicConfig(level=logging.INFO)\n"
        "from taskpose_mjx.sim import quiet; quiet.silence_jax_probing()\n"
        "import jax; jax.devices()\n"
        "logging.getLogger('jax._src.xla_bridge').warning('An NVIDIA GPU may be present')\n"
    )
    out = _run(code)
    assert "Unable to initialize backend" not in out.stderr
    assert "An NVIDIA GPU may be present" in out.stderr
    loud = _run(code.replace("quiet.silence_jax_probing()", "pass"))
    assert "Unable to initialize backend 'tpu'" in loud.stderr  # the filter is what removes it


def test_warp_module_load_lines_are_off_and_its_warnings_kept(monkeypatch):
    import types

    from taskpose_mjx.sim import quiet

    # A stand-in for warp (not installed without a GPU): its logger's levels and threshold.
    warp = types.SimpleNamespace(
        LOG_DEBUG=10, LOG_INFO=20, LOG_WARNING=30, LOG_ERROR=40,
        config=types.SimpleNamespace(log_level=20),
    )  # fmt: skip
    monkeypatch.setitem(sys.modules, "warp", warp)
    quiet.quiet_warp()
    assert warp.config.log_level == warp.LOG_WARNING  # INFO (the module load lines) off
    warp.config.log_level = warp.LOG_ERROR  # a caller who asked for less keeps it
    quiet.quiet_warp()
    assert warp.config.log_level == warp.LOG_ERROR
    monkeypatch.delitem(sys.modules, "warp")
    quiet.quiet_warp()  # without warp: nothing to do, no error
