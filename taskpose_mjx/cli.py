"""Command-line entry points: `taskpose-sweep`, `taskpose-render`, `taskpose-evaluate` (Hydra) and
`taskpose-score`.

This is the only module that sees Hydra. Each app turns its `DictConfig` into plain containers once,
validates them and builds the frozen task config and the `ErrorGrid` before anything is simulated or
jitted; a bad config or file ends the process with a one-line message and exit status 2 (in a
multirun, the job is skipped and the failures are listed at the end, exit status 2). Ctrl-C ends a
sweep with the count of saved cells and exit status 130; a stalled batch with exit status 3. The
apps dispatch on the task protocol (`sim/tasks/__init__.py`): a task without a decision experiment
or without anything to draw is refused by `taskpose-evaluate` or `taskpose-render` in the same way.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import os
import signal
import sys
import threading
import zipfile
import zlib
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np

from taskpose_mjx.sim import tasks

if TYPE_CHECKING:
    from taskpose_mjx.core.grid import ErrorGrid
    from taskpose_mjx.sim.sweep import RandomizeConfig

# JAX, zarr and the sweep runner are imported where they are used, not here: a native sweep's
# pool workers (spawned) re-import the console script, hence this module, and need none of them.

TASK_KEYS = ("task", "object", "gripper", "sim")
GRID_KEYS = ("t_limits", "t_step", "r_limits", "r_step")
SWEEP_KEYS = frozenset(
    {*TASK_KEYS, "grid", "store", "progress", "collect_timeout_s", "launcher", "refine"}
)
OPTIONAL_KEYS = frozenset({"progress", "collect_timeout_s", "launcher", "refine"})
RENDER_KEYS = frozenset({*SWEEP_KEYS, "error", "out_dir", "width", "height"})
LAUNCHERS = ("local", "ray")
EXIT_BAD_CONFIG = 2
EXIT_STALLED = 3
EXIT_INTERRUPTED = 130  # 128 + SIGINT, what a shell reports for a command ended by Ctrl-C


class _SkipJob(Exception):
    """Ends one job of a multirun after its failure was reported; the others run on."""


# Failures of this process's multirun jobs: (job number, overrides, message).
_MULTIRUN_FAILURES: list[tuple[int, str, str]] = []
_MULTIRUN_JOBS: list[int] = []


class ConfigError(ValueError):
    """A command-line configuration that cannot be run."""


@dataclasses.dataclass(frozen=True)
class SweepJob:
    """Everything `taskpose-sweep` needs, validated.

    Attributes:
      task: the task (`tasks.get(name)`), providing `make_simulator`.
      task_config: its frozen config.
      grid: the error grid.
      store: the store path, or an fsspec URL (kept as given).
      progress: whether to show a progress bar.
      collect_timeout_s: seconds the runner waits for one batch's codes (None: forever).
      randomize: the physics draws (`sim.randomize`).
      draw_configs: the task config of each draw, the nominal one first (one when not randomised).
      launcher: None to sweep in this process, or the Ray launcher's config (`launcher=ray`).
      refine: the refinement and sub-cell samples (`refine.*`).
    """

    task: tasks.Task
    task_config: Any
    grid: ErrorGrid
    store: Path | str
    progress: bool
    randomize: RandomizeConfig
    draw_configs: list
    collect_timeout_s: float | None = None
    launcher: Any = None
    refine: Any = None


def grid_from_dict(d: Mapping) -> ErrorGrid:
    """Builds the grid of a `grid` config node, refusing unknown or missing keys.

    Raises:
      ConfigError: naming the offending key or value.
    """
    from taskpose_mjx.core.grid import ErrorGrid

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
    from taskpose_mjx.sim.sweep import RandomizeConfig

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
    missing = sorted(allowed - set(d) - OPTIONAL_KEYS)
    if unknown or missing:
        raise ConfigError(f"config: unknown top-level keys {unknown}, missing {missing}")


def sweep_job(d: Mapping, task_name: str) -> SweepJob:
    """Validates a resolved `taskpose-sweep` config and converts it to frozen objects.

    Args:
      d: the resolved config as plain containers (keys task, object, gripper, sim, grid, store and
        optionally progress and collect_timeout_s).
      task_name: the selected task (the Hydra choice of the `task` group).

    Returns:
      The job.

    Raises:
      ConfigError: on a typo in a key, a missing key, or an invalid value (e.g. a negative step or a
        limit that is not a multiple of its step).
    """
    from taskpose_mjx.sim.sweep import DEFAULT_COLLECT_TIMEOUT_S, physics_draws

    _check_keys(d, SWEEP_KEYS)
    grid = grid_from_dict(d["grid"])
    _, randomize = _randomize(d)
    task, task_config = _task_config(d, task_name)
    mesh = getattr(getattr(task_config, "object", None), "mesh", None)
    if mesh is not None and not Path(mesh).is_file():
        raise ConfigError(f"object.mesh: no mesh file at {mesh}")
    try:
        configs, _ = physics_draws(task_config, randomize)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    progress = bool(d.get("progress", True))
    timeout = d.get("collect_timeout_s", DEFAULT_COLLECT_TIMEOUT_S)
    if timeout is not None and (
        isinstance(timeout, bool) or not isinstance(timeout, int | float) or not timeout > 0
    ):
        raise ConfigError(f"collect_timeout_s must be a positive number or null, got {timeout!r}")
    store = str(d["store"]) if "://" in str(d["store"]) else Path(d["store"])
    launcher = launcher_config(d.get("launcher") or {"name": "local"})
    from taskpose_mjx.sim.refine import RefineConfig

    try:
        refine = RefineConfig(**d.get("refine", {}))
    except (TypeError, ValueError) as e:
        raise ConfigError(f"refine: {e}") from None
    if refine.enabled and launcher is not None:
        raise ConfigError("refine=true runs in one process: it cannot take launcher=ray")
    return SweepJob(
        task, task_config, grid, store, progress, randomize, configs, timeout, launcher, refine
    )


def _multirun_job() -> tuple[int, str] | None:
    """(job number, its overrides) in a Hydra multirun, else None."""
    try:
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode

        hydra = HydraConfig.get()
    except (ImportError, ValueError):  # not inside a Hydra app
        return None
    if hydra.mode != RunMode.MULTIRUN:
        return None
    return int(hydra.job.num), " ".join(hydra.overrides.task)


def launcher_config(d: Mapping) -> Any:
    """The `launcher` node: None for `local`, a `RayConfig` for `ray`.

    Raises:
      ConfigError: on an unknown launcher name or key.
    """
    d = dict(d)
    name = d.pop("name", None)
    if name not in LAUNCHERS:
        raise ConfigError(f"launcher.name must be one of {LAUNCHERS}, got {name!r}")
    if name == "local":
        if d:
            raise ConfigError(f"launcher=local takes no keys, got {sorted(d)}")
        return None
    from taskpose_mjx.config import from_dict
    from taskpose_mjx.sim.launchers.ray import RayConfig  # Ray itself is imported when it runs

    try:
        return from_dict(RayConfig, d, "launcher")
    except ValueError as e:
        raise ConfigError(str(e)) from None


def _fail(prog: str, e: Exception) -> None:
    """Reports `e` on one line; exits with status 2, or in a multirun skips to the next job."""
    message = " ".join(str(e).split())
    job = _multirun_job()
    if job is None:
        print(f"{prog}: error: {message}", file=sys.stderr)
        sys.exit(EXIT_BAD_CONFIG)
    num, overrides = job
    print(f"{prog}: job {num} ({overrides}): error: {message}", file=sys.stderr, flush=True)
    _MULTIRUN_FAILURES.append((num, overrides, message))
    raise _SkipJob


def _job(app: Any, prog: str) -> Any:
    """Wraps a Hydra app so that a multirun goes on past a failed job, and Ctrl-C is one line."""

    def run(cfg: Any) -> None:
        from taskpose_mjx.sim.sweep import SweepInterrupted

        job = _multirun_job()
        if job is not None:
            _MULTIRUN_JOBS.append(job[0])
        try:
            app(cfg)
        except _SkipJob:
            pass
        except (SweepInterrupted, KeyboardInterrupt) as e:  # e.g. an experiment's own sweeps
            print(
                f"{prog}: {e if isinstance(e, SweepInterrupted) else 'interrupted'}",
                file=sys.stderr,
            )
            sys.exit(EXIT_INTERRUPTED)

    return run


def _report_multirun(prog: str) -> None:
    """After a multirun: lists the failed jobs and exits with status 2 if there were any."""
    if not _MULTIRUN_FAILURES:
        return
    failed = "; ".join(f"job {n} ({o})" for n, o, _ in _MULTIRUN_FAILURES)
    print(
        f"{prog}: {len(_MULTIRUN_FAILURES)} of {len(_MULTIRUN_JOBS)} jobs failed: {failed}",
        file=sys.stderr,
    )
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
    from taskpose_mjx.core.multiscale import Lattice
    from taskpose_mjx.sim import refine
    from taskpose_mjx.sim.sweep import (
        SweepInterrupted,
        SweepStalledError,
        outcome_config,
        run_sweep,
    )

    try:
        job = sweep_job(*_resolved(cfg))
        draws = job.refine.subcell(Lattice.of_grid(job.grid), 0)
        if job.launcher is None:
            # Refuse a store that cannot be resumed before a simulator is built or compiled.
            config = outcome_config(
                job.grid,
                job.task.resolve_config(job.task_config),
                job.randomize,
                draws and draws.config(),
            )
            resuming = check_resumable(job.store, config)
            if job.refine.enabled:
                refine.check_refinable(job.store, config, job.refine)
    except Exception as e:  # noqa: BLE001 - any config failure becomes the one-line message
        _fail("taskpose-sweep", e)
    if job.launcher is not None:
        return _launch_ray(job)
    if not job.refine.enabled and resuming and open_acceptance(job.store).complete == 1.0:
        print(f"{job.store}: complete, nothing to simulate ({job.grid.size} cells)")
        return
    simulators = []
    try:
        try:
            for draw in job.draw_configs:
                simulators.append(job.task.make_simulator(draw))
        except (OSError, ValueError) as e:  # e.g. an unreadable mesh, a bad physics option
            _fail("taskpose-sweep", e)
        print(f"taskpose-sweep: {_start_line(simulators[0], job)}", file=sys.stderr, flush=True)
        if simulators[0].config.sim.backend == "mjx":
            # Else the bar sits at 0 for minutes, now that warp's per-kernel lines are off.
            print(_COMPILE_LINE, file=sys.stderr, flush=True)
        sims = simulators if job.randomize.active else simulators[0]
        if job.refine.enabled:
            summary = refine.run_refine(
                job.store,
                job.grid,
                sims,
                job.refine,
                randomize=job.randomize,
                progress=job.progress,
            )
        else:
            summary = run_sweep(
                job.store,
                job.grid,
                sims,
                randomize=job.randomize,
                cell_draws=draws,
                progress=job.progress,
                collect_timeout_s=job.collect_timeout_s,
            )
    except AcceptanceMapError as e:
        _fail("taskpose-sweep", e)
    except SweepStalledError as e:
        print(f"taskpose-sweep: error: {e}", file=sys.stderr, flush=True)
        _exit_stalled(simulators)
    except (SweepInterrupted, KeyboardInterrupt) as e:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C: leave all the same
        what = e if isinstance(e, SweepInterrupted) else "interrupted before the sweep started"
        print(f"taskpose-sweep: {what}", file=sys.stderr, flush=True)
        _exit_now(simulators, EXIT_INTERRUPTED)
    finally:
        for simulator in simulators:
            simulator.close()
    print(f"{job.store}: {summary.line()}")


_COMPILE_LINE = (
    "taskpose-sweep: the first batch compiles the MJX rollout first (MJX warp builds its kernels"
    " once per machine, a few minutes, and caches them in ~/.cache/warp)"
)


def _start_line(simulator: Any, job: SweepJob) -> str:
    """What runs: backend, device, batch size, and the store with its saved cells."""
    from taskpose_mjx.sim import backends

    sim = simulator.config.sim
    backend = backends.describe(sim.backend, getattr(sim, "impl", ""))
    draws = f", {len(job.draw_configs)} physics draws" if job.randomize.active else ""
    return (
        f"{backend} on {simulator.device}, batch size {simulator.batch_size}{draws}; "
        f"{job.grid.size} cells into {job.store}"
    )


def _exit_stalled(simulators: list) -> None:
    """Ends the process after a stall, whatever the stalled computation still holds."""
    _exit_now(simulators, EXIT_STALLED)


def _exit_now(simulators: list, status: int) -> None:
    """Ends the process with `status`, whatever a stalled or interrupted computation still holds.

    Closing a process pool waits for its busy workers, and so do the interpreter's exit handlers:
    each simulator gets a few seconds to close, then the process exits without them. The store
    needs nothing more: every chunk was written and flagged as it completed.
    """
    closer = threading.Thread(target=lambda: [s.close() for s in simulators], daemon=True)
    closer.start()
    closer.join(timeout=10)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)


def _launch_ray(job: SweepJob) -> None:
    # The run-time choices are resolved on a worker (not here), and so is the store's hash
    # checked: the machine that launches need not be like the ones that simulate.
    from taskpose_mjx.core.acceptance_map import AcceptanceMapError
    from taskpose_mjx.sim.launchers import ray as ray_launcher

    try:
        import ray  # noqa: F401
    except ImportError:
        _fail(
            "taskpose-sweep", ConfigError('launcher=ray needs Ray: pip install "taskpose_mjx[ray]"')
        )
    try:
        summary = ray_launcher.run(
            job.store,
            job.grid,
            job.task,
            job.draw_configs,
            randomize=job.randomize,
            launcher=job.launcher,
            progress=job.progress,
        )
    except AcceptanceMapError as e:
        _fail("taskpose-sweep", e)
    except ray_launcher.LauncherError as e:
        print(f"taskpose-sweep: {e}", file=sys.stderr)
        sys.exit(1)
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


def config_label(group: str, choice: str, node: Mapping) -> str:
    """A config's part of a default store name: its name, plus a short hash when overridden.

    `grid=quickstart` gives "quickstart"; `grid=quickstart grid.t_step=0.02` gives "quickstart-"
    and the first 8 hex digits of the grid's hash, and `object=mug object.mesh=...` "mug-" and the
    object's, so that stores of different grids or objects never share a path.

    Args:
      group: the config group (`grid`, `object`).
      choice: the selected config (`conf/<group>/<choice>.yaml`).
      node: the resolved node.
    """
    from omegaconf import DictConfig, OmegaConf

    from taskpose_mjx.core.store_config import config_hash

    values = OmegaConf.to_container(node, resolve=True) if isinstance(node, DictConfig) else node
    path = resources.files("taskpose_mjx.conf") / group / f"{choice}.yaml"
    try:
        named = OmegaConf.to_container(OmegaConf.create(path.read_text()))
    except (OSError, ValueError):
        named = None
    if named is not None and config_hash(named) == config_hash(dict(values)):
        return choice
    return f"{choice}-{config_hash(dict(values))[:8]}"


def _register_resolvers() -> None:
    from omegaconf import OmegaConf

    if not OmegaConf.has_resolver("taskpose_label"):
        OmegaConf.register_new_resolver("taskpose_label", config_label)


def _hydra_main(app: Any, config_name: str, prog: str) -> None:
    import hydra

    from taskpose_mjx.sim import quiet

    quiet.silence_jax_probing()
    _register_resolvers()
    # An absolute file path: the package's conf/ is data, not an importable module.
    conf = str(resources.files("taskpose_mjx.conf"))
    hydra.main(version_base=None, config_path=conf, config_name=config_name)(_job(app, prog))()
    _report_multirun(prog)


def refine_shorthand(argv: list[str]) -> list[str]:
    """`refine=true` / `refine=false` as `refine.enabled=...` (Hydra cannot set a node to a bool)."""
    return [
        f"refine.enabled={a.split('=', 1)[1]}"
        if a.split("=", 1)[0] in ("refine", "+refine") and "=" in a
        else a
        for a in argv
    ]


def sweep_main() -> None:
    """`taskpose-sweep`: simulate a grid into an acceptance map (Hydra overrides as arguments)."""
    sys.argv[1:] = refine_shorthand(sys.argv[1:])
    _hydra_main(_sweep_app, "config", "taskpose-sweep")


def render_main() -> None:
    """`taskpose-render`: PNG frames of one rollout, e.g. `taskpose-render object=mug error=[...]`."""
    if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
        # Headless: GLFW cannot open a context; mujoco reads MUJOCO_GL when it is first imported.
        os.environ.setdefault("MUJOCO_GL", "egl")
    _hydra_main(_render_app, "render", "taskpose-render")


def evaluate_main() -> None:
    """`taskpose-evaluate [task=ik] [mode=synthetic]`: the decision experiment (BE, VC, GU, Ours)
    on the perception loop (or the synthetic tracker), tables and plots."""
    if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
        # Headless: the perception loop renders offscreen; mujoco reads MUJOCO_GL on import.
        gl = "egl" if Path("/dev/nvidia0").exists() else "osmesa"
        os.environ.setdefault("MUJOCO_GL", gl)
        os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
    _hydra_main(_evaluate_app, "evaluate", "taskpose-evaluate")


def example_distribution_path(name: str = "cracker_box") -> Path:
    """Path of a bundled example pose distribution (npz with estimate, samples, weights)."""
    return Path(str(resources.files("taskpose_mjx.assets") / "examples" / f"{name}.npz"))


def read_npz(path: str | Path) -> dict[str, np.ndarray]:
    """Every array of an npz file, read without pickles (`allow_pickle=False`).

    Raises:
      ValueError: in one line, when the file is missing, empty, truncated, not an npz archive (a
        single .npy array, random bytes), or holds an array that is not plain numbers (an object
        array would need a pickle).
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise ValueError(f"{path} is empty, not an .npz file")
    try:
        f = np.load(path, allow_pickle=False)
        if not isinstance(f, np.lib.npyio.NpzFile):
            raise ValueError(f"{path} holds a single .npy array, not an .npz of named arrays")
        with f:
            return {k: f[k] for k in f.files}
    except (EOFError, OSError, zipfile.BadZipFile, zlib.error) as e:
        raise ValueError(
            f"{path} is not a readable .npz file (truncated or corrupt: {e})"
        ) from None
    except ValueError as e:
        if "single .npy" in str(e):
            raise
        if "pickle" in str(e):  # numpy's advice for anything that is neither .npy nor .npz
            raise ValueError(
                f"{path} is not an .npz file of numeric arrays (unknown format, or an object "
                "array, which is never unpickled)"
            ) from None
        raise ValueError(f"{path}: {e}") from None


def load_distribution(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Reads `estimate (4, 4)`, `samples (N, 4, 4)` and optional `weights (N,)` from an npz file.

    Raises:
      ValueError: when the file is not a readable npz (`read_npz`) or lacks `estimate` or `samples`.
    """
    f = read_npz(path)
    missing = [k for k in ("estimate", "samples") if k not in f]
    if missing:
        raise ValueError(f"{path} lacks {missing} (has {sorted(f)})")
    return f["estimate"], f["samples"], f.get("weights")


ROTATION_SET_KEYS = ("estimate", "rotations", "rotation_probs", "translations")


def load_rotation_set(path: str | Path) -> tuple[np.ndarray, ...]:
    """Reads `estimate`, `rotations (R, 3, 3)`, `rotation_probs (R,) or (T, R)`, `translations
    (T, 3)` and optional `translation_weights (T,)` from an npz file (the factored scorer's form).

    Raises:
      ValueError: when the file is not a readable npz (`read_npz`) or lacks one of the four
        required arrays.
    """
    f = read_npz(path)
    missing = [k for k in ROTATION_SET_KEYS if k not in f]
    if missing:
        raise ValueError(f"{path} lacks {missing} (has {sorted(f)})")
    return (*(f[k] for k in ROTATION_SET_KEYS), f.get("translation_weights"))


def score_main(argv: list[str] | None = None) -> None:
    """`taskpose-score STORE (DIST.npz | --example) [--p-thres X] [--no-unstable]`.

    A refined store (`refine=true`) is scored at the finest level covering each sample.
    """
    parser = argparse.ArgumentParser(
        prog="taskpose-score",
        description="Print P(success) of a pose distribution against an acceptance map.",
    )
    parser.add_argument("store", help="acceptance map (Zarr store directory or fsspec URL)")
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
    parser.add_argument(
        "--soft",
        action="store_true",
        help="score each cell's success rate (sub-cell or physics draws) as a graded acceptance",
    )
    args = parser.parse_args(argv)
    if (args.dist is None) == (not args.example):
        parser.error("give either DIST.npz or --example")
    from taskpose_mjx.core.acceptance_map import open_acceptance
    from taskpose_mjx.core.multiscale import MultiscaleMap, open_multiscale
    from taskpose_mjx.core.rotation_set import success_probability_rotation_set
    from taskpose_mjx.core.success_probability import success_probability

    try:
        amap = open_multiscale(args.store)
        if not amap.depth:  # a plain map: the dense array (and the scorer's fast paths)
            amap = open_acceptance(args.store)
        path = example_distribution_path() if args.example else args.dist
        if args.soft and not amap.has_success_rate:
            raise ValueError(f"{args.store} has no success_rate: --soft needs one")
        if args.soft and isinstance(amap, MultiscaleMap):
            acceptance = amap.acceptance(soft=True)
        elif args.soft:
            acceptance = np.asarray(amap.success_rate[...], np.float32)
        else:
            acceptance = amap.acceptance(count_unstable=not args.no_unstable)
        if "rotations" in read_npz(path):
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
