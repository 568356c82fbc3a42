"""Tests of the command-line edge: config validation, taskpose-score, and an end-to-end sweep."""

import csv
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
    with pytest.raises(ConfigError, match="not a multiple of the step"):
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
        ("grid.t_limits=[0.025,0.02,0.0]", "not a multiple of the step"),
        ("+task.lift_hieght=0.2", "lift_hieght"),
        ("sim.randomize.spread=1.5", "spread must lie in [0, 1)"),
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
    from taskpose_mjx.sim import tasks
    from taskpose_mjx.sim.sweep import outcome_config

    tiny = ["grid.t_limits=[0,0,0]", f"grid.r_limits=[0,0,{np.pi}]", f"grid.r_step={np.pi / 6}"]
    command = [*SWEEP, "sim=native", "progress=false", *tiny]
    proc = run([*command, "sim.batch_size=8"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    store = tmp_path / "maps" / "grasp" / "cracker_box.zarr"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["maps"]  # nothing else in the cwd
    assert "cells 12 (computed now 12)" in proc.stdout
    amap = acceptance_map.open_acceptance(store)
    assert amap.complete == 1.0 and amap.grid.shape == (1, 1, 1, 1, 1, 12)
    codes = amap.outcome[...].reshape(-1)
    assert set(codes) <= {1, 2, 3, 4}
    attrs = amap.attrs
    assert attrs["object"]["name"] == "cracker_box" and attrs["sim"]["backend"] == "native"
    assert attrs["summary"]["computed"] == 12
    cfg = grasp.config_from_dict(
        {k: attrs["config"]["task"][k] | ({"batch_size": 8} if k == "sim" else {}) for k in
         ("task", "object", "gripper", "sim")}
    )  # fmt: skip
    assert attrs["config_hash"] == store_config.config_hash(outcome_config(amap.grid, cfg))
    # The same cells through simulate() (no store, no runner) give the same codes.
    np.testing.assert_array_equal(tasks.simulate(cfg, amap.grid.errors(np.arange(12))), codes)
    again = run([*command, "sim.batch_size=5"], tmp_path)  # another batch size resumes
    assert again.returncode == 0 and "complete, nothing to simulate" in again.stdout
    # Determinism: a second store of the same config (another batch size) has the same bytes.
    other = run([*command, "sim.batch_size=5", "store=again.zarr"], tmp_path)
    assert other.returncode == 0, other.stderr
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


# Sweeps a 3-cell map and simulates the executed grasps: 72 s at load 12.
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


@pytest.mark.slow  # a 3-cell map, 2 perception trials x 2 seeds, their executions: about 2 min
def test_evaluate_runs_the_perception_loop_by_default(tmp_path):
    tiny = [
        "objects=[mug]",
        "occlusions=[[0.0,1],[0.5,1]]",
        "grid.t_limits=[0.01,0.0,0.0]",
        "grid.r_limits=[0.0,0.0,0.0]",
        "perception.seeds=[0]",
        "perception.tuning_seeds=[1]",
        "perception.world.draws=2",
        "progress=false",
    ]
    proc = run([*EVALUATE, *tiny], tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = tmp_path / "results"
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
        "comparisons_grasp.csv",
        "table_grasp.md",
    ):
        assert (out / name).is_file()
    bad = run([*EVALUATE, "mode=dream"], tmp_path)
    assert bad.returncode != 0 and "dream" in bad.stderr
