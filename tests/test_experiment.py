"""The synthetic trials, the experiment's config, and the evaluator end to end on a tiny configuration."""

import csv
import dataclasses
import math
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from taskpose_mjx import ErrorGrid, plotting
from taskpose_mjx.evaluation import experiments, policies, reports, trials
from taskpose_mjx.evaluation.experiments import grasp as experiment
from taskpose_mjx.sim import objects
from taskpose_mjx.sim.scenes.grasp import build_model
from taskpose_mjx.sim.tasks import grasp, grasp_native


def errors_numpy(estimate, samples):
    """Error 6-vectors by numpy and scipy, independent of se3.py."""
    e = np.linalg.inv(estimate) @ samples
    return np.concatenate([e[:, :3, 3], Rotation.from_matrix(e[:, :3, :3]).as_euler("xyz")], 1)


def test_evaluate_yaml_is_the_default_config():
    from taskpose_mjx.evaluation.experiments import grasp_perception

    text = resources.files("taskpose_mjx.conf").joinpath("experiment/grasp.yaml").read_text()
    d = yaml.safe_load(text)
    assert d["mode"] == "perception"
    assert experiment.config_from_dict(d) == grasp_perception.default_config()
    d["mode"] = "synthetic"
    assert experiment.config_from_dict(d) == experiment.default_config()
    with pytest.raises(ValueError, match="mode must be one of"):
        experiment.config_from_dict({**d, "mode": "real"})


def test_the_default_perception_run_is_the_reduced_one():
    """`taskpose-evaluate`'s default (RESULTS.md, "Time"): one table seed and one tuning seed, the
    reduced grid, 4 physics draws; its own maps and results folders, so the committed full run's
    journal and tables are never overwritten. The synthetic mode keeps the CPU grid."""
    from taskpose_mjx.evaluation.experiments import grasp_perception

    text = resources.files("taskpose_mjx.conf").joinpath("experiment/grasp.yaml").read_text()
    c = experiment.config_from_dict(yaml.safe_load(text))
    assert c.seeds == (0,) and c.tuning_seeds == (100,) and c.world.draws == 4
    trials = len(c.objects) * len(grasp_perception.trial_plan(c)) * 2
    assert trials == 200  # against the full run's 600
    # tx, ty: ±2 cm at 1 cm; tz fixed; rx, ry: ±20° at 20°; rz: the circle at 20°.
    assert c.grid.shape == (5, 5, 1, 3, 3, 18)
    assert (c.maps_dir, c.results_dir) == ("maps/grasp_reduced", "results/reduced")
    synthetic = experiment.config_from_dict({**yaml.safe_load(text), "mode": "synthetic"})
    assert synthetic.grid.shape == (5, 5, 3, 3, 3, 36) and synthetic.results_dir == "results"


def test_the_perception_mode_refuses_the_synthetic_modes_own_keys():
    """A top-level `grid`, `maps_dir` or `results_dir` is the synthetic mode's: the perception
    mode reads those under `perception`, and says so instead of ignoring them."""
    d = yaml.safe_load(
        resources.files("taskpose_mjx.conf").joinpath("experiment/grasp.yaml").read_text()
    )
    for key, value in (("results_dir", "elsewhere"), ("maps_dir", "maps/x")):
        with pytest.raises(ValueError, match=f"reads perception.{key}, not {key}"):
            experiment.config_from_dict({**d, key: value})
    grid = {**d["grid"], "r_step": d["grid"]["r_step"] / 2}
    with pytest.raises(ValueError, match="reads perception.grid, not grid"):
        experiment.config_from_dict({**d, "grid": grid})
    own = {**d["perception"]["grid"], "t_step": 0.02}
    moved = {**d, "perception": {**d["perception"], "grid": own, "results_dir": "elsewhere"}}
    c = experiment.config_from_dict(moved)
    assert c.grid.shape == (3, 3, 1, 3, 3, 18) and c.results_dir == "elsewhere"


def test_config_refuses_unknown_keys():
    with pytest.raises(ValueError, match="unknown experiment config keys"):
        experiment.config_from_dict({"seeds": 3})
    with pytest.raises(ValueError, match="unknown policy config keys"):
        experiment.config_from_dict({"policy": {"ours_treshold": 0.5}})
    with pytest.raises(ValueError, match="bad grid config"):
        experiment.config_from_dict({"grid": {"t_limits": [0, 0, 0]}})
    with pytest.raises(ValueError, match="objects"):
        experiment.config_from_dict({"objects": ["teapot"]})


def test_protocol_is_the_papers():
    cfg = experiment.default_config()
    plan = experiment.trial_plan(cfg)
    assert len(cfg.objects) * len(plan) == 100
    levels = [level for _, level in plan]
    assert (levels.count(0.0), levels.count(0.3), levels.count(0.5)) == (4, 8, 8)
    assert cfg.trial.views == 8 and cfg.policy.ours_threshold == 0.6


def test_trials_are_seeded():
    a = trials.make_trial("mug", 0.3, (0, 4, 1))
    b = trials.make_trial("mug", 0.3, (0, 4, 1))
    c = trials.make_trial("mug", 0.3, (0, 4, 2))
    np.testing.assert_array_equal(a.views[3].samples, b.views[3].samples)
    assert not np.allclose(a.views[3].samples, c.views[3].samples)


def test_true_error_is_the_estimates_error():
    t = trials.make_trial("cracker_box", 0.5, (1, 0, 0))
    for v in (0, 7):
        ref = errors_numpy(t.views[v].estimate, t.true_pose[None])[0]
        np.testing.assert_allclose(t.true_error(v), ref, atol=1e-5)


def test_spread_grows_with_occlusion_and_shrinks_over_views():
    def spread(occlusion, view):
        out = []
        for k in range(12):
            t = trials.make_trial("cracker_box", occlusion, (2, 0, k))
            e = errors_numpy(t.views[view].estimate, t.views[view].samples)
            out.append(np.std(e[:, 0]))
        return np.median(out)

    assert spread(0.5, 0) > 1.5 * spread(0.0, 0)
    assert spread(0.0, 7) < 0.6 * spread(0.0, 0)


def test_symmetry_modes():
    # An unresolved box holds two modes a half turn apart about z; a resolved view one.
    t = trials.make_trial("cracker_box", 0.0, (3, 0, 0))
    for view in t.views:
        e = errors_numpy(view.estimate, view.samples)
        flipped = np.mean(np.abs(e[:, 5]) > math.pi / 2)
        assert (0.2 < flipped < 0.8) if not view.resolved else flipped < 0.01
    # The bowl is never resolved: its samples spread around the axis.
    bowl = trials.make_trial("bowl", 0.0, (3, 3, 0))
    assert not any(v.resolved for v in bowl.views)
    rz = errors_numpy(bowl.views[-1].estimate, bowl.views[-1].samples)[:, 5]
    assert np.histogram(rz, bins=4, range=(-math.pi, math.pi))[0].min() > 100
    # The mug's hidden handle: a half-turn window of rz that holds the truth.
    mug = trials.make_trial("mug", 0.5, (3, 4, 0))
    view = next(v for v in mug.views if not v.resolved)
    rz = errors_numpy(view.estimate, view.samples)[:, 5]
    # Relative to an estimate inside the window the errors do not wrap: they span about pi.
    assert 2.4 < np.percentile(rz, 97.5) - np.percentile(rz, 2.5) < math.pi + 0.5


def test_visible_fraction_follows_occlusion():
    vis = [
        [v.visible_fraction for v in trials.make_trial("mustard_bottle", occ, (4, 1, k)).views]
        for occ in (0.0, 0.5)
        for k in range(5)
    ]
    assert np.all(np.array(vis[:5]) == 1.0)
    assert 0.4 < np.mean(vis[5:]) < 0.7


def test_plot_trial(tmp_path):
    path = tmp_path / "trial.png"
    fig = plotting.plot_trial(trials.make_trial("mug", 0.3, (0, 4, 5)))
    assert len(fig.axes) == 16  # two rows of eight views
    fig.savefig(path, dpi=110)
    assert path.stat().st_size > 10_000


def tiny_config(tmp_path) -> experiment.ExperimentConfig:
    cfg = experiment.default_config()
    return dataclasses.replace(
        cfg,
        objects=("cracker_box",),
        occlusions=((0.0, 1), (0.5, 1)),
        trial=dataclasses.replace(cfg.trial, samples=300),
        policy=dataclasses.replace(cfg.policy, gu_samples=250),
        grid=ErrorGrid((0.01, 0.0, 0.0), 0.01, (0.0, 0.0, math.pi), math.pi / 2),
        sim=dataclasses.replace(cfg.sim, batch_size=16, workers=1),
        maps_dir=str(tmp_path / "maps"),
        results_dir=str(tmp_path / "results"),
        progress=False,
    )


def test_evaluator_end_to_end(tmp_path):
    cfg = tiny_config(tmp_path)
    results = experiment.run(cfg)

    out = tmp_path / "results"
    with open(out / "table_grasp.csv") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == list(reports.CSV_COLUMNS)
    assert {(r["method"], r["object"]) for r in rows} == {
        (m, o) for m in policies.METHODS for o in ("cracker_box", "all")
    }
    for r in rows:
        attempts, trials_ = int(r["attempts"]), int(r["trials"])
        assert trials_ == 2 and attempts <= trials_
        assert int(r["successes"]) + int(r["failures"]) == attempts
        assert int(r["unstable"]) <= int(r["successes"])
    assert (out / "table_grasp.md").read_text().count("|") > 40
    assert (out / "table_grasp.png").stat().st_size > 5_000

    # BE executes at the first view of every trial.
    be = [r for r in results.records if r.method == "BE"]
    assert [r.view for r in be] == [1, 1]
    # Every executed true error is the estimate's error at that view, and its code is what the
    # native rollout gives for it, simulated here in-process without the pool.
    grasp_cfg = dataclasses.replace(grasp.default_config("cracker_box"), sim=cfg.sim)
    obj = objects.load_object(grasp_cfg.object)
    m = build_model(obj, grasp_cfg.gripper, grasp_cfg.sim)
    params = grasp_native.native_params(grasp_cfg, m, obj.T_og)
    executed = [r for r in results.records if r.view]
    for r in executed:
        seed = experiments.trial_seed(cfg.seed, "cracker_box", r.trial)
        t = trials.make_trial("cracker_box", r.occlusion, seed, cfg.trial)
        ref = errors_numpy(t.views[r.view - 1].estimate, t.true_pose[None])[0]
        np.testing.assert_allclose(r.true_error, ref, atol=1e-5)
    errors = np.array([r.true_error for r in executed])
    codes = grasp_native.run_cells(
        m,
        mujoco.MjData(m),
        grasp_native.tool_poses(errors, params),
        params,
    )
    assert [r.code for r in executed] == codes.tolist()
    assert results.sweeps["cracker_box"].startswith("cells 12 (computed now 12)")


def test_gu_passes_resolved_views_at_its_level():
    # A resolved view without a spurious mode is one Gaussian in the error parameters, so GU's
    # abandonments in the experiment come from the modes, not from the tracker model's weights.
    gu = policies.GaussianUncertainty()
    passed = []
    for k in range(12):
        t = trials.make_trial("mustard_bottle", 0.3, (5, 1, k))
        for v, view in enumerate(t.views):
            if view.resolved and not view.spurious:
                ctx = policies.Context(seed=v)
                passed.append(gu.decide(view.estimate, view.samples, view.weights, ctx))
    assert len(passed) > 40
    assert np.mean(passed) > 0.85, np.mean(passed)


def test_the_reported_perception_runs_command_resumes_its_committed_journal():
    """RESULTS.md's `taskpose-evaluate` command of the reported run (the mug at the 4 ms every object
    had then) hashes to the committed journal's head, so it resumes it; without the 4 ms it must not
    (the mug steps at its own 1 ms now), or a journal of other physics would be read as this one's."""
    import json

    from hydra import compose, initialize_config_module
    from omegaconf import OmegaConf

    from taskpose_mjx.cli import evaluate_job
    from taskpose_mjx.evaluation.experiments import grasp_perception
    from taskpose_mjx.evaluation.experiments.journal import config_hash

    journal = Path(__file__).resolve().parents[1] / "results" / grasp_perception.JOURNAL
    with open(journal) as f:
        head = json.loads(f.readline())["config_hash"]
    overrides = [
        "perception.seeds=[0,1,2,3,4]",
        "perception.world.ycb_dir=../shared/ycb",
        "perception.world.coacd_cache=tests/data/coacd",
        "perception.maps_dir=maps/grasp_reduced_r2",
        "perception.results_dir=results",
    ]
    hashes = []
    with initialize_config_module("taskpose_mjx.conf", version_base=None):
        for extra in (["+sim.timestep=0.004"], []):
            d = OmegaConf.to_container(
                compose("evaluate", overrides=overrides + extra), resolve=True
            )
            del d["task"]
            _, config = evaluate_job(d, "grasp")
            hashes.append(config_hash(grasp_perception.journal_config(config)))
    assert hashes[0] == head
    assert hashes[1] != head
