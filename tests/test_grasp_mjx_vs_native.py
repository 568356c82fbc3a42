"""MJX (impl=jax, impl=warp) against native MuJoCo on stratified cells where outcomes mix.

The cells of `tests/data/agreement/<object>.json` were drawn by `benchmarks/physics.py scan` and
`select` (native MuJoCo, near the grasp): at least 20 native cells of each of failure, success and
unstable per object, and a few invalid ones. The tests simulate them again natively (so a physics
change that empties a class fails loudly instead of weakening the test) and with MJX, and compare
per-class recall and Cohen's kappa against the design's bar (recall >= 0.9, kappa >= 0.85).
"""

import dataclasses
import io
import json
import os
import shutil
import subprocess
import sys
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
# The five real meshes: ../shared/ycb beside the checkout, or where TASKPOSE_YCB says (a GPU host).
YCB = Path(os.environ.get("TASKPOSE_YCB", Path(__file__).resolve().parents[2] / "shared" / "ycb"))
COACD_CACHE = Path(__file__).resolve().parent / "data" / "coacd"
# impl=jax compiles for minutes on multi-hull objects on 2 CPU cores: 20 cells per class of the
# one-hull box and of the four-hull mustard bottle (default suite), the whole stored sets (24 per
# class, slow), the GPU all five real meshes with warp.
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
    ms = grasp_native.measure_cells(m, mujoco.MjData(m), errors, p)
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


def _jax_measures(cfg: grasp.GraspConfig, errors: np.ndarray):
    """MJX jax's measures of `errors` in one compiled batch, and their outcome codes."""
    obj = objects.load_object(cfg.object)
    m = scene.build_model(obj, cfg.gripper, cfg.sim)
    params = grasp_mjx.device_params(grasp.rollout_params(cfg, m, obj.T_og, "jax", len(errors)))
    got = jax.jit(jax.vmap(grasp_mjx.measure, in_axes=(None, 0, None)))(
        mjx.put_model(m, impl="jax"), jp.asarray(errors, jp.float32), params
    )
    return got, np.asarray(jax.vmap(lambda x: grasp.classify(x, cfg.task, jp))(got))


def _small_set(name: str):
    """The first `MIN_PER_CLASS` stored cells of each class as native MuJoCo simulates them now
    (fewer where a class has fewer), with their codes and native measures."""
    errors = _cells(name)
    codes, ms = _native_measures(_cfg(name), errors)
    take = np.concatenate([np.flatnonzero(codes == k)[:MIN_PER_CLASS] for k in CLASSES])
    return errors[take], codes[take], [ms[i] for i in take]


# Each object's jax side runs in a process of its own (tests/jax_small_set.py), all at once: a
# compilation or a rollout runs on one thread, so one object after the other leaves a core idle.
# The bottle's rollout is the longest part (CPU seconds: the box 8 tracing, 30 compiling, 18
# rolling out; the bottle 12, 45, 97), so its batch is split over two XLA CPU devices.
SMALL_SET_DEVICES = {"cracker_box": 1, "mustard_bottle": 2}
SMALL_SET_SCRIPT = Path(__file__).resolve().parent / "jax_small_set.py"


@pytest.fixture(scope="module")
def small_sets(request, tmp_path_factory):
    """For each object whose small-set test runs: its native cells, codes and measures, and the
    process that simulates them with MJX jax (started before the native runs, to compile meanwhile)."""
    names = [
        item.callspec.params["name"]
        for item in request.session.items
        if item.originalname == "test_jax_agrees_with_native_on_small_stratified_sets"
    ]
    cells = len(CLASSES) * MIN_PER_CLASS
    out, procs = tmp_path_factory.mktemp("small_sets"), {}
    for name in names:
        env = dict(os.environ)
        flags = [f for f in env.get("XLA_FLAGS", "").split() if "device_count" not in f]
        flags.append(f"--xla_force_host_platform_device_count={SMALL_SET_DEVICES[name]}")
        env.update(XLA_FLAGS=" ".join(flags), JAX_PLATFORMS="cpu")
        command = [sys.executable, str(SMALL_SET_SCRIPT), name, str(cells), str(out / name)]
        with open(out / f"{name}.log", "wb") as log:
            procs[name] = subprocess.Popen(
                command, env=env, stdin=subprocess.PIPE, stdout=log, stderr=subprocess.STDOUT
            )
    sets = {}
    try:
        for name, proc in procs.items():
            errors, want, ms = _small_set(name)
            buffer = io.BytesIO()
            # Padded to the compiled batch with the first cell; its copies are dropped below.
            np.save(buffer, np.concatenate([errors, np.repeat(errors[:1], cells - len(errors), 0)]))
            proc.stdin.write(buffer.getvalue())
            proc.stdin.close()
            sets[name] = (errors, want, ms, proc, out / f"{name}.npz")
        yield sets
    finally:
        for proc in procs.values():
            proc.kill()
            proc.wait()


def _jax_small_set(sets: dict, name: str):
    errors, want, ms, proc, path = sets[name]
    proc.wait(timeout=1800)
    log = path.with_suffix(".log").read_text()
    assert proc.returncode == 0, log[-3000:]
    print("\n" + log.strip().splitlines()[-1])
    got = dict(np.load(path))
    return errors, want, ms, {k: v[: len(errors)] for k, v in got.items()}


# 60 cells of 738 steps per object, the box's and the bottle's at once (`small_sets`): 223 CPU s
# for the two, 236 s wall on the 2-core machine at load 6.5 (the box's alone took about 70 CPU s).
@pytest.mark.parametrize("name", JAX_OBJECTS)
def test_jax_agrees_with_native_on_small_stratified_sets(name, small_sets):
    """20 native cells of each of failure, success and unstable: per-class recall >= 0.9 and
    kappa >= 0.85; on the cells both call a success, the object's rise and the pad forces agree."""
    errors, want, ms, got = _jax_small_set(small_sets, name)
    counts = np.bincount(want, minlength=5)
    assert all(counts[k] >= MIN_PER_CLASS for k in CLASSES), (
        f"{name}: the stored cells no longer hold {MIN_PER_CLASS} native cells of each class "
        f"({counts[1:].tolist()}); rerun benchmarks/physics.py scan and select"
    )
    codes = got["codes"]
    both = (want == Outcome.SUCCESS) & (codes == Outcome.SUCCESS)
    assert both.sum() >= MIN_PER_CLASS // 2
    rise = np.array([x.rise for x in ms])
    np.testing.assert_allclose(got["rise"][both], rise[both], atol=3e-3)
    touch = np.array([x.touch for x in ms])[both]
    # Where the object tips in the grip and loads one pad more than the other, friction locks part
    # of the squeeze in, and its split between the pads depends on the path (a box cell: 52/86 N
    # native, 53/93 N jax): every reading within 10 %, and the typical one within 1 %.
    rel = np.abs(got["touch"][both] - touch) / touch
    assert rel.max() <= 0.10 and np.median(rel) <= 0.01, rel
    _check(want, codes, f"{name} jax, {len(errors)} cells")


@pytest.mark.slow
@pytest.mark.parametrize("name", JAX_OBJECTS)
def test_jax_agrees_with_native_on_stratified_cells(name):
    errors = _cells(name)
    native = _native(_cfg(name), errors)
    got = tasks.simulate(_cfg(name, impl="jax", batch_size=len(errors)), errors)
    _check(native, got, f"{name} jax")


@pytest.mark.slow  # one compilation of the four-hull bracket and 13 cells: about 100 s
def test_jax_agrees_with_native_on_the_one_pad_lift(tmp_path, monkeypatch):
    """The named one-pad case (test_grasp.py's slotted bracket, wedged on the left finger against
    the palm): jax lifts it as native MuJoCo does, on the left pad alone, and calls it a failure."""
    from test_grasp import bracket_config

    monkeypatch.setenv("TASKPOSE_CACHE", str(tmp_path / "coacd"))
    cfg = bracket_config(tmp_path / "bracket.obj")
    errors = np.zeros((13, 6))
    for i, (axis, sign) in enumerate((a, s) for a in range(6) for s in (-1, 1)):
        errors[i + 1, axis] = sign * (0.0005 if axis < 3 else np.radians(0.5))
    want, ms = _native_measures(cfg, errors)
    got, codes = _jax_measures(cfg, errors)
    np.testing.assert_array_equal(want, Outcome.FAILURE)
    np.testing.assert_array_equal(codes, want)
    touch = np.asarray(got.touch)
    assert np.all(touch[:, 1] == 0.0) and np.all(touch[:, 0] > 10 * cfg.task.touch_min), touch
    np.testing.assert_allclose(touch[:, 0], [x.touch[0] for x in ms], rtol=0.1)
    np.testing.assert_allclose(np.asarray(got.rise), [x.rise for x in ms], atol=3e-3)
    assert not np.asarray(got.stopped).any()


@pytest.mark.slow  # one compilation of the 16-hull mug at 1 ms and 2 cells: about 130 s
def test_jax_agrees_with_native_on_the_mug_hung_from_one_finger():
    """The named one-pad case on the mug stand-in (test_grasp.py's `MUG_HOOK`, hung by its handle
    from the right fingertip): jax hangs it from the right pad alone too and calls it a failure;
    the nominal grasp, the control, is a success in both."""
    from test_grasp import MUG_HOOK

    cfg = grasp.default_config("mug")
    errors = np.stack([MUG_HOOK[False], np.zeros(6)])
    want, ms = _native_measures(cfg, errors)
    got, codes = _jax_measures(cfg, errors)
    np.testing.assert_array_equal(want, [Outcome.FAILURE, Outcome.SUCCESS])
    np.testing.assert_array_equal(codes, want)
    touch = np.asarray(got.touch)[0]
    assert touch[0] == 0.0 and cfg.task.touch_min < touch[1] < 3.0, touch  # about its 1.16 N
    np.testing.assert_allclose(np.asarray(got.rise)[0], ms[0].rise, atol=5e-3)
    assert not np.asarray(got.stopped).any()


@pytest.mark.slow
def test_simulate_mjx_pads_and_batches_without_changing_outcomes():
    errors = _cells("cracker_box")[::8]
    one = tasks.simulate(_cfg("cracker_box", impl="jax", batch_size=len(errors)), errors)
    padded = tasks.simulate(_cfg("cracker_box", impl="jax", batch_size=4), errors)
    assert padded.dtype == np.uint8
    np.testing.assert_array_equal(padded, one)


@pytest.mark.slow
@pytest.mark.gpu  # a warp test, though it runs on the CPU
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
