"""The batch boundary of the grasp task: `jax.jit(jax.vmap(rollout))` for MJX, a process pool for native.

Both simulators follow the `Simulator` protocol of docs/architecture.md: the sweep runner hands them
exactly `batch_size` errors at a time (it pads) and gets uint8 outcome codes back.
"""

import concurrent.futures
import dataclasses
import json
import math
import multiprocessing
import os
from collections.abc import Callable

import jax
import jax.numpy as jp
import mujoco
import numpy as np
from mujoco import mjx

from taskpose_mjx import objects
from taskpose_mjx.scene import build_model, resolve_impl
from taskpose_mjx.tasks import grasp, grasp_native
from taskpose_mjx.tasks.grasp import GraspConfig

Thunk = Callable[[], np.ndarray]


def metadata(cfg: GraspConfig, obj: objects.ObjectModel) -> dict:
    """JSON-safe store attributes of a grasp map: task, object, gripper, `T_ot`, sim."""
    attrs = {
        "task": dataclasses.asdict(cfg.task),
        "object": {
            "name": obj.name,
            "mesh_hash": obj.mesh_hash,
            "mass": float(obj.mass),
            "friction": float(obj.friction),
            "config": dataclasses.asdict(cfg.object),
        },
        "gripper": dataclasses.asdict(cfg.gripper),
        "T_ot": np.asarray(obj.T_og, float).tolist(),
        "sim": dataclasses.asdict(cfg.sim),
    }
    return json.loads(json.dumps(attrs))


def agreement(reference: np.ndarray, other: np.ndarray) -> dict:
    """How well one simulator's outcome codes match a reference's on the same cells.

    Args:
        reference: (n,) uint8 codes of the reference (native MuJoCo).
        other: (n,) codes of the simulator under test.

    Returns:
        `confusion` (4x4 counts, rows reference codes 1..4, columns other), `recall` (per
        reference class among failure, success and unstable that occurs: the fraction the other
        simulator gave the same code) and Cohen's `kappa` over the four codes.
    """
    reference, other = np.asarray(reference, int), np.asarray(other, int)
    c = np.zeros((4, 4), int)
    np.add.at(c, (reference - 1, other - 1), 1)
    n = c.sum()
    chance = (c.sum(0) * c.sum(1)).sum() / n**2
    kappa = (np.trace(c) / n - chance) / (1 - chance) if chance < 1 else 1.0
    recall = {k: float(c[k - 1, k - 1] / c[k - 1].sum()) for k in (1, 2, 3) if c[k - 1].sum()}
    return {"confusion": c, "recall": recall, "kappa": float(kappa)}


def _check_batch(errors: np.ndarray, batch_size: int) -> np.ndarray:
    errors = np.asarray(errors)
    if errors.shape != (batch_size, 6):
        raise ValueError(f"errors must have shape ({batch_size}, 6), got {errors.shape}")
    return errors


class MjxSimulator:
    """MJX rollouts, `jax.jit(jax.vmap(grasp.rollout))` over fixed batches on the default device."""

    def __init__(self, cfg: GraspConfig, obj: objects.ObjectModel | None = None):
        obj = obj if obj is not None else objects.load_object(cfg.object)
        m = build_model(obj, cfg.gripper, cfg.sim)
        self.impl = resolve_impl(cfg.sim.impl)
        self.batch_size = cfg.sim.batch_size
        self._params = grasp.rollout_params(cfg, m, obj.T_og, self.impl, self.batch_size)
        self.steps_per_cell = int(self._params.back.shape[0])
        self._mx = mjx.put_model(m, impl=self.impl)
        self._rollout = jax.jit(jax.vmap(grasp.rollout, in_axes=(None, 0, None)))
        self._metadata = metadata(cfg, obj)

    def dispatch(self, errors: np.ndarray) -> Thunk:
        """Starts simulating (batch_size, 6) errors; the thunk blocks and returns uint8 codes."""
        errors = _check_batch(errors, self.batch_size)
        codes = self._rollout(self._mx, jp.asarray(errors, jp.float32), self._params)
        return lambda: np.asarray(codes, np.uint8)

    def metadata(self) -> dict:
        return self._metadata

    def close(self) -> None:
        pass


_WORKER: tuple | None = None  # (model, data, params) of this pool process


def _init_worker(cfg: GraspConfig, obj: objects.ObjectModel) -> None:
    global _WORKER
    # A worker needs JAX only to build its params: on a GPU host, sixteen workers each opening a
    # CUDA client took the GPU's memory and ran the pool at 20 K env-steps/s on 16 cores.
    jax.config.update("jax_platforms", "cpu")
    m = build_model(obj, cfg.gripper, cfg.sim)
    params = grasp_native.numpy_params(grasp.rollout_params(cfg, m, obj.T_og, "jax"))
    _WORKER = (m, mujoco.MjData(m), params)


def _run_chunk(poses: tuple[np.ndarray, ...]) -> np.ndarray:
    m, d, params = _WORKER
    return grasp_native.run_cells(m, d, poses, params)


class NativeSimulator:
    """Native MuJoCo over a process pool; each worker builds the model once."""

    def __init__(self, cfg: GraspConfig, obj: objects.ObjectModel | None = None):
        obj = obj if obj is not None else objects.load_object(cfg.object)
        m = build_model(obj, cfg.gripper, cfg.sim)
        self._params = grasp.rollout_params(cfg, m, obj.T_og, "jax")
        self.batch_size = cfg.sim.batch_size
        self.steps_per_cell = int(self._params.back.shape[0])
        self.workers = cfg.sim.workers or os.cpu_count() or 1
        # spawn, not fork: the parent has JAX's threads running.
        self._pool = concurrent.futures.ProcessPoolExecutor(
            self.workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_init_worker,
            initargs=(cfg, obj),
        )
        self._metadata = metadata(cfg, obj)

    def dispatch(self, errors: np.ndarray) -> Thunk:
        """Starts simulating (batch_size, 6) errors; the thunk blocks and returns uint8 codes."""
        errors = _check_batch(errors, self.batch_size)
        poses = grasp_native.tool_poses(errors, self._params)
        # A few chunks per worker even out cells that end early or late.
        size = max(1, math.ceil(len(errors) / (4 * self.workers)))
        futures = [
            self._pool.submit(_run_chunk, tuple(a[i : i + size] for a in poses))
            for i in range(0, len(errors), size)
        ]
        return lambda: np.concatenate([f.result() for f in futures]).astype(np.uint8)

    def metadata(self) -> dict:
        return self._metadata

    def close(self) -> None:
        self._pool.shutdown()


def make_simulator(
    cfg: GraspConfig, obj: objects.ObjectModel | None = None
) -> MjxSimulator | NativeSimulator:
    """The simulator of `cfg.sim.backend`.

    Args:
        cfg: the grasp config.
        obj: the loaded object; by default `objects.load_object(cfg.object)`.
    """
    cls = MjxSimulator if cfg.sim.backend == "mjx" else NativeSimulator
    return cls(cfg, obj)


def simulate(
    cfg: GraspConfig, errors: np.ndarray, obj: objects.ObjectModel | None = None
) -> np.ndarray:
    """Outcome codes (n,) uint8 of a list of errors (n, 6), in batches of at most `cfg.sim.batch_size`.

    Args:
        cfg: the grasp config (its `sim` picks the backend).
        errors: (n, 6) errors (tx, ty, tz, rx, ry, rz).
        obj: the loaded object; by default `objects.load_object(cfg.object)`.

    Raises:
        ValueError: if `errors` is not (n, 6).
    """
    errors = np.asarray(errors, np.float64)
    if errors.ndim != 2 or errors.shape[1] != 6 or len(errors) == 0:
        raise ValueError(f"errors must have shape (n, 6) with n > 0, got {errors.shape}")
    batch = min(len(errors), cfg.sim.batch_size)
    sim = make_simulator(
        dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, batch_size=batch)), obj
    )
    try:
        padded = np.concatenate([errors, np.zeros((-len(errors) % batch, 6))])
        thunks = [sim.dispatch(padded[i : i + batch]) for i in range(0, len(padded), batch)]
        return np.concatenate([t() for t in thunks])[: len(errors)]
    finally:
        sim.close()
