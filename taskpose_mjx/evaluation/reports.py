"""What the decision experiments report: per-trial records, the tally per method and object, CSVs.

Both experiments write `table_<task>.csv` (`CSV_COLUMNS`: one row per method and object, then per
method over all objects as `object = all`) and `trials_<task>.csv` (one row per method and trial);
their markdown tables, in the layout of the seed paper's, are the experiments' own.
"""

import csv
import dataclasses
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from taskpose_mjx.evaluation.policies import METHODS
from taskpose_mjx.outcomes import SUCCEEDED, Outcome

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
    """One line of the results table (`object = all` for a method's totals).

    A success is an execution with code 2 or 3 (of which `unstable` with 3); every other
    execution is a failure; `trials - attempts` trials were abandoned. `avg_views` is the mean
    number of views looked at before executing, over the attempts.
    """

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
    """An experiment's outcome.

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


def tally(records: Iterable[TrialRecord], objects: Sequence[str]) -> tuple[Row, ...]:
    """The rows of the results table: per method and object, then per method over all objects."""
    records = list(records)
    rows = []
    for scope in (*objects, "all"):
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
    return tuple(rows)


def write_table(rows: Iterable[Row], path: str | Path) -> None:
    """Writes the rows as CSV (`CSV_COLUMNS`, `avg_views` to two decimals)."""
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(CSV_COLUMNS)
        for r in rows:
            writer.writerow([*(getattr(r, c) for c in CSV_COLUMNS[:-1]), f"{r.avg_views:.2f}"])


def write_trials(
    records: Iterable[TrialRecord],
    path: str | Path,
    columns: Sequence[str],
    error_digits: int = 3,
) -> None:
    """Writes one CSV row per record.

    Args:
      records: the records.
      path: the CSV file.
      columns: `TrialRecord` fields to write, in order; `scores` and `true_error` are written as
        space-separated numbers.
      error_digits: significant digits of the true error's components (scores get 3).
    """
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        for r in records:
            writer.writerow([_cell(r, c, error_digits) for c in columns])


def _cell(record: TrialRecord, column: str, error_digits: int) -> object:
    value = getattr(record, column)
    if column == "scores":
        return " ".join(f"{s:.3g}" for s in value)
    if column == "true_error":
        return " ".join(f"{e:.{error_digits}g}" for e in value)
    return value
