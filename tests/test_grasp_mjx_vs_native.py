"""MJX (impl=jax, impl=warp) against native MuJoCo on stratified cells where outcomes mix.

The cells of `tests/data/agreement/<object>.json` were drawn by `benchmarks/physics.py scan` and
`select` (native MuJoCo, near the grasp): at least 20 native cells of each of failure, success and
unstable per object, and a few invalid ones. The tests simulate them again natively (so a physics
change that empties a class fails loudly instead of weakening the test) and with MJX, and compare
per-class recall and Cohen's kappa against the design's bar (recall >= 0.9, kappa >= 0.85).
"""

import dataclasses
import json
import shutil
from pathlib import Path

import jax
import jax.numpy as jp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from taskpose_mjx.outcomes import Outcome
from taskpose_mjx.sim import objects, tasks
from taskpose_mjx.sim.agreement import agreement
from taskpose_mjx.sim.scenes import grasp as scene
from taskpose_mjx.sim.tasks import grasp, grasp_mjx, grasp_native

AGREEMENT = Path(__file__).resolve().parent / "data" / "agreement"
YCB = Path(__file__).resolve().parents[2] / "shared" / "ycb"
COACD_CACHE = Path(__file__).resolve().parent / "data" / "coacd"
# impl=jax compiles for minutes on multi-hull objects on 2 CPU cores and runs a stratified set in
# about nine minutes: the slow set runs the one-hull box and the four-hull mustard bottle; the GPU
# runs all five real meshes with warp.
JAX_OBJECTS = ("cracker_box", "mustard_bottle")
MIN_PER_CLASS = 20
CLASSES = (Outcome.FAILURE, Outcome.SUCCESS, Outcome.UNSTABLE)


def _cfg(name: str, real: bool = False, **sim) -> grasp.GraspConfig:
    cfg = grasp.default_config(name)
    if real:
        mesh = YCB / objects.YCB_IDS[name] / "textured.obj"
        if not mesh.exists():
            pytest.skip(f"{mesh} is missing (the real YCB meshes live in ../shared/ycb/)")
        cfg = dataclasses.replace(cfg, object=dataclasses.replace(cfg.object, mesh=str(mesh)))
    return dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, **sim))


def _cells(name: str, real: bool = False) -> np.ndarray:
    path = AGREEMENT / f"{name}{'_real' if real else ''}.json"
    return np.asarray(json.loads(path.read_text())["errors"], float)


def _native(cfg: grasp.GraspConfig, errors: np.ndarray) -> np.ndarray:
    return _native_measures(cfg, errors)[0]


def _native_measures(cfg: grasp.GraspConfig, errors: np.ndarray):
    obj = objects.load_object(cfg.object)
    m = scene.build_model(obj, cfg.gripper, cfg.sim)
    p = grasp_native.native_params(cfg, m, obj.T_og)
    poses = grasp_native.tool_poses(errors, p)
    d = mujoco.MjData(m)
    ms = [grasp_native.measure(m, d, *(a[i] for a in poses), p) for i in range(len(errors))]
    return np.array([grasp.classify(x, cfg.task, np) for x in ms], np.uint8), ms


def test_agreement_statistics_against_hand_counts():
    native = np.array([1] * 10 + [2] * 10 + [3] * 10)
    other = native.copy()
    other[0], other[10:12] = 2, 3  # one failure read as success, two successes as unstable
    a = agreement(native, other)
    assert a["recall"] == {1: 0.9, 2: 0.8, 3: 1.0}
    # observed 27/30; chance (9*10 + 9*10 + 12*10) / 900 = 1/3 -> kappa = (0.9 - 1/3) / (2/3)
    assert a["kappa"] == pytest.approx(0.85)
    assert agreement(native, np.ones(30, int))["kappa"] == pytest.approx(0.0)


def _check(native: np.ndarray, got: np.ndarray, label: str) -> None:
    a = agreement(native, got)
    print(f"\n{label}: recall {a['recall']}, kappa {a['kappa']:.3f}")
    print("rows native 1..4, columns MJX 1..4\n", a["confusion"])
    counts = np.bincount(native, minlength=5)
    assert all(counts[k] >= MIN_PER_CLASS for k in CLASSES), (
        f"{label}: the stored cells no longer hold {MIN_PER_CLASS} native cells of each class "
        f"({counts[1:].tolist()}); rerun benchmarks/physics.py scan and select"
    )
    assert min(a["recall"].values()) >= 0.9 and a["kappa"] >= 0.85, a


# Clear cells of the cracker box: the nominal grasp (success), a 2 cm closing-axis error (a pad on
# the top: the protective stop, failure) and a pre-grasp inside the table (invalid).
CLEAR_CELLS = np.array(
    [
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.02, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.3, 0.0, 0.0, 0.0],
    ]
)


def test_jax_matches_native_codes_and_measures_on_clear_cells():
    """A quick check of the rollout itself: codes, the object's rise and the pad forces."""
    cfg = _cfg("cracker_box", impl="jax")
    want, ms = _native_measures(cfg, CLEAR_CELLS)
    np.testing.assert_array_equal(want, [Outcome.SUCCESS, Outcome.FAILURE, Outcome.INVALID])
    obj = objects.load_object(cfg.object)
    m = scene.build_model(obj, cfg.gripper, cfg.sim)
    n = len(CLEAR_CELLS)
    params = grasp_mjx.device_params(grasp.rollout_params(cfg, m, obj.T_og, "jax", n))
    got = jax.jit(jax.vmap(grasp_mjx.measure, in_axes=(None, 0, None)))(
        mjx.put_model(m, impl="jax"), jp.asarray(CLEAR_CELLS, jp.float32), params
    )
    codes = np.asarray(jax.vmap(lambda x: grasp.classify(x, cfg.task, jp))(got))
    np.testing.assert_array_equal(codes, want)
    lifted = want == Outcome.SUCCESS
    rise = np.array([x.rise for x in ms])
    np.testing.assert_allclose(np.asarray(got.rise)[lifted], rise[lifted], atol=3e-3)
    touch = np.array([x.touch for x in ms])
    np.testing.assert_allclose(np.asarray(got.touch)[lifted], touch[lifted], rtol=0.05)
    assert bool(np.asarray(got.stopped)[1]) and ms[1].stopped  # the pad on the top: a stop


@pytest.mark.slow
@pytest.mark.parametrize("name", JAX_OBJECTS)
def test_jax_agrees_with_native_on_stratified_cells(name):
    errors = _cells(name)
    native = _native(_cfg(name), errors)
    got = tasks.simulate(_cfg(name, impl="jax", batch_size=len(errors)), errors)
    _check(native, got, f"{name} jax")


@pytest.mark.slow
def test_simulate_mjx_pads_and_batches_without_changing_outcomes():
    errors = _cells("cracker_box")[::8]
    one = tasks.simulate(_cfg("cracker_box", impl="jax", batch_size=len(errors)), errors)
    padded = tasks.simulate(_cfg("cracker_box", impl="jax", batch_size=4), errors)
    assert padded.dtype == np.uint8
    np.testing.assert_array_equal(padded, one)


@pytest.mark.slow
def test_warp_on_cpu_matches_native_on_a_few_cells():
    pytest.importorskip("mujoco_warp")
    cells = _cells("cracker_box")[::16]
    got = tasks.simulate(_cfg("cracker_box", impl="warp", batch_size=len(cells)), cells)
    np.testing.assert_array_equal(got, _native(_cfg("cracker_box"), cells))


@pytest.mark.gpu
@pytest.mark.parametrize("name", objects.PROCEDURAL_OBJECTS)
def test_warp_agrees_with_native_on_real_meshes(name, tmp_path, monkeypatch):
    pytest.importorskip("mujoco_warp")
    if jax.default_backend() != "gpu":
        pytest.skip("needs an NVIDIA GPU")
    shutil.copytree(COACD_CACHE, tmp_path / "coacd")
    monkeypatch.setenv("TASKPOSE_CACHE", str(tmp_path / "coacd"))
    errors = _cells(name, real=True)
    native = _native(_cfg(name, real=True), errors)
    got = tasks.simulate(_cfg(name, real=True, impl="warp", batch_size=len(errors)), errors)
    _check(native, got, f"{name} (real) warp")
