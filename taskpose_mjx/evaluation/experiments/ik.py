"""The IK approach experiment of the seed paper, in simulation: BE, VC, GU and Ours on the same trials.

Per object:

1. **Base.** The base pose `T_ob` is the centre of the grasp's acceptable region in its
   inverse-reachability map, facing the object (`base_selection.select_base`), at the object's
   place by the table.
2. **Map.** The IK acceptance map is swept (or resumed) on `grid` in the canonical frame (below)
   with that `T_ob`; a cell whose base stands in the table is INVALID, so never accepted.
3. **Trials.** For every seed and trial the object stands at its place, turned by a random twin of
   its declared symmetry (a half turn either way for boxes and bottles, any turn for the bowl; the
   mug's handle away from the robot); the robot drives towards it from `start` to `end` metres
   along a heading drawn in `headings`, and the tracker (`approach_tracking.TRACKERS`) reports a
   distribution at each of `frames` frames.
4. **Canonical frame.** At each frame the planner turns the estimate to its symmetric twin nearest
   the robot's approach (the twin whose planned base comes up to the table as the selected base
   does at the object's known place; `symmetry.canonical`), and every sample and the truth to their twins nearest that estimate:
   the bowl's ring, the boxes' flips and the hidden mug's arc collapse onto one pose. Every policy
   reads the canonical distribution; the true error is `inv(canonical estimate) @ canonical truth`.
5. **Protocol.** At each frame every policy first checks the planned base (`T_wo @ estimate @
   T_ob`) against the known table and waits if it would stand in it; otherwise it executes when
   its score reaches its threshold. An execution's base goes where planned and succeeds when
   collision-free IK reaches the true grasp from there (the IK task's rollout of the true error);
   after the last frame the trial is abandoned. A trial in which a policy would have executed into
   the table is a collision avoided.

`run(config)` writes `table_ik.csv` (per method and object: the counts with Wilson 95 % intervals,
the seeds, the collisions avoided), `trials_ik.csv` (one row per method and trial),
`comparisons_ik.csv` (Ours against each baseline on the same trials: exact McNemar and a paired
bootstrap), `table_ik.md` and `reachability_ik.png` (the inverse-reachability maps and bases); `taskpose-evaluate task=ik` runs it (`conf/experiment/ik.yaml`).
"""

import csv
import dataclasses
import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from taskpose_mjx import plotting
from taskpose_mjx.config import from_dict
from taskpose_mjx.core.acceptance_map import open_acceptance
from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.evaluation import approach_tracking, policies, statistics
from taskpose_mjx.evaluation.experiments import execute, trial_seed, view_seed
from taskpose_mjx.evaluation.policies import METHODS
from taskpose_mjx.outcomes import SUCCEEDED, Outcome
from taskpose_mjx.sim import objects
from taskpose_mjx.sim.objects import symmetry
from taskpose_mjx.sim.scenes import ik as robot
from taskpose_mjx.sim.sweep import run_sweep
from taskpose_mjx.sim.tasks import ik
from taskpose_mjx.sim.tasks.ik import base_selection

# The seed paper's IK experiment (50 trials per method): successes, failures.
PAPER = {"Ours": (48, 0), "GU": (44, 3), "VC": (45, 4), "BE": (45, 4)}
_P8 = math.pi / 8
TABLE_COLUMNS = (
    "method",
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
    "collisions_avoided",
)
TRIAL_COLUMNS = (
    "method",
    "seed",
    "object",
    "trial",
    "heading",
    "view",
    "code",
    "waits",
    "scores",
    "true_error",
)


@dataclasses.dataclass(frozen=True)
class ApproachConfig:
    """The robot's drive towards the object.

    Attributes:
      frames: frames between `start` and `end` (at least 30, the paper's approaches had 19-148).
      start, end: distance (m) of the first and last frame from the object.
      headings: (low, high) of the drive's heading (rad, uniform per trial), 0 straight at the
        table's open side; the camera looks along it.
      camera_height: the camera's height above the table top (m).
    """

    frames: int = 30
    start: float = 3.0
    end: float = 1.0
    headings: tuple[float, float] = (-math.pi / 4, math.pi / 4)
    camera_height: float = 0.5

    def __post_init__(self):
        if int(self.frames) != self.frames or self.frames < 1:
            raise ValueError(f"approach.frames must be a positive integer, got {self.frames}")
        if not self.start >= self.end > 0:
            raise ValueError(f"approach needs start >= end > 0, got {self.start}, {self.end}")
        lo, hi = (float(h) for h in self.headings)
        if not -math.pi / 2 < lo <= hi < math.pi / 2:
            raise ValueError("approach.headings must lie inside (-pi/2, pi/2): the open side")
        object.__setattr__(self, "headings", (lo, hi))

    def cameras(self, heading: float) -> np.ndarray:
        """(frames, 3) camera positions in the object's nominal frame along a drive heading."""
        d = np.linspace(self.start, self.end, self.frames)
        u = np.array([math.cos(heading), math.sin(heading)])
        return np.concatenate([-d[:, None] * u, np.full((len(d), 1), self.camera_height)], 1)


@dataclasses.dataclass(frozen=True)
class IkExperimentConfig:
    """The whole IK experiment.

    Attributes:
      objects: objects, each with its own inverse-reachability map and IK acceptance map.
      trials: trials per object and seed.
      seeds: the experiment's seeds; trial `k` of an object under seed `s` uses
        `trial_seed(s, object, k)`, whichever other objects or seeds a run includes.
      approach: the drive.
      tracker: the tracker's name (`approach_tracking.TRACKERS`).
      synthetic: the synthetic tracker's model.
      policy: the policies' thresholds (as in the grasp experiment).
      reachability: the planar grid of the inverse-reachability maps.
      grid: the maps' grid, in the canonical frame: translation +-30 cm at 10 cm, rz periodic at
        pi/8 (the paper's), rx and ry within one pi/8 step of zero: (7, 7, 7, 3, 3, 16) = 49,392
        cells. The objects stand upright on a known table, so a tilt beyond pi/8 is no estimate of
        them (the tracker's tilt spread is 0.03 rad at 3 m; a larger one falls outside the grid and
        counts as failure for Ours), and the whole ry range would cost 3 x 16 / 9 more cells.
      batch_size: cells per IK dispatch.
      maps_dir: maps are cached at `maps_dir/<object>.zarr`.
      results_dir: where the tables go; nothing is written when empty.
      progress: show the sweeps' progress bars.
    """

    objects: tuple[str, ...] = objects.PROCEDURAL_OBJECTS
    trials: int = 10
    seeds: tuple[int, ...] = (0, 1, 2)
    approach: ApproachConfig = ApproachConfig()
    tracker: str = "synthetic"
    synthetic: approach_tracking.SyntheticConfig = approach_tracking.SyntheticConfig()
    policy: policies.PolicyConfig = policies.PolicyConfig()
    reachability: base_selection.ReachabilityConfig = base_selection.ReachabilityConfig()
    grid: ErrorGrid = ErrorGrid((0.3, 0.3, 0.3), 0.1, (_P8, _P8, math.pi), _P8)
    batch_size: int = 1024
    maps_dir: str = "maps/ik_canonical"
    results_dir: str = "results"
    progress: bool = True

    def __post_init__(self):
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be distinct and at least one, got {self.seeds}")
        if self.trials < 1:
            raise ValueError(f"trials must be at least 1, got {self.trials}")
        if self.tracker not in approach_tracking.TRACKERS:
            raise ValueError(
                f"unknown tracker {self.tracker!r}; known trackers: {', '.join(approach_tracking.TRACKERS)}"
            )


@dataclasses.dataclass(frozen=True)
class Scene:
    """One trial's world: the object's true pose and the drive's heading and cameras."""

    true_pose: np.ndarray
    heading: float
    cameras: np.ndarray


@dataclasses.dataclass(frozen=True)
class IkRecord:
    """What one policy did in one trial.

    Attributes:
      method, seed, object, trial: which.
      heading: the drive's heading (rad).
      view: the frame (1-based) at which it executed; 0 when it abandoned the trial.
      code: the simulated outcome code of the execution; 0 when abandoned.
      waits: frames at which its score passed but the planned base stood in the table.
      scores: its score at each frame it looked at.
      true_error: the canonical true error 6-vector that was simulated (zeros when abandoned).
    """

    method: str
    seed: int
    object: str
    trial: int
    heading: float
    view: int
    code: int
    waits: int
    scores: tuple[float, ...]
    true_error: tuple[float, ...]


@dataclasses.dataclass(frozen=True)
class IkRow:
    """One line of `table_ik.csv` (`object = all` for a method's totals): the counts, their Wilson
    95 % intervals as counts, the seeds, and the trials in which waiting avoided a collision."""

    method: str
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
    collisions_avoided: int


@dataclasses.dataclass(frozen=True)
class Results:
    """The experiment's outcome.

    Attributes:
      rows: per method and object, then per method over all objects.
      records: every (method, trial) record.
      comparisons: Ours against each baseline, per outcome (success, failure).
      bases: each object's selected base (x, y, heading) in the object frame and its margin (m).
      reachability: each object's inverse-reachability map.
      timings: wall seconds of each object's base selection, sweep and evaluation, the total, and
        the process's CPU seconds (`cpu`).
      sweeps: each object's sweep summary line.
    """

    rows: tuple[IkRow, ...]
    records: tuple[IkRecord, ...]
    comparisons: tuple[statistics.PairedComparison, ...]
    bases: dict[str, tuple[float, float, float, float]]
    reachability: dict[str, base_selection.ReachabilityMap]
    timings: dict[str, float]
    sweeps: dict[str, str]

    def row(self, method: str, object_name: str = "all") -> IkRow:
        """The row of a method (and object)."""
        return next(r for r in self.rows if r.method == method and r.object == object_name)


def draw_scene(obj: objects.ObjectConfig, seed: Sequence[int], cfg: ApproachConfig) -> Scene:
    """The true pose (a random twin of the nominal place) and the drive of one trial."""
    rng = np.random.default_rng(np.random.SeedSequence([*seed, 0]))
    sym = obj.symmetry
    if sym.yaw == "half_turn":
        turn = math.pi * rng.integers(2)
    elif sym.yaw == "any" and sym.until_seen is None:
        turn = rng.uniform(-math.pi, math.pi)
    else:  # no symmetry, or the mug: its handle away from the robot, as the map assumes
        turn = 0.0
    heading = float(rng.uniform(*cfg.headings))
    true_pose = symmetry.about_axis(np.asarray(turn), sym.axis_xy)
    return Scene(true_pose, heading, cfg.cameras(heading))


def canonical_frame(
    planner: base_selection.BasePlanner, frame: approach_tracking.Frame, true_pose: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A frame in the canonical frame: the estimate turned to the twin nearest the robot's
    approach, the samples and the truth to their twins nearest that estimate, and the true error.

    Returns:
      `(estimate (4, 4), samples (N, 4, 4), true error (6,))`.
    """
    sym = planner.symmetry
    est = planner.canonical(frame.estimate, frame.seen)
    samples = symmetry.canonical(frame.samples, sym, est, frame.seen)
    truth = symmetry.canonical(true_pose, sym, est, frame.seen)
    # The map's cells and the executions' rollout place the canonical truth at the object's
    # known place; a scene or a tracker that moves it would be simulated wrongly.
    off = np.abs(truth - np.eye(4))
    if off[:3, 3].max() > 1e-3 or off[:3, :3].max() > 1e-2:
        raise ValueError(
            "the canonical true pose must be the object's known place (the map's frame), "
            f"got translation {truth[:3, 3].round(4)} and rotation off by {off[:3, :3].max():.3g}"
        )
    # One pose: numpy, as `sample_errors` computes it (eager JAX costs ~0.3 s a call here).
    eps = np.linalg.inv(est) @ truth
    error = np.concatenate([eps[:3, 3], Rotation.from_matrix(eps[:3, :3]).as_euler("xyz")])
    return est, samples, error


def decide(
    planner: base_selection.BasePlanner,
    scene: Scene,
    frames: Sequence[approach_tracking.Frame],
    methods: Mapping[str, policies.Policy],
    acceptance: Any,
    grid: ErrorGrid,
    entropy: tuple[int, ...],
    seed: int,
    index: int,
    object_name: str,
) -> list[IkRecord]:
    """What every policy decides on one approach, frame by frame; codes are 0 until executed.

    At each frame a policy whose score reaches its threshold executes, unless the planned base
    would stand in the table: then it waits (counted in `waits`) and looks at the next frame.

    Args:
      planner: the object's base planner.
      scene: the trial's truth and drive.
      frames: the tracker's frames.
      methods: the policies by name.
      acceptance: the object's acceptance map `1_acc` (for Ours), in the canonical frame.
      grid: its grid.
      entropy: the trial's entropy; frame `v` of it seeds the policies' draws (`view_seed`).
      seed, index, object_name: recorded.
    """
    canon = [canonical_frame(planner, f, scene.true_pose) for f in frames]
    collides = planner.collides(planner.plan(np.stack([c[0] for c in canon])))
    out = []
    for method, policy in methods.items():
        scores, view, waits = [], 0, 0
        for v, (frame, (est, samples, _)) in enumerate(zip(frames, canon, strict=True)):
            context = policies.Context(
                visible_fraction=frame.confidence,
                acceptance=acceptance,
                grid=grid,
                seed=view_seed(*entropy, v),
            )
            score = policy.score(est, samples, frame.weights, context)
            scores.append(float(score))
            if score >= policy.threshold:
                if collides[v]:
                    waits += 1
                    continue
                view = v + 1
                break
        error = canon[view - 1][2] if view else np.zeros(6)
        out.append(
            IkRecord(
                method=method,
                seed=seed,
                object=object_name,
                trial=index,
                heading=scene.heading,
                view=view,
                code=0,
                waits=waits,
                scores=tuple(scores),
                true_error=tuple(float(e) for e in error),
            )
        )
    return out


def run(config: IkExperimentConfig) -> Results:
    """Runs the experiment and, when `config.results_dir` is set, writes its tables.

    Raises:
      AcceptanceMapError: when a cached map was swept with another grid or task config (its
        config hash differs, e.g. another selected base); delete it, or choose another `maps_dir`.
    """
    start, cpu_start = time.perf_counter(), time.process_time()
    tracker = approach_tracking.make_tracker(config.tracker, config.synthetic)
    methods = config.policy.build()
    records: list[IkRecord] = []
    timings: dict[str, float] = {}
    sweeps: dict[str, str] = {}
    bases: dict[str, tuple[float, float, float, float]] = {}
    irms: dict[str, base_selection.ReachabilityMap] = {}
    for name in config.objects:
        t0 = time.perf_counter()
        cfg = ik.default_config(name)
        cfg = dataclasses.replace(
            cfg, sim=dataclasses.replace(cfg.sim, batch_size=config.batch_size)
        )
        cfg, irms[name] = base_selection.select_base(cfg, config.reachability)
        irm = irms[name]
        bases[name] = (*cfg.task.base_pos, cfg.task.base_yaw, irm.margin())
        timings[f"base/{name}"] = time.perf_counter() - t0
        simulator = ik.make_simulator(cfg)
        try:
            t0 = time.perf_counter()
            store = Path(config.maps_dir) / f"{name}.zarr"
            sweeps[name] = run_sweep(store, config.grid, simulator, progress=config.progress).line()
            timings[f"sweep/{name}"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            acceptance = open_acceptance(store).acceptance(config.policy.count_unstable)
            params = ik.rollout_params(cfg, robot.build_model())
            planner = base_selection.BasePlanner(cfg.object.symmetry, params)
            decided = []
            for seed in config.seeds:
                for k in range(config.trials):
                    entropy = trial_seed(seed, name, k)
                    scene = draw_scene(cfg.object, entropy, config.approach)
                    frames = tracker.track(cfg.object, scene.true_pose, scene.cameras, entropy)
                    decided += decide(
                        planner,
                        scene,
                        frames,
                        methods,
                        acceptance,
                        config.grid,
                        entropy,
                        seed,
                        k,
                        cfg.object.name,
                    )
            records += execute(decided, simulator)
            timings[f"evaluate/{name}"] = time.perf_counter() - t0
        finally:
            simulator.close()
    timings["total"] = time.perf_counter() - start
    timings["cpu"] = time.process_time() - cpu_start
    rows = tally(records, config.objects)
    results = Results(rows, tuple(records), compare(records), bases, irms, timings, sweeps)
    if config.results_dir:
        write_results(results, config.results_dir)
        figure = plotting.plot_reachability(irms, bases, params)
        figure.savefig(Path(config.results_dir) / "reachability_ik.png", dpi=110)
    return results


def _succeeded(r: IkRecord) -> bool:
    return bool(r.view) and r.code in SUCCEEDED


def _failed(r: IkRecord) -> bool:
    return bool(r.view) and r.code not in SUCCEEDED


def tally(records: Sequence[IkRecord], objects_: Sequence[str]) -> tuple[IkRow, ...]:
    """The table: per method and object, then per method over all objects."""
    rows = []
    for scope in (*objects_, "all"):
        for method in METHODS:
            rs = [r for r in records if r.method == method and scope in ("all", r.object)]
            done = [r for r in rs if r.view]
            s, f = sum(map(_succeeded, rs)), sum(map(_failed, rs))
            s_lo, s_hi = statistics.proportion_interval(s, len(rs))
            f_lo, f_hi = statistics.proportion_interval(f, len(rs))
            rows.append(
                IkRow(
                    method=method,
                    object=scope,
                    trials=len(rs),
                    attempts=len(done),
                    successes=s,
                    unstable=sum(r.code == Outcome.UNSTABLE for r in done),
                    failures=f,
                    avg_views=float(np.mean([r.view for r in done])) if done else float("nan"),
                    successes_ci_low=s_lo * len(rs),
                    successes_ci_high=s_hi * len(rs),
                    failures_ci_low=f_lo * len(rs),
                    failures_ci_high=f_hi * len(rs),
                    seeds=len({r.seed for r in rs}),
                    collisions_avoided=sum(r.waits > 0 for r in rs),
                )
            )
    return tuple(rows)


def compare(records: Sequence[IkRecord]) -> tuple[statistics.PairedComparison, ...]:
    """Ours against each baseline on the same trials, for successes and for failures."""
    by = {(r.method, r.seed, r.object, r.trial): r for r in records}
    keys = sorted({k[1:] for k in by})
    out = []
    for method in METHODS[1:]:
        for outcome, hit in (("success", _succeeded), ("failure", _failed)):
            a = np.array([hit(by["Ours", *k]) for k in keys])
            b = np.array([hit(by[method, *k]) for k in keys])
            out.append(statistics.compare("Ours", method, outcome, a, b))
    return tuple(out)


def write_results(results: Results, out_dir: str | Path) -> None:
    """Writes `table_ik.csv`, `trials_ik.csv`, `comparisons_ik.csv` and `table_ik.md`."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_table(results.rows, out / "table_ik.csv")
    with open(out / "trials_ik.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(TRIAL_COLUMNS)
        for r in results.records:
            writer.writerow(
                [
                    r.method,
                    r.seed,
                    r.object,
                    r.trial,
                    f"{r.heading:.4f}",
                    r.view,
                    r.code,
                    r.waits,
                    " ".join(f"{s:.3g}" for s in r.scores),
                    " ".join(f"{e:.3g}" for e in r.true_error),
                ]
            )
    fields = [f.name for f in dataclasses.fields(statistics.PairedComparison)]
    with open(out / "comparisons_ik.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(fields)
        for c in results.comparisons:
            writer.writerow([_fmt(getattr(c, k)) for k in fields])
    (out / "table_ik.md").write_text(markdown_table(results))


def write_table(rows: Sequence[IkRow], path: str | Path) -> None:
    """Writes the rows as CSV (`TABLE_COLUMNS`; averages and intervals to two decimals)."""
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(TABLE_COLUMNS)
        for r in rows:
            writer.writerow([_fmt(getattr(r, c)) for c in TABLE_COLUMNS])


def _fmt(v: Any) -> Any:
    return f"{v:.2f}" if isinstance(v, float) else v


def markdown_table(results: Results) -> str:
    """The totals per method next to the paper's numbers, and the paired tests."""
    lines = [
        "| Method | Successes (95 % CI) | Failures (95 % CI) | Abandoned | Collisions avoided | "
        "Avg frames | Paper S | Paper F |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for method in METHODS:
        t = results.row(method)
        s, f = PAPER[method]
        lines.append(
            f"| {method} | {t.successes} ({t.successes_ci_low:.1f}-{t.successes_ci_high:.1f}) | "
            f"{t.failures} ({t.failures_ci_low:.1f}-{t.failures_ci_high:.1f}) | "
            f"{t.trials - t.attempts} | {t.collisions_avoided} | {t.avg_views:.2f} | {s} | {f} |"
        )
    total = results.row("Ours")
    lines += [
        "",
        f"Of {total.trials} trials per method ({len(results.bases)} objects x "
        f"{total.trials // max(len(results.bases), 1) // max(total.seeds, 1)} trials x "
        f"{total.seeds} seeds). Paper: the seed paper's IK experiment, 50 trials per method.",
        "",
        "| Ours against | outcome | only Ours | only the other | McNemar p | difference (95 % CI) |",
        "|---|---|---:|---:|---:|---|",
    ]
    for c in results.comparisons:
        lines.append(
            f"| {c.baseline} | {c.outcome} | {c.method_only} | {c.baseline_only} | "
            f"{c.p_value:.3g} | {c.difference:+.3f} ({c.ci_low:+.3f} to {c.ci_high:+.3f}) |"
        )
    return "\n".join(lines) + "\n"


def default_config() -> IkExperimentConfig:
    """The IK experiment of the seed paper's second task: 5 objects x 10 approaches x 3 seeds."""
    return IkExperimentConfig()


def config_from_dict(d: Mapping[str, Any]) -> IkExperimentConfig:
    """Builds an `IkExperimentConfig` from plain mappings (e.g. a resolved Hydra config).

    Raises:
      ValueError: on an unknown key (named in the message) or a bad value.
    """
    return from_dict(IkExperimentConfig, d, "experiment")


def report(results: Results) -> str:
    """What `taskpose-evaluate task=ik` prints: the table of `markdown_table` and the bases."""
    bases = "\n".join(
        f"{name}: base at ({x:+.2f}, {y:+.2f}) m heading {math.degrees(h):+.0f} deg, margin {m:.2f} m"
        for name, (x, y, h, m) in results.bases.items()
    )
    t = results.timings

    def part(kind: str) -> float:
        return sum(v for k, v in t.items() if k.startswith(f"{kind}/"))

    clock = (
        f"time: base selection {part('base'):.0f} s, sweeps {part('sweep'):.0f} s, trials "
        f"{part('evaluate'):.0f} s, total {t['total']:.0f} s wall; {t['cpu']:.0f} s CPU"
    )
    return markdown_table(results) + "\n" + bases + "\n" + clock + "\n"
