"""The decision experiment of the seed paper's Table I, in simulation: BE, VC, GU and Ours on the same trials.

Two modes (`config_from_dict`'s `mode`): `perception`, the default, runs the perception loop
(`grasp_perception`: rendered views, a particle-filter tracker, executions in a world that
differs from the map); `synthetic` runs the fast synthetic tracker of `trials.py`, described here.

Per object: an acceptance map is swept (or resumed from its store) on the experiment's grid; then
each trial (`trials.make_trial`, seeded by `(seed, object, trial)`) is shown to every policy view by
view. A policy that declines moves the robot to the next view; after the last view the trial is
abandoned. When a policy executes at view `v`, the grasp computed from the estimate is simulated at
the true object pose, i.e. the true error `inv(estimate_v) @ true_pose` is simulated exactly by the
same rollout and classification as the sweep (`experiments.execute`), and its outcome code counts:
success (2) or unstable success (3) are successes, failure (1) and invalid (4) are failures.

`run(config)` does all of it and writes `results/table_grasp.csv` (`reports.CSV_COLUMNS`;
`object = all` sums the objects), a markdown table in the paper's layout, a bar plot and the
per-trial records (`trials_grasp.csv`).
"""

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from taskpose_mjx import plotting
from taskpose_mjx.config import from_dict
from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.evaluation import policies, reports, trials
from taskpose_mjx.evaluation.experiments import run_objects, trial_seed
from taskpose_mjx.evaluation.policies import METHODS
from taskpose_mjx.evaluation.reports import Results
from taskpose_mjx.outcomes import SUCCEEDED
from taskpose_mjx.sim import objects
from taskpose_mjx.sim.refine import RefineConfig
from taskpose_mjx.sim.scenes.grasp import SimConfig
from taskpose_mjx.sim.tasks import grasp

# The seed paper's Table I (100 trials per method): successes (unstable), failures.
PAPER = {"Ours": (91, 19, 6), "GU": (75, 21, 16), "VC": (72, 24, 28), "BE": (58, 14, 42)}
_R10 = math.radians(10.0)
# The CPU grid (24,300 cells): the synthetic mode's maps, and the perception run's full-size ones.
CPU_GRID = ErrorGrid((0.02, 0.02, 0.01), 0.01, (_R10, _R10, math.pi), _R10)
# The true errors to 9 digits, so that `results/derive.py` finds each execution's cell in the map.
TRIAL_COLUMNS = ("method", "object", "trial", "occlusion", "view", "code", "scores", "true_error")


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
      refine: when enabled, each map is an adaptive one (`sim/refine.py`): `grid` is its level 0
        and Ours scores against the finest level covering each sample.
      maps_dir: maps are cached at `maps_dir/<object>.zarr` (resumed when there).
      results_dir: where the tables and plots go; nothing is written when empty.
      progress: show the sweeps' progress bars.
    """

    objects: tuple[str, ...] = objects.PROCEDURAL_OBJECTS
    occlusions: tuple[tuple[float, int], ...] = ((0.0, 4), (0.3, 8), (0.5, 8))
    seed: int = 0
    trial: trials.TrialConfig = trials.TrialConfig()
    policy: policies.PolicyConfig = policies.PolicyConfig()
    grid: ErrorGrid = CPU_GRID
    sim: SimConfig = SimConfig(backend="native", batch_size=512)
    refine: RefineConfig = RefineConfig()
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


def default_config() -> ExperimentConfig:
    """The experiment of the seed paper: 5 objects x 20 trials, on the CPU grid, native physics."""
    return ExperimentConfig()


# Keys of conf/experiment/grasp.yaml that the perception experiment shares with the synthetic
# one; its own are under `perception`.
PERCEPTION_SHARED_KEYS = ("objects", "occlusions", "sim", "progress")
# The synthetic mode's keys that the perception mode has under `perception` with other defaults
# (the reduced grid, its own maps and results folders): set at the top level, they are refused.
PERCEPTION_OWN_KEYS = ("grid", "maps_dir", "results_dir")
MODES = ("perception", "synthetic")


def config_from_dict(d: Mapping[str, Any]) -> ExperimentConfig:
    """Builds an `ExperimentConfig` from plain mappings (e.g. a resolved Hydra config).

    Args:
      d: any of the config's fields; `trial`, `policy`, `grid` and `sim` are mappings of their
        fields (`grid` of `t_limits, t_step, r_limits, r_step`), `occlusions` a list of
        `[level, trials]` pairs. Missing fields take their defaults. With `mode: perception`
        (conf/experiment/grasp.yaml's default) the result is the perception experiment's config
        (`grasp_perception.ExperimentConfig`): the shared keys (`PERCEPTION_SHARED_KEYS`) and
        those under `perception` (its own `grid`, `maps_dir` and `results_dir` among them);
        `mode: synthetic` or no `mode` gives the synthetic one.

    Returns:
      The frozen config.

    Raises:
      ValueError: on an unknown key (named in the message) or a bad value; in the perception
        mode also on a top-level `grid`, `maps_dir` or `results_dir` other than the synthetic
        mode's default (the perception mode reads its own, under `perception`).
    """
    d = dict(d)
    mode = d.pop("mode", "synthetic")
    perception = d.pop("perception", None) or {}
    if mode not in MODES:
        raise ValueError(f"mode must be one of {list(MODES)}, got {mode!r}")
    if mode == "perception":
        from taskpose_mjx.evaluation.experiments import grasp_perception

        synthetic = from_dict(
            ExperimentConfig, {k: d[k] for k in PERCEPTION_OWN_KEYS if k in d}, "experiment"
        )
        default = default_config()
        moved = [k for k in PERCEPTION_OWN_KEYS if getattr(synthetic, k) != getattr(default, k)]
        if moved:
            raise ValueError(
                f"mode=perception reads {', '.join('perception.' + k for k in moved)}, not "
                f"{', '.join(moved)} (the synthetic mode's)"
            )
        shared = {k: d[k] for k in PERCEPTION_SHARED_KEYS if k in d}
        return grasp_perception.config_from_dict({**shared, **perception})
    return from_dict(ExperimentConfig, d, "experiment")


def report(results: Any) -> str:
    """What `taskpose-evaluate` prints: the markdown tables of either mode."""
    if not isinstance(results, Results):
        from taskpose_mjx.evaluation.experiments import grasp_perception

        return grasp_perception.markdown(results)
    return markdown_table(results)


def trial_plan(config: ExperimentConfig) -> list[tuple[int, float]]:
    """`(trial index, occlusion level)` of each trial of one object, in order."""
    levels = [level for level, n in config.occlusions for _ in range(n)]
    return list(enumerate(levels))


def run(config: Any) -> Any:
    """Runs the experiment and, when `config.results_dir` is set, writes its tables and plot.

    Args:
      config: the experiment: an `ExperimentConfig` (synthetic) or a
        `grasp_perception.ExperimentConfig` (the perception loop, run by `grasp_perception.run`).

    Returns:
      The results.

    Raises:
      AcceptanceMapError: when a cached map was swept with another grid or task config (its
        config hash differs); delete it, or choose another `maps_dir`.
    """

    if not isinstance(config, ExperimentConfig):
        from taskpose_mjx.evaluation.experiments import grasp_perception

        return grasp_perception.run(config)

    def simulator(name: str):
        return grasp.make_simulator(dataclasses.replace(grasp.default_config(name), sim=config.sim))

    def plan(name: str):
        for k, occlusion in trial_plan(config):
            entropy = trial_seed(config.seed, name, k)
            yield k, trials.make_trial(name, occlusion, entropy, config.trial), entropy

    return run_objects(config, simulator, plan, write_results)


def write_results(results: Results, out_dir: str | Path) -> None:
    """Writes `table_grasp.csv`, `table_grasp.md`, `table_grasp.png` and `trials_grasp.csv`.

    Args:
      results: the experiment's results.
      out_dir: the folder (created).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    reports.write_table(results.rows, out / "table_grasp.csv")
    reports.write_trials(results.records, out / "trials_grasp.csv", TRIAL_COLUMNS, error_digits=9)
    (out / "table_grasp.md").write_text(markdown_table(results))
    figure = plotting.plot_decision_counts(
        results,
        PAPER,
        title="Grasp decisions: simulated trials (left bars) vs the paper's Table I (hatched)",
    )
    figure.savefig(out / "table_grasp.png", dpi=110)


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
