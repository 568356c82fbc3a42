"""The task protocol: a third task, defined here and not in the package, sweeps and scores through
the registry and the command-line code; what it lacks, the apps refuse in one line."""

import dataclasses
from collections.abc import Mapping
from typing import Any

import jax.numpy as jp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from taskpose_mjx import ErrorGrid, open_acceptance, success_probability
from taskpose_mjx.cli import ConfigError, evaluate_job, render_job, sweep_job
from taskpose_mjx.config import from_dict
from taskpose_mjx.core import store_config
from taskpose_mjx.outcomes import Outcome
from taskpose_mjx.sim import boundary, tasks
from taskpose_mjx.sim.sweep import outcome_config, run_sweep

GRID = {
    "t_limits": [0.02, 0.02, 0.0],
    "t_step": 0.01,
    "r_limits": [0.0, 0.0, np.pi],
    "r_step": np.pi / 6,
}


@dataclasses.dataclass(frozen=True)
class ReachConfig:
    """A point tool reaches the object when the error's translation is within `radius` and its
    turn about z within `turn`; a negative tz below -1 cm puts it in the table."""

    name: str = "reach"
    radius: float = 0.015
    turn: float = 0.6


@dataclasses.dataclass(frozen=True)
class ToySimConfig:
    batch_size: int = 16


@dataclasses.dataclass(frozen=True)
class ToyObjectConfig:
    name: str = "point"


@dataclasses.dataclass(frozen=True)
class ToyConfig:
    task: ReachConfig = ReachConfig()
    object: ToyObjectConfig = ToyObjectConfig()
    sim: ToySimConfig = ToySimConfig()


def config_from_dict(d: Mapping[str, Any]) -> ToyConfig:
    d = {k: v for k, v in d.items() if k != "gripper"}  # the toy has no gripper
    return from_dict(ToyConfig, d, "toy")


def reach(model: dict, error: jp.ndarray) -> jp.ndarray:
    """Pure and unbatched, as the boundary wants it."""
    near = jp.linalg.norm(error[:3]) <= model["radius"]
    turned = jp.abs(jp.angle(jp.exp(1j * error[5]))) <= model["turn"]
    code = jp.where(near & turned, Outcome.SUCCESS, Outcome.FAILURE)
    return jp.where(error[2] < -0.01, Outcome.INVALID, code).astype(jp.uint8)


def make_simulator(cfg: ToyConfig) -> boundary.VmapSimulator:
    model = {"radius": jp.asarray(cfg.task.radius), "turn": jp.asarray(cfg.task.turn)}
    attrs = {"task": dataclasses.asdict(cfg.task), "object": {"name": cfg.object.name}}
    return boundary.VmapSimulator(
        reach, model, batch_size=cfg.sim.batch_size, steps_per_cell=1, config=cfg, metadata=attrs
    )


TOY = tasks.Task(
    name="reach",
    config_type=ToyConfig,
    default_config=lambda object_name: ToyConfig(object=ToyObjectConfig(object_name)),
    config_from_dict=config_from_dict,
    make_simulator=make_simulator,
)


def reference_codes(errors: np.ndarray, cfg: ToyConfig) -> np.ndarray:
    """The toy's rule in plain numpy."""
    near = np.linalg.norm(errors[:, :3], axis=1) <= cfg.task.radius
    turned = np.abs(np.angle(np.exp(1j * errors[:, 5]))) <= cfg.task.turn
    codes = np.where(near & turned, 2, 1)
    return np.where(errors[:, 2] < -0.01, 4, codes).astype(np.uint8)


@pytest.fixture
def toy():
    tasks.register(TOY)
    yield TOY
    tasks.unregister(TOY.name)


def test_a_registered_task_sweeps_and_scores(toy, tmp_path):
    d = {
        "task": {"radius": 0.012},
        "object": {"name": "point"},
        "gripper": {},
        "sim": {"batch_size": 7},
        "grid": GRID,
        "store": str(tmp_path / "reach.zarr"),
    }
    job = sweep_job(d, "reach")  # what taskpose-sweep task=reach builds from its Hydra config
    assert job.task is toy and job.task_config == ToyConfig(
        ReachConfig(radius=0.012), sim=ToySimConfig(7)
    )
    assert "reach" in tasks.names() and tasks.task_of(job.task_config) is toy
    simulator = job.task.make_simulator(job.task_config)
    summary = run_sweep(job.store, job.grid, simulator, progress=False)
    amap = open_acceptance(job.store)
    errors = amap.grid.errors(np.arange(amap.grid.size))
    want = reference_codes(errors, job.task_config)
    np.testing.assert_array_equal(amap.outcome[...].reshape(-1), want)
    assert summary.success == int((want == 2).sum()) > 0 and summary.failure > 0
    assert amap.attrs["config_hash"] == store_config.config_hash(
        outcome_config(job.grid, job.task_config)
    )
    np.testing.assert_array_equal(tasks.simulate(job.task_config, errors[::5]), want[::5])

    # Score a two-mode distribution against the toy's map; the reference bins in numpy.
    rng = np.random.default_rng(0)
    n = 2000
    rz = np.where(rng.random(n) < 0.7, 0.0, np.pi) + rng.normal(0, 0.2, n)
    rot = Rotation.from_euler("z", rz[:, None])
    samples = np.tile(np.eye(4), (n, 1, 1))
    samples[:, :3, :3] = rot.as_matrix()
    samples[:, :2, 3] = rng.normal(0, 0.008, (n, 2))
    weights = rng.random(n)
    p = float(success_probability(amap.acceptance(), amap.grid, np.eye(4), samples, weights))
    e = np.concatenate([samples[:, :3, 3], rot.as_euler("xyz")], axis=1)
    grid = amap.grid
    k = [np.round((e[:, a] - grid.starts[a]) / grid.steps[a]).astype(int) for a in range(6)]
    k[5] %= grid.shape[5]
    inside = np.all([(k[a] >= 0) & (k[a] < grid.shape[a]) for a in range(5)], axis=0)
    cells = np.ravel_multi_index(
        [np.clip(k[a], 0, grid.shape[a] - 1) for a in range(6)], grid.shape
    )
    accepted = np.isin(amap.outcome[...].reshape(-1)[cells], (2, 3)) & inside
    assert 0.2 < p < 0.8 and p == pytest.approx(
        (weights * accepted).sum() / weights.sum(), abs=1e-5
    )


def test_the_apps_refuse_what_a_task_lacks_in_one_line(toy):
    with pytest.raises(
        ConfigError,
        match=r"^task 'reach' has no decision experiment; tasks that have one: grasp, ik$",
    ):
        evaluate_job({}, "reach")
    render = {"task": {}, "object": {}, "gripper": {}, "sim": {}, "grid": GRID, "store": "x",
              "error": [0.0] * 6, "out_dir": "r", "width": 8, "height": 8}  # fmt: skip
    with pytest.raises(
        ConfigError, match=r"^task 'reach' has nothing to render; tasks that have one: grasp, ik$"
    ):
        render_job(render, "reach")
    sweep = {k: render[k] for k in ("task", "object", "gripper", "sim", "grid", "store")}
    with pytest.raises(ConfigError, match="unknown task 'walk'; known tasks: grasp, ik, reach"):
        sweep_job(sweep, "walk")


def test_every_task_of_the_package_provides_the_protocol():
    assert tasks.names() == ("grasp", "ik")
    for name in tasks.names():
        task = tasks.get(name)
        cfg = task.default_config("mug")
        assert task.name == name == cfg.task.name and isinstance(cfg, task.config_type)
        assert tasks.task_of(cfg) is task and task.resolve_config(
            task.resolve_config(cfg)
        ) == task.resolve_config(cfg)
        assert task.config_from_dict(dataclasses.asdict(cfg)) == cfg
        assert task.experiment and task.render is not None
    with pytest.raises(ValueError, match="not a config of task 'ik'"):
        tasks.task_of(
            dataclasses.replace(
                tasks.get("grasp").default_config("mug"),
                task=tasks.get("ik").default_config("mug").task,
            )
        )


def test_evaluate_task_ik_takes_its_own_keys_and_refuses_the_grasps():
    """`taskpose-evaluate task=ik grid...` runs on that grid (it used to be validated and ignored);
    a key only the grasp experiment has is refused in one line."""
    import importlib.resources

    import yaml

    from taskpose_mjx.evaluation.experiments import ik as experiment_ik

    text = (importlib.resources.files("taskpose_mjx.conf") / "experiment" / "ik.yaml").read_text()
    d = yaml.safe_load(text)
    module, config = evaluate_job(d, "ik")
    assert module is experiment_ik and config == experiment_ik.default_config()
    grid = {
        "t_limits": [0.2, 0.2, 0.0],
        "t_step": 0.1,
        "r_limits": [0.0, 0.0, np.pi],
        "r_step": np.pi / 4,
    }
    _, config = evaluate_job({**d, "grid": grid}, "ik")
    assert config.grid == ErrorGrid((0.2, 0.2, 0.0), 0.1, (0.0, 0.0, np.pi), np.pi / 4)
    with pytest.raises(ConfigError, match=r"^unknown experiment config keys: \['occlusions'\]$"):
        evaluate_job({**d, "occlusions": [[0.0, 4]]}, "ik")
