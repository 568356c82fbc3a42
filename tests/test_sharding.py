"""Batches split over several JAX devices give the store of one device, byte for byte.

Each sweep runs in its own process (`sharded_sweep.py`): XLA reads the CPU's device count from
`XLA_FLAGS=--xla_force_host_platform_device_count=4` once, when JAX starts.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from taskpose_mjx.core import acceptance_map

SCRIPT = Path(__file__).parent / "sharded_sweep.py"


def sweep(store: Path, task: str, placement: str, devices: int) -> dict:
    env = dict(os.environ)
    flags = [f for f in env.get("XLA_FLAGS", "").split() if "host_platform_device_count" not in f]
    env["XLA_FLAGS"] = " ".join([*flags, f"--xla_force_host_platform_device_count={devices}"])
    env["JAX_PLATFORMS"] = "cpu"
    out = subprocess.run(
        [sys.executable, str(SCRIPT), str(store), task, placement],
        env=env,
        capture_output=True,
        text=True,
        timeout=1200,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def store_bytes(store: Path) -> dict[str, bytes]:
    """Every file of the store but the group's metadata (its summary holds wall times)."""
    files = (p for p in store.rglob("*") if p.is_file() and p != store / "zarr.json")
    return {str(p.relative_to(store)): p.read_bytes() for p in files}


def check_mixed(store: Path, codes: set) -> None:
    outcome = acceptance_map.open_acceptance(store).outcome[...]
    assert set(np.unique(outcome)) >= codes  # a constant answer would not pass


def test_four_devices_give_the_one_device_store_for_both_placements(tmp_path):
    one = sweep(tmp_path / "one.zarr", "reach", "mesh", devices=1)
    assert one == {"devices": 1, "batch_size": 24}
    for placement in ("mesh", "per_device"):
        four = sweep(tmp_path / f"{placement}.zarr", "reach", placement, devices=4)
        assert four == {"devices": 4, "batch_size": 24}
        assert store_bytes(tmp_path / f"{placement}.zarr") == store_bytes(tmp_path / "one.zarr")
    check_mixed(tmp_path / "one.zarr", {1, 2})


# Two MJX jax compilations of the cracker box grasp (batch 8 on one device, 2 per device on
# four), each 1.5-3 minutes on two loaded cores.
@pytest.mark.slow
def test_sharded_mjx_jax_grasp_store_equals_one_device(tmp_path):
    assert sweep(tmp_path / "one.zarr", "grasp", "mesh", devices=1)["devices"] == 1
    assert sweep(tmp_path / "four.zarr", "grasp", "mesh", devices=4) == {
        "devices": 4,
        "batch_size": 8,
    }
    check_mixed(tmp_path / "one.zarr", {1, 2})
    assert store_bytes(tmp_path / "four.zarr") == store_bytes(tmp_path / "one.zarr")
