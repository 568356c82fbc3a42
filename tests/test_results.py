"""The committed results regenerate from each other: the tables from the per-trial CSVs, and
RESULTS.md's derived numbers from `results/derive.py`. The synthetic grasp run lives in
`results/synthetic/`; `results/table_grasp.csv` is the perception experiment's."""

import csv
import subprocess
import sys
from pathlib import Path

import pytest

from taskpose_mjx.evaluation import reports

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "results"
# Where each task's synthetic-format CSVs are.
SYNTHETIC = {"grasp": RESULTS / "synthetic", "ik": RESULTS}


def test_the_grasp_table_is_the_tally_of_the_trials(tmp_path):
    """The synthetic (fast) mode's table, recounted from its `trials_grasp.csv`."""
    with open(SYNTHETIC["grasp"] / "trials_grasp.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    records = [
        reports.TrialRecord(
            method=r["method"],
            object=r["object"],
            trial=int(r["trial"]),
            occlusion=float(r.get("occlusion", 0.0)),
            view=int(r["view"]),
            code=int(r["code"]),
            scores=(),
            true_error=(),
        )  # fmt: skip
        for r in rows
    ]
    objects = list(dict.fromkeys(r.object for r in records))
    reports.write_table(reports.tally(records, objects), tmp_path / "table.csv")
    assert (tmp_path / "table.csv").read_text() == (
        SYNTHETIC["grasp"] / "table_grasp.csv"
    ).read_text()


def test_the_ik_table_is_the_tally_of_the_trials(tmp_path):
    """Counts, Wilson intervals, seeds and collisions avoided, recomputed from `trials_ik.csv`."""
    from taskpose_mjx.evaluation.experiments import ik as experiment_ik

    with open(RESULTS / "trials_ik.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    records = [
        experiment_ik.IkRecord(
            r["method"],
            int(r["seed"]),
            r["object"],
            int(r["trial"]),
            float(r["heading"]),
            int(r["view"]),
            int(r["code"]),
            int(r["waits"]),
            (),
            (),
        )  # fmt: skip
        for r in rows
    ]
    objects = list(dict.fromkeys(r.object for r in records))
    experiment_ik.write_table(experiment_ik.tally(records, objects), tmp_path / "table.csv")
    assert (tmp_path / "table.csv").read_text() == (RESULTS / "table_ik.csv").read_text()


def derive(*args: str) -> str:
    command = [sys.executable, str(RESULTS / "derive.py"), *args]
    proc = subprocess.run(command, capture_output=True, text=True, cwd=REPO, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


@pytest.mark.parametrize("task", ["grasp", "ik"])
def test_results_md_holds_what_derive_computes(task, tmp_path):
    """Calibration, the view-1 table and the failed executions, computed from the CSVs alone (no
    maps: their codes show as '-'), stand in RESULTS.md as printed."""
    out = derive(
        "--task", task, "--results", str(SYNTHETIC[task]), "--maps", str(tmp_path / "no_maps")
    )
    text = (REPO / "RESULTS.md").read_text()
    calibration = next(line for line in out.splitlines() if line.startswith("Ours executed"))
    assert calibration in text
    table = [line for line in out.splitlines() if line.startswith("| ")]
    failures = [line for line in table if line.count("|") == 8]
    # The IK run may have none (then its lines are the header alone); the grasp run has some.
    assert failures or task == "ik", "no failed execution of Ours in the CSV"
    for line in table:
        if line in failures:  # RESULTS.md gives the map's code where derive had no maps
            assert line.rsplit("|", 2)[0] in text, line
        else:
            assert line in text, line
    assert "(Brier score" in out and out.split("(Brier score")[1].split(")")[0] in text


def test_results_md_holds_the_ik_tables_as_written():
    """RESULTS.md's IK table and paired tests are `taskpose-evaluate task=ik`'s `table_ik.md`."""
    text = (REPO / "RESULTS.md").read_text()
    lines = [
        line
        for line in (RESULTS / "table_ik.md").read_text().splitlines()
        if line.startswith("| ") and "---" not in line
    ]
    assert len(lines) == 2 + 4 + 6  # two headers, the methods, the comparisons
    for line in lines:
        assert line in text, line


def test_the_perception_table_is_the_count_of_its_executions():
    """Every row of the perception experiment's table counts its table seeds' executions (one
    `executes` row per executed trial) as they stand in `trials_grasp.csv`."""
    with open(RESULTS / "trials_grasp.csv", newline="") as f:
        views = [v for v in csv.DictReader(f) if v["split"] == "table"]
    with open(RESULTS / "table_grasp.csv", newline="") as f:
        table = list(csv.DictReader(f))
    assert views and table
    for row in table:
        scoped = [
            v
            for v in views
            if (v["method"], v["thresholds"]) == (row["method"], row["thresholds"])
            and row["object"] in ("all", v["object"])
        ]
        trials = {(v["seed"], v["object"], v["trial"]) for v in scoped}
        done = [v for v in scoped if v["executes"] == "1"]
        ok = [v for v in done if v["outcome"] in ("2", "3")]
        assert int(row["trials"]) == len(trials), row
        assert int(row["attempts"]) == len(done), row
        assert int(row["successes"]) == len(ok), row
        assert int(row["unstable"]) == sum(v["outcome"] == "3" for v in done), row
        assert int(row["failures"]) == len(done) - len(ok), row
        assert int(row["seeds"]) == len({v["seed"] for v in scoped}), row
        assert float(row["successes_ci_low"]) <= len(ok) <= float(row["successes_ci_high"]), row


def test_results_md_holds_the_perception_tables_as_written():
    """RESULTS.md's perception tables (counts with intervals, GU's reductions, the paired tests,
    the map against the world) are `taskpose-evaluate`'s `table_grasp.md`."""
    text = (REPO / "RESULTS.md").read_text()
    lines = [
        line
        for line in (RESULTS / "table_grasp.md").read_text().splitlines()
        if line.startswith(("| ", "Ours (paper threshold) executed"))
    ]
    assert len(lines) > 20
    for line in lines:
        assert line in text, line


def test_results_md_holds_what_derive_computes_of_the_perception_run():
    """The scores against the world, the tracker's errors, the failed executions and the
    threshold sweep, computed from `results/trials_grasp.csv`, stand in RESULTS.md as printed."""
    out = derive("--task", "perception", "--results", str(RESULTS))
    text = (REPO / "RESULTS.md").read_text()
    lines = [
        line
        for line in out.splitlines()
        if line.startswith(("| ", "Table seeds", "First-view occlusion", "Trials per object"))
        or "area under the ROC" in line
    ]
    assert any("(tuned)" in line for line in lines)
    for line in lines:
        assert line in text, line
