"""The decision experiment's outcome per method, beside the seed paper's."""

from collections.abc import Mapping

import numpy as np
from matplotlib.figure import Figure

from taskpose_mjx.evaluation.policies import METHODS
from taskpose_mjx.evaluation.reports import Results, Row


def plot_decision_counts(
    results: Results,
    paper: Mapping[str, tuple[int, int, int]],
    paper_trials: int = 100,
    title: str | None = None,
) -> Figure:
    """Bar plot of successes (stable, unstable), failures and abandoned trials per method, ours
    beside the paper's.

    Args:
      results: the experiment's results (their totals over all objects).
      paper: per method, the paper's successes, unstable successes among them, and failures.
      paper_trials: the paper's trials per method (the rest of them abandoned).
      title: the axis title.

    Returns:
      The figure, 7.5 x 4 in.
    """
    fig = Figure(figsize=(7.5, 4.0))
    ax = fig.subplots()
    x = np.arange(len(METHODS))
    width = 0.38

    def paper_counts(method: str) -> list[int]:
        s, u, f = paper[method]
        return [s - u, u, f, paper_trials - s - f]

    for offset, label, counts in (
        (-width / 2, "simulated", [_counts(results.row(m)) for m in METHODS]),
        (width / 2, "paper", [paper_counts(m) for m in METHODS]),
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
    if title:
        ax.set_title(title)
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    return fig


def _counts(r: Row) -> list[int]:
    return [r.successes - r.unstable, r.unstable, r.failures, r.trials - r.attempts]
