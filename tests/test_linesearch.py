"""MJX jax's line search as a `while_loop` (`linesearch.py`) against MJX's own scan, under `vmap`."""

import jax
import jax.numpy as jp
import mujoco
import numpy as np
import pytest
from mujoco import mjx
from mujoco.mjx._src import solver

from taskpose_mjx.sim import linesearch, objects
from taskpose_mjx.sim.scenes import grasp as scene
from taskpose_mjx.sim.tasks import grasp, grasp_native


def _contact_states(name: str, errors: np.ndarray, steps: tuple[int, ...]):
    """Native states of the grasp of each error after each of `steps`, as one batch of MJX data."""
    cfg = grasp.default_config(name)
    obj = objects.load_object(cfg.object)
    m = scene.build_model(obj, cfg.gripper, cfg.sim)
    p = grasp_native.native_params(cfg, m, obj.T_og)
    states = []

    def grab(k, d):
        if k in steps:
            states.append(mjx.put_data(m, d, impl="jax"))

    d = mujoco.MjData(m)
    for cell in zip(*grasp_native.tool_poses(errors, p), strict=True):
        grasp_native.measure(m, d, *cell, p, on_step=grab)
    return m, jax.tree.map(lambda *x: jp.stack(x), *states)


# 12 s on two loaded cores, one compilation of the solver (traced twice in it): slow-marked to
# keep the default suite's time for the two objects' agreement tests, which run the while_loop
# against native MuJoCo.
@pytest.mark.slow
def test_the_while_loop_solves_every_state_of_a_batch_as_the_scan_does():
    """Contact states of four box grasps, each while the pads close on it, after the lift and late
    in the hold: twelve different solves in one batch, whose line searches need not end together."""
    errors = np.array(
        [
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [0.01, -0.01, 0.0, 0.2618, 0.0, 0.5236],
            [-0.02, 0.01, 0.01, -0.2618, 0.2618, 1.309],
            [0.0, 0.02, -0.01, 0.5236, -0.2618, 2.618],
        ]
    )
    m, dx = _contact_states("cracker_box", errors, (300, 420, 700))
    mx = mjx.put_model(m, impl="jax")
    native = np.asarray(dx.qacc)
    # From the unconstrained accelerations rather than native MuJoCo's answer, so that the solver
    # (and its line search) has work to do.
    dx = dx.replace(qacc_warmstart=dx.qacc_smooth)

    def both(d):
        # One program with the solver traced twice, so that one compilation covers the two.
        scan = solver.solve(mx, d)
        with linesearch.while_loop_line_search():
            assert solver._while_loop_scan is not linesearch.SCAN
            loop = solver.solve(mx, d)
        return scan, loop

    # The native constraint rows of each state (`put_data` keeps them), solved by MJX jax.
    want, got = jax.jit(jax.vmap(both))(dx)
    assert solver._while_loop_scan is linesearch.SCAN
    assert np.asarray(dx._impl.contact.dist < 0).any(axis=1).all()  # every state in contact
    for field in ("qacc", "qfrc_constraint"):
        np.testing.assert_array_equal(getattr(got, field), getattr(want, field), err_msg=field)
    # Both reach native MuJoCo's (float64) accelerations from 100-430 away, to within 2e-3.
    correction = np.abs(native - np.asarray(dx.qacc_smooth)).max(axis=1)
    assert correction.min() > 50.0, correction
    np.testing.assert_allclose(np.asarray(got.qacc), native, atol=1e-2)
