"""The grasp decision experiment on the perception loop: rendered views, a tracker, a world that
differs from the map, seeds, intervals and paired tests.

Per object:

1. **Map.** The acceptance map is swept (or resumed) on the procedural stand-in with nominal
   physics (`maps_dir/<object>.zarr`).
2. **Trials.** For every seed (the table's and the tuning seeds) and trial of the plan (4 at 0 %,
   8 at about 30 %, 8 at about 50 % first-view occlusion), the perception loop renders the world's
   mesh from eight viewpoints and the tracker follows it (`loop.PerceptionLoop`). At every view
   each method's score is recorded: Ours the success probability of the tracker's posterior
   against the map, VC the tracker's confidence, every GU reduction its p-value, BE 1.
3. **World.** The estimate of *every* view is executed: its true error `inv(estimate) @ truth` is
   simulated by the task's public simulator on the world's object (the real YCB mesh when
   `world.ycb_dir` is set, else the stand-in), with friction, mass and grip force of one of
   `world.draws` physics draws (`sweep.physics_draws`, uniform within `±world.spread`; the draw is
   fixed per trial so that every method meets the same world). Executing every view makes every
   threshold's outcome known, so the success-failure curves need no further simulation; the
   map's verdict on the same true error (its cell's acceptance) is kept beside the outcome.
4. **Decisions.** A method executes at the first view whose score reaches its threshold. Two sets
   of thresholds: the paper's (Ours 0.6, VC 0.7, GU 0.05) and thresholds tuned on the tuning seeds
   (the most successes with at most `tune_max_failure_rate` failures per trial), which the table
   seeds never see.

`run(config)` returns the `Results` and writes `table_grasp.csv` (per method and object, counts
over the table seeds with Wilson 95 % intervals and the seed count), `trials_grasp.csv` (one row per
method, trial and view), `comparisons_grasp.csv` (Ours against each baseline on the same trials:
exact McNemar and a paired bootstrap), `table_grasp.md` and the figures.
"""

import csv
import dataclasses
import json
import math
import resource
import time
import zlib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from taskpose_mjx import plotting
from taskpose_mjx.config import from_dict
from taskpose_mjx.core.acceptance_map import open_acceptance
from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.core.se3 import pose_from_error
from taskpose_mjx.core.success_probability import success_probability
from taskpose_mjx.evaluation import statistics
from taskpose_mjx.evaluation.experiments.journal import Journal
from taskpose_mjx.evaluation.perception import decisions
from taskpose_mjx.evaluation.perception.loop import PerceptionConfig, PerceptionLoop
from taskpose_mjx.outcomes import SUCCEEDED, Outcome
from taskpose_mjx.sim import boundary, objects
from taskpose_mjx.sim.scenes.grasp import SimConfig
from taskpose_mjx.sim.sweep import RandomizeConfig, physics_draws, run_sweep
from taskpose_mjx.sim.tasks import grasp

# The seed paper's Table I (100 trials per method): successes (unstable), failures.
PAPER = {"Ours": (91, 19, 6), "GU": (75, 21, 16), "VC": (72, 24, 28), "BE": (58, 14, 42)}
BASE_METHODS = ("Ours", "GU", "VC", "BE")
_R20 = math.radians(20.0)
# The maps' grids. The default is the reduced one (4,050 cells per object: tz fixed, 20° rotation
# steps), so that the default run's whole CPU time, maps included, stays well under an hour on two
# cores; the CPU grid (`grasp.CPU_GRID`, 24,300 cells, the synthetic mode's) costs six times as
# much per map.
REDUCED_GRID = ErrorGrid((0.02, 0.02, 0.0), 0.01, (_R20, _R20, math.pi), _R20)
TABLE_COLUMNS = (
    "method",
    "thresholds",
    "threshold",
    "object",
    "trials",
    "attempts",
    "successes",
    "unstable",
    "failures",
    "avg_views",
    "successes_ci_low",
    "successes_ci_high",
    "failures_ci_low",
    "failures_ci_high",
    "seeds",
)
TRIAL_COLUMNS = (
    "method",
    "thresholds",
    "split",
    "seed",
    "object",
    "trial",
    "level",
    "view",
    "true_occlusion",
    "tracker_confidence",
    "p_success",
    "score",
    "threshold",
    "executes",
    "true_error",
    "map_accepts",
    "outcome",
    "draw",
)


@dataclasses.dataclass(frozen=True)
class Thresholds:
    """The paper's thresholds.

    Attributes:
      ours: Ours executes at a success probability of at least this.
      vc: VC at a tracker confidence of at least this.
      gu: GU at a Henze-Zirkler p-value of at least this.
    """

    ours: float = 0.6
    vc: float = 0.7
    gu: float = 0.05


@dataclasses.dataclass(frozen=True)
class WorldConfig:
    """Where the grasps are executed.

    Attributes:
      ycb_dir: a folder holding the YCB meshes as `<id>/textured.obj` (`objects.YCB_IDS`), rendered
        and executed in place of the stand-ins; None keeps the stand-ins (the map's own objects).
      coacd_cache: the CoACD cache of the real meshes' collision hulls (default cache when None).
      draws: physics draws (friction, mass, grip force); draw 0 is the nominal physics. Each
        draw of an object starts its own simulator (a native pool), so fewer draws cost less.
      spread: each drawn parameter is the nominal one times `U(1 - spread, 1 + spread)`.
      seed: seed of the draws.
    """

    ycb_dir: str | None = None
    coacd_cache: str | None = None
    draws: int = 4
    spread: float = 0.2
    seed: int = 0

    def __post_init__(self):
        if self.draws < 1:
            raise ValueError(f"world.draws must be at least 1, got {self.draws}")
        if not 0.0 <= self.spread < 1.0:
            raise ValueError(f"world.spread must lie in [0, 1), got {self.spread}")


@dataclasses.dataclass(frozen=True)
class ExperimentConfig:
    """The experiment (module docstring).

    Attributes:
      objects: the objects.
      occlusions: `(level, trials)` per object and seed: the paper's 4 at 0, 8 at 0.3, 8 at 0.5.
      seeds: the seeds of the table (each a run of every trial of the plan). One by default (the
        reduced run); RESULTS.md's full run has five.
      tuning_seeds: the seeds the tuned thresholds are chosen on (never in the table).
      perception: the perception loop (scene, sensor, tracker).
      thresholds: the paper's thresholds.
      gu: GU's reductions; the first is the table's GU, the others are reported beside it.
      ours_p_thres: Ours drops error cells at or below this probability.
      count_unstable: whether the map counts unstable successes as accepted.
      tune_max_failure_rate: the tuned threshold of a method gives the most successes on the
        tuning seeds with at most this many failures per trial.
      grid: the maps' error grid (`REDUCED_GRID` by default; the full run may use `grasp.CPU_GRID`).
      sim: how grasps are simulated (sweeps and executions).
      world: where the grasps are executed.
      maps_dir: maps are cached at `maps_dir/<object>.zarr`.
      sdf_cache: the tracker models' SDF cache (default cache when None).
      results_dir: where the tables and figures go; nothing is written when empty.
      progress: progress bars.
    """

    objects: tuple[str, ...] = objects.PROCEDURAL_OBJECTS
    occlusions: tuple[tuple[float, int], ...] = ((0.0, 4), (0.3, 8), (0.5, 8))
    seeds: tuple[int, ...] = (0,)
    tuning_seeds: tuple[int, ...] = (100,)
    perception: PerceptionConfig = PerceptionConfig()
    thresholds: Thresholds = Thresholds()
    gu: tuple[decisions.GUReduction, ...] = (
        decisions.GUReduction(100, "logmap", True),
        decisions.GUReduction(500, "logmap", True),
        decisions.GUReduction(500, "euler", False),
        decisions.GUReduction(500, "translation", True),
    )
    ours_p_thres: float = 0.0
    count_unstable: bool = True
    tune_max_failure_rate: float = 0.05
    grid: ErrorGrid = REDUCED_GRID
    sim: SimConfig = SimConfig(backend="native", batch_size=512)
    world: WorldConfig = WorldConfig()
    maps_dir: str = "maps/grasp_reduced"
    sdf_cache: str | None = None
    results_dir: str = "results/reduced"
    progress: bool = True

    def __post_init__(self):
        unknown = [o for o in self.objects if o not in objects.PROCEDURAL_OBJECTS]
        if unknown or not self.objects:
            raise ValueError(
                f"objects must be some of {list(objects.PROCEDURAL_OBJECTS)}, got {unknown}"
            )
        if not self.seeds:
            raise ValueError("the experiment needs at least one table seed")
        if set(self.seeds) & set(self.tuning_seeds):
            raise ValueError("tuning seeds must differ from the table's seeds")
        if not self.gu:
            raise ValueError("GU needs at least one reduction")
        if not self.occlusions or any(n < 0 or not 0 <= lv <= 0.9 for lv, n in self.occlusions):
            raise ValueError("occlusions must be (level in [0, 0.9], trials >= 0) pairs")

    @property
    def methods(self) -> tuple[str, ...]:
        """Every method: Ours, each GU reduction, VC, BE."""
        return ("Ours", *(g.name for g in self.gu), "VC", "BE")


def default_config() -> ExperimentConfig:
    """The reduced run of the seed paper's experiment on the perception loop: 5 objects x 20
    trials, one table seed and one tuning seed (200 trials), the reduced grid, 4 physics draws."""
    return ExperimentConfig()


def config_from_dict(d: Mapping[str, Any]) -> ExperimentConfig:
    """Builds the config from plain nested mappings (a resolved Hydra config).

    Nested sections are mappings of their dataclass's fields, `grid` of `t_limits, t_step,
    r_limits, r_step`, `gu` a list of `{samples, parametrisation, dequantize}`; lists become tuples;
    missing fields take their defaults.

    Raises:
      ValueError: on an unknown key (named with its section) or a bad value.
    """
    return from_dict(ExperimentConfig, d, "experiment")


def trial_plan(config: ExperimentConfig) -> list[tuple[int, float]]:
    """`(trial index, occlusion level)` of each trial of one object and seed, in order."""
    levels = [level for level, n in config.occlusions for _ in range(n)]
    return list(enumerate(levels))


def trial_entropy(seed: int, object_name: str, k: int) -> tuple[int, int, int]:
    """The entropy of trial `k` of an object under a seed, whichever objects a run includes."""
    return (seed, zlib.crc32(object_name.encode()), k)


@dataclasses.dataclass(frozen=True)
class ViewRecord:
    """One view of one trial, as every method saw it, and its execution in the world.

    Attributes:
      seed, object, trial, level: which trial (level: the requested first-view occlusion).
      view: 1-based.
      true_occlusion: measured from the rendered masks.
      confidence: the tracker's confidence (VC's score).
      scores: every method's score at this view.
      true_error: the estimate's true error 6-vector.
      map_accepts: the map's verdict on that error (its cell's acceptance).
      code: the outcome of executing this view's estimate in the world.
      draw: the trial's physics draw.
    """

    seed: int
    object: str
    trial: int
    level: float
    view: int
    true_occlusion: float
    confidence: float
    scores: dict[str, float]
    true_error: tuple[float, ...]
    map_accepts: bool
    code: int
    draw: int


@dataclasses.dataclass(frozen=True)
class Row:
    """One line of the table: a method under a set of thresholds, over the table seeds."""

    method: str
    thresholds: str
    threshold: float
    object: str
    trials: int
    attempts: int
    successes: int
    unstable: int
    failures: int
    avg_views: float
    successes_ci_low: float
    successes_ci_high: float
    failures_ci_low: float
    failures_ci_high: float
    seeds: int


@dataclasses.dataclass(frozen=True)
class Results:
    """The experiment's outcome.

    Attributes:
      config: the config it ran.
      views: every view record (table and tuning seeds).
      thresholds: per threshold set (`paper`, `tuned`), each method's threshold.
      rows: the table.
      comparisons: Ours against each baseline, per threshold set and outcome.
      timings: seconds per stage.
      sweeps: each object's sweep summary line.
      complete: False when a deadline stopped the run before every trial was done.
      cpu_s: CPU seconds (this process and the pools' workers) of each object's sweep
        (`sweep/<object>`) and trials (`trials/<object>`: tracking, scores, executions), and of
        the whole run before its outputs are written (`run`).
      tracked: per object, the trials tracked by this run (not read from the journal).
    """

    config: ExperimentConfig
    views: tuple[ViewRecord, ...]
    thresholds: dict[str, dict[str, float]]
    rows: tuple[Row, ...]
    comparisons: tuple[statistics.PairedComparison, ...]
    timings: dict[str, float]
    sweeps: dict[str, str]
    complete: bool = True
    cpu_s: dict[str, float] = dataclasses.field(default_factory=dict)
    tracked: dict[str, int] = dataclasses.field(default_factory=dict)

    def row(self, method: str, thresholds: str = "paper", object_name: str = "all") -> Row:
        """The row of a method (and threshold set and object)."""
        return next(
            r
            for r in self.rows
            if (r.method, r.thresholds, r.object) == (method, thresholds, object_name)
        )


def _trials(views: Sequence[ViewRecord]) -> dict[tuple, list[ViewRecord]]:
    out: dict[tuple, list[ViewRecord]] = {}
    for v in views:
        out.setdefault((v.seed, v.object, v.trial), []).append(v)
    for vs in out.values():
        vs.sort(key=lambda r: r.view)
    return out


def outcomes(
    views: Sequence[ViewRecord], method: str, threshold: float
) -> dict[tuple, tuple[int, int]]:
    """Per trial `(view executed at, code)`; `(0, 0)` when the method abandons it."""
    out = {}
    for key, vs in _trials(views).items():
        v = decisions.first_execution([r.scores[method] for r in vs], threshold)
        out[key] = (v, vs[v - 1].code if v else 0)
    return out


def tune(
    views: Sequence[ViewRecord], method: str, max_failure_rate: float, fallback: float
) -> float:
    """The threshold with the most successes and at most `max_failure_rate` failures per trial
    (ties: the lower threshold); `fallback` when no views are given."""
    if not views:
        return fallback
    candidates = sorted({r.scores[method] for r in views} | {fallback})
    best = None
    for t in candidates:
        res = outcomes(views, method, t).values()
        n = len(res)
        s = sum(c in SUCCEEDED for v, c in res if v)
        f = sum(c not in SUCCEEDED for v, c in res if v)
        key = (f <= max_failure_rate * n, s if f <= max_failure_rate * n else -f)
        if best is None or key > best[0]:
            best = (key, t)
    return float(best[1])


def _row(
    views: Sequence[ViewRecord],
    method: str,
    label: str,
    threshold: float,
    scope: str,
    seeds: int,
) -> Row:
    res = list(outcomes(views, method, threshold).values())
    done = [(v, c) for v, c in res if v]
    s = sum(c in SUCCEEDED for _, c in done)
    f = len(done) - s
    s_ci = statistics.proportion_interval(s, len(res))
    f_ci = statistics.proportion_interval(f, len(res))
    return Row(
        method=method,
        thresholds=label,
        threshold=threshold,
        object=scope,
        trials=len(res),
        attempts=len(done),
        successes=s,
        unstable=sum(c == Outcome.UNSTABLE for _, c in done),
        failures=f,
        avg_views=float(np.mean([v for v, _ in done])) if done else float("nan"),
        successes_ci_low=s_ci[0] * len(res),
        successes_ci_high=s_ci[1] * len(res),
        failures_ci_low=f_ci[0] * len(res),
        failures_ci_high=f_ci[1] * len(res),
        seeds=seeds,
    )


def summarise(
    config: ExperimentConfig, views: Sequence[ViewRecord]
) -> tuple[dict[str, dict[str, float]], tuple[Row, ...], tuple[statistics.PairedComparison, ...]]:
    """Thresholds (paper and tuned), the table rows and the paired comparisons of the views."""
    table = [v for v in views if v.seed in config.seeds]
    tuning = [v for v in views if v.seed in config.tuning_seeds]
    paper = {"Ours": config.thresholds.ours, "VC": config.thresholds.vc, "BE": 0.0}
    paper |= {g.name: config.thresholds.gu for g in config.gu}
    tuned = {
        m: (tune(tuning, m, config.tune_max_failure_rate, t) if m != "BE" else 0.0)
        for m, t in paper.items()
    }
    sets = {"paper": paper, "tuned": tuned}
    rows, comparisons = [], []
    for label, thresholds in sets.items():
        for scope in (*config.objects, "all"):
            scoped = [v for v in table if scope in ("all", v.object)]
            for m in config.methods:
                seeds = len({v.seed for v in scoped})  # a partial run may lack an object's seed
                rows.append(_row(scoped, m, label, thresholds[m], scope, seeds))
        ours = outcomes(table, "Ours", thresholds["Ours"])
        keys = sorted(ours)
        for m in config.methods[1:]:
            other = outcomes(table, m, thresholds[m])
            for outcome in ("success", "failure"):

                def hit(res, key, outcome=outcome):
                    v, c = res[key]
                    good = c in SUCCEEDED
                    return bool(v) and (good if outcome == "success" else not good)

                a = np.array([hit(ours, k) for k in keys])
                b = np.array([hit(other, k) for k in keys])
                c = statistics.compare("Ours", m, outcome, a, b)
                comparisons.append(dataclasses.replace(c, method=f"Ours ({label})"))
    return sets, tuple(rows), tuple(comparisons)


def world_object(config: ExperimentConfig, name: str) -> objects.ObjectConfig:
    """The object config of the world: the real mesh of `world.ycb_dir`, else the stand-in."""
    base = objects.default_config(name)
    if config.world.ycb_dir is None:
        return base
    mesh = Path(config.world.ycb_dir).expanduser() / objects.YCB_IDS[name] / "textured.obj"
    if not mesh.is_file():
        raise ValueError(f"world.ycb_dir has no mesh for {name}: {mesh} is missing")
    return dataclasses.replace(base, mesh=str(mesh))


def _map_verdicts(acceptance: Any, config: ExperimentConfig, errors: np.ndarray) -> np.ndarray:
    """Whether the map accepts each true error: its cell's acceptance (outside the grid: no)."""
    import jax

    poses = jax.numpy.asarray(pose_from_error(errors), jax.numpy.float32)
    eye = jax.numpy.eye(4)
    one = jax.jit(jax.vmap(lambda p: success_probability(acceptance, config.grid, eye, p[None])))
    return np.asarray(one(poses)) > 0.5


class _World:
    """The world's simulators of one object, one per physics draw, made on first use and kept
    for the object's every execution (a process pool starts once per draw)."""

    def __init__(self, config: ExperimentConfig, name: str):
        world = dataclasses.replace(
            grasp.default_config(name), object=world_object(config, name), sim=config.sim
        )
        randomize = RandomizeConfig(
            n=config.world.draws, seed=config.world.seed, spread=config.world.spread
        )
        self._configs, _ = physics_draws(world, randomize)
        self._coacd_cache = config.world.coacd_cache
        self._simulators: dict[int, boundary.Simulator] = {}

    def execute(self, errors: np.ndarray, draws: np.ndarray) -> np.ndarray:
        """Outcome codes of true errors executed in the world, each under its physics draw."""
        codes = np.zeros(len(errors), np.uint8)
        for k in np.unique(draws):
            idx = np.flatnonzero(draws == k)
            if k not in self._simulators:
                cfg = self._configs[k]
                obj = objects.load_object(cfg.object, self._coacd_cache)
                self._simulators[k] = grasp.make_simulator(cfg, obj)
            codes[idx] = boundary.run_batches(self._simulators[k], errors[idx])
        return codes

    def close(self) -> None:
        for simulator in self._simulators.values():
            simulator.close()
        self._simulators.clear()


JOURNAL = "grasp_perception.journal.jsonl"
# Fields that change the summary, not the records: a journal resumes across them (records are
# keyed by object and seed, so a run of fewer objects or other seeds reuses those done).
_UNJOURNALED = (
    "objects",
    "seeds",
    "tuning_seeds",
    "thresholds",
    "tune_max_failure_rate",
    "maps_dir",
    "sdf_cache",
    "results_dir",
    "progress",
)


def journal_config(config: ExperimentConfig) -> dict:
    """The part of the config that decides the journal's records (hashed in its first line)."""
    d = dataclasses.asdict(config)
    for k in _UNJOURNALED:
        d.pop(k)
    d["grid"] = config.grid.to_attrs()
    for k in ("batch_size", "workers"):
        d["sim"].pop(k, None)
    d["world"].pop("coacd_cache")
    return d


def _track(
    config: ExperimentConfig,
    perception: PerceptionLoop,
    acceptance: Any,
    name: str,
    seed: int,
    k: int,
    level: float,
    timings: dict[str, float],
) -> list[dict]:
    """One trial through the perception loop: every view's scores, truth and physics draw."""
    entropy = trial_entropy(seed, name, k)
    trial = perception.run(level, entropy)
    for stage, dt in trial.timings.items():
        timings[f"{stage}/{name}"] = timings.get(f"{stage}/{name}", 0.0) + dt
    t1 = time.perf_counter()
    draw = int(np.random.default_rng((*entropy, 1)).integers(config.world.draws))
    out = []
    for v, view in enumerate(trial.views):
        scores = {
            "Ours": decisions.score_rotation_set(
                acceptance, config.grid, view.posterior, config.ours_p_thres
            ),
            "VC": view.confidence,
            "BE": 1.0,
        }
        view_seed = int(np.random.SeedSequence((*entropy, v)).generate_state(1)[0])
        jitter = config.perception.tracker.jitter
        for g in config.gu:
            scores[g.name] = decisions.gu_score(view.posterior, g, view_seed, jitter)
        out.append(
            dict(
                seed=seed,
                object=name,
                trial=k,
                level=level,
                view=v + 1,
                true_occlusion=float(view.true_occlusion),
                confidence=float(view.confidence),
                scores=scores,
                true_error=[float(e) for e in trial.true_error(v)],
                draw=draw,
            )
        )
    timings[f"score/{name}"] = timings.get(f"score/{name}", 0.0) + time.perf_counter() - t1
    return out


def cpu_seconds() -> float:
    """User and system CPU seconds of this process (every thread) and of its waited-for children:
    a simulator's pool workers count once it is closed."""
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + children.ru_utime + children.ru_stime


def run(config: ExperimentConfig, deadline: float | None = None) -> Results:
    """Runs the experiment (module docstring) and writes its outputs to `config.results_dir`.

    With a `results_dir`, every tracked trial and its executions go into its journal (`JOURNAL`,
    `journal.Journal`) as soon as they are done; a rerun of the same config resumes from it (more
    seeds or objects reuse those done), so an interruption loses at most the trial under way.

    Args:
      config: the experiment.
      deadline: a `time.time()` after which no new trial is tracked: the trials done so far (in
        this run or in the journal, by any run) are executed and summarised (`Results.complete`
        is then False), and a rerun resumes.

    Raises:
      AcceptanceMapError: when a cached map was swept with another grid or task config.
      JournalError: when the results folder's journal was written under another config.
      ValueError: when `world.ycb_dir` lacks an object's mesh.
    """
    from tqdm.auto import tqdm

    start = time.perf_counter()
    cpu0 = cpu_seconds()
    timings: dict[str, float] = {}
    cpu: dict[str, float] = {}
    tracked: dict[str, int] = {}
    sweeps: dict[str, str] = {}
    records: list[ViewRecord] = []
    seeds = (*config.tuning_seeds, *config.seeds)
    plan = trial_plan(config)
    stopped = False
    book = (
        Journal(Path(config.results_dir) / JOURNAL, journal_config(config))
        if config.results_dir
        else None
    )
    bar = tqdm(
        total=len(config.objects) * len(seeds) * len(plan),
        desc="perception trials",
        unit="trial",
        disable=not config.progress,
    )
    try:
        for name in config.objects:
            t0, c0 = time.perf_counter(), cpu_seconds()
            cfg = dataclasses.replace(grasp.default_config(name), sim=config.sim)
            simulator = grasp.make_simulator(cfg)
            try:
                store = Path(config.maps_dir) / f"{name}.zarr"
                summary = run_sweep(store, config.grid, simulator, progress=config.progress)
            finally:
                simulator.close()
            sweeps[name] = summary.line()
            amap = open_acceptance(store)
            acceptance = amap.acceptance(config.count_unstable)
            # Ours's scores and the world's physics follow the map's config: a map swept anew
            # (other physics) makes the journal's records of this object stale.
            map_hash = amap.attrs["config_hash"]
            timings[f"sweep/{name}"] = time.perf_counter() - t0
            c1 = cpu_seconds()
            cpu[f"sweep/{name}"] = c1 - c0
            tracked[name] = 0
            world_cfg = world_object(config, name)
            perception = None
            world = _World(config, name)
            try:
                for seed in seeds:
                    chunk = []
                    for k, level in plan:
                        key = ("trial", name, map_hash, seed, k)
                        if book is not None and key in book:
                            views = book[key]
                        elif deadline is not None and time.time() > deadline:
                            stopped = True  # past the deadline: only what the journal holds
                            continue
                        else:
                            if perception is None:
                                t0 = time.perf_counter()
                                vertices, faces, _ = objects.load_mesh(world_cfg)
                                perception = PerceptionLoop(
                                    name,
                                    (vertices, faces),
                                    cfg=config.perception,
                                    sdf_cache=config.sdf_cache,
                                )
                                timings[f"setup/{name}"] = time.perf_counter() - t0
                            views = _track(
                                config, perception, acceptance, name, seed, k, level, timings
                            )
                            tracked[name] += 1
                            if book is not None:
                                book.add(key, views)
                        chunk.append((k, views))
                        bar.update(1)
                    # The seed's executions in one batch per physics draw, journaled per trial.
                    todo = [
                        (k, views)
                        for k, views in chunk
                        if book is None or ("codes", name, map_hash, seed, k) not in book
                    ]
                    codes = {}
                    if todo:
                        t0 = time.perf_counter()
                        flat = [p for _, views in todo for p in views]
                        done = world.execute(
                            np.array([p["true_error"] for p in flat]),
                            np.array([p["draw"] for p in flat]),
                        )
                        timings[f"execute/{name}"] = (
                            timings.get(f"execute/{name}", 0.0) + time.perf_counter() - t0
                        )
                        at = 0
                        for k, views in todo:
                            codes[k] = [int(c) for c in done[at : at + len(views)]]
                            at += len(views)
                            if book is not None:
                                book.add(("codes", name, map_hash, seed, k), codes[k])
                    for k, views in chunk:
                        trial_codes = (
                            codes[k] if k in codes else book[("codes", name, map_hash, seed, k)]
                        )
                        errors = np.array([p["true_error"] for p in views])
                        verdicts = _map_verdicts(acceptance, config, errors)
                        records += [
                            ViewRecord(
                                map_accepts=bool(a),
                                code=int(c),
                                **{**p, "true_error": tuple(p["true_error"])},
                            )
                            for p, a, c in zip(views, verdicts, trial_codes, strict=True)
                        ]
            finally:
                world.close()
                if perception is not None:
                    perception.close()
                cpu[f"trials/{name}"] = cpu_seconds() - c1
    finally:
        bar.close()
    thresholds, rows, comparisons = summarise(config, records)
    timings["total"] = time.perf_counter() - start
    cpu["run"] = cpu_seconds() - cpu0
    results = Results(
        config,
        tuple(records),
        thresholds,
        rows,
        comparisons,
        timings,
        sweeps,
        not stopped,
        cpu,
        tracked,
    )
    if config.results_dir:
        write_results(results, config.results_dir)
    return results


def _fmt(x: float) -> str:
    return f"{x:.4g}"


def _exact(x: float) -> str:
    """Scores and thresholds to the digits that keep `score >= threshold` as the run decided it
    (a tuned threshold is one of the scores)."""
    return repr(float(x))


def write_results(results: Results, out_dir: str | Path) -> None:
    """Writes `table_grasp.csv`, `trials_grasp.csv`, `comparisons_grasp.csv`, `table_grasp.md`,
    `table_grasp.png`, `thresholds_grasp.png`, `scores_grasp.png` and `timings_grasp.json` (the
    run's wall seconds per stage and object, CPU seconds per object's sweep and trials, trials
    tracked per object).

    Args:
      results: the experiment's results.
      out_dir: the folder (created).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "table_grasp.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(TABLE_COLUMNS)
        for r in results.rows:
            writer.writerow(
                [_fmt(v) if isinstance(v, float) else v for v in dataclasses.astuple(r)]
            )
    config = results.config
    with open(out / "trials_grasp.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(TRIAL_COLUMNS)
        trials = _trials(results.views)
        for label, thresholds in results.thresholds.items():
            for m in config.methods:
                t = thresholds[m]
                for vs in trials.values():
                    first = decisions.first_execution([r.scores[m] for r in vs], t)
                    for r in vs:
                        writer.writerow(
                            [
                                m,
                                label,
                                "table" if r.seed in config.seeds else "tuning",
                                r.seed,
                                r.object,
                                r.trial,
                                r.level,
                                r.view,
                                _fmt(r.true_occlusion),
                                _exact(r.confidence),
                                _exact(r.scores["Ours"]),
                                _exact(r.scores[m]),
                                _exact(t),
                                int(r.view == first),
                                " ".join(f"{e:.4g}" for e in r.true_error),
                                int(r.map_accepts),
                                r.code,
                                r.draw,
                            ]
                        )
    with open(out / "comparisons_grasp.csv", "w", newline="") as f:
        writer = csv.writer(f)
        fields = [x.name for x in dataclasses.fields(statistics.PairedComparison)]
        writer.writerow(fields)
        for c in results.comparisons:
            writer.writerow(
                [
                    _fmt(getattr(c, k)) if isinstance(getattr(c, k), float) else getattr(c, k)
                    for k in fields
                ]
            )
    (out / "table_grasp.md").write_text(markdown(results))
    plotting.plot_perception_counts(results, PAPER).savefig(out / "table_grasp.png", dpi=110)
    plotting.plot_threshold_curves(results).savefig(out / "thresholds_grasp.png", dpi=110)
    plotting.plot_scores_against_outcomes(results).savefig(out / "scores_grasp.png", dpi=110)
    timings = {"wall_s": results.timings, "cpu_s": results.cpu_s, "tracked": results.tracked}
    (out / "timings_grasp.json").write_text(json.dumps(timings, indent=1) + "\n")


def disagreement(views: Sequence[ViewRecord]) -> dict[str, int]:
    """How the map's verdict and the executed outcome of the same true errors compare."""
    ok = np.array([v.code in SUCCEEDED for v in views], bool)
    acc = np.array([v.map_accepts for v in views], bool)
    return {
        "views": len(views),
        "map accepts, world succeeds": int((acc & ok).sum()),
        "map accepts, world fails": int((acc & ~ok).sum()),
        "map rejects, world succeeds": int((~acc & ok).sum()),
        "map rejects, world fails": int((~acc & ~ok).sum()),
    }


def _ci(low: float, high: float) -> str:
    return f"[{low:.0f}, {high:.0f}]"


def markdown(results: Results) -> str:
    """The tables of RESULTS.md: per method, successes (unstable) and failures with 95 %
    intervals over the table seeds, per object and in total, the paper's beside ours; GU over its
    reductions; the paired comparisons; the map against the world; Ours's calibration."""
    config = results.config
    table = [v for v in results.views if v.seed in config.seeds]
    lines = []
    for label in ("paper", "tuned"):
        th = results.thresholds[label]
        head = ["Method", "threshold", *(o.replace("_", " ") for o in config.objects)]
        head += ["Total S (U)", "S 95 % CI", "Total F", "F 95 % CI", "Abandoned", "Avg views"]
        head += ["Paper S (U)", "Paper F"]
        lines += [f"**Thresholds: {label}**", "", "| " + " | ".join(head) + " |"]
        lines.append("|" + "---|" * len(head))
        for m in config.methods:
            cells = [m, f"{th[m]:.3g}"]
            for o in config.objects:
                r = results.row(m, label, o)
                cells.append(f"{r.successes} ({r.unstable}) / {r.failures}")
            r = results.row(m, label)
            base = "GU" if m.startswith("GU") else m
            ps = PAPER[base] if m in BASE_METHODS or m == config.gu[0].name else None
            cells += [
                f"{r.successes} ({r.unstable})",
                _ci(r.successes_ci_low, r.successes_ci_high),
                str(r.failures),
                _ci(r.failures_ci_low, r.failures_ci_high),
                str(r.trials - r.attempts),
                f"{r.avg_views:.2f}",
                f"{ps[0]} ({ps[1]})" if ps else "",
                str(ps[2]) if ps else "",
            ]
            lines.append("| " + " | ".join(cells) + " |")
        n = results.row("BE", label).trials
        per_seed = {}
        for v in table:
            if v.view == 1:
                per_seed[v.seed] = per_seed.get(v.seed, 0) + 1
        seeds = ", ".join(f"seed {s}: {k}" for s, k in sorted(per_seed.items()))
        lines += ["", f"{n} trials per method ({seeds})."]
        lines.append("")
    lines += [
        "**Ours against each baseline on the same trials** (exact McNemar p; paired bootstrap 95 % interval of the difference in rate)",
        "",
    ]
    lines.append(
        "| thresholds | baseline | outcome | Ours only | baseline only | p | difference | 95 % CI |"
    )
    lines.append("|---|---|---|---|---|---|---|---|")
    for c in results.comparisons:
        lines.append(
            f"| {c.method[6:-1]} | {c.baseline} | {c.outcome} | {c.method_only} | {c.baseline_only} "
            f"| {c.p_value:.2g} | {c.difference:+.3f} | [{c.ci_low:+.3f}, {c.ci_high:+.3f}] |"
        )
    d = disagreement(table)
    executed = []
    for th in results.thresholds.values():
        for m in config.methods:
            for key, (v, _) in outcomes(table, m, th[m]).items():
                if v:
                    executed.append(_trials(table)[key][v - 1])
    de = disagreement(executed) if executed else None
    lines += [
        "",
        "**The map against the world** (the same true errors: map verdict on the stand-in with nominal physics, outcome in the world)",
        "",
    ]
    lines.append(
        "| views | map accepts, world succeeds | map accepts, world fails | map rejects, world succeeds | map rejects, world fails | disagree |"
    )
    lines.append("|---|---|---|---|---|---|")
    for what, dd in (("every view", d), ("executions", de)):
        if dd:
            dis = dd["map accepts, world fails"] + dd["map rejects, world succeeds"]
            lines.append(
                f"| {what} ({dd['views']}) | {dd['map accepts, world succeeds']} | "
                f"{dd['map accepts, world fails']} | {dd['map rejects, world succeeds']} | "
                f"{dd['map rejects, world fails']} | {dis / max(dd['views'], 1):.1%} |"
            )
    th = results.thresholds["paper"]["Ours"]
    done = [(k, v) for k, (v, _) in outcomes(table, "Ours", th).items() if v]
    if done:
        trials = _trials(table)
        p = np.mean([trials[k][v - 1].scores["Ours"] for k, v in done])
        obs = np.mean([trials[k][v - 1].code in SUCCEEDED for k, v in done])
        lines += [
            "",
            f"Ours (paper threshold) executed {len(done)} times with a mean predicted success probability of {p:.3f}; {obs:.3f} of those executions succeeded.",
        ]
    return "\n".join(lines) + "\n"
