"""The IK approach experiment: the tracker's frames, the trials' seeds, the tables it writes."""

import csv
import dataclasses
import math

import numpy as np
import pytest

from taskpose_mjx.core.error_space import sample_errors
from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.evaluation import approach_tracking
from taskpose_mjx.evaluation.experiments import ik as experiment_ik
from taskpose_mjx.evaluation.policies import METHODS
from taskpose_mjx.outcomes import Outcome
from taskpose_mjx.sim import objects
from taskpose_mjx.sim.tasks.ik import base_selection


def _track(name: str, seed: int, symmetric: bool = True, **tracker):
    obj = objects.default_config(name)
    if not symmetric:
        obj = dataclasses.replace(obj, symmetry=objects.SymmetryConfig())
    cfg = experiment_ik.ApproachConfig()
    scene = experiment_ik.draw_scene(obj, (seed, 0, 0), cfg)
    model = approach_tracking.SyntheticConfig(**{"spurious_rate": 0.0, **tracker})
    frames = approach_tracking.SyntheticTracker(model).track(
        obj, scene.true_pose, scene.cameras, (seed, 0, 0)
    )
    return obj, scene, frames


def test_the_spread_shrinks_with_distance_and_is_widest_along_the_viewing_ray():
    _, scene, frames = _track("cracker_box", 1, symmetric=False)
    assert len(frames) == 30 and frames[0].distance == pytest.approx(3.0)
    assert frames[-1].distance == pytest.approx(1.0)
    u = np.array([math.cos(scene.heading), math.sin(scene.heading)])
    depth, lateral = [], []
    for f in frames:
        t = f.samples[:, :2, 3] - f.samples[:, :2, 3].mean(0)
        depth.append(np.std(t @ u))
        lateral.append(np.std(t @ np.array([-u[1], u[0]])))
    depth, lateral = np.array(depth), np.array(lateral)
    assert np.all(depth > 1.5 * lateral)
    assert depth[-1] < 0.45 * depth[0]
    assert depth[0] == pytest.approx(0.03 * 3.0, rel=0.15)


def test_the_modes_follow_the_declared_symmetry_and_collapse_to_one_twin():
    """Raw frames keep the box's flip (never resolved here) and the bowl's ring; turned to the
    planner's twins, each frame is one mode."""
    for name in ("cracker_box", "bowl", "mug"):
        obj, scene, frames = _track(name, 2, resolve_rate=0.0)
        errors = np.asarray(sample_errors(frames[-1].estimate, frames[-1].samples))
        spread = np.std(np.angle(np.exp(1j * errors[:, 5])))
        assert spread > 0.8, (name, spread)  # two modes, an arc or a ring
        planner = base_selection.BasePlanner(obj.symmetry, _params(name))
        est, samples, _ = experiment_ik.canonical_frame(planner, frames[-1], scene.true_pose)
        rz = np.asarray(sample_errors(est, samples))[:, 5]
        assert np.std(rz) < 0.1, name
    _, _, frames = _track("mug", 3, resolve_rate=1.0)  # certain at the last frame, 1 m away
    seen = [f.seen for f in frames]
    assert seen[-1] and seen == sorted(seen)  # once seen, the handle stays known
    _, _, frames = _track("cracker_box", 3, resolve_rate=1.0)
    assert not any(f.seen for f in frames)  # the box has no feature to see, only its print


def _params(name):
    from taskpose_mjx.sim.scenes import ik as robot
    from taskpose_mjx.sim.tasks import ik

    return ik.rollout_params(ik.default_config(name), robot.build_model())


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    base = experiment_ik.default_config()
    tmp = tmp_path_factory.mktemp("ik")
    return dataclasses.replace(
        base,
        trials=2,
        seeds=(0, 1),
        approach=dataclasses.replace(base.approach, frames=3),
        synthetic=dataclasses.replace(base.synthetic, samples=100),
        reachability=base_selection.ReachabilityConfig(x=(-1.2, -0.4), y=(-0.4, 0.4), step=0.1),
        grid=ErrorGrid((0.0, 0.0, 0.0), 0.1, (0.0, 0.0, math.pi), math.pi / 2),
        maps_dir=str(tmp / "maps"),
        results_dir="",
        progress=False,
    )


@pytest.mark.slow  # 18 s on two idle cores
def test_trials_depend_on_the_object_and_seed_not_on_the_others(tiny, tmp_path):
    """Trial seeds come from the seed and the object's name: the mug's trials are the same whether
    or not the cracker box runs first; the written table is the tally of the written trials."""
    out = tmp_path / "results"
    alone = experiment_ik.run(dataclasses.replace(tiny, objects=("mug",)))
    both = experiment_ik.run(
        dataclasses.replace(tiny, objects=("cracker_box", "mug"), results_dir=str(out))
    )
    mug = [r for r in both.records if r.object == "mug"]
    assert len(mug) == len(alone.records) == 4 * 2 * 2 and mug == list(alone.records)
    assert {(r.seed, r.trial) for r in mug} == {(0, 0), (0, 1), (1, 0), (1, 1)}

    with open(out / "table_ik.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == experiment_ik.TABLE_COLUMNS
    assert [(r["method"], r["object"]) for r in rows[-4:]] == [(m, "all") for m in METHODS]
    for r in rows:
        s, f, n = int(r["successes"]), int(r["failures"]), int(r["trials"])
        assert float(r["successes_ci_low"]) <= s <= float(r["successes_ci_high"]) <= n
        assert float(r["failures_ci_low"]) <= f <= float(r["failures_ci_high"]) <= n
        assert int(r["seeds"]) == 2 and n == 4 * (2 if r["object"] == "all" else 1)
    with open(out / "trials_ik.csv", newline="") as f:
        trials = list(csv.DictReader(f))
    rebuilt = experiment_ik.tally(
        [
            experiment_ik.IkRecord(
                t["method"],
                int(t["seed"]),
                t["object"],
                int(t["trial"]),
                0.0,
                int(t["view"]),
                int(t["code"]),
                int(t["waits"]),
                (),
                (),
            )  # fmt: skip
            for t in trials
        ],
        ("cracker_box", "mug"),
    )
    experiment_ik.write_table(rebuilt, tmp_path / "again.csv")
    assert (tmp_path / "again.csv").read_text() == (out / "table_ik.csv").read_text()
    assert (out / "reachability_ik.png").stat().st_size > 10_000
    with open(out / "comparisons_ik.csv", newline="") as f:
        comparisons = list(csv.DictReader(f))
    assert [(c["baseline"], c["outcome"]) for c in comparisons] == [
        (m, o) for m in METHODS[1:] for o in ("success", "failure")
    ]


def test_an_exact_tracker_succeeds_at_the_first_frame(tiny):
    """Without noise or ambiguity the estimate is a twin of the truth: zero canonical error,
    executed at once and successful for BE, VC and Ours; GU sees a point, no Gaussian, and waits."""
    exact = dataclasses.replace(
        tiny.synthetic,
        sigma_depth=0.0,
        sigma_lateral=0.0,
        sigma_vertical=0.0,
        sigma_tilt=0.0,
        sigma_rz=0.0,
        spurious_rate=0.0,
        resolve_rate=1.0,
        confidence=(1.0, 1.0),
    )
    res = experiment_ik.run(dataclasses.replace(tiny, objects=("bowl",), synthetic=exact))
    for r in res.records:
        if r.method == "GU":
            assert r.view == 0
        else:
            assert (r.view, r.code) == (1, Outcome.SUCCESS), r
            np.testing.assert_allclose(r.true_error, 0.0, atol=1e-6)
