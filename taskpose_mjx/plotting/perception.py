"""Figures of the perception experiment, drawn on `matplotlib.figure.Figure` (never pyplot).

- `plot_perception_counts`: per method, successes, failures and abandoned trials per 100 trials over the
  table seeds, with Wilson 95 % intervals, beside the seed paper's Table I.
- `plot_threshold_curves`: successes against failures per 100 trials as each method's threshold varies
  (table seeds), the paper's threshold (circle) and the one tuned on the other seeds (star) marked.
- `plot_scores_against_outcomes`: Ours's P(success) and the tracker's confidence (VC's score) of
  every table view, split by what executing that view's estimate did in the world: a score that
  can tell a grasp that will fail from one that will not separates the two histograms.
"""

from typing import Any

import numpy as np
from matplotlib.figure import Figure

_COLOURS = ("tab:green", "tab:red", "lightgray")


def plot_perception_counts(results: Any, paper: dict[str, tuple[int, int, int]]) -> Figure:
    """Grouped bars of the paper-threshold table (see the module docstring)."""
    config = results.config
    methods = list(config.methods)
    fig = Figure(figsize=(9.0, 4.2))
    ax = fig.add_subplot()
    x = np.arange(len(methods))
    width = 0.27
    for j, (part, colour) in enumerate(
        zip(("successes", "failures", "abandoned"), _COLOURS, strict=True)
    ):
        rows = [results.row(m, "paper") for m in methods]
        scale = [100.0 / r.trials for r in rows]
        if part == "abandoned":
            values = [(r.trials - r.attempts) * s for r, s in zip(rows, scale, strict=True)]
            err = None
        else:
            values = [getattr(r, part) * s for r, s in zip(rows, scale, strict=True)]
            lo = [getattr(r, f"{part}_ci_low") * s for r, s in zip(rows, scale, strict=True)]
            hi = [getattr(r, f"{part}_ci_high") * s for r, s in zip(rows, scale, strict=True)]
            err = np.array([np.subtract(values, lo), np.subtract(hi, values)])
        ax.bar(x + (j - 1) * width, values, width, color=colour, label=part, yerr=err, capsize=3)
        for i, m in enumerate(methods):
            base = "GU" if m == config.gu[0].name else m
            if base in paper:
                s, _, f = paper[base]
                value = {"successes": s, "failures": f, "abandoned": 100 - s - f}[part]
                ax.plot(x[i] + (j - 1) * width, value, marker="_", ms=16, mew=2.5, color="black")
    ax.set_xticks(x, [m.replace("[", "\n[") for m in methods], fontsize=8)
    ax.set_ylabel("per 100 trials")
    ax.set_title(
        f"Grasp decisions on the perception loop ({len(config.seeds)} seeds, paper thresholds);"
        " black ticks: the paper's Table I",
        fontsize=9,
    )
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_threshold_curves(results: Any) -> Figure:
    """Successes against failures as the threshold varies (see the module docstring)."""
    from taskpose_mjx.evaluation.experiments.grasp_perception import outcomes
    from taskpose_mjx.outcomes import SUCCEEDED

    config = results.config
    table = [v for v in results.views if v.seed in config.seeds]
    fig = Figure(figsize=(6.5, 5.0))
    ax = fig.add_subplot()
    for m in config.methods:
        scores = sorted({v.scores[m] for v in table})
        if m == "BE":
            scores = [0.0]
        points = []
        for t in scores if m == "BE" else [*scores, np.inf]:
            res = list(outcomes(table, m, t).values())
            s = sum(c in SUCCEEDED for v, c in res if v)
            f = sum(c not in SUCCEEDED for v, c in res if v)
            points.append((100 * f / len(res), 100 * s / len(res)))
        pts = np.array(points)
        (line,) = ax.plot(
            pts[:, 0],
            pts[:, 1],
            marker="." if m != "BE" else "s",
            ms=3 if m != "BE" else 7,
            lw=1.2,
            label=m,
        )
        for label, marker in (("paper", "o"), ("tuned", "*")):
            t = results.thresholds[label][m]
            res = list(outcomes(table, m, t).values())
            s = sum(c in SUCCEEDED for v, c in res if v)
            f = sum(c not in SUCCEEDED for v, c in res if v)
            ax.plot(
                100 * f / len(res),
                100 * s / len(res),
                marker=marker,
                ms=10,
                mfc="none",
                mec=line.get_color(),
                mew=1.5,
            )
    ax.set_xlabel("failures per 100 trials")
    ax.set_ylabel("successes per 100 trials")
    ax.set_title(
        "As each threshold varies (o: paper's threshold, *: tuned on other seeds)", fontsize=9
    )
    ax.legend(fontsize=7, loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def plot_scores_against_outcomes(results: Any) -> Figure:
    """Histograms of two scores per world outcome over the table views (module docstring)."""
    from taskpose_mjx.outcomes import SUCCEEDED

    table = [v for v in results.views if v.seed in results.config.seeds]
    ok = np.array([v.code in SUCCEEDED for v in table], bool)
    fig = Figure(figsize=(9.0, 3.6))
    panels = (
        ("Ours's P(success)", np.array([v.scores["Ours"] for v in table])),
        ("tracker confidence (VC's score)", np.array([v.confidence for v in table])),
    )
    bins = np.linspace(0.0, 1.0, 21)
    for i, (label, x) in enumerate(panels):
        ax = fig.add_subplot(1, 2, i + 1)
        for sel, name, colour in ((ok, "succeeded", "tab:green"), (~ok, "failed", "tab:red")):
            if sel.any():
                ax.hist(
                    x[sel],
                    bins,
                    weights=np.full(sel.sum(), 1.0 / sel.sum()),
                    color=colour,
                    alpha=0.55,
                    label=f"{name} in the world ({sel.sum()})",
                )
        ax.set_xlabel(label)
        ax.set_ylabel("share of the views")
        ax.set_yscale("log")
        ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(
        f"Every table view's estimate executed ({len(table)} views): the scores by outcome",
        fontsize=9,
    )
    fig.tight_layout()
    return fig
