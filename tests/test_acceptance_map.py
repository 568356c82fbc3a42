"""Tests of the acceptance-map store: layout, reopening from disk, xarray, scoring and refusals."""

import hashlib
import json
import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from scipy.spatial.transform import Rotation
from test_sweep import FakeConfig, FakeSimulator, fake_outcome, reference, sweep, tiny_grid

from taskpose_mjx.cli import example_distribution_path, load_distribution
from taskpose_mjx.core import acceptance_map, store_config
from taskpose_mjx.core.distributions import from_rotation_set
from taskpose_mjx.core.success_probability import success_probability
from taskpose_mjx.sim.sweep import outcome_config

SCORE = [
    sys.executable,
    "-c",
    "import sys; from taskpose_mjx.cli import score_main; score_main(sys.argv[1:])",
]


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("maps") / "fake.zarr"
    sweep(path)
    return path


def numpy_score(accepted: np.ndarray, grid, estimate, samples, weights) -> float:
    """Independent reference of P(success): scipy Euler angles, per-axis rounding, weight sums."""
    eps = np.linalg.inv(estimate) @ samples
    v = np.concatenate([eps[:, :3, 3], Rotation.from_matrix(eps[:, :3, :3]).as_euler("xyz")], 1)
    idx, inside = [], np.ones(len(v), bool)
    for a in range(6):
        k = np.round((v[:, a] - grid.axes[a][0]) / grid.steps[a]).astype(int)
        if grid.periodic[a]:
            k %= grid.shape[a]
        else:
            inside &= (k >= 0) & (k < grid.shape[a])
            k = np.clip(k, 0, grid.shape[a] - 1)
        idx.append(k)
    w = weights / weights.sum()
    return float(np.sum(w * inside * accepted[tuple(idx)]))


def test_layout_follows_the_design(store):
    grid = tiny_grid()
    amap = acceptance_map.open_acceptance(store)
    out = amap.outcome
    assert out.dtype == np.uint8 and out.shape == grid.shape and out.fill_value == 0
    assert out.metadata.dimension_names == ("tx", "ty", "tz", "rx", "ry", "rz")
    assert out.chunks[3:] == grid.shape[3:]  # rotations whole inside a chunk
    # A shard holds one chunk of tx and all of ty and tz, so a writer of a tx range owns its shards.
    assert out.chunks[:3] == (1, 5, 3) and out.shards == (1, 5, 3, 1, 3, 30)
    for name, axis in zip(("tx", "ty", "tz", "rx", "ry", "rz"), grid.axes, strict=True):
        np.testing.assert_array_equal(amap.group[name][...], axis)
    attrs = amap.attrs
    assert attrs["schema_version"] == acceptance_map.SCHEMA_VERSION
    assert attrs["euler_convention"] == "scipy extrinsic xyz"
    assert attrs["grid"] == grid.to_attrs() and amap.grid == grid
    meta = FakeSimulator(FakeConfig()).metadata()
    assert {k: attrs[k] for k in meta} == meta
    assert attrs["versions"]["mujoco"] == __import__("mujoco").__version__
    # sha256 of the canonical JSON, integers written as floats (40 and 40.0 are the same config).
    as_floats = json.loads(json.dumps(attrs["config"]), parse_int=float)
    canonical = json.dumps(as_floats, sort_keys=True, separators=(",", ":"))
    assert attrs["config_hash"] == hashlib.sha256(canonical.encode()).hexdigest()
    assert store_config.config_hash({"a": [40, 1.5]}) == store_config.config_hash(
        {"a": [40.0, 1.5]}
    )
    assert store_config.config_hash({"a": True}) != store_config.config_hash({"a": 1})
    assert "batch_size" not in attrs["config"]["task"]["sim"]  # an execution setting, not hashed
    assert attrs["config"] == outcome_config(grid, FakeConfig())


def test_xarray_gives_a_labelled_dataset(store):
    grid = tiny_grid()
    ds = xr.open_zarr(store)
    assert ds.outcome.dims == ("tx", "ty", "tz", "rx", "ry", "rz")
    np.testing.assert_allclose(ds.rz.values, grid.axes[5])
    cell = ds.outcome.sel(tx=0.01, ty=-0.02, tz=0.0, rx=0.0, ry=0.0, rz=0.0, method="nearest")
    i = np.ravel_multi_index((3, 0, 1, 0, 1, 15), grid.shape)
    assert int(cell) == fake_outcome(grid.errors([i]))[0]
    assert ds.attrs["config_hash"] == acceptance_map.open_acceptance(store).attrs["config_hash"]


def test_reopened_in_a_new_process_codes_attrs_and_score_match_memory(store):
    grid = tiny_grid()
    expected = reference(grid)  # the in-memory outcomes
    code = (
        "import hashlib, json, sys; from taskpose_mjx.core.acceptance_map import open_acceptance; "
        f"m = open_acceptance({str(store)!r}); o = m.outcome[...]; "
        "print(json.dumps({'sha': hashlib.sha256(o.tobytes()).hexdigest(), 'shape': o.shape, "
        "'complete': m.complete, 'attrs': m.attrs}))"
    )
    out = json.loads(
        subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        ).stdout
    )
    assert out["sha"] == hashlib.sha256(expected.tobytes()).hexdigest()
    assert tuple(out["shape"]) == grid.shape and out["complete"] == 1.0
    assert out["attrs"]["summary"]["success"] == int(np.sum(expected == 2))
    estimate, samples, weights = load_distribution(example_distribution_path())
    for flag, accepted in (([], np.isin(expected, (2, 3))), (["--no-unstable"], expected == 2)):
        score = subprocess.run(
            [*SCORE, str(store), "--example", *flag],
            capture_output=True, text=True, check=True,
        ).stdout  # fmt: skip
        p_disk = float(score.split("=")[1])
        p_memory = float(success_probability(accepted, grid, estimate, samples, weights))
        assert p_disk == pytest.approx(p_memory, abs=1e-4)
        assert p_memory == pytest.approx(
            numpy_score(accepted, grid, estimate, samples, weights), abs=1e-6
        )
        assert 0.05 < p_memory < 0.95


def test_score_command_takes_a_rotation_set_and_scores_it_factored(store, tmp_path):
    """An npz with rotations, rotation_probs, translations: the CLI equals the dense scorer."""
    grid, expected = tiny_grid(), reference(tiny_grid())
    estimate, _, _ = load_distribution(example_distribution_path())
    rng = np.random.default_rng(0)
    rotations = (
        Rotation.from_matrix(estimate[:3, :3])
        * Rotation.from_rotvec(rng.normal(size=(300, 3)) * 0.3)
    ).as_matrix()
    translations = estimate[:3, 3] + rng.normal(size=(12, 3)) * 0.01
    probs, t_weights = rng.random((12, 300)), rng.random(12)
    path = tmp_path / "rotation_set.npz"
    np.savez(path, estimate=estimate, rotations=rotations, rotation_probs=probs,
             translations=translations, translation_weights=t_weights)  # fmt: skip
    out = subprocess.run(
        [*SCORE, str(store), str(path)], capture_output=True, text=True, check=True
    ).stdout
    samples, weights = from_rotation_set(rotations, probs, translations, t_weights)
    accepted = np.isin(expected, (2, 3))
    p_dense = float(success_probability(accepted, grid, estimate, samples, weights))
    assert float(out.split("=")[1]) == pytest.approx(p_dense, abs=1e-4)
    assert 0.05 < p_dense < 0.95


def test_acceptance_and_complete_follow_the_codes(tmp_path):
    grid = tiny_grid()
    amap = acceptance_map.create_or_resume(
        tmp_path / "m.zarr", grid, outcome_config(grid, FakeConfig()), {}
    )
    assert amap.complete == 0.0 and not np.any(amap.acceptance())
    codes = reference(grid)[amap.chunk_slices((2, 0, 0))]
    amap.write_chunk((2, 0, 0), codes)
    assert amap.complete == pytest.approx(codes.size / grid.size)
    acc = np.asarray(amap.acceptance())[amap.chunk_slices((2, 0, 0))]
    np.testing.assert_array_equal(acc, np.isin(codes, (2, 3)))
    strict = np.asarray(amap.acceptance(count_unstable=False))[amap.chunk_slices((2, 0, 0))]
    np.testing.assert_array_equal(strict, codes == 2)
    with pytest.raises(ValueError, match="codes outside 1..4"):
        amap.write_chunk((0, 0, 0), np.zeros_like(codes))
    with pytest.raises(ValueError, match="shape"):
        amap.write_chunk((0, 0, 0), codes[:, :1])
    with pytest.raises(ValueError, match="outside the chunk grid"):
        amap.write_chunk((0, 1, 0), codes)


def _resume(path: Path):
    grid = tiny_grid()
    return acceptance_map.create_or_resume(path, grid, outcome_config(grid, FakeConfig()), {})


def test_a_store_path_that_is_a_file_is_refused(tmp_path):
    path = tmp_path / "m.zarr"
    path.write_text("not a store")
    with pytest.raises(acceptance_map.AcceptanceMapError, match="is a file"):
        _resume(path)
    with pytest.raises(acceptance_map.AcceptanceMapError, match="is a file"):
        acceptance_map.open_acceptance(path)


def test_a_directory_that_is_not_a_store_is_refused(tmp_path):
    (tmp_path / "m.zarr").mkdir()
    (tmp_path / "m.zarr" / "notes.txt").write_text("x")
    with pytest.raises(acceptance_map.AcceptanceMapError, match="not an acceptance map"):
        _resume(tmp_path / "m.zarr")


def test_a_newer_schema_version_is_refused(store, tmp_path):
    path = tmp_path / "m.zarr"
    shutil.copytree(store, path)
    amap = _resume(path)
    amap.update_attrs(schema_version=acceptance_map.SCHEMA_VERSION + 1)
    with pytest.raises(acceptance_map.AcceptanceMapError, match="schema_version 2, newer"):
        _resume(path)
    with pytest.raises(acceptance_map.AcceptanceMapError, match="upgrade taskpose_mjx"):
        acceptance_map.open_acceptance(path)


def test_a_store_whose_grid_no_longer_gives_its_shape_is_refused(store, tmp_path):
    """E.g. a map written when an ry limit of pi made a periodic ry axis (now clamped to pi/2)."""
    path = tmp_path / "m.zarr"
    shutil.copytree(store, path)
    amap = _resume(path)
    grid = dict(amap.attrs["grid"])
    grid["r_limits"] = [grid["r_limits"][0], 2 * grid["r_limits"][1], grid["r_limits"][2]]
    amap.update_attrs(grid=grid)
    with pytest.raises(acceptance_map.AcceptanceMapError, match="regenerate the map"):
        acceptance_map.open_acceptance(path)


def test_a_read_only_store_is_refused(store, tmp_path):
    path = tmp_path / "m.zarr"
    shutil.copytree(store, path)
    code = (
        f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); "
        "from pathlib import Path; import test_acceptance_map as t; "
        f"t._resume(Path({str(path)!r}))"
    )
    if os.geteuid() != 0:
        for p in [path, *path.rglob("*")]:
            os.chmod(p, 0o555 if p.is_dir() else 0o444)
        command = [sys.executable, "-c", code]
    else:
        # Root ignores permission bits: mount the store read-only in a private mount namespace.
        if shutil.which("unshare") is None:
            pytest.skip("running as root without unshare(1) to make a read-only mount")
        mount = f"mount --bind {path} {path} && mount -o remount,ro,bind {path}"
        python = " ".join(shlex.quote(a) for a in (sys.executable, "-c", code))
        command = ["unshare", "-m", "--propagation", "private", "sh", "-c", f"{mount} && {python}"]
    try:
        proc = subprocess.run(command, capture_output=True, text=True)
    finally:
        for p in [path, *path.rglob("*")]:
            os.chmod(p, 0o755)
    if "mount" in proc.stderr and "AcceptanceMapError" not in proc.stderr:
        pytest.skip(f"cannot make a read-only mount here: {proc.stderr.strip()}")
    assert proc.returncode != 0
    assert "AcceptanceMapError" in proc.stderr and "is read-only" in proc.stderr
    assert acceptance_map.open_acceptance(path).complete == 1.0  # reading still works
