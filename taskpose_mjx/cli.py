"""Command-line entry points: `taskpose-sweep`, `taskpose-render` (Hydra) and `taskpose-score`.

This is the only module that sees Hydra. Each app turns its `DictConfig` into plain containers once,
validates them and builds the frozen task config and the `ErrorGrid` before anything is simulated or
jitted; a bad config ends the process with a one-line message and exit status 2.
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

from taskpose_mjx.grid import ErrorGrid
from taskpose_mjx.sweep import RandomizeConfig, physics_draws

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
      task_module: the task module (`taskpose_mjx.tasks.<task>`), providing `make_simulator`.
      task_config: its frozen config.
      grid: the error grid.
      store: the store path.
      progress: whether to show a progress bar.
      randomize: the physics draws (`sim.randomize`).
      draw_configs: the task config of each draw, the nominal one first (one when not randomised).
    """

    task_module: ModuleType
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


def _task_config(d: Mapping, task_name: str) -> tuple[ModuleType, Any]:
    d, _ = _randomize(d)
    try:
        module = importlib.import_module(f"taskpose_mjx.tasks.{task_name}")
    except ModuleNotFoundError:
        raise ConfigError(
            f"task {task_name!r} has no module taskpose_mjx.tasks.{task_name}"
        ) from None
    try:
        return module, module.config_from_dict({k: d[k] for k in TASK_KEYS})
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
    module, task_config = _task_config(d, task_name)
    try:
        configs, _ = physics_draws(task_config, randomize)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    progress = bool(d.get("progress", True))
    return SweepJob(module, task_config, grid, Path(d["store"]), progress, randomize, configs)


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
    from taskpose_mjx.acceptance_map import AcceptanceMapError, check_resumable, open_acceptance
    from taskpose_mjx.sweep import outcome_config, run_sweep

    try:
        job = sweep_job(*_resolved(cfg))
        # Refuse a store that cannot be resumed before a simulator is built or compiled.
        config = outcome_config(job.grid, job.task_config, job.randomize)
        resuming = check_resumable(job.store, config)
    except Exception as e:  # noqa: BLE001 - any config failure becomes the one-line message
        _fail("taskpose-sweep", e)
    if resuming and open_acceptance(job.store).complete == 1.0:
        print(f"{job.store}: complete, nothing to simulate ({job.grid.size} cells)")
        return
    simulators = []
    try:
        for draw in job.draw_configs:
            simulators.append(job.task_module.make_simulator(draw))
        summary = run_sweep(
            job.store,
            job.grid,
            simulators if job.randomize.active else simulators[0],
            job.task_config,
            randomize=job.randomize,
            progress=job.progress,
        )
    except AcceptanceMapError as e:
        _fail("taskpose-sweep", e)
    finally:
        for simulator in simulators:
            simulator.close()
    print(f"{job.store}: {summary.line()}")


def _render_app(cfg: Any) -> None:
    try:
        d, task_name = _resolved(cfg)
        _check_keys(d, RENDER_KEYS)
        error = np.asarray(d["error"], dtype=float)
        if error.shape != (6,) or not np.all(np.isfinite(error)):
            raise ConfigError(
                f"error must be six finite numbers (tx, ty, tz, rx, ry, rz), got {d['error']}"
            )
        _, task_config = _task_config(d, task_name)
    except Exception as e:  # noqa: BLE001 - any config failure becomes the one-line message
        _fail("taskpose-render", e)
    from taskpose_mjx.render import render_rollout

    frames = render_rollout(
        task_config, error, Path(d["out_dir"]), width=int(d["width"]), height=int(d["height"])
    )
    print(f"wrote {len(frames)} frames to {d['out_dir']}")


# Keys of conf/evaluate.yaml that the IK experiment shares; the rest configure the grasp one.
IK_EVALUATE_KEYS = ("objects", "seed", "policy", "results_dir", "progress")


# Keys of conf/evaluate.yaml that the perception experiment shares with the synthetic one; its
# own are under `perception`.
PERCEPTION_SHARED_KEYS = (
    "objects",
    "occlusions",
    "grid",
    "sim",
    "maps_dir",
    "results_dir",
    "progress",
)


def _evaluate_app(cfg: Any) -> None:
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import OmegaConf

    from taskpose_mjx import experiment, experiment_ik

    d = OmegaConf.to_container(cfg, resolve=True)
    del d["task"]  # the experiments build their task configs per object
    task = HydraConfig.get().runtime.choices["task"]
    mode = d.pop("mode", "perception")
    perception = d.pop("perception", {}) or {}
    if task == "grasp" and mode == "perception":
        _evaluate_perception(perception, d)
        return
    try:
        if task == "grasp" and mode != "synthetic":
            raise ConfigError(f"mode must be perception or synthetic, got {mode!r}")
        if task == "grasp":
            config = experiment.config_from_dict(d)
        elif task == "ik":
            base = experiment.config_from_dict(d)
            config = experiment_ik.IkExperimentConfig(
                **{k: getattr(base, k) for k in IK_EVALUATE_KEYS}
            )
        else:
            raise ConfigError(f"taskpose-evaluate has experiments for grasp and ik, not {task!r}")
    except Exception as e:  # noqa: BLE001 - any config failure becomes the one-line message
        _fail("taskpose-evaluate", e)
    if task == "grasp":
        results = experiment.run(config)
        print(experiment.markdown_table(results))
    else:
        experiment_ik.run(config)
        print(Path(config.results_dir, "table_ik.md").read_text())


def _evaluate_perception(perception: dict, d: dict) -> None:
    from taskpose_mjx.evaluation.perception import experiment as perception_experiment

    try:
        shared = {k: d[k] for k in PERCEPTION_SHARED_KEYS if k in d}
        config = perception_experiment.config_from_dict({**shared, **perception})
    except Exception as e:  # noqa: BLE001 - any config failure becomes the one-line message
        _fail("taskpose-evaluate", e)
    results = perception_experiment.run(config)
    print(perception_experiment.markdown(results))


def _hydra_main(app: Any, config_name: str) -> None:
    import hydra

    # An absolute file path: the package's conf/ is data, not an importable module.
    conf = str(Path(__file__).with_name("conf"))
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
    return Path(str(resources.files("taskpose_mjx") / "assets" / "examples" / f"{name}.npz"))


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


def score_main(argv: list[str] | None = None) -> None:
    """`taskpose-score STORE (DIST.npz | --example) [--p-thres X] [--no-unstable]`."""
    parser = argparse.ArgumentParser(
        prog="taskpose-score",
        description="Print P(success) of a pose distribution against an acceptance map.",
    )
    parser.add_argument("store", type=Path, help="acceptance map (Zarr store directory)")
    parser.add_argument("dist", type=Path, nargs="?", help="npz with estimate, samples[, weights]")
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
    from taskpose_mjx.acceptance_map import open_acceptance
    from taskpose_mjx.success_probability import success_probability

    try:
        amap = open_acceptance(args.store)
        estimate, samples, weights = load_distribution(
            example_distribution_path() if args.example else args.dist
        )
        p = success_probability(
            amap.acceptance(count_unstable=not args.no_unstable),
            amap.grid,
            estimate,
            samples,
            weights,
            p_thres=args.p_thres,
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
