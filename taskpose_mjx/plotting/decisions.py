"""Figures of decisions: success probability against the cell threshold, one trial's decisions."""

from collections.abc import Mapping, Sequence

import numpy as np
from jax.typing import ArrayLike
from matplotlib.figure import Figure

from taskpose_mjx.evaluation.policies import first_execution
from taskpose_mjx.outcomes import Outcome
from taskpose_mjx.plotting.maps import outcome_legend

_POLICY_COLOURS = ("#1f77b4", "#9467bd", "#8c564b", "#17becf", "#e377c2", "#7f7f7f")


def plot_success_curves(
    p_thres: ArrayLike, curves: Mapping[str, ArrayLike], title: str | None = None
) -> Figure:
    """P(success) against `p_thres`, one line per distribution (e.g. per spread).

    Args:
      p_thres: (k,) the thresholds.
      curves: label -> (k,) success probabilities at those thresholds.
      title: the axis title.

    Returns:
      The figure, 6.5 x 4 in.

    Raises:
      ValueError: when a curve's length differs from `p_thres`'s, or there is no curve.
    """
    x = np.asarray(p_thres, np.float64).reshape(-1)
    if not curves:
        raise ValueError("curves must hold at least one curve")
    fig = Figure(figsize=(6.5, 4.0))
    fig.set_layout_engine("constrained")
    ax = fig.add_subplot()
    for label, y in curves.items():
        y = np.asarray(y, np.float64).reshape(-1)
        if y.shape != x.shape:
            raise ValueError(f"curve {label!r} has {y.size} values for {x.size} thresholds")
        ax.plot(x, y, marker="o", markersize=3, label=label)
    ax.set_xlabel("p_thres (cells with P <= p_thres dropped)")
    ax.set_ylabel("P(success)")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or "success probability against the cell threshold", fontsize=10)
    return fig


def plot_decisions(
    scores: Mapping[str, Sequence[float]],
    thresholds: Mapping[str, float],
    outcomes: Mapping[str, int] | None = None,
    title: str | None = None,
) -> Figure:
    """One trial viewpoint by viewpoint: each policy's score trace and its decisions.

    Top: every policy's score at every view (Ours: the success probability; VC: the visible
    fraction; GU: the Henze-Zirkler p-value; BE: 1) with its threshold dashed. Bottom: per policy and
    view, a filled marker where the score reaches the threshold (execute) and a hollow one where it
    does not (move on); the ring marks the view where the policy actually executes (its first
    "execute"), coloured by the outcome code of that execution when given.

    Args:
      scores: policy name -> its score at each view (all views, also after it would execute).
      thresholds: policy name -> its threshold.
      outcomes: policy name -> outcome code (1..4) of its execution; 0 or absent when abandoned.
      title: the figure's title.

    Returns:
      The figure, 9 x 6 in.

    Raises:
      ValueError: when a policy lacks a threshold or the policies have different view counts.
    """
    names = list(scores)
    if not names:
        raise ValueError("scores must hold at least one policy")
    views = {len(scores[n]) for n in names}
    if len(views) != 1:
        raise ValueError(f"every policy needs a score per view, got view counts {sorted(views)}")
    missing = [n for n in names if n not in thresholds]
    if missing:
        raise ValueError(f"thresholds lack the policies {missing}")
    n_views = views.pop()
    x = np.arange(1, n_views + 1)
    fig = Figure(figsize=(9, 6))
    fig.set_layout_engine("constrained")
    top, bottom = fig.subplots(2, 1, height_ratios=(3, 2), sharex=True)
    # Not the outcome colours: the rings say the outcome, the lines say the policy.
    colours = {n: _POLICY_COLOURS[k % len(_POLICY_COLOURS)] for k, n in enumerate(names)}
    for n in names:
        top.plot(x, scores[n], marker="o", color=colours[n], label=n, lw=2 if n == "Ours" else 1)
        top.axhline(thresholds[n], color=colours[n], ls="--", lw=0.8)
    top.set_ylabel("score (dashed: threshold)")
    top.set_ylim(-0.03, 1.05)
    top.grid(alpha=0.3)
    top.legend(fontsize=8, loc="lower right", ncol=len(names))
    for row, n in enumerate(names):
        s = np.asarray(scores[n], np.float64)
        ok = s >= thresholds[n]
        bottom.scatter(x[ok], np.full(ok.sum(), row), marker="s", color=colours[n], s=60)
        bottom.scatter(
            x[~ok], np.full((~ok).sum(), row), marker="s", facecolors="none",
            edgecolors=colours[n], s=60,
        )  # fmt: skip
        v = first_execution(s, thresholds[n])
        code = int((outcomes or {}).get(n, 0))
        if v:
            bottom.scatter(
                [v], [row], marker="o", s=260, facecolors="none", linewidths=2.5,
                edgecolors=Outcome(code).colour if code else "black",
            )  # fmt: skip
        label = f"view {v}" if v else "abandoned"
        if code:
            label += f", {Outcome(code).key}"
        bottom.annotate(label, (n_views + 0.6, row), va="center", fontsize=8, annotation_clip=False)
    bottom.set_yticks(range(len(names)), names)
    bottom.set_ylim(-0.6, len(names) - 0.4)
    bottom.set_xlim(0.5, n_views + 0.5)
    bottom.set_xticks(x)
    bottom.set_xlabel("viewpoint")
    bottom.set_title(
        "filled: execute, hollow: look again; ring: the execution (colour: outcome)", fontsize=9
    )
    if outcomes:
        fig.legend(handles=outcome_legend((1, 2, 3, 4)), loc="outside right center", fontsize=8)
    if title:
        fig.suptitle(title)
    return fig
