"""The perception experiment's bookkeeping: configs, decisions at thresholds, tuning, the table.

Built on hand-made view records (scores and outcomes chosen here), so the counts can be checked
by hand; the whole loop end to end runs in tests/test_cli.py (slow).
"""

import math

import numpy as np
import pytest

from taskpose_mjx.evaluation.experiments import grasp_perception as ex
from taskpose_mjx.evaluation.experiments.journal import Journal, JournalError
from taskpose_mjx.evaluation.perception.decisions import GUReduction

GU = GUReduction().name


def _record(seed, trial, view, ours, vc, gu, code, obj="mug"):
    return ex.ViewRecord(
        seed=seed,
        object=obj,
        trial=trial,
        level=0.3,
        view=view,
        true_occlusion=0.3,
        confidence=vc,
        scores={"Ours": ours, "VC": vc, GU: gu, "BE": 1.0},
        true_error=(0.0,) * 6,
        map_accepts=code == 2,
        code=code,
        draw=0,
    )


def _config(**kw):
    return ex.ExperimentConfig(
        objects=("mug",), seeds=(0,), tuning_seeds=(9,), gu=(GUReduction(),), **kw
    )


def _views():
    """Two views per trial. Trial 0: view 1 fails, view 2 succeeds; Ours is unsure at view 1 (0.5)
    and sure at 2 (0.9); VC is fooled at view 1 (0.8). Trial 1: both views succeed, Ours 0.7 then
    0.95, VC 0.5 then 0.6 (never reaches 0.7: abandoned)."""
    out = []
    for seed in (0, 9):
        out += [_record(seed, 0, 1, 0.5, 0.8, 0.01, 1), _record(seed, 0, 2, 0.9, 0.9, 0.2, 2)]
        out += [_record(seed, 1, 1, 0.7, 0.5, 0.1, 2), _record(seed, 1, 2, 0.95, 0.6, 0.3, 2)]
    return out


def test_outcomes_follow_the_first_view_at_the_threshold():
    views = _views()
    assert ex.outcomes(views, "Ours", 0.6)[(0, "mug", 0)] == (2, 2)
    assert ex.outcomes(views, "Ours", 0.6)[(0, "mug", 1)] == (1, 2)
    assert ex.outcomes(views, "VC", 0.7)[(0, "mug", 0)] == (1, 1)  # fooled at view 1
    assert ex.outcomes(views, "VC", 0.7)[(0, "mug", 1)] == (0, 0)  # abandoned
    assert ex.outcomes(views, "BE", 0.0)[(0, "mug", 0)] == (1, 1)


def test_tuning_takes_the_most_successes_within_the_failure_budget():
    tuning = [v for v in _views() if v.seed == 9]
    # VC: at 0.7 one failure in two trials (50 %); above 0.8 none fails, one succeeds.
    assert ex.tune(tuning, "VC", 0.05, 0.7) > 0.8
    # With a budget of one failure per two trials, the lowest threshold with two successes wins.
    assert ex.tune(tuning, "VC", 0.5, 0.7) == pytest.approx(0.5)
    # Ours: 0.5 executes trial 0 at its failing view; from 0.6 (the lowest such candidate) both
    # trials succeed.
    assert ex.tune(tuning, "Ours", 0.05, 0.6) == pytest.approx(0.6)


def test_summary_counts_intervals_and_pairs_the_same_trials():
    config = _config()
    sets, rows, comparisons = ex.summarise(config, _views())
    assert sets["paper"]["Ours"] == 0.6 and sets["paper"]["VC"] == 0.7
    results = ex.Results(config, tuple(_views()), sets, rows, comparisons, {}, {})
    ours = results.row("Ours", "paper")
    assert (ours.trials, ours.attempts, ours.successes, ours.failures) == (2, 2, 2, 0)
    assert ours.seeds == 1 and ours.avg_views == pytest.approx(1.5)
    assert ours.successes_ci_low < 2 <= ours.successes_ci_high + 1e-9
    vc = results.row("VC", "paper")
    assert (vc.attempts, vc.successes, vc.failures) == (1, 0, 1)
    assert vc.failures_ci_low < 1 < vc.failures_ci_high
    be = results.row("BE", "paper")
    assert (be.successes, be.failures) == (1, 1)
    pair = next(
        c
        for c in comparisons
        if c.baseline == "BE" and c.outcome == "failure" and "paper" in c.method
    )
    assert (pair.trials, pair.method_only, pair.baseline_only) == (2, 0, 1)
    # The table never reads the tuning seed: its rows hold two trials.
    assert all(r.trials == 2 for r in rows if r.object == "all")
    md = ex.markdown(results)
    assert "Ours against each baseline" in md and "The map against the world" in md


def test_disagreement_counts_map_against_world():
    views = _views()
    d = ex.disagreement(views)
    assert d["views"] == 8 and d["map accepts, world fails"] == 0
    assert d["map rejects, world fails"] == 2


def test_config_from_nested_mappings():
    c = ex.config_from_dict(
        {
            "objects": ["mug", "bowl"],
            "seeds": [3, 4],
            "tuning_seeds": [7],
            "gu": [{"samples": 200, "parametrisation": "euler", "dequantize": False}],
            "perception": {"tracker": {"translations": 8, "rotations": {"yaw_step": 10.0}}},
            "world": {"ycb_dir": "/x", "draws": 3},
            "grid": {
                "t_limits": [0.01, 0.01, 0.0],
                "t_step": 0.01,
                "r_limits": [0, 0, math.pi],
                "r_step": math.pi / 6,
            },
        }
    )
    assert c.objects == ("mug", "bowl") and c.seeds == (3, 4)
    assert c.gu == (GUReduction(200, "euler", False),)
    assert c.perception.tracker.translations == 8
    assert c.perception.tracker.rotations.shape == (5, 5, 36)
    assert c.world.ycb_dir == "/x" and c.world.draws == 3
    assert c.grid.shape == (3, 3, 1, 1, 1, 12)
    assert c.methods == ("Ours", "GU[euler,200]", "VC", "BE")
    with pytest.raises(ValueError, match=r"unknown tracker config keys: \['particles'\]"):
        ex.config_from_dict({"perception": {"tracker": {"particles": 3}}})
    with pytest.raises(ValueError, match="tuning seeds must differ"):
        ex.config_from_dict({"seeds": [1], "tuning_seeds": [1]})


def test_trial_entropy_is_stable_and_distinct():
    assert ex.trial_entropy(0, "mug", 3) == ex.trial_entropy(0, "mug", 3)
    assert (
        len({ex.trial_entropy(s, o, k) for s in (0, 1) for o in ("mug", "bowl") for k in (0, 1)})
        == 8
    )
    assert np.all(np.diff([k for k, _ in ex.trial_plan(_config())]) == 1)


@pytest.mark.slow  # 4 perception trials of the mug, a 3-cell map, their executions: about 3 min
def test_an_interrupted_run_resumes_from_its_journal_and_loses_no_finished_trial(
    tmp_path, monkeypatch
):
    import dataclasses

    from taskpose_mjx import ErrorGrid

    config = dataclasses.replace(
        _config(),
        occlusions=((0.0, 1), (0.5, 1)),
        grid=ErrorGrid((0.01, 0.0, 0.0), 0.01, (0.0, 0.0, 0.0), 0.1),
        world=ex.WorldConfig(draws=2),
        maps_dir=str(tmp_path / "maps"),
        sdf_cache=str(tmp_path / "sdf"),
        results_dir=str(tmp_path / "results"),
        progress=False,
    )
    track, calls = ex._track, []

    def interrupted(*args, **kw):
        if len(calls) == 3:
            raise KeyboardInterrupt  # Ctrl-C while the third trial is tracked
        calls.append(args[4:6])
        return track(*args, **kw)

    monkeypatch.setattr(ex, "_track", interrupted)
    with pytest.raises(KeyboardInterrupt):
        ex.run(config)
    book = Journal(tmp_path / "results" / ex.JOURNAL, ex.journal_config(config))
    assert {k[3:] for k in book.keys() if k[0] == "trial"} == {(9, 0), (9, 1), (0, 0)}
    # The tuning seed's executions, one record per trial.
    assert sorted(k[3:] for k in book.keys() if k[0] == "codes") == [(9, 0), (9, 1)]

    calls.clear()
    monkeypatch.setattr(ex, "_track", lambda *a, **kw: calls.append(a[4:6]) or track(*a, **kw))
    resumed = ex.run(config)
    assert calls == [(0, 1)]  # only the trial that was cut off is tracked again
    assert resumed.tracked == {"mug": 1}  # what timings_grasp.json reports
    assert len(resumed.views) == 4 * 8 and {v.seed for v in resumed.views} == {0, 9}

    def never(*args, **kw):
        raise AssertionError("a finished run tracks nothing")

    monkeypatch.setattr(ex, "_track", never)
    again = ex.run(config)
    assert again.views == resumed.views and again.rows == resumed.rows
    assert again.tracked == {"mug": 0}
    # Another config is refused in one line, not mixed in.
    other = dataclasses.replace(config, ours_p_thres=0.01)
    with pytest.raises(JournalError, match="another experiment config"):
        ex.run(other)
    # A deadline already past tracks nothing new and summarises what the journal holds.
    more = dataclasses.replace(config, seeds=(0, 1))
    partial = ex.run(more, deadline=0.0)
    assert not partial.complete and partial.views == resumed.views
