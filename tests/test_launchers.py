"""The launcher configs at the command line, the SLURM example's composition, a `launcher=ray`
sweep of the native grasp against a single-process one, and stores at fsspec URLs."""

import sys
import uuid
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from test_sweep import FakeConfig, FakeSimulator, reference, tiny_grid

from taskpose_mjx.cli import ConfigError, launcher_config, sweep_job
from taskpose_mjx.core import acceptance_map
from taskpose_mjx.sim.launchers.ray import RayConfig
from taskpose_mjx.sim.sweep import run_sweep

SWEEP = [sys.executable, "-c", "from taskpose_mjx.cli import sweep_main; sweep_main()"]
# 27 cells around the cracker box's top-down grasp, 3 shards; successes and failures mix.
TINY = [
    "grid.t_limits=[0.01,0.01,0.0]",
    "grid.t_step=0.01",
    "grid.r_limits=[0,0,0.2618]",
    "grid.r_step=0.2618",
]


def test_launcher_configs_are_checked_in_one_line():
    assert launcher_config({"name": "local"}) is None
    assert launcher_config({"name": "ray", "address": "auto"}) == RayConfig(address="auto")
    with pytest.raises(ConfigError, match=r"launcher.name must be one of \('local', 'ray'\)"):
        launcher_config({"name": "dask"})
    with pytest.raises(ConfigError, match=r"unknown launcher config keys: \['adress'\]"):
        launcher_config({"name": "ray", "adress": "auto"})
    with pytest.raises(ConfigError, match="shards_per_unit must be an integer >= 1"):
        launcher_config({"name": "ray", "shards_per_unit": 0})
    with pytest.raises(ConfigError, match="launcher=local takes no keys"):
        launcher_config({"name": "local", "address": "auto"})


def _compose(overrides: list[str]):
    from hydra import compose, initialize_config_dir

    conf = str(resources.files("taskpose_mjx.conf"))
    with initialize_config_dir(config_dir=conf, version_base=None):
        return compose("config", overrides=overrides, return_hydra_config=True)


def test_slurm_example_selects_submitit_and_runs_the_local_sweep_in_each_job():
    cfg = _compose(["launcher=slurm", "hydra.launcher.partition=gpu"])
    assert cfg.hydra.launcher._target_.endswith("submitit_launcher.SlurmLauncher")
    assert cfg.hydra.launcher.gpus_per_node == 1 and cfg.hydra.launcher.partition == "gpu"
    assert launcher_config(cfg.launcher) is None
    ray_cfg = _compose(["launcher=ray", "launcher.address=auto"])
    assert launcher_config(ray_cfg.launcher) == RayConfig(address="auto")
    assert ray_cfg.hydra.launcher._target_.endswith("BasicLauncher")


def test_sweep_job_keeps_a_url_store_as_given():
    d = {
        "task": {},
        "object": {"name": "cracker_box", "mass": 0.411, "friction": 0.6,
                   "grasp": {"pos": [0.0, 0.0, 0.19], "euler": [np.pi, 0.0, np.pi / 2]}},
        "gripper": {},
        "sim": {"backend": "native"},
        "grid": dict(t_limits=[0.01, 0.0, 0.0], t_step=0.01, r_limits=[0, 0, 0], r_step=0.1),
        "store": "s3://bucket/maps/box.zarr",
        "launcher": {"name": "ray", "max_retries": 1},
    }  # fmt: skip
    job = sweep_job(d, "grasp")
    assert job.store == "s3://bucket/maps/box.zarr" and job.launcher.max_retries == 1


def test_store_at_an_fsspec_url_holds_the_local_bytes_and_resumes(tmp_path):
    grid, sim = tiny_grid(), FakeSimulator(FakeConfig())
    url = f"memory://maps-{uuid.uuid4().hex}/m.zarr"
    run_sweep(url, grid, sim, progress=False)
    amap = acceptance_map.open_acceptance(url)
    np.testing.assert_array_equal(amap.outcome[...], reference(grid))
    assert amap.complete == 1.0 and amap.attrs["summary"]["computed"] == grid.size
    # Forget a chunk's flag as a crash would; the resumed sweep redoes that chunk only.
    writable = acceptance_map.open_shared(url, acceptance_map.open_acceptance(url).attrs["config"])
    writable.done[2, 0, 0] = 0
    assert run_sweep(url, grid, sim, progress=False).computed == 1350
    local = tmp_path / "m.zarr"
    run_sweep(local, grid, sim, progress=False)
    np.testing.assert_array_equal(
        acceptance_map.open_acceptance(url).outcome[...],
        acceptance_map.open_acceptance(local).outcome[...],
    )
    # file:// URLs are local paths, written durably.
    assert acceptance_map.open_acceptance(f"file://{local}").path == local
    with pytest.raises(acceptance_map.AcceptanceMapError, match="create it before its writers"):
        acceptance_map.open_shared(f"memory://{uuid.uuid4().hex}/none.zarr", {})


def _sweep(tmp_path: Path, *overrides: str):
    import subprocess

    proc = subprocess.run(
        [*SWEEP, "sim=native", "object=cracker_box", *TINY, *overrides],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def store_bytes(store: Path) -> dict[str, bytes]:
    """Every file of the store but the group's metadata (its summary holds wall times)."""
    files = (p for p in store.rglob("*") if p.is_file() and p != store / "zarr.json")
    return {str(p.relative_to(store)): p.read_bytes() for p in files}


# Three sweeps in fresh processes, two of them starting a local Ray: 3 minutes on two loaded cores.
@pytest.mark.slow
def test_ray_launcher_from_the_command_line_matches_a_single_process_sweep(tmp_path):
    _sweep(tmp_path, "store=single.zarr", "sim.workers=2")
    proc = _sweep(tmp_path, "store=ray.zarr", "launcher=ray", "launcher.num_cpus=2")
    assert "ray.zarr: cells 27 (computed now 27)" in proc.stdout
    single = acceptance_map.open_acceptance(tmp_path / "single.zarr")
    assert set(np.unique(single.outcome[...])) >= {1, 2}  # outcomes mix on these cells
    assert store_bytes(tmp_path / "ray.zarr") == store_bytes(tmp_path / "single.zarr")
    ray_attrs = acceptance_map.open_acceptance(tmp_path / "ray.zarr").attrs
    assert ray_attrs["config_hash"] == single.attrs["config_hash"]
    rerun = _sweep(tmp_path, "store=ray.zarr", "launcher=ray", "launcher.num_cpus=2")
    assert "computed now 0" in rerun.stdout
