"""Command-line entry points: `taskpose-sweep`, `taskpose-render`, `taskpose-evaluate` (Hydra) and
`taskpose-score`.

This is the only module that sees Hydra. Each app turns its `DictConfig` into plain containers once,
validates them and builds the frozen task config and the `ErrorGrid` before anything is simulated or
jitted; a bad config ends the process with a one-line message and exit status 2. The apps dispatch
on the task protocol (`sim/tasks/__init__.py`): a task without a decision experiment or without
anything to draw is refused by `taskpose-evaluate` or `taskpose-render` in the same way.
"""

import argparse
import dataclasses
import importlib
import os
import sys
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.sim import tasks
from taskpose_mjx.sim.sweep import RandomizeConfig, physics_draws

TASK_KEYS = ("task", "object", "gripper", "sim")
GRID_KEYS = ("t_limits", "t_step", "r_limits", "r_step")
SWEEP_KEYS = frozenset({*TASK_KEYS, "grid", "store", "progress"})
RENDER_KEYS = frozenset({*SWEEP_KEYS, "error", "out_dir", "width", "height"})
EXIT_BAD_CONFIG = 2


class ConfigError(ValueError):
    """A command-line configuration that cannot be run."""


@dataclasses.dataclass(frozen=True)
class SweepJob:
    """Everything `taskpose-sweep` needs, validated.

    Attributes:
      task: the task (`tasks.get(name)`), providing `make_simulator`.
      task_config: its frozen config.
      grid: the error grid.
      store: the store path.
      progress: whether to show a progress bar.
      randomize: the physics draws (`sim.randomize`).
      draw_configs: the task config of each draw, the nominal one first (one when not randomised).
    """

    task: tasks.Task
    task_config: Any
    grid: ErrorGrid
    store: Path
    progress: bool
    randomize: RandomizeConfig
    draw_configs: list


def grid_from_dict(d: Mapping) -> ErrorGrid:
    """Builds the grid of a `grid` config node, refusing unknown or missing keys.

    Raises:
      ConfigError: naming the offending key or value.
    """
    if not isinstance(d, Mapping):
        raise ConfigError(f"grid must be a mapping of {', '.join(GRID_KEYS)}, got {d!r}")
    unknown = sorted(set(d) - set(GRID_KEYS))
    missing = [k for k in GRID_KEYS if k not in d]
    if unknown or missing:
        raise ConfigError(
            f"grid: unknown keys {unknown}, missing keys {missing} (expected {list(GRID_KEYS)})"
        )
    try:
        return ErrorGrid(**{k: d[k] for k in GRID_KEYS})
    except (TypeError, ValueError) as e:
        raise ConfigError(f"grid: {e}") from None


def _randomize(d: Mapping) -> tuple[dict, RandomizeConfig]:
    # `sim.randomize` belongs to the runner, not to the task's physics config.
    sim = dict(d.get("sim") or {})
    r = sim.pop("randomize", None) or {}
    names = {f.name for f in dataclasses.fields(RandomizeConfig)}
    if not isinstance(r, Mapping) or set(r) - names:
        raise ConfigError(
            f"sim.randomize: unknown keys {sorted(set(r) - names)} (expected {sorted(names)})"
        )
    try:
        return {**d, "sim": sim}, RandomizeConfig(**r)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"sim.randomize: {e}") from None


def _task(name: str) -> tasks.Task:
    try:
        return tasks.get(name)
    except ValueError as e:
        raise ConfigError(str(e)) from None


def _task_config(d: Mapping, task_name: str) -> tuple[tasks.Task, Any]:
    d, _ = _randomize(d)
    task = _task(task_name)
    try:
        return task, task.config_from_dict({k: d[k] for k in TASK_KEYS})
    except (KeyError, TypeError, ValueError) as e:
        raise ConfigError(f"{type(e).__name__}: {e}") from None


def _check_keys(d: Mapping, allowed: frozenset) -> None:
    unknown = sorted(set(d) - allowed)
    missing = sorted(allowed - set(d) - {"progress"})
    if unknown or missing:
        raise ConfigError(f"config: unknown top-level keys {unknown}, missing {missing}")


def sweep_job(d: Mapping, task_name: str) -> SweepJob:
    """Validates a resolved `taskpose-sweep` config and converts it to frozen objects.

    Args:
      d: the resolved config as plain containers (keys task, object, gripper, sim, grid, store and
        optionally progress).
      task_name: the selected task (the Hydra choice of the `task` group).

    Returns:
      The job.

    Raises:
      ConfigError: on a typo in a key, a missing key, or an invalid value (e.g. a negative step or a
        limit that is not a multiple of its step).
    """
    _check_keys(d, SWEEP_KEYS)
    grid = grid_from_dict(d["grid"])
    _, randomize = _randomize(d)
    task, task_config = _task_config(d, task_name)
    try:
        configs, _ = physics_draws(task_config, randomize)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    progress = bool(d.get("progress", True))
    return SweepJob(task, task_config, grid, Path(d["store"]), progress, randomize, configs)


def _fail(prog: str, e: Exception) -> None:
    message = " ".join(str(e).split())
    print(f"{prog}: error: {message}", file=sys.stderr)
    sys.exit(EXIT_BAD_CONFIG)


def _resolved(cfg: Any) -> tuple[dict, str]:
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import OmegaConf

    d = OmegaConf.to_container(cfg, resolve=True)
    return d, HydraConfig.get().runtime.choices["task"]


def _sweep_app(cfg: Any) -> None:
    from taskpose_mjx.core.acceptance_map import (
        AcceptanceMapError,
        check_resumable,
        open_acceptance,
    )
    from taskpose_mjx.sim.sweep import outcome_config, run_sweep

    try:
        job = sweep_job(*_resolved(cfg))
        # Refuse a store that cannot be resumed before a simulator is built or compiled.
        config = outcome_config(job.grid, job.task.resolve_config(job.task_config), job.randomize)
        resuming = check_resumable(job.store, config)
    except Exception as e:  # noqa: BLE001 - any config failure becomes the one-line message
        _fail("taskpose-sweep", e)
    if resuming and open_acceptance(job.store).complete == 1.0:
        print(f"{job.store}: complete, nothing to simulate ({job.grid.size} cells)")
        return
    simulators = []
    try:
        for draw in job.draw_configs:
            simulators.append(job.task.make_simulator(draw))
        summary = run_sweep(
            job.store,
            job.grid,
            simulators if job.randomize.active else simulators[0],
            randomize=job.randomize,
            progress=job.progress,
        )
    except AcceptanceMapError as e:
        _fail("taskpose-sweep", e)
    finally:
        for simulator in simulators:
            simulator.close()
    print(f"{job.store}: {summary.line()}")


def render_job(d: Mapping, task_name: str) -> tuple[tasks.Task, Any, np.ndarray]:
    """Validates a resolved `taskpose-render` config: the task, its config and the cell's error.

    Raises:
      ConfigError: on a bad key or value, or when the task has nothing to render.
    """
    _check_keys(d, RENDER_KEYS)
    error = np.asarray(d["error"], dtype=float)
    if error.shape != (6,) or not np.all(np.isfinite(error)):
        raise ConfigError(
            f"error must be six finite numbers (tx, ty, tz, rx, ry, rz), got {d['error']}"
        )
    task, task_config = _task_config(d, task_name)
    if task.render is None:
        raise ConfigError(f"task {task.name!r} has nothing to render; {_tasks_with('render')}")
    return task, task_config, error


def _render_app(cfg: Any) -> None:
    try:
        d, task_name = _resolved(cfg)
        task, task_config, error = render_job(d, task_name)
    except Exception as e:  # noqa: BLE001 - any config failure becomes the one-line message
        _fail("taskpose-render", e)
    paths = task.render(
        task_config, error, Path(d["out_dir"]), width=int(d["width"]), height=int(d["height"])
    )
    print(f"wrote {len(paths)} images to {d['out_dir']}")


def _tasks_with(hook: str) -> str:
    have = [n for n in tasks.names() if getattr(tasks.get(n), hook) is not None]
    return f"tasks that have one: {', '.join(have) or 'none'}"


def evaluate_job(d: Mapping, task_name: str) -> tuple[ModuleType, Any]:
    """Validates a resolved `taskpose-evaluate` config: the task's experiment module and config.

    Args:
      d: the resolved config without its `task` node (the experiment's keys,
        `conf/experiment/<task>.yaml`).
      task_name: the selected task.

    Raises:
      ConfigError: when the task has no decision experiment, or on a bad key or value.
    """
    task = _task(task_name)
    if task.experiment is None:
        raise ConfigError(
            f"task {task.name!r} has no decision experiment; {_tasks_with('experiment')}"
        )
    experiment = importlib.import_module(task.experiment)
    try:
        return experiment, experiment.config_from_dict(d)
    except (TypeError, ValueError) as e:
        raise ConfigError(str(e)) from None


def _evaluate_app(cfg: Any) -> None:
    try:
        d, task_name = _resolved(cfg)
        del d["task"]  # the experiments build their task configs per object
        experiment, config = evaluate_job(d, task_name)
    except Exception as e:  # noqa: BLE001 - any config failure becomes the one-line message
        _fail("taskpose-evaluate", e)
    print(experiment.report(experiment.run(config)))


def _hydra_main(app: Any, config_name: str) -> None:
    import hydra

    # An absolute file path: the package's conf/ is data, not an importable module.
    conf = str(resources.files("taskpose_mjx.conf"))
    hydra.main(version_base=None, config_path=conf, config_name=config_name)(app)()


def sweep_main() -> None:
    """`taskpose-sweep`: simulate a grid into an acceptance map (Hydra overrides as arguments)."""
    _hydra_main(_sweep_app, "config")


def render_main() -> None:
    """`taskpose-render`: PNG frames of one rollout, e.g. `taskpose-render object=mug error=[...]`."""
    if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
        # Headless: GLFW cannot open a context; mujoco reads MUJOCO_GL when it is first imported.
        os.environ.setdefault("MUJOCO_GL", "egl")
    _hydra_main(_render_app, "render")


def evaluate_main() -> None:
    """`taskpose-evaluate [task=ik] [mode=synthetic]`: the decision experiment (BE, VC, GU, Ours)
    on the perception loop (or the synthetic tracker), tables and plots."""
    if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
        # Headless: the perception loop renders offscreen; mujoco reads MUJOCO_GL on import.
        gl = "egl" if Path("/dev/nvidia0").exists() else "osmesa"
        os.environ.setdefault("MUJOCO_GL", gl)
        os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
    _hydra_main(_evaluate_app, "evaluate")


def example_distribution_path(name: str = "cracker_box") -> Path:
    """Path of a bundled example pose distribution (npz with estimate, samples, weights)."""
    return Path(str(resources.files("taskpose_mjx.assets") / "examples" / f"{name}.npz"))


def load_distribution(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Reads `estimate (4, 4)`, `samples (N, 4, 4)` and optional `weights (N,)` from an npz file.

    Raises:
      ValueError: when the file lacks `estimate` or `samples`.
    """
    with np.load(path) as f:
        missing = [k for k in ("estimate", "samples") if k not in f]
        if missing:
            raise ValueError(f"{path} lacks {missing} (has {sorted(f.files)})")
        weights = f["weights"] if "weights" in f else None
        return f["estimate"], f["samples"], weights


ROTATION_SET_KEYS = ("estimate", "rotations", "rotation_probs", "translations")


def load_rotation_set(path: str | Path) -> tuple[np.ndarray, ...]:
    """Reads `estimate`, `rotations (R, 3, 3)`, `rotation_probs (R,) or (T, R)`, `translations
    (T, 3)` and optional `translation_weights (T,)` from an npz file (the factored scorer's form).

    Raises:
      ValueError: when the file lacks one of the four required arrays.
    """
    with np.load(path) as f:
        missing = [k for k in ROTATION_SET_KEYS if k not in f]
        if missing:
            raise ValueError(f"{path} lacks {missing} (has {sorted(f.files)})")
        weights = f["translation_weights"] if "translation_weights" in f else None
        return (*(f[k] for k in ROTATION_SET_KEYS), weights)


def score_main(argv: list[str] | None = None) -> None:
    """`taskpose-score STORE (DIST.npz | --example) [--p-thres X] [--no-unstable]`."""
    parser = argparse.ArgumentParser(
        prog="taskpose-score",
        description="Print P(success) of a pose distribution against an acceptance map.",
    )
    parser.add_argument("store", type=Path, help="acceptance map (Zarr store directory)")
    parser.add_argument(
        "dist",
        type=Path,
        nargs="?",
        help="npz with estimate, samples[, weights], or with estimate, rotations, rotation_probs, "
        "translations[, translation_weights] (a rotation set, scored factored)",
    )
    parser.add_argument(
        "--example", action="store_true", help="use the bundled cracker-box example distribution"
    )
    parser.add_argument("--p-thres", type=float, default=0.0, help="drop cells with P <= this")
    parser.add_argument(
        "--no-unstable", action="store_true", help="do not count unstable successes (code 3)"
    )
    args = parser.parse_args(argv)
    if (args.dist is None) == (not args.example):
        parser.error("give either DIST.npz or --example")
    from taskpose_mjx.core.acceptance_map import open_acceptance
    from taskpose_mjx.core.rotation_set import success_probability_rotation_set
    from taskpose_mjx.core.success_probability import success_probability

    try:
        amap = open_acceptance(args.store)
        path = example_distribution_path() if args.example else args.dist
        acceptance = amap.acceptance(count_unstable=not args.no_unstable)
        with np.load(path) as f:
            factored = "rotations" in f
        if factored:
            dist = load_rotation_set(path)
            p = success_probability_rotation_set(acceptance, amap.grid, *dist, args.p_thres)
        else:
            estimate, samples, weights = load_distribution(path)
            p = success_probability(
                acceptance, amap.grid, estimate, samples, weights, p_thres=args.p_thres
            )
    except (OSError, ValueError) as e:
        _fail("taskpose-score", e)
    if amap.complete < 1.0:
        print(
            f"taskpose-score: warning: {args.store} is {amap.complete:.1%} computed; "
            "cells not computed count as failure",
            file=sys.stderr,
        )
    print(f"P(success) = {float(p):.4f}")
