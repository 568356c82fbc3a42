"""The Ray launcher on a local Ray cluster: several workers fill one store, a killed worker's
shards are filled by a re-run, and the store's bytes equal a single-process sweep's."""

import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import psutil
import pytest
import ray
import test_sweep
from test_sweep import FakeConfig, FakeSimConfig, FakeSimulator, reference

from taskpose_mjx.core import acceptance_map
from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.sim import tasks
from taskpose_mjx.sim.launchers import ray as ray_launcher
from taskpose_mjx.sim.sweep import create_store, run_sweep

# The fake task lives in the tests, which the workers cannot import: ship it by value.
ray.cloudpickle.register_pickle_by_value(test_sweep)
ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])

FAKE = tasks.Task(
    name="fake",
    config_type=FakeConfig,
    default_config=lambda name: FakeConfig(),
    config_from_dict=lambda d: FakeConfig(**d),
    make_simulator=FakeSimulator,
)
# Slow enough per batch (60 cells; 9 s a unit) that a worker can be killed in the middle of its
# unit, even when the second worker process is slow to start on a loaded machine.
SLOW = FakeConfig(sim=FakeSimConfig(batch_size=60, sleep=0.1))


def grid() -> ErrorGrid:
    """3 x 5 x 3 x 1 x 3 x 120 = 16,200 cells: 3 shards (one per tx) of 5 chunks each."""
    return ErrorGrid((0.01, 0.02, 0.01), 0.01, (0.0, np.pi / 60, np.pi), np.pi / 60)


@pytest.fixture(scope="module")
def cluster():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def store_bytes(store: Path) -> dict[str, bytes]:
    """Every file of the store but the group's metadata (its summary holds wall times)."""
    files = (p for p in store.rglob("*") if p.is_file() and p != store / "zarr.json")
    return {str(p.relative_to(store)): p.read_bytes() for p in files}


def _unit_workers() -> list[psutil.Process]:
    out = []
    for proc in psutil.process_iter(["cmdline"]):
        cmdline = proc.info["cmdline"] or []
        if cmdline and cmdline[0].startswith("ray::_run_unit"):
            out.append(proc)
    return out


def test_layout_gives_several_chunks_per_shard(tmp_path):
    sim = FakeSimulator(FakeConfig())
    run_sweep(tmp_path / "m.zarr", grid(), sim, progress=False)
    amap = create_store(tmp_path / "m.zarr", grid(), [sim])  # resumed, writable
    assert amap.done.shape == (3, 5, 1) and {amap.shard_of(c) for c in np.ndindex(3, 5, 1)} == {
        (0, 0, 0),
        (1, 0, 0),
        (2, 0, 0),
    }
    assert ray_launcher.work_units(amap) == []
    amap.done[1, 2, 0] = 0
    assert ray_launcher.work_units(amap) == [[(1, 0, 0)]]
    amap.done[0, 0, 0] = amap.done[2, 4, 0] = 0
    assert ray_launcher.work_units(amap, shards_per_unit=2) == [[(0, 0, 0), (1, 0, 0)], [(2, 0, 0)]]


def _launch_and_kill_one_worker(store: Path, launcher: ray_launcher.RayConfig) -> dict:
    """Runs the launcher in a thread and SIGKILLs one worker mid-run; returns its result."""
    result: dict = {}

    def launch():
        try:
            result["summary"] = ray_launcher.run(
                store, grid(), FAKE, [SLOW], launcher=launcher, progress=False
            )
        except ray_launcher.LauncherError as e:
            result["error"] = e

    thread = threading.Thread(target=launch)
    thread.start()
    # Once both workers run a unit and a chunk is flagged, kill the worker that started first:
    # mid-run, with chunks of its shard written and others not.
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline:
        workers = _unit_workers()
        flagged = (store / "done").exists() and acceptance_map.open_acceptance(store).complete > 0
        if len(workers) == 2 and flagged:
            break
        time.sleep(0.05)
    assert len(workers) == 2, "two units run at once on a 2-CPU cluster"
    os.kill(min(workers, key=lambda w: w.create_time()).pid, signal.SIGKILL)
    thread.join(timeout=300)
    return result


def test_killed_worker_then_rerun_gives_the_single_process_bytes(tmp_path, cluster):
    g = grid()
    single = tmp_path / "single.zarr"
    run_sweep(single, g, FakeSimulator(FakeConfig()), progress=False)
    store = tmp_path / "ray.zarr"
    result = _launch_and_kill_one_worker(store, ray_launcher.RayConfig(max_retries=0))
    assert "re-run the same command" in str(result.get("error"))
    partial = acceptance_map.open_acceptance(store)
    assert 0 < partial.complete < 1
    expected = reference(g)
    written = partial.outcome[...]
    assert np.all((written == 0) | (written == expected))  # every cell unwritten or final
    ray_launcher.run(store, g, FAKE, [SLOW], progress=False)  # the re-run
    resumed = acceptance_map.open_acceptance(store)
    assert resumed.complete == 1.0 and resumed.attrs["summary"]["not_computed"] == 0
    assert resumed.attrs["summary"]["computed"] < g.size  # it filled only what was missing
    assert len(store_bytes(single)) > 10 and store_bytes(store) == store_bytes(single)
    assert not list(store.rglob("*.partial"))


# A second launch of the 16,200-cell fake sweep: 40-80 s on two loaded cores.
@pytest.mark.slow
def test_ray_retries_a_killed_worker_unit_itself(tmp_path, cluster):
    single = tmp_path / "single.zarr"
    run_sweep(single, grid(), FakeSimulator(FakeConfig()), progress=False)
    store = tmp_path / "ray.zarr"
    result = _launch_and_kill_one_worker(store, ray_launcher.RayConfig(max_retries=1))
    assert "error" not in result and result["summary"].not_computed == 0
    assert store_bytes(store) == store_bytes(single)
