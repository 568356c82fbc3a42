"""The decision experiments, one module per task, and the steps they share.

Per object (`run_objects`): the object's acceptance map is swept (or resumed from its store);
every trial shows every policy the tracker's output view by view (`decide`): a policy executes at
the first view whose score reaches its threshold, or abandons the trial after the last. An
execution's true error `inv(estimate_v) @ true_pose` is then simulated by the task's own
simulator, all of an object's executions in padded batches through the batch boundary (`execute`).

Each experiment module provides `default_config()`, `config_from_dict(d)`, `run(config)` and
`report(results) -> str`, which `taskpose-evaluate` calls (`tasks.Task.experiment` names it).
"""

import dataclasses
import time
import zlib
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from taskpose_mjx.core.acceptance_map import open_acceptance
from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.core.multiscale import open_multiscale
from taskpose_mjx.evaluation import policies
from taskpose_mjx.evaluation.reports import Results, TrialRecord, tally
from taskpose_mjx.evaluation.trials import Trial
from taskpose_mjx.sim import boundary
from taskpose_mjx.sim.refine import run_refine
from taskpose_mjx.sim.sweep import run_sweep

# An object's trials: (index, trial, the trial's entropy).
TrialPlan = Callable[[str], Iterable[tuple[int, Trial, tuple[int, ...]]]]


def trial_seed(seed: int, object_name: str, k: int) -> tuple[int, int, int]:
    """The entropy of trial `k` of an object: stable whichever objects a run includes."""
    return (seed, zlib.crc32(object_name.encode()), k)


def view_seed(*entropy: int) -> int:
    """A 32-bit seed of entropy (a trial's, then the view's index), for a policy's random draws."""
    return int(np.random.SeedSequence(entropy).generate_state(1)[0])


def decide(
    trial: Trial,
    methods: Mapping[str, policies.Policy],
    acceptance: Any,
    grid: ErrorGrid,
    entropy: tuple[int, ...],
    index: int,
) -> list[TrialRecord]:
    """What every policy decides on one trial, view by view; codes are 0 until `execute`.

    Args:
      trial: the trial.
      methods: the policies by name.
      acceptance: the object's acceptance map `1_acc` (for Ours).
      grid: its grid.
      entropy: the trial's entropy; view `v` of it seeds the policies' draws (`view_seed`).
      index: the trial's index, recorded.
    """
    out = []
    for method, policy in methods.items():
        scores, view = [], 0
        for v, obs in enumerate(trial.views):
            context = policies.Context(
                visible_fraction=obs.visible_fraction,
                acceptance=acceptance,
                grid=grid,
                seed=view_seed(*entropy, v),
            )
            score = policy.score(obs.estimate, obs.samples, obs.weights, context)
            scores.append(float(score))
            if score >= policy.threshold:
                view = v + 1
                break
        error = trial.true_error(view - 1) if view else np.zeros(6)
        out.append(
            TrialRecord(
                method=method,
                object=trial.object_name,
                trial=index,
                occlusion=trial.occlusion,
                view=view,
                code=0,
                scores=tuple(scores),
                true_error=tuple(float(e) for e in error),
            )
        )
    return out


def execute(records: list, simulator: boundary.Simulator) -> list:
    """The records (grasp or IK trials) with the simulated code of every execution; abandoned
    trials keep code 0."""
    executed = [i for i, r in enumerate(records) if r.view]
    out = list(records)
    if executed:
        errors = np.array([records[i].true_error for i in executed])
        for i, code in zip(executed, boundary.run_batches(simulator, errors), strict=True):
            out[i] = dataclasses.replace(records[i], code=int(code))
    return out


def run_objects(
    config: Any,
    make_simulator: Callable[[str], boundary.Simulator],
    plan: TrialPlan,
    write: Callable[[Results, str], None],
) -> Results:
    """Sweeps each object's map, runs its trials past every policy and executes the decisions.

    Args:
      config: an experiment config: its `objects` (each with a map at `maps_dir/<object>.zarr`,
        resumed there), `policy`, `grid`, `maps_dir`, `results_dir` and `progress`.
      make_simulator: the task's simulator of an object (sweep and executions alike).
      plan: an object's trials.
      write: writes the results into `config.results_dir` (skipped when that is empty).

    Returns:
      The rows, the records, and wall times of each object's sweep and evaluation.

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
        simulator = make_simulator(name)
        try:
            t0 = time.perf_counter()
            store = Path(config.maps_dir) / f"{name}.zarr"
            adaptive = getattr(config, "refine", None)
            if adaptive is not None and adaptive.enabled:
                summary = run_refine(
                    store, config.grid, simulator, adaptive, progress=config.progress
                )
                acceptance = open_multiscale(store).acceptance(config.policy.count_unstable)
            else:
                summary = run_sweep(store, config.grid, simulator, progress=config.progress)
                acceptance = open_acceptance(store).acceptance(config.policy.count_unstable)
            sweeps[name] = summary.line()
            timings[f"sweep/{name}"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            decided = []
            for k, trial, entropy in plan(name):
                decided += decide(trial, methods, acceptance, config.grid, entropy, k)
            records += execute(decided, simulator)
            timings[f"evaluate/{name}"] = time.perf_counter() - t0
        finally:
            simulator.close()
    timings["total"] = time.perf_counter() - start
    results = Results(tally(records, config.objects), tuple(records), timings, sweeps)
    if config.results_dir:
        write(results, config.results_dir)
    return results
