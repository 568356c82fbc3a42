"""MJX (impl=jax, impl=warp) against native MuJoCo on the same cells of the cracker box grasp."""

import dataclasses

import jax
import jax.numpy as jp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.outcomes import Outcome
from taskpose_mjx.sim import objects, tasks
from taskpose_mjx.sim.scenes import grasp as scene
from taskpose_mjx.sim.tasks import grasp, grasp_mjx, grasp_native

# Cells of every kind: success, both sides of the closing-axis boundary, a turned and a shifted
# grasp, the 180-degree symmetric grasp, and an invalid pre-grasp.
CELLS = np.array(
    [
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.02, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.02, -0.01, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.2618, 0.0, 0.0],
        [0.01, 0.0, 0.02, 0.0, 0.0, np.pi],
        [0.0, 0.0, 0.3, 0.0, 0.0, 0.0],
    ]
)


def _cfg(**sim) -> grasp.GraspConfig:
    cfg = grasp.default_config("cracker_box")
    return dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, **sim))


def _native(cfg, errors):
    obj = objects.load_object(cfg.object)
    m = scene.build_model(obj, cfg.gripper, cfg.sim)
    p = grasp_native.native_params(cfg, m, obj.T_og)
    poses = grasp_native.tool_poses(errors, p)
    d = mujoco.MjData(m)
    ms = [grasp_native.measure(m, d, *(a[i] for a in poses), p) for i in range(len(errors))]
    return np.array([grasp.classify(x, cfg.task, np) for x in ms]), ms


def _confusion(native, other) -> np.ndarray:
    """Rows: native code 1..4; columns: the other implementation's."""
    c = np.zeros((4, 4), int)
    np.add.at(c, (native - 1, other - 1), 1)
    return c


def test_jax_matches_native_codes_and_measures():
    cfg = _cfg(impl="jax")
    want, ms = _native(cfg, CELLS)
    np.testing.assert_array_equal(np.unique(want), [1, 2, 4])  # the cells cover three outcomes
    obj = objects.load_object(cfg.object)
    m = scene.build_model(obj, cfg.gripper, cfg.sim)
    params = grasp_mjx.device_params(grasp.rollout_params(cfg, m, obj.T_og, "jax", len(CELLS)))
    mx = mjx.put_model(m, impl="jax")
    got = jax.jit(jax.vmap(grasp_mjx.measure, in_axes=(None, 0, None)))(
        mx, jp.asarray(CELLS, jp.float32), params
    )
    codes = np.asarray(jax.vmap(lambda ms: grasp.classify(ms, cfg.task, jp))(got))
    np.testing.assert_array_equal(codes, want)
    lifted = want == Outcome.SUCCESS
    rise_native = np.array([x.rise for x in ms])
    np.testing.assert_allclose(np.asarray(got.rise)[lifted], rise_native[lifted], atol=3e-3)
    touch_native = np.array([x.touch for x in ms])
    np.testing.assert_allclose(np.asarray(got.touch)[lifted], touch_native[lifted], rtol=0.05)


# One MJX compilation at batch 4: 111 s at load 12 (about 80 s idle).
def test_simulate_mjx_matches_its_rollout():
    """`tasks.simulate` pads and batches without changing the outcomes."""
    codes = tasks.simulate(_cfg(impl="jax", batch_size=4), CELLS)
    assert codes.dtype == np.uint8
    np.testing.assert_array_equal(codes, _native(_cfg(), CELLS)[0])


def _mixed_cells(n: int = 200, seed: int = 1) -> np.ndarray:
    """Cells within 3 cm and 15 degrees of the grasp, where outcomes mix (random default-grid
    cells are nearly all failures: agreeing on them shows little)."""
    grid = ErrorGrid(
        t_limits=[0.03] * 3, t_step=0.01, r_limits=[np.radians(15)] * 3, r_step=np.radians(7.5)
    )
    return grid.errors(np.random.default_rng(seed).choice(grid.size, n, replace=False))


def test_jax_agrees_with_native_near_the_grasp():
    """Where outcomes mix, the cells jax gets wrong are knife-edge: a pad landing on the box's top
    edge, or an in-hand turn within a degree of the threshold."""
    errors = _mixed_cells()
    want = _native(_cfg(), errors)[0]
    got = tasks.simulate(_cfg(impl="jax", batch_size=200), errors)
    print("rows native 1..4, columns jax 1..4\n", _confusion(want, got))
    assert len(np.unique(want)) >= 3 and np.mean(got == want) >= 0.95


@pytest.mark.slow  # warp's kernels build on the CPU for minutes
def test_warp_on_cpu_matches_native_on_a_few_cells():
    pytest.importorskip("mujoco_warp")
    cells = CELLS[[0, 1, 5]]
    got = tasks.simulate(_cfg(impl="warp", batch_size=3), cells)
    np.testing.assert_array_equal(got, _native(_cfg(), cells)[0])


@pytest.mark.gpu
def test_warp_agrees_with_native_near_the_grasp():
    pytest.importorskip("mujoco_warp")
    if jax.default_backend() != "gpu":
        pytest.skip("needs an NVIDIA GPU")
    errors = _mixed_cells()
    want = _native(_cfg(), errors)[0]
    got = tasks.simulate(_cfg(impl="warp", batch_size=200), errors)
    print("rows native 1..4, columns warp 1..4\n", _confusion(want, got))
    assert len(np.unique(want)) >= 3 and np.mean(got == want) >= 0.95
