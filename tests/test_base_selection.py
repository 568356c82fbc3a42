"""Base pose selection: symmetric twins of an estimate, the inverse-reachability base, the table check."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from taskpose_mjx.core.error_space import sample_errors
from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.evaluation import approach_tracking, policies
from taskpose_mjx.evaluation.experiments import ik as experiment_ik
from taskpose_mjx.evaluation.trials import error_pose
from taskpose_mjx.outcomes import Outcome
from taskpose_mjx.sim import objects, tasks
from taskpose_mjx.sim.objects import symmetry
from taskpose_mjx.sim.scenes import ik as robot
from taskpose_mjx.sim.tasks import ik
from taskpose_mjx.sim.tasks.ik import base_selection


def planner(name: str) -> base_selection.BasePlanner:
    cfg = ik.default_config(name)
    return base_selection.BasePlanner(
        cfg.object.symmetry, ik.rollout_params(cfg, robot.build_model())
    )


# An estimate a few centimetres and degrees off the object's place, tilted a little.
ESTIMATE = error_pose(np.array([0.04, -0.03, 0.002, 0.02, -0.015, 0.3]))


def test_symmetries_are_declared_per_object():
    sym = {n: objects.default_config(n).symmetry for n in objects.PROCEDURAL_OBJECTS}
    assert {n: s.yaw for n, s in sym.items()} == {
        "cracker_box": "half_turn",
        "mustard_bottle": "half_turn",
        "bleach_cleanser": "half_turn",
        "bowl": "any",
        "mug": "any",
    }
    assert sym["mug"].until_seen == "handle" and sym["mug"].axis_xy == (-0.0123, 0.0)
    with pytest.raises(ValueError, match="symmetry.yaw must be one of"):
        objects.SymmetryConfig(yaw="quarter_turn")


def test_a_bowl_estimate_rotated_by_any_yaw_gives_the_same_base():
    bowl = planner("bowl")
    base = bowl.plan(ESTIMATE[None])[0]
    turns = np.linspace(-math.pi, math.pi, 37)
    rotated = bowl.plan(ESTIMATE @ symmetry.about_axis(turns, (0.0, 0.0)))
    np.testing.assert_allclose(rotated, np.broadcast_to(base, rotated.shape), atol=1e-9)
    # Not a constant: where the bowl is estimated moves the base, and a box's base turns with it.
    moved = ESTIMATE.copy()
    moved[0, 3] += 0.1
    assert abs(bowl.plan(moved[None])[0, 0] - base[0]) > 0.09
    box = planner("cracker_box")
    assert np.ptp(box.plan(ESTIMATE @ symmetry.about_axis(turns[::6], (0.0, 0.0)))[:, 1]) > 0.5


def test_a_box_estimate_flipped_by_a_half_turn_gives_the_same_base():
    for name in ("cracker_box", "mustard_bottle", "bleach_cleanser"):
        box = planner(name)
        flipped = ESTIMATE @ symmetry.about_axis(np.asarray(math.pi), (0.0, 0.0))
        np.testing.assert_allclose(box.plan(flipped[None]), box.plan(ESTIMATE[None]), atol=1e-9)
        # A quarter turn is no twin of a box: its base goes elsewhere.
        quarter = ESTIMATE @ symmetry.about_axis(np.asarray(math.pi / 2), (0.0, 0.0))
        assert (
            np.linalg.norm(box.plan(quarter[None])[0, :2] - box.plan(ESTIMATE[None])[0, :2]) > 0.3
        )


def test_the_mug_turns_freely_only_while_its_handle_is_hidden():
    mug = planner("mug")
    axis = objects.default_config("mug").symmetry.axis_xy
    turned = ESTIMATE @ symmetry.about_axis(np.asarray(2.0), axis)
    np.testing.assert_allclose(mug.plan(turned[None]), mug.plan(ESTIMATE[None]), atol=1e-9)
    seen = mug.plan(turned[None], seen=True)[0]
    assert np.linalg.norm(seen[:2] - mug.plan(ESTIMATE[None], seen=True)[0, :2]) > 0.3


def test_twins_leave_no_yaw_against_their_reference():
    """Against scipy: the relative rotation of a pose's twin to the reference has rz 0 (any turn)
    or |rz| <= pi/2 (half turns), and the twin is the pose turned about its own vertical axis."""
    rng = np.random.default_rng(3)
    poses = error_pose(
        np.concatenate([rng.normal(0, 0.05, (200, 3)), rng.normal(0, 0.05, (200, 2)),
                        rng.uniform(-math.pi, math.pi, (200, 1))], axis=1)
    )  # fmt: skip
    ref = error_pose(np.array([0.0, 0.0, 0.0, 0.03, -0.02, 0.7]))
    for yaw, bound in (("any", 1e-9), ("half_turn", math.pi / 2 + 1e-9)):
        sym = objects.SymmetryConfig(yaw=yaw, axis_xy=(0.01, -0.02))
        twins = symmetry.canonical(poses, sym, ref)
        rel = np.swapaxes(ref[:3, :3], 0, 1) @ twins[:, :3, :3]
        rz = Rotation.from_matrix(rel).as_euler("xyz")[:, 2]
        assert np.all(np.abs(rz) <= bound)
        turn = np.linalg.inv(poses) @ twins  # a rotation about the object's own z through axis_xy
        np.testing.assert_allclose(turn[:, 2, :3], np.broadcast_to([0, 0, 1], (200, 3)), atol=1e-9)
        axis = np.array([0.01, -0.02, 0.0])
        fixed = turn[:, :3, :3] @ axis + turn[:, :3, 3]
        np.testing.assert_allclose(fixed, np.broadcast_to(axis, fixed.shape), atol=1e-9)
    sym = objects.SymmetryConfig(yaw="half_turn")
    assert np.mean(np.abs(symmetry.twin_angles(poses, sym, ref)) > 0) == pytest.approx(0.5, abs=0.1)


def _frames(estimate: np.ndarray, n: int = 3) -> tuple[approach_tracking.Frame, ...]:
    rng = np.random.default_rng(0)
    noise = np.concatenate([rng.normal(0, 0.005, (200, 3)), rng.normal(0, 0.005, (200, 3))], 1)
    samples = estimate @ error_pose(noise)
    return tuple(
        approach_tracking.Frame(2.0 - 0.5 * v, estimate, samples, np.ones(200), 1.0, False)
        for v in range(n)
    )


def test_a_planned_base_inside_the_table_makes_every_policy_wait():
    """Estimated 40 cm further from the robot than the object is, the base would stand in the
    table: BE, VC, GU and Ours all pass their thresholds and all wait, every frame; at the true
    place they all execute at the first frame."""
    box = planner("cracker_box")
    grid = ErrorGrid((0.1, 0.1, 0.1), 0.1, (math.pi / 8, math.pi / 8, math.pi), math.pi / 8)
    accept_all = np.ones(grid.shape, bool)
    methods = policies.PolicyConfig().build()
    scene = experiment_ik.Scene(np.eye(4), 0.0, np.zeros((3, 3)))
    far = np.eye(4)
    far[0, 3] = 0.4
    args = dict(acceptance=accept_all, grid=grid, entropy=(0, 0, 0), seed=0, index=0)
    waited = experiment_ik.decide(box, scene, _frames(far), methods, object_name="box", **args)
    assert box.collides(box.plan(far[None]))[0]
    assert [(r.method, r.view, r.waits) for r in waited] == [(m, 0, 3) for m in methods]
    assert all(min(r.scores) >= methods[r.method].threshold for r in waited)
    went = experiment_ik.decide(box, scene, _frames(np.eye(4)), methods, object_name="box", **args)
    assert [(r.view, r.waits) for r in went] == [(1, 0)] * 4


def test_zero_error_succeeds_from_the_selected_base():
    """The base at the centre of the inverse-reachability region reaches the grasp at zero error;
    the region is bounded by failures and by the table, and its margin is real."""
    cfg = ik.default_config("mug")
    irm_grid = base_selection.ReachabilityConfig(x=(-1.2, -0.3), y=(-0.6, 0.6), step=0.1)
    selected, irm = base_selection.select_base(cfg, irm_grid)
    codes = set(np.unique(irm.codes))
    assert {Outcome.SUCCESS, Outcome.FAILURE, Outcome.INVALID} <= codes
    x, y = selected.task.base_pos
    assert selected.task.base_yaw == pytest.approx(math.atan2(-y, -x))
    errors = np.zeros((3, 6))
    errors[1, 0] = -(irm.margin() + 0.5)  # the base much closer: inside the table
    errors[2, 0] = irm.margin() + 0.5  # much further back: out of reach
    assert list(tasks.simulate(selected, errors)) == [
        Outcome.SUCCESS,
        Outcome.INVALID,
        Outcome.FAILURE,
    ]


def test_the_canonical_true_error_of_an_exact_estimate_is_zero():
    """An estimate equal to a twin of the truth (the bowl turned, the box flipped) has no error in
    the canonical frame, so its execution is the map's zero cell: success."""
    for name, turn in (("bowl", 1.3), ("cracker_box", math.pi), ("mug", -2.0)):
        p = planner(name)
        axis = p.symmetry.axis_xy
        truth = symmetry.about_axis(np.asarray(turn), axis)
        frame = _frames(np.eye(4), 1)[0]
        _, samples, error = experiment_ik.canonical_frame(p, frame, truth)
        np.testing.assert_allclose(error, 0.0, atol=1e-9)
        assert np.abs(np.asarray(sample_errors(np.eye(4), samples))).max() < 0.1
