"""Tasks whose acceptable error space the sweep simulates: the task protocol and its registry.

A task is a module that defines `TASK = Task(...)`: its config type and constructors, the
simulator factory, and the hooks the command-line apps need. The apps look a task up by name
(`get("grasp")`), so adding one is a module plus its yaml (`conf/task/<name>.yaml`, and
`conf/experiment/<name>.yaml` when it has a decision experiment):

- a module `taskpose_mjx.sim.tasks.<name>` is found by its name;
- any other module registers its `TASK` with `register(TASK)` (e.g. a task defined in a test).

A task config is a frozen dataclass with the sections `task` (its `name` is the task's name),
`object`, `gripper` and `sim` (with `batch_size`, and `workers` where a pool runs it).
"""

import dataclasses
import importlib
import json
import pkgutil
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np


def _unchanged(cfg: Any) -> Any:
    return cfg


@dataclasses.dataclass(frozen=True)
class Task:
    """What a task provides to the sweep, the experiments and the command-line apps.

    Attributes:
        name: the registry key, equal to the config's `task.name`.
        config_type: the frozen config dataclass.
        default_config: `default_config(object_name) -> config` for a packaged object.
        config_from_dict: builds a config from plain mappings (a resolved Hydra node), refusing
            unknown keys with a `ValueError`.
        make_simulator: `make_simulator(config) -> Simulator` (`sim/boundary.py`).
        resolve_config: the config with every choice left to run time made (e.g. the MJX
            implementation `auto`); what a store's hash covers, and what `make_simulator` runs.
        experiment: module of the task's decision experiment (`taskpose-evaluate`), which provides
            `config_from_dict(d)`, `run(config)` and `report(results) -> str`; None if it has none.
        render: `render(config, error, out_dir, width, height) -> list[Path]`, drawing one cell
            (`taskpose-render`); None if the task has nothing to draw.
    """

    name: str
    config_type: type
    default_config: Callable[[str], Any]
    config_from_dict: Callable[[Mapping[str, Any]], Any]
    make_simulator: Callable[[Any], Any]
    resolve_config: Callable[[Any], Any] = _unchanged
    experiment: str | None = None
    render: Callable[..., list[Path]] | None = None


_REGISTERED: dict[str, Task] = {}


def register(task: Task) -> None:
    """Makes a task defined outside this package known by its name (replacing one of that name)."""
    _REGISTERED[task.name] = task


def unregister(name: str) -> None:
    """Forgets a registered task (tasks of this package stay found by name)."""
    _REGISTERED.pop(name, None)


def _builtin(name: str) -> Task | None:
    try:
        module = importlib.import_module(f"{__name__}.{name}")
    except ModuleNotFoundError as e:
        if e.name != f"{__name__}.{name}":
            raise  # the task's module exists but misses a dependency: say so
        return None
    task = getattr(module, "TASK", None)
    return task if isinstance(task, Task) else None


def names() -> tuple[str, ...]:
    """The known tasks: this package's task modules and the registered ones."""
    found = [m.name for m in pkgutil.iter_modules(__path__) if _builtin(m.name) is not None]
    return tuple(sorted({*found, *_REGISTERED}))


def get(name: str) -> Task:
    """The task of a name.

    Raises:
        ValueError: naming the known tasks.
    """
    task = _REGISTERED.get(name) or (_builtin(name) if name.isidentifier() else None)
    if task is None:
        raise ValueError(f"unknown task {name!r}; known tasks: {', '.join(names())}")
    return task


def task_of(cfg: Any) -> Task:
    """The task a config belongs to (by its `task.name`).

    Raises:
        ValueError: when the name is unknown or names a task of another config type.
    """
    task = get(cfg.task.name)
    if not isinstance(cfg, task.config_type):
        raise ValueError(f"a {type(cfg).__name__} is not a config of task {task.name!r}")
    return task


def simulate(cfg: Any, errors: np.ndarray) -> np.ndarray:
    """Outcome codes (n,) uint8 of errors (n, 6), simulated by the config's task.

    Makes the task's simulator with batches of at most `cfg.sim.batch_size` (fewer when there are
    fewer errors), runs the errors through it and closes it.

    Raises:
        ValueError: if `errors` is not (n, 6) with n > 0, or the config's task is unknown.
    """
    from taskpose_mjx.sim import boundary

    errors = np.asarray(errors, np.float64)
    if errors.ndim != 2 or errors.shape[1] != 6 or len(errors) == 0:
        raise ValueError(f"errors must have shape (n, 6) with n > 0, got {errors.shape}")
    batch = min(len(errors), cfg.sim.batch_size)
    cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, batch_size=batch))
    simulator = task_of(cfg).make_simulator(cfg)
    try:
        return boundary.run_batches(simulator, errors)
    finally:
        simulator.close()


def store_metadata(cfg: Any, mesh_hash: str, T_ot: np.ndarray, **extra: Any) -> dict:
    """JSON-safe store attributes of a task config: task, object, gripper, `T_ot`, sim, extras.

    Args:
        cfg: the task config (resolved).
        mesh_hash: the object's mesh hash (`objects.load_mesh`).
        T_ot: (4, 4) the tool (grasp) pose in the object frame.
        extra: further JSON-safe attributes of the task.
    """
    attrs = {
        "task": dataclasses.asdict(cfg.task),
        "object": {
            "name": cfg.object.name,
            "mesh_hash": mesh_hash,
            "mass": float(cfg.object.mass),
            "friction": float(cfg.object.friction),
            "config": dataclasses.asdict(cfg.object),
        },
        "gripper": dataclasses.asdict(cfg.gripper),
        "T_ot": np.asarray(T_ot, float).tolist(),
        "sim": dataclasses.asdict(cfg.sim),
        **extra,
    }
    return json.loads(json.dumps(attrs))
