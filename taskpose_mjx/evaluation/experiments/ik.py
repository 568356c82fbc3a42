"""The IK approach experiment of the seed paper, in simulation: BE, VC, GU and Ours on the same trials.

A mobile manipulator approaches the object from `start` metres, one frame every
`(start - end) / (frames - 1)` metres. At each frame the tracker reports a pose distribution whose
spread grows with the distance (`sigma_* x distance`), multi-modal while the object's symmetry is
unresolved (the `trials.SYMMETRIES` model: a half-turn flip for the boxes and bottles, masses
30-70 % and calibrated, i.e. a mode of mass m holds the truth with probability m; a half-turn arc
for the mug with its handle hidden; any turn for the bowl); nearer frames resolve it more often
(probability `resolve_rate x end / distance` per frame). The estimate is the heavier mode's centre
(for the arc and the ring, a uniform pick along the ambiguity). A policy that declines lets the robot drive
on to the next frame; after the last frame the trial is abandoned. On execution the base goes to the
base pose computed from the estimate, `T_ob` of it, and IK is checked against the true object, i.e.
the true error `inv(estimate) @ true_pose` is simulated by the IK task's rollout (`tasks/ik.py`):
success (2) counts as a success, failure (1) and invalid (4) as failures.

`run(config)` sweeps (or resumes) each object's IK acceptance map on `config.grid`, runs the trials
and writes `results/table_ik.csv` (the grasp table's columns), `table_ik.md` (next to the paper's
numbers) and `trials_ik.csv`; `taskpose-evaluate task=ik` runs it (`conf/experiment/ik.yaml`).
"""

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from taskpose_mjx.config import from_dict
from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.evaluation import policies, reports, trials
from taskpose_mjx.evaluation.experiments import run_objects, trial_seed
from taskpose_mjx.evaluation.policies import METHODS
from taskpose_mjx.evaluation.reports import Results
from taskpose_mjx.sim import objects
from taskpose_mjx.sim.tasks import ik

# The seed paper's IK experiment (50 trials per method): successes, failures.
PAPER = {"Ours": (48, 0), "GU": (44, 3), "VC": (45, 4), "BE": (45, 4)}
_P8 = math.pi / 8
TRIAL_COLUMNS = ("method", "object", "trial", "view", "code", "scores", "true_error")


@dataclasses.dataclass(frozen=True)
class ApproachConfig:
    """The synthetic tracker during the approach.

    Attributes:
      frames: frames between `start` and `end`.
      start, end: distance (m) of the first and last frame from the object.
      samples: particles per frame.
      sigma_t: translation noise (m per m of distance) along x and y; z gets a quarter of it (the
        object rests on the table, whose height the robot knows).
      sigma_tilt: rotation noise about the object's x and y (rad per m).
      sigma_rz: rotation noise about its z (rad per m).
      resolve_rate: chance that the nearest frame resolves the symmetry (scaled by end / distance).
      drift_correlation: AR(1) correlation of the belief's offset between frames.
      visible: range of the visible fraction (uniform per frame), what VC reads.
      weight_jitter: log-standard deviation of the particle weights.
    """

    frames: int = 8
    start: float = 3.0
    end: float = 1.0
    samples: int = 500
    sigma_t: float = 0.02
    sigma_tilt: float = 0.01
    sigma_rz: float = 0.03
    resolve_rate: float = 0.4
    drift_correlation: float = 0.7
    visible: tuple[float, float] = (0.5, 1.0)
    weight_jitter: float = 0.3


@dataclasses.dataclass(frozen=True)
class IkExperimentConfig:
    """The whole IK experiment.

    Attributes:
      objects: objects, each with its own IK acceptance map.
      trials: trials per object.
      seed: the experiment's seed; trial `k` of an object uses `trial_seed(seed, object, k)`,
        so an object's trials do not depend on which other objects a run includes.
      approach: the tracker during the approach.
      policy: the policies' thresholds (as in the grasp experiment).
      grid: the maps' grid: the default IK grid's translation (+-30 cm at 10 cm, tz +-10 cm), rx and
        ry within one pi/8 step of zero, rz periodic at pi/8: (7, 7, 3, 3, 3, 16) = 21,168 cells;
        tilts beyond pi/8 are counted as failures by Ours (outside the grid), which the approach's
        tilt noise (<= 0.03 rad) never reaches.
      batch_size: cells per IK dispatch.
      maps_dir: maps are cached at `maps_dir/<object>.zarr`.
      results_dir: where the tables go; nothing is written when empty.
      progress: show the sweeps' progress bars.
    """

    objects: tuple[str, ...] = objects.PROCEDURAL_OBJECTS
    trials: int = 10
    seed: int = 0
    approach: ApproachConfig = ApproachConfig()
    policy: policies.PolicyConfig = policies.PolicyConfig()
    grid: ErrorGrid = ErrorGrid((0.3, 0.3, 0.1), 0.1, (_P8, _P8, math.pi), _P8)
    batch_size: int = 1024
    maps_dir: str = "maps/ik_experiment"
    results_dir: str = "results"
    progress: bool = True


def make_approach(object_name: str, seed: tuple[int, ...], cfg: ApproachConfig) -> trials.Trial:
    """One approach: the object at the origin of its frame, seen from `cfg.frames` distances.

    Returns:
      A `trials.Trial` (true pose the identity), its views in the order the robot drives by them.
    """
    sym = trials.SYMMETRIES[object_name]
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    per_m = np.array([cfg.sigma_t, cfg.sigma_t, cfg.sigma_t / 4] + [cfg.sigma_tilt] * 2)
    per_m = np.append(per_m, cfg.sigma_rz)
    window = rng.uniform(-math.pi, 0.0)  # the mug's hidden half-turn holds the truth
    z = rng.normal(size=6)
    resolved, views = False, []
    for d in np.linspace(cfg.start, cfg.end, cfg.frames):
        sigma = per_m * d
        z = cfg.drift_correlation * z + math.sqrt(1 - cfg.drift_correlation**2) * rng.normal(size=6)
        resolved |= sym.kind != "ring" and rng.random() < cfg.resolve_rate * cfg.end / d
        centre = np.linalg.inv(trials.error_pose(sigma * z))
        n = cfg.samples
        if resolved:
            offsets, est = np.zeros(n), 0.0
        elif sym.kind == "flip":
            # Calibrated: a mode of mass m holds the truth with probability m.
            m = rng.uniform(0.3, 0.7)
            mass = m if rng.random() < m else 1.0 - m  # the true mode's mass
            offsets = np.where(rng.random(n) < mass, 0.0, math.pi)
            est = 0.0 if mass >= 0.5 else math.pi
        else:
            lo, hi = (window, window + math.pi) if sym.kind == "arc" else (-math.pi, math.pi)
            offsets, est = rng.uniform(lo, hi, n), rng.uniform(lo, hi)
        samples = centre @ trials.about_axis(offsets, sym.axis_xy)
        samples = samples @ trials.error_pose(sigma * rng.normal(size=(n, 6)))
        weights = np.exp(cfg.weight_jitter * rng.normal(size=n))
        estimate = centre @ trials.about_axis(np.asarray(est), sym.axis_xy)
        visible = float(rng.uniform(*cfg.visible))
        views.append(trials.View(estimate, samples, weights, visible, bool(resolved), False))
    return trials.Trial(object_name, 0.0, tuple(seed), np.eye(4), tuple(views))


def run(config: IkExperimentConfig) -> Results:
    """Runs the experiment and, when `config.results_dir` is set, writes its tables.

    Returns:
      The results: the table rows (per method and object, then per method over all objects),
      every trial record, and wall times (s) of each object's sweep and evaluation.
    """

    def simulator(name: str):
        cfg = ik.default_config(name)
        return ik.make_simulator(
            dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, batch_size=config.batch_size))
        )

    def plan(name: str):
        for k in range(config.trials):
            entropy = trial_seed(config.seed, name, k)
            yield k, make_approach(name, entropy, config.approach), entropy

    return run_objects(config, simulator, plan, write_results)


def write_results(results: Results, out_dir: str | Path) -> None:
    """Writes `table_ik.csv`, `table_ik.md` and `trials_ik.csv` into `out_dir` (created)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    reports.write_table(results.rows, out / "table_ik.csv")
    reports.write_trials(results.records, out / "trials_ik.csv", TRIAL_COLUMNS)
    (out / "table_ik.md").write_text(markdown_table(results))


def markdown_table(results: Results) -> str:
    """The totals per method next to the paper's numbers."""
    lines = [
        "| Method | Successes | Failures | Abandoned | Avg frames | Paper S | Paper F |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for method in METHODS:
        t = results.row(method)
        s, f = PAPER[method]
        lines.append(
            f"| {method} | {t.successes} | {t.failures} | {t.trials - t.attempts} | "
            f"{t.avg_views:.2f} | {s} | {f} |"
        )
    note = "\nOf 50 trials per method (5 objects x 10). Paper: the seed paper's IK experiment.\n"
    return "\n".join(lines) + "\n" + note


def default_config() -> IkExperimentConfig:
    """The IK experiment of the seed paper's second task: 5 objects x 10 approaches."""
    return IkExperimentConfig()


def config_from_dict(d: Mapping[str, Any]) -> IkExperimentConfig:
    """Builds an `IkExperimentConfig` from plain mappings (e.g. a resolved Hydra config).

    Raises:
      ValueError: on an unknown key (named in the message) or a bad value.
    """
    return from_dict(IkExperimentConfig, d, "experiment")


def report(results: Results) -> str:
    """What `taskpose-evaluate task=ik` prints: the table of `markdown_table`."""
    return markdown_table(results)
