"""The decision experiment of the seed paper's Table I, in simulation: BE, VC, GU and Ours on the same trials.

Per object: an acceptance map is swept (or resumed from its store) on the experiment's grid; then
each trial (`trials.make_trial`, seeded by `(seed, object, trial)`) is shown to every policy view by
view. A policy that declines moves the robot to the next view; after the last view the trial is
abandoned. When a policy executes at view `v`, the grasp computed from the estimate is simulated at
the true object pose, i.e. the true error `inv(estimate_v) @ true_pose` is simulated exactly by the
same rollout and classification as the sweep (`Simulator.dispatch`), and its outcome code counts:
success (2) or unstable success (3) are successes, failure (1) and invalid (4) are failures.

`run(config)` does all of it and writes `results/table_grasp.csv` (columns `method, object, trials,
attempts, successes, unstable, failures, avg_views`; `object = all` sums the objects), a markdown
table in the paper's layout, a bar plot and the per-trial records. `avg_views` is the mean number of
views a policy looked at before executing, over its attempts.
"""

import csv
import dataclasses
import math
import time
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from taskpose_mjx.config import from_dict
from taskpose_mjx.core.acceptance_map import open_acceptance
from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.evaluation import policies, trials
from taskpose_mjx.outcomes import SUCCEEDED, Outcome
from taskpose_mjx.sim import boundary, objects
from taskpose_mjx.sim.scenes.grasp import SimConfig
from taskpose_mjx.sim.sweep import run_sweep
from taskpose_mjx.sim.tasks import grasp

METHODS = ("Ours", "GU", "VC", "BE")
# The seed paper's Table I (100 trials per method): successes (unstable), failures.
PAPER = {"Ours": (91, 19, 6), "GU": (75, 21, 16), "VC": (72, 24, 28), "BE": (58, 14, 42)}
_R10 = math.radians(10.0)
CSV_COLUMNS = (
    "method",
    "object",
    "trials",
    "attempts",
    "successes",
    "unstable",
    "failures",
    "avg_views",
)


@dataclasses.dataclass(frozen=True)
class PolicyConfig:
    """Thresholds of the four policies.

    Attributes:
      vc_threshold: VC executes when the visible fraction is at least this.
      gu_alpha: GU executes when the Henze-Zirkler p-value is at least this.
      gu_samples: samples GU draws by weight for the test.
      ours_threshold: Ours executes when the success probability is at least this.
      ours_p_thres: Ours drops error cells at or below this probability.
      count_unstable: whether Ours's acceptance map counts unstable successes as accepted.
    """

    vc_threshold: float = 0.7
    gu_alpha: float = 0.05
    gu_samples: int = 500
    ours_threshold: float = 0.6
    ours_p_thres: float = 0.0
    count_unstable: bool = True

    def build(self) -> dict[str, policies.Policy]:
        """The four policies, keyed by method name."""
        return {
            "Ours": policies.SuccessProbability(
                threshold=self.ours_threshold, p_thres=self.ours_p_thres
            ),
            "GU": policies.GaussianUncertainty(threshold=self.gu_alpha, n=self.gu_samples),
            "VC": policies.VisualConfidence(threshold=self.vc_threshold),
            "BE": policies.BlindExecution(),
        }


@dataclasses.dataclass(frozen=True)
class ExperimentConfig:
    """The whole experiment.

    Attributes:
      objects: objects, each with its own acceptance map.
      occlusions: `(level, trials)` pairs per object; the paper's 4 without occlusion, 8 at about
        30 % and 8 at about 50 %.
      seed: the experiment's seed; trial `k` of an object uses `trial_seed(seed, object, k)`.
      trial: the synthetic tracker.
      policy: the policies' thresholds.
      grid: the acceptance maps' error grid. The default is the CPU grid: tx, ty ±2 cm and tz
        ±1 cm at 1 cm, rx and ry ±10° at 10°, rz periodic at 10°, shape (5, 5, 3, 3, 3, 36). The
        grasps tolerate about ±5° of ry, so rotation steps coarser than 10° misjudge them.
      sim: how the grasp is simulated (sweep and trial executions alike).
      maps_dir: maps are cached at `maps_dir/<object>.zarr` (resumed when there).
      results_dir: where the tables and plots go; nothing is written when empty.
      progress: show the sweeps' progress bars.
    """

    objects: tuple[str, ...] = objects.PROCEDURAL_OBJECTS
    occlusions: tuple[tuple[float, int], ...] = ((0.0, 4), (0.3, 8), (0.5, 8))
    seed: int = 0
    trial: trials.TrialConfig = trials.TrialConfig()
    policy: PolicyConfig = PolicyConfig()
    grid: ErrorGrid = ErrorGrid((0.02, 0.02, 0.01), 0.01, (_R10, _R10, math.pi), _R10)
    sim: SimConfig = SimConfig(backend="native", batch_size=512)
    maps_dir: str = "maps/grasp_cpu"
    results_dir: str = "results"
    progress: bool = True

    def __post_init__(self):
        unknown = [o for o in self.objects if o not in trials.SYMMETRIES]
        if unknown or not self.objects:
            raise ValueError(f"objects must be some of {sorted(trials.SYMMETRIES)}, got {unknown}")
        if not self.occlusions or any(n < 0 for _, n in self.occlusions):
            raise ValueError(
                f"occlusions must be (level, trials >= 0) pairs, got {self.occlusions}"
            )


@dataclasses.dataclass(frozen=True)
class TrialRecord:
    """What one policy did in one trial.

    Attributes:
      method, object, trial, occlusion: which.
      view: the view (1-based) at which it executed; 0 when it abandoned the trial.
      code: the simulated outcome code of the execution; 0 when abandoned.
      scores: the policy's score at each view it looked at.
      true_error: the true error 6-vector that was simulated (zeros when abandoned).
    """

    method: str
    object: str
    trial: int
    occlusion: float
    view: int
    code: int
    scores: tuple[float, ...]
    true_error: tuple[float, ...]


@dataclasses.dataclass(frozen=True)
class Row:
    """One line of the results table (`object = all` for a method's totals)."""

    method: str
    object: str
    trials: int
    attempts: int
    successes: int
    unstable: int
    failures: int
    avg_views: float


@dataclasses.dataclass(frozen=True)
class Results:
    """The experiment's outcome.

    Attributes:
      rows: per method and object, then per method over all objects.
      records: every (method, trial) record.
      timings: wall seconds of each object's sweep and evaluation, and the total.
      sweeps: each object's sweep summary line.
    """

    rows: tuple[Row, ...]
    records: tuple[TrialRecord, ...]
    timings: dict[str, float]
    sweeps: dict[str, str]

    def row(self, method: str, object_name: str = "all") -> Row:
        """The row of a method (and object)."""
        return next(r for r in self.rows if r.method == method and r.object == object_name)


def default_config() -> ExperimentConfig:
    """The experiment of the seed paper: 5 objects x 20 trials, on the CPU grid, native physics."""
    return ExperimentConfig()


def config_from_dict(d: Mapping[str, Any]) -> ExperimentConfig:
    """Builds an `ExperimentConfig` from plain mappings (e.g. a resolved Hydra config).

    Args:
      d: any of the config's fields; `trial`, `policy`, `grid` and `sim` are mappings of their
        fields (`grid` of `t_limits, t_step, r_limits, r_step`), `occlusions` a list of
        `[level, trials]` pairs. Missing fields take their defaults.

    Returns:
      The frozen config.

    Raises:
      ValueError: on an unknown key (named in the message) or a bad value.
    """
    return from_dict(ExperimentConfig, d, "experiment")


def report(results: Results) -> str:
    """What `taskpose-evaluate` prints: the markdown tables of `markdown_table`."""
    return markdown_table(results)


def trial_seed(seed: int, object_name: str, k: int) -> tuple[int, int, int]:
    """The entropy of trial `k` of an object: stable whichever objects a run includes."""
    return (seed, zlib.crc32(object_name.encode()), k)


def trial_plan(config: ExperimentConfig) -> list[tuple[int, float]]:
    """`(trial index, occlusion level)` of each trial of one object, in order."""
    levels = [level for level, n in config.occlusions for _ in range(n)]
    return list(enumerate(levels))


def run(config: ExperimentConfig) -> Results:
    """Runs the experiment and, when `config.results_dir` is set, writes its tables and plot.

    Args:
      config: the experiment.

    Returns:
      The results.

    Raises:
      AcceptanceMapError: when a cached map was swept with another grid or task config (its
        config hash differs); delete it, or choose another `maps_dir`.
    """
    start = time.perf_counter()
    methods = config.policy.build()
    records: list[TrialRecord] = []
    timings: dict[str, float] = {}
    sweeps: dict[str, str] = {}
    for name in config.objects:
        cfg = dataclasses.replace(grasp.default_config(name), sim=config.sim)
        simulator = grasp.make_simulator(cfg)
        try:
            t0 = time.perf_counter()
            store = Path(config.maps_dir) / f"{name}.zarr"
            summary = run_sweep(store, config.grid, simulator, progress=config.progress)
            sweeps[name] = summary.line()
            timings[f"sweep/{name}"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            acceptance = open_acceptance(store).acceptance(config.policy.count_unstable)
            pending = _decide_all(config, name, methods, acceptance)
            records += _execute(pending, simulator)
            timings[f"evaluate/{name}"] = time.perf_counter() - t0
        finally:
            simulator.close()
    timings["total"] = time.perf_counter() - start
    results = Results(tuple(_rows(records, config)), tuple(records), timings, sweeps)
    if config.results_dir:
        write_results(results, config.results_dir)
    return results


def _decide_all(
    config: ExperimentConfig, name: str, methods: dict[str, policies.Policy], acceptance: Any
) -> list[dict]:
    pending = []
    for k, occlusion in trial_plan(config):
        trial = trials.make_trial(name, occlusion, trial_seed(config.seed, name, k), config.trial)
        for method, policy in methods.items():
            scores, view = [], 0
            for v, obs in enumerate(trial.views):
                context = policies.Context(
                    visible_fraction=obs.visible_fraction,
                    acceptance=acceptance,
                    grid=config.grid,
                    seed=_view_seed(*trial_seed(config.seed, name, k), v),
                )
                score = policy.score(obs.estimate, obs.samples, obs.weights, context)
                scores.append(score)
                if score >= policy.threshold:
                    view = v + 1
                    break
            error = trial.true_error(view - 1) if view else np.zeros(6)
            pending.append(
                dict(
                    method=method,
                    object=name,
                    trial=k,
                    occlusion=occlusion,
                    view=view,
                    scores=tuple(scores),
                    true_error=tuple(float(e) for e in error),
                )
            )
    return pending


def _view_seed(*entropy: int) -> int:
    return int(np.random.SeedSequence(entropy).generate_state(1)[0])


def _execute(pending: list[dict], simulator: Any) -> list[TrialRecord]:
    """Simulates every execution's true error in one padded batch sequence; abandoned get code 0."""
    executed = [p for p in pending if p["view"]]
    codes: list[int] = []
    if executed:
        errors = np.array([p["true_error"] for p in executed])
        codes = boundary.run_batches(simulator, errors).tolist()
    by_id = {id(p): c for p, c in zip(executed, codes, strict=True)}
    return [TrialRecord(code=int(by_id.get(id(p), 0)), **p) for p in pending]


def _rows(records: list[TrialRecord], config: ExperimentConfig) -> list[Row]:
    rows = []
    for scope in (*config.objects, "all"):
        for method in METHODS:
            rs = [r for r in records if r.method == method and scope in ("all", r.object)]
            done = [r for r in rs if r.view]
            rows.append(
                Row(
                    method=method,
                    object=scope,
                    trials=len(rs),
                    attempts=len(done),
                    successes=sum(r.code in SUCCEEDED for r in done),
                    unstable=sum(r.code == Outcome.UNSTABLE for r in done),
                    failures=sum(r.code not in SUCCEEDED for r in done),
                    avg_views=float(np.mean([r.view for r in done])) if done else float("nan"),
                )
            )
    return rows


def write_results(results: Results, out_dir: str | Path) -> None:
    """Writes `table_grasp.csv`, `table_grasp.md`, `table_grasp.png` and `trials_grasp.csv`.

    Args:
      results: the experiment's results.
      out_dir: the folder (created).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "table_grasp.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(CSV_COLUMNS)
        for r in results.rows:
            writer.writerow([*(getattr(r, c) for c in CSV_COLUMNS[:-1]), f"{r.avg_views:.2f}"])
    with open(out / "trials_grasp.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["method", "object", "trial", "occlusion", "view", "code", "scores"])
        for r in results.records:
            scores = " ".join(f"{s:.3g}" for s in r.scores)
            writer.writerow([r.method, r.object, r.trial, r.occlusion, r.view, r.code, scores])
    (out / "table_grasp.md").write_text(markdown_table(results))
    plot_results(results, out / "table_grasp.png")


def markdown_table(results: Results) -> str:
    """The paper's layout: per method, successes (unstable) and failures, per object and in total,
    with the paper's totals beside ours."""
    names = [r.object for r in results.rows if r.method == METHODS[0] and r.object != "all"]
    head = ["Method", *(n.replace("_", " ") for n in names), "Total S (U)", "Total F"]
    head += ["Abandoned", "Avg views", "Paper S (U)", "Paper F"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for method in METHODS:
        cells = [method]
        for n in names:
            r = results.row(method, n)
            cells.append(f"{r.successes} ({r.unstable}) / {r.failures}")
        t = results.row(method, "all")
        s, u, f = PAPER[method]
        cells += [f"{t.successes} ({t.unstable})", str(t.failures), str(t.trials - t.attempts)]
        cells += [f"{t.avg_views:.2f}", f"{s} ({u})", str(f)]
        lines.append("| " + " | ".join(cells) + " |")
    note = (
        "\nPer object: successes (of which unstable) / failures; abandoned trials are neither. "
        "Paper: Table I of the seed paper, 100 real trials per method.\n"
    )
    return "\n".join(lines) + "\n" + note + "\n" + occlusion_table(results)


def occlusion_table(results: Results) -> str:
    """Successes / failures / abandoned per method and occlusion level, and how well Ours's
    success probability at execution predicted the outcome."""
    levels = sorted({r.occlusion for r in results.records})
    head = ["Method", *(f"occlusion {level:.0%}: S / F / A" for level in levels)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for method in METHODS:
        cells = [method]
        for level in levels:
            rs = [r for r in results.records if r.method == method and r.occlusion == level]
            ok = sum(r.code in SUCCEEDED for r in rs if r.view)
            failed = sum(r.code not in SUCCEEDED for r in rs if r.view)
            cells.append(f"{ok} / {failed} / {len(rs) - ok - failed}")
        lines.append("| " + " | ".join(cells) + " |")
    ours = [r for r in results.records if r.method == "Ours" and r.view]
    if ours:
        predicted = np.mean([r.scores[-1] for r in ours])
        observed = np.mean([r.code in SUCCEEDED for r in ours])
        lines.append(
            f"\nOurs executed {len(ours)} times with a mean predicted success probability of "
            f"{predicted:.3f}; {observed:.3f} of those executions succeeded.\n"
        )
    return "\n".join(lines) + "\n"


def plot_results(results: Results, path: str | Path) -> None:
    """Bar plot of successes (stable, unstable), failures and abandoned trials per method, ours
    beside the paper's."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.0))
    x = np.arange(len(METHODS))
    width = 0.38
    for offset, label, counts in (
        (-width / 2, "simulated", [_counts(results.row(m)) for m in METHODS]),
        (width / 2, "paper", [_paper_counts(m) for m in METHODS]),
    ):
        counts = np.array(counts, float)  # (methods, 4): stable, unstable, failures, abandoned
        bottom = np.zeros(len(METHODS))
        colours = ("tab:green", "yellowgreen", "tab:red", "lightgray")
        parts = ("success", "unstable success", "failure", "abandoned")
        for j in range(4):
            ax.bar(
                x + offset,
                counts[:, j],
                width,
                bottom=bottom,
                color=colours[j],
                edgecolor="black" if label == "paper" else "white",
                hatch="//" if label == "paper" else None,
                label=parts[j] if label == "simulated" else None,
            )
            bottom += counts[:, j]
    ax.set_xticks(x, [f"{m}\n(sim | paper)" for m in METHODS])
    ax.set_ylabel("trials")
    ax.set_title("Grasp decisions: simulated trials (left bars) vs the paper's Table I (hatched)")
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _counts(r: Row) -> list[int]:
    return [r.successes - r.unstable, r.unstable, r.failures, r.trials - r.attempts]


def _paper_counts(method: str) -> list[int]:
    s, u, f = PAPER[method]
    return [s - u, u, f, 100 - s - f]
