"""Tests of the command-line edge: config validation, taskpose-score, and an end-to-end sweep."""

import contextlib
import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from taskpose_mjx.cli import ConfigError, grid_from_dict, sweep_job
from taskpose_mjx.core import acceptance_map, store_config
from taskpose_mjx.sim.tasks import grasp

GRID = {
    "t_limits": [0.02, 0.02, 0.0],
    "t_step": 0.01,
    "r_limits": [0.0, 0.0, np.pi],
    "r_step": np.pi / 6,
}
SWEEP = [sys.executable, "-c", "from taskpose_mjx.cli import sweep_main; sweep_main()"]
SCORE = [
    sys.executable,
    "-c",
    "import sys; from taskpose_mjx.cli import score_main; score_main(sys.argv[1:])",
]


def run(command: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(command, cwd=cwd, capture_output=True, text=True, timeout=300)


def test_grid_config_errors_are_clear():
    assert grid_from_dict(GRID).shape == (5, 5, 1, 1, 1, 12)
    with pytest.raises(ConfigError, match=r"unknown keys \['t_setp'\]"):
        grid_from_dict({**GRID, "t_setp": 0.01})
    with pytest.raises(ConfigError, match="t_step must be a positive number"):
        grid_from_dict({**GRID, "t_step": -0.01})
    with pytest.raises(
        ConfigError, match=r"t_limits \(tx\): the limit 0.025 is not a multiple of t_step=0.01"
    ):
        grid_from_dict({**GRID, "t_limits": [0.025, 0.02, 0.0]})


def sweep_dict(**changes) -> dict:
    d = {
        "task": {},
        "object": {"name": "cracker_box", "mass": 0.411, "friction": 0.6,
                   "grasp": {"pos": [0.0, 0.0, 0.19], "euler": [np.pi, 0.0, np.pi / 2]}},
        "gripper": {},
        "sim": {"backend": "native"},
        "grid": GRID,
        "store": "maps/x.zarr",
    }  # fmt: skip
    return {**d, **changes}


def test_sweep_job_converts_to_frozen_config_and_refuses_typos():
    job = sweep_job(sweep_dict(), "grasp")
    assert (
        isinstance(job.task_config, grasp.GraspConfig) and job.task_config.sim.backend == "native"
    )
    assert job.grid.shape == (5, 5, 1, 1, 1, 12) and job.store == Path("maps/x.zarr")
    with pytest.raises(ConfigError, match="unknown top-level keys"):
        sweep_job({**sweep_dict(), "stroe": "x"}, "grasp")
    with pytest.raises(ConfigError, match="lift_hieght"):
        sweep_job(sweep_dict(task={"lift_hieght": 0.2}), "grasp")
    with pytest.raises(ConfigError, match="unknown task 'juggle'; known tasks: grasp, ik"):
        sweep_job(sweep_dict(), "juggle")


def test_collect_timeout_defaults_and_refuses_a_bad_value():
    from taskpose_mjx.sim.sweep import DEFAULT_COLLECT_TIMEOUT_S

    assert sweep_job(sweep_dict(), "grasp").collect_timeout_s == DEFAULT_COLLECT_TIMEOUT_S
    assert sweep_job(sweep_dict(collect_timeout_s=None), "grasp").collect_timeout_s is None
    assert sweep_job(sweep_dict(collect_timeout_s=30), "grasp").collect_timeout_s == 30
    for bad in (0, -1, "10", True):
        with pytest.raises(ConfigError, match="collect_timeout_s must be a positive number"):
            sweep_job(sweep_dict(collect_timeout_s=bad), "grasp")


@pytest.mark.slow  # one process-pool start-up, about half a minute on a loaded 2-core box
def test_stalled_sweep_exits_with_one_line_naming_the_batch(tmp_path):
    tiny = ["grid.t_limits=[0,0,0]", f"grid.r_limits=[0,0,{np.pi}]", f"grid.r_step={np.pi / 6}"]
    # No native batch finishes in a millisecond: to the watchdog, the first collect stalls.
    command = [*SWEEP, "sim=native", "sim.workers=1", "sim.batch_size=8", "progress=false", *tiny]
    proc = run([*command, "store=m.zarr", "collect_timeout_s=0.001"], tmp_path)
    assert proc.returncode == 3, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("taskpose-sweep: error: batch 0 "), lines
    assert "cell 0, grid index (0, 0, 0, 0, 0, 0), chunk (0, 0, 0)" in lines[0]
    assert "re-running the same command resumes" in lines[0]
    assert acceptance_map.open_acceptance(tmp_path / "m.zarr").complete == 0.0


def test_sim_randomize_gives_nominal_then_drawn_configs():
    d = sweep_dict(sim={"backend": "native", "randomize": {"n": 3, "seed": 0, "spread": 0.2}})
    job = sweep_job(d, "grasp")
    assert job.randomize.active and len(job.draw_configs) == 3
    assert job.draw_configs[0] == job.task_config and "randomize" not in str(job.task_config.sim)
    masses = [c.object.mass for c in job.draw_configs]
    assert masses[0] == 0.411 and all(0.8 * 0.411 <= m <= 1.2 * 0.411 for m in masses[1:])
    assert len({c.gripper.grip_force for c in job.draw_configs}) == 3
    with pytest.raises(ConfigError, match=r"unknown keys \['m'\]"):
        sweep_job(sweep_dict(sim={"randomize": {"m": 3}}), "grasp")
    with pytest.raises(ConfigError, match="not a field"):
        sweep_job(sweep_dict(sim={"randomize": {"n": 2, "fields": ["object.frictoin"]}}), "grasp")


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("grid.t_step=-0.01", "t_step must be a positive number"),
        ("grid.t_limits=[0.025,0.02,0.0]", "the limit 0.025 is not a multiple of t_step=0.01"),
        ("+task.lift_hieght=0.2", "lift_hieght"),
        ("sim.randomize.spread=1.5", "spread must lie in [0, 1)"),
        ("refine.factor=1", "refine.factor must be an integer >= 2"),
        ("refine.samples_per_cell=0", "samples_per_cell must be a positive integer"),
    ],
)
def test_bad_sweep_config_exits_with_one_line_before_simulating(tmp_path, override, message):
    proc = run([*SWEEP, override, "sim=native", "store=m.zarr"], tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("taskpose-sweep: error:") and message in lines[0]
    assert list(tmp_path.iterdir()) == []  # no store, no Hydra output in the working directory


def test_score_errors_are_one_line(tmp_path):
    proc = run([*SCORE, str(tmp_path / "missing.zarr"), "--example"], tmp_path)
    assert proc.returncode == 2 and proc.stderr.strip() == (
        f"taskpose-score: error: no acceptance map at {tmp_path / 'missing.zarr'}"
    )
    proc = run([*SCORE, str(tmp_path / "missing.zarr")], tmp_path)
    assert proc.returncode == 2 and "give either DIST.npz or --example" in proc.stderr


def test_bundled_example_regenerates_from_its_seed():
    import importlib.resources
    import importlib.util

    path = Path(
        str(importlib.resources.files("taskpose_mjx.assets") / "examples" / "make_examples.py")
    )
    spec = importlib.util.spec_from_file_location("make_examples", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    fresh = module.cracker_box_example()
    with np.load(path.with_name("cracker_box.npz")) as bundled:
        assert sorted(bundled.files) == ["estimate", "samples", "weights"]
        for key in bundled.files:
            np.testing.assert_array_equal(bundled[key], fresh[key])
    assert fresh["samples"].shape == (1000, 4, 4) and np.isclose(fresh["weights"].sum(), 1.0)


# Three process-pool start-ups: 54 s on the 2-core machine at load 12 (the default suite's budget
# allows it).
def test_native_sweep_from_the_command_line_resumes_and_matches_simulate(tmp_path):
    """The default sim=auto on a machine without a GPU: native MuJoCo, batch size chosen."""
    from taskpose_mjx.sim import backends, tasks
    from taskpose_mjx.sim.sweep import outcome_config

    tiny = ["grid.t_limits=[0,0,0]", f"grid.r_limits=[0,0,{np.pi}]", f"grid.r_step={np.pi / 6}"]
    proc = run([*SWEEP, "progress=false", *tiny], tmp_path)
    assert proc.returncode == 0, proc.stderr
    # The import-time noise of optional backends is gone, on both streams.
    assert "Failed to import" not in proc.stdout + proc.stderr
    assert "Unable to initialize backend" not in proc.stdout + proc.stderr
    workers = backends.workers(0)
    batch = backends.native_batch_size(workers)
    stores = sorted((tmp_path / "maps" / "grasp").iterdir())
    assert [p.name for p in stores] == [f"cracker_box-grasp-{stores[0].name[-13:-5]}.zarr"]
    store = stores[0]
    start = [line for line in proc.stderr.splitlines() if line.startswith("taskpose-sweep: ")]
    assert start == [
        f"taskpose-sweep: native MuJoCo on {workers} CPU workers ({os.cpu_count()} cores), "
        f"batch size {batch}; 12 cells into {store.relative_to(tmp_path)}"
    ], proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["maps"]  # nothing else in the cwd
    assert "cells 12 (computed now 12)" in proc.stdout
    amap = acceptance_map.open_acceptance(store)
    assert amap.complete == 1.0 and amap.grid.shape == (1, 1, 1, 1, 1, 12)
    codes = amap.outcome[...].reshape(-1)
    assert set(codes) <= {1, 2, 3, 4}
    attrs = amap.attrs
    assert attrs["object"]["name"] == "cracker_box" and attrs["sim"]["backend"] == "native"
    # The batch size used is recorded; the hash does not cover it.
    assert attrs["sim"]["batch_size"] == attrs["summary"]["batch_size"] == batch
    assert attrs["summary"]["computed"] == 12
    cfg = grasp.config_from_dict(
        {k: attrs["config"]["task"][k] | ({"batch_size": 8} if k == "sim" else {}) for k in
         ("task", "object", "gripper", "sim")}
    )  # fmt: skip
    assert attrs["config_hash"] == store_config.config_hash(outcome_config(amap.grid, cfg))
    # The same cells through simulate() (no store, no runner) give the same codes.
    np.testing.assert_array_equal(tasks.simulate(cfg, amap.grid.errors(np.arange(12))), codes)
    command = [*SWEEP, "sim=native", "progress=false", *tiny]
    again = run([*command, "sim.batch_size=5"], tmp_path)  # another batch size resumes
    assert again.returncode == 0 and "complete, nothing to simulate" in again.stdout
    # Determinism: a second store of the same config (another batch size) has the same bytes.
    other = run([*command, "sim.batch_size=5", "store=again.zarr"], tmp_path)
    assert other.returncode == 0, other.stderr
    assert acceptance_map.open_acceptance(tmp_path / "again.zarr").attrs["sim"]["batch_size"] == 5
    for path in (store / "outcome").rglob("*"):
        if path.is_file():
            assert (
                tmp_path / "again.zarr" / path.relative_to(store)
            ).read_bytes() == path.read_bytes()


# Builds the scene and renders a rollout: 15 s at load 12.
def test_render_writes_png_frames(tmp_path):
    render = [sys.executable, "-c", "from taskpose_mjx.cli import render_main; render_main()"]
    proc = run(
        [*render, "error=[0.005,0,0,0,0,0.1]", "out_dir=frames", "width=64", "height=48"], tmp_path
    )
    if proc.returncode != 0 and "OpenGL" in proc.stderr:
        pytest.skip("no OpenGL (EGL) context on this machine")
    assert proc.returncode == 0, proc.stderr
    frames = sorted((tmp_path / "frames").glob("*.png"))
    assert frames and all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in frames)


EVALUATE = [sys.executable, "-c", "from taskpose_mjx.cli import evaluate_main; evaluate_main()"]


# Sweeps a 3-cell map and simulates the executed grasps.
@pytest.mark.slow  # 36 s on two idle cores
def test_evaluate_writes_the_table_and_refuses_a_bad_task(tmp_path):
    tiny = [
        "mode=synthetic",
        "objects=[cracker_box]",
        "occlusions=[[0.0,2]]",
        "grid.t_limits=[0.01,0.0,0.0]",
        "grid.r_limits=[0.0,0.0,0.0]",
        "progress=false",
    ]
    proc = run([*EVALUATE, *tiny], tmp_path)
    assert proc.returncode == 0, proc.stderr
    rows = (tmp_path / "results" / "table_grasp.csv").read_text().splitlines()
    assert rows[0] == "method,object,trials,attempts,successes,unstable,failures,avg_views"
    assert {r.split(",")[0] for r in rows[1:]} == {"Ours", "GU", "VC", "BE"}
    assert all(r.split(",")[2] == "2" for r in rows[1:])  # two trials each, the same ones
    bad = run([*EVALUATE, "task=walk"], tmp_path)
    assert bad.returncode != 0 and "walk" in bad.stderr


def _saved_chunks(store: Path) -> int:
    try:
        return int(acceptance_map.open_acceptance(store).done_chunks().sum())
    except (acceptance_map.AcceptanceMapError, FileNotFoundError, KeyError, ValueError):
        return 0  # not created yet (or caught mid-creation)


# Three native sweeps of 150 cells on one worker: about half a minute on the loaded 2-core machine.
def test_ctrl_c_saves_the_finished_chunks_exits_130_and_a_rerun_completes_the_same_map(tmp_path):
    import re
    import signal
    import time

    grid = [
        "grid.t_limits=[0.02,0.02,0]",
        f"grid.r_limits=[0,0,{np.pi}]",
        f"grid.r_step={np.pi / 3}",
    ]
    # 5 x 5 x 6 = 150 cells in five chunks of 30 (one per tx); batches of 6 cells on one worker.
    command = [*SWEEP, "sim=native", "sim.workers=1", "sim.batch_size=6", *grid]
    clean = run([*command, "progress=false", "store=clean.zarr"], tmp_path)
    assert clean.returncode == 0, clean.stderr
    # Ctrl-C in a terminal signals the whole process group, pool workers included.
    # As a terminal starts it: SIGINT at its default, whatever this process inherited (an
    # ignored SIGINT survives exec, and Python then never raises KeyboardInterrupt).
    proc = subprocess.Popen(
        [*command, "store=m.zarr"],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 240
    while _saved_chunks(tmp_path / "m.zarr") < 1 and time.monotonic() < deadline:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)
    time.sleep(0.1)
    with contextlib.suppress(ProcessLookupError):  # a second Ctrl-C while it saves changes nothing
        os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    saved = _saved_chunks(tmp_path / "m.zarr")
    assert 1 <= saved < 5, "the sweep finished before the interrupt; slow it down"
    message = err.strip().splitlines()[-1]
    assert message == (
        f"taskpose-sweep: interrupted: {30 * saved} of 150 cells are saved in m.zarr; re-running "
        "the same command resumes"
    ), err
    # The bar counted saved cells: its last count is what the store holds.
    counts = [int(n) for n in re.findall(r"(\d+)/150", err)]
    assert counts and counts[-1] == 30 * saved and set(counts) <= {0, 30, 60, 90, 120}
    partial = acceptance_map.open_acceptance(tmp_path / "m.zarr")
    assert partial.attrs["summary"]["computed"] == 30 * saved
    resumed = run([*command, "progress=false", "store=m.zarr"], tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    assert f"computed now {150 - 30 * saved}" in resumed.stdout
    a = acceptance_map.open_acceptance(tmp_path / "m.zarr").outcome[...]
    b = acceptance_map.open_acceptance(tmp_path / "clean.zarr").outcome[...]
    assert a.tobytes() == b.tobytes() and set(np.unique(a)) >= {1, 2}


# Two native sweeps of 12 cells (pool start-ups): about 30 s on the loaded 2-core machine.
def test_a_multirun_goes_on_past_a_refused_job_and_reports_it_at_the_end(tmp_path):
    tiny = ["grid.t_limits=[0,0,0]", f"grid.r_limits=[0,0,{np.pi}]", f"grid.r_step={np.pi / 6}"]
    command = [*SWEEP, "sim=native", "sim.workers=1", "progress=false", *tiny]
    first = run(command, tmp_path)  # the cracker box's store, at the default lift height
    assert first.returncode == 0, first.stderr
    # Another lift height: the cracker box's store refuses it; the mug's is new.
    multirun = [*SWEEP, "-m", *command[len(SWEEP) :], "object=cracker_box,mug"]
    proc = run([*multirun, "task.lift_height=0.11"], tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    refused = [line for line in lines if line.startswith("taskpose-sweep: job 0 (")]
    assert len(refused) == 1 and "refusing to resume" in refused[0]
    # The difference is named as on the command line, not as the store's nested config.
    assert "task.lift_height: 0.1 -> 0.11" in refused[0] and "task.task." not in refused[0]
    assert lines[-1].startswith("taskpose-sweep: 1 of 2 jobs failed: job 0 (")
    assert "object=cracker_box" in lines[-1] and "object=mug" not in lines[-1]
    stores = sorted(p.name for p in (tmp_path / "maps" / "grasp").iterdir())
    assert len(stores) == 2 and stores[1].startswith("mug-grasp-")
    mug = acceptance_map.open_acceptance(tmp_path / "maps" / "grasp" / stores[1])
    assert mug.complete == 1.0 and mug.attrs["task"]["lift_height"] == 0.11
    assert mug.attrs["sim"]["timestep"] == 0.001  # the mug's own (conf/object/mug.yaml)


def _job(*overrides: str):
    """The sweep job of `taskpose-sweep OVERRIDES` (composed by Hydra, nothing simulated)."""
    from importlib import resources

    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    with initialize_config_dir(
        config_dir=str(resources.files("taskpose_mjx.conf")), version_base=None
    ):
        cfg = compose("config", overrides=[*overrides, "sim=native", "store=x.zarr"])
    return sweep_job(OmegaConf.to_container(cfg, resolve=True), "grasp")


def test_the_mug_sweeps_at_its_own_timestep_a_named_one_wins_and_the_hash_knows(tmp_path):
    """`object=mug` sweeps at the mug's 1 ms, every other object at 4 ms; `sim.timestep=` wins
    over the object's. The store's hash covers the step once (as sim.timestep): a 4 ms mug store
    is refused at 1 ms, naming the step, and the other objects' hashes are what they were."""
    from taskpose_mjx.sim.objects import PROCEDURAL_OBJECTS
    from taskpose_mjx.sim.sweep import outcome_config

    def hashed(job):
        return outcome_config(job.grid, grasp.resolve_config(job.task_config))

    for name in PROCEDURAL_OBJECTS:
        job = _job(f"object={name}")
        assert job.task_config.sim.timestep == (0.001 if name == "mug" else 0.004), name
        assert "timestep" not in hashed(job)["task"]["object"]
    assert _job("object=mug", "sim.timestep=0.004").task_config.sim.timestep == 0.004
    assert _job("object=mug", "object.timestep=0.002").task_config.sim.timestep == 0.002
    both = _job("object=mug", "object.timestep=0.002", "sim.timestep=0.004")
    assert both.task_config.sim.timestep == 0.004
    box, box_named = _job("object=cracker_box"), _job("object=cracker_box", "sim.timestep=0.004")
    assert store_config.config_hash(hashed(box)) == store_config.config_hash(hashed(box_named))
    # The same physics, the same hash, however the step was chosen.
    at_4 = hashed(_job("object=mug", "sim.timestep=0.004"))
    assert at_4 == hashed(_job("object=mug", "object.timestep=null"))
    at_1 = hashed(_job("object=mug"))
    assert store_config.config_hash(at_1) != store_config.config_hash(at_4)
    store = tmp_path / "mug.zarr"
    acceptance_map.create_or_resume(store, box.grid, at_4, {})
    with pytest.raises(acceptance_map.AcceptanceMapError, match=r"sim\.timestep: 0\.004 -> 0\.001"):
        acceptance_map.check_resumable(store, at_1)
    assert acceptance_map.check_resumable(store, at_4)


def test_default_store_names_never_collide_across_grids_or_objects(tmp_path):
    from taskpose_mjx.cli import config_label

    assert config_label("grid", "quickstart", _conf_yaml("grid", "quickstart")) == "quickstart"
    other = {**_conf_yaml("grid", "quickstart"), "t_step": 0.02}
    label = config_label("grid", "quickstart", other)
    assert label.startswith("quickstart-") and len(label) == len("quickstart-") + 8
    assert config_label("grid", "quickstart", dict(other)) == label  # stable
    mug = _conf_yaml("object", "mug")
    assert config_label("object", "mug", mug) == "mug"
    assert config_label("object", "mug", {**mug, "mesh": "/ycb/025_mug/textured.obj"}) != "mug"


def _conf_yaml(group: str, name: str) -> dict:
    import importlib.resources

    import yaml

    path = importlib.resources.files("taskpose_mjx.conf") / group / f"{name}.yaml"
    return yaml.safe_load(path.read_text())


def test_a_missing_or_unreadable_mesh_is_one_line(tmp_path):
    tiny = ["grid.t_limits=[0,0,0]", f"grid.r_limits=[0,0,{np.pi}]", f"grid.r_step={np.pi / 6}"]
    command = [*SWEEP, "sim=native", "progress=false", "store=m.zarr", *tiny]
    proc = run([*command, f"object.mesh={tmp_path / 'nope.obj'}"], tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip() == (
        f"taskpose-sweep: error: object.mesh: no mesh file at {tmp_path / 'nope.obj'}"
    )
    (tmp_path / "bad.obj").write_text("this is not a mesh\n")
    proc = run([*command, f"object.mesh={tmp_path / 'bad.obj'}"], tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert (
        len(lines) == 1 and lines[0].startswith("taskpose-sweep: error: ") and "bad.obj" in lines[0]
    )


def _corrupt_files(tmp_path: Path) -> dict[str, Path]:
    from taskpose_mjx.cli import example_distribution_path

    good = example_distribution_path().read_bytes()
    files = {
        "empty": b"",
        "truncated": good[: len(good) // 2],
        "random bytes": np.random.default_rng(0).bytes(4096),
    }
    paths = {}
    for name, data in files.items():
        paths[name] = tmp_path / f"{name.replace(' ', '_')}.npz"
        paths[name].write_bytes(data)
    np.save(tmp_path / "one.npy", np.eye(4))
    paths["a single .npy"] = (tmp_path / "one.npy").rename(tmp_path / "one.npz")
    np.savez(tmp_path / "pickled.npz", estimate=np.array([{"a": 1}], object), samples=np.eye(4))
    paths["an object array"] = tmp_path / "pickled.npz"
    return paths


def test_score_refuses_corrupt_npz_files_in_one_line_without_unpickling(tmp_path):
    from test_sweep import sweep

    from taskpose_mjx.cli import example_distribution_path

    store = tmp_path / "m.zarr"
    sweep(store)
    expected = {
        "empty": "is empty, not an .npz file",
        "truncated": "is not a readable .npz file (truncated or corrupt",
        "random bytes": "is not an .npz file of numeric arrays",
        "a single .npy": "holds a single .npy array, not an .npz of named arrays",
        "an object array": "is not an .npz file of numeric arrays",
    }
    for name, path in _corrupt_files(tmp_path).items():
        proc = run([*SCORE, str(store), str(path)], tmp_path)
        assert proc.returncode == 2, (name, proc.stderr)
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"taskpose-score: error: {path}"), lines
        assert expected[name] in lines[0] and "allow_pickle" not in lines[0], (name, lines)
    # A reflection as the estimate is refused as a reflection.
    with np.load(example_distribution_path(), allow_pickle=False) as f:
        dist = dict(f)
    dist["estimate"][:3, 0] *= -1
    np.savez(tmp_path / "mirror.npz", **dist)
    proc = run([*SCORE, str(store), str(tmp_path / "mirror.npz")], tmp_path)
    assert proc.returncode == 2 and "estimate must hold rotations, not reflections" in proc.stderr


def test_importing_the_command_line_module_starts_no_jax():
    """A native sweep's spawned pool workers re-import the console script, hence `cli`."""
    heavy = ("jax", "jaxlib", "mujoco.mjx", "warp", "zarr")
    code = f"import sys, taskpose_mjx.cli; print([m for m in {heavy!r} if m in sys.modules])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.slow  # a 3-cell map, 2 perception trials x 2 seeds, their executions: about 2 min
def test_evaluate_runs_the_perception_loop_by_default(tmp_path):
    tiny = [
        "objects=[mug]",
        "occlusions=[[0.0,1],[0.5,1]]",
        "perception.grid.t_limits=[0.01,0.0,0.0]",
        "perception.grid.r_limits=[0.0,0.0,0.0]",
        "perception.seeds=[0]",
        "perception.tuning_seeds=[1]",
        "perception.world.draws=2",
        "progress=false",
    ]
    proc = run([*EVALUATE, *tiny], tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = tmp_path / "results" / "reduced"  # the perception mode's own default folder
    with open(out / "table_grasp.csv", newline="") as f:
        reader = csv.DictReader(f)
        head, rows = reader.fieldnames, list(reader)
    for column in ("successes_ci_low", "successes_ci_high", "failures_ci_low", "failures_ci_high"):
        assert column in head
    assert head[-1] == "seeds"
    assert {r["method"] for r in rows} >= {"Ours", "VC", "BE", "GU[logmap,100,dq]"}
    assert all(r["trials"] == "2" and r["seeds"] == "1" for r in rows)
    with open(out / "trials_grasp.csv", newline="") as f:
        trials = list(csv.reader(f))
    head = trials[0]
    for column in (
        "seed",
        "true_occlusion",
        "tracker_confidence",
        "p_success",
        "true_error",
        "outcome",
    ):
        assert column in head
    # One row per method, threshold set, trial and view: 7 methods x 2 sets x (2 + 2) trials (table
    # and tuning seed) x 8 views.
    assert len(trials) - 1 == 7 * 2 * 4 * 8
    for name in (
        "table_grasp.png",
        "thresholds_grasp.png",
        "scores_grasp.png",
        "comparisons_grasp.csv",
        "table_grasp.md",
    ):
        assert (out / name).is_file()
    timings = json.loads((out / "timings_grasp.json").read_text())
    assert timings["tracked"] == {"mug": 4}  # 2 trials x (table + tuning seed), none resumed
    assert {"sweep/mug", "trials/mug", "run"} <= set(timings["cpu_s"])
    assert timings["cpu_s"]["run"] >= timings["cpu_s"]["sweep/mug"] + timings["cpu_s"]["trials/mug"]
    bad = run([*EVALUATE, "mode=dream"], tmp_path)
    assert bad.returncode != 0 and "dream" in bad.stderr
