"""Recomputes RESULTS.md's derived numbers from the decision experiments' CSVs (and their maps).

`taskpose-evaluate mode=synthetic results_dir=results/synthetic` writes
`results/synthetic/trials_grasp.csv` (`taskpose-evaluate task=ik`: `results/trials_ik.csv`): per
method and trial the view it executed at, the outcome code, its score at every view and the true
error it executed with. From it:

- calibration: Ours's mean predicted success probability at execution against the observed rate;
- the probability at view 1 against BE's outcomes (BE grasps at view 1 of every trial, so Ours's
  first score predicts exactly the grasp BE made; in the IK experiment only the trials where BE's
  first planned base was clear of the table), its Brier score and BE's base rate;
- the trace of every failed Ours grasp: its true error, whether it lies inside the grid and, when
  the experiment's maps are there (`maps/grasp_cpu/`, swept by the same command), the code of
  the cell it snaps to: an accepted cell means the grid's discretisation misjudged it.

    python results/derive.py [--task grasp] [--results results/synthetic] [--maps maps/grasp_cpu]
        [--also results/synthetic/ours_threshold_0.9]
    python results/derive.py --task ik --maps maps/ik_canonical

Prints markdown; `--also` adds the calibration line of a second run (e.g. Ours at 0.9). The
perception experiment's tables (`results/table_grasp.csv`) are the tally of its own
`results/trials_grasp.csv` (`tests/test_results.py` recounts them).
"""

import argparse
import csv
import importlib.resources
import sys
from pathlib import Path

import numpy as np
import yaml

from taskpose_mjx import ErrorGrid, open_acceptance
from taskpose_mjx.outcomes import SUCCEEDED, Outcome


def read_trials(results: Path, task: str = "grasp") -> list[dict]:
    """The rows of `trials_<task>.csv`, numbers parsed."""
    with open(results / f"trials_{task}.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        r["trial"], r["view"], r["code"] = int(r["trial"]), int(r["view"]), int(r["code"])
        r["scores"] = [float(s) for s in r["scores"].split()]
        r["true_error"] = np.array([float(e) for e in r.get("true_error", "").split()])
    return rows


def calibration(rows: list[dict]) -> str:
    """Ours's mean predicted probability at execution against the share that succeeded."""
    ours = [r for r in rows if r["method"] == "Ours" and r["view"]]
    predicted = np.mean([r["scores"][-1] for r in ours])
    observed = np.mean([r["code"] in SUCCEEDED for r in ours])
    return (
        f"Ours executed {len(ours)} times with a mean predicted success probability of "
        f"{predicted:.3f}; {observed:.3f} of those executions succeeded."
    )


def _trial(row: dict) -> tuple:
    """A trial's key: (seed, object, trial); the grasp experiment's rows have no seed."""
    return row.get("seed", ""), row["object"], row["trial"]


def view_one_table(rows: list[dict]) -> str:
    """Ours's success probability at view 1, binned, against BE's success rate in those trials."""
    # BE executes at view 1 unless its planned base stood in the table (the IK protocol waits).
    be = {_trial(r): r["code"] in SUCCEEDED for r in rows if r["method"] == "BE" and r["view"] == 1}
    p1 = {_trial(r): r["scores"][0] for r in rows if r["method"] == "Ours"}
    keys = sorted(be)
    p = np.array([p1[k] for k in keys])
    ok = np.array([be[k] for k in keys], float)
    lines = [
        "| Ours's P at view 1 | trials | mean P | BE's success rate |",
        "|---|---|---|---|",
    ]
    for label, lo, hi in (
        ("below 0.6", 0, 0.6),
        ("0.6 to 0.9", 0.6, 0.9),
        ("0.9 and above", 0.9, 2),
    ):
        sel = (p >= lo) & (p < hi)
        if sel.any():
            lines.append(f"| {label} | {sel.sum()} | {p[sel].mean():.2f} | {ok[sel].mean():.2f} |")
        else:
            lines.append(f"| {label} | 0 | - | - |")
    brier = np.mean((p - ok) ** 2)
    return (
        "\n".join(lines) + f"\n\n(Brier score {brier:.3f} against a base rate of {ok.mean():.2f}.)"
    )


def grid_of(maps: Path | None, task: str) -> ErrorGrid:
    """The experiment's grid: from a map's attributes, else from `conf/experiment/<task>.yaml`."""
    if maps is not None and any(maps.glob("*.zarr")):
        return open_acceptance(next(maps.glob("*.zarr"))).grid
    conf = importlib.resources.files("taskpose_mjx.conf") / "experiment" / f"{task}.yaml"
    return ErrorGrid(**yaml.safe_load(conf.read_text())["grid"])


def failure_traces(rows: list[dict], maps: Path | None, task: str) -> str:
    """One line per failed execution of Ours: object, trial, P, true error, grid membership, map code."""
    grid = grid_of(maps, task)
    failed = [r for r in rows if r["method"] == "Ours" and r["view"] and r["code"] not in SUCCEEDED]
    if failed and failed[0]["true_error"].size != 6:
        return f"(trials_{task}.csv has no true_error column: rerun taskpose-evaluate)"
    lines = [
        "| object | trial | view | P | true error (mm, deg) | in the grid | map's code there |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in failed:
        e = r["true_error"]
        flat, inside = (int(x) for x in grid.nearest(e))
        code = "-"
        if inside and maps is not None and (maps / f"{r['object']}.zarr").exists():
            amap = open_acceptance(maps / f"{r['object']}.zarr")
            code = Outcome(int(amap.outcome[np.unravel_index(flat, grid.shape)])).key
        trial = f"{r['trial']} (seed {r['seed']})" if "seed" in r else r["trial"]
        shown = " ".join(f"{1000 * v:+.1f}" for v in e[:3]) + " / "
        shown += " ".join(f"{np.degrees(v):+.1f}" for v in e[3:])
        lines.append(
            f"| {r['object']} | {trial} | {r['view']} | {r['scores'][-1]:.2f} | {shown} | "
            f"{'yes' if inside else 'no'} | {code} |"
        )
    return "\n".join(lines)


def read_perception(results: Path) -> list[dict]:
    """The rows of the perception experiment's `trials_grasp.csv`, numbers parsed."""
    with open(results / "trials_grasp.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        for k in ("seed", "trial", "view", "outcome", "executes", "map_accepts", "draw"):
            r[k] = int(r[k])
        for k in ("level", "true_occlusion", "tracker_confidence", "p_success", "score"):
            r[k] = float(r[k])
        r["threshold"] = float(r["threshold"])
        r["true_error"] = np.array([float(e) for e in r["true_error"].split()])
        r["ok"] = r["outcome"] in SUCCEEDED
    return rows


def auroc(score: np.ndarray, ok: np.ndarray) -> float:
    """The probability that a succeeding view scores above a failing one (ties count half)."""
    good, bad = score[ok], score[~ok]
    if not len(good) or not len(bad):
        return float("nan")
    above = (good[:, None] > bad[None, :]).sum() + 0.5 * (good[:, None] == bad[None, :]).sum()
    return float(above / (len(good) * len(bad)))


def _views(rows: list[dict], split: str = "table") -> list[dict]:
    """Every view once (BE's rows under the paper's thresholds carry each view)."""
    return [r for r in rows if (r["method"], r["thresholds"], r["split"]) == ("BE", "paper", split)]


def score_bins(rows: list[dict]) -> str:
    """P(success) and the tracker's confidence, binned, against the share of views that succeeded."""
    views = _views(rows)
    ok = np.array([v["ok"] for v in views])
    lines = ["| score | bin | views | succeeded |", "|---|---|---|---|"]
    for key, label, edges in (
        ("p_success", "Ours's P(success)", (0.0, 0.6, 0.9, 0.99, 1.01)),
        ("tracker_confidence", "tracker confidence (VC)", (0.0, 0.3, 0.5, 0.7, 1.01)),
    ):
        x = np.array([v[key] for v in views])
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            sel = (x >= lo) & (x < hi)
            rate = f"{ok[sel].mean():.3f}" if sel.any() else "-"
            lines.append(
                f"| {label} | [{lo:g}, {min(hi, 1):g}{']' if hi > 1 else ')'} | {sel.sum()} | {rate} |"
            )
    p = np.array([v["p_success"] for v in views])
    c = np.array([v["tracker_confidence"] for v in views])
    lines += [
        "",
        f"{len(views)} table views, {(~ok).sum()} of them failing in the world "
        f"({(~ok).mean():.3f}); area under the ROC curve of the views' outcomes: "
        f"P(success) {auroc(p, ok):.3f}, tracker confidence {auroc(c, ok):.3f}; P(success) "
        f"quantiles 1 %, 10 %, 50 %: {' '.join(f'{q:.3f}' for q in np.quantile(p, [0.01, 0.1, 0.5]))}.",
    ]
    return "\n".join(lines)


def error_table(rows: list[dict]) -> str:
    """The tracker's true errors and the world's success rate, per object and occlusion level."""
    views = _views(rows)
    lines = [
        "| object | level | views | median t (mm) | t > 1 cm | median r (deg) | r > 10 deg | succeeded |",
        "|---|---|---|---|---|---|---|---|",
    ]
    groups = {}
    for v in views:
        groups.setdefault((v["object"], v["level"]), []).append(v)
        groups.setdefault((v["object"], "all"), []).append(v)
    for (name, level), vs in groups.items():
        e = np.array([v["true_error"] for v in vs])
        t = 1000 * np.linalg.norm(e[:, :3], axis=1)
        r = np.degrees(np.linalg.norm(e[:, 3:], axis=1))
        ok = np.mean([v["ok"] for v in vs])
        lv = level if level == "all" else f"{level:g}"
        lines.append(
            f"| {name} | {lv} | {len(vs)} | {np.median(t):.1f} | {(t > 10).mean():.2f} | "
            f"{np.median(r):.1f} | {(r > 10).mean():.2f} | {ok:.3f} |"
        )
    return "\n".join(lines)


# Kinds of tracker error a failed view has (RESULTS.md): laterally off by more than the grid's
# 1.5 cm half-extent past its last cell (the wrong-face modes: the box seen turned, the bottle
# half-turned and shifted), else off in height by more than half the translation step, outside
# the reduced grid's one tz cell (the height slides), else small.
LATERAL = 0.015
HEIGHT = 0.005


def error_kind(e: np.ndarray) -> str:
    """`wrong face`, `height slide` or `small` for a true error `(tx, ty, tz, rx, ry, rz)`."""
    if np.hypot(e[0], e[1]) > LATERAL:
        return "wrong face"
    return "height slide" if abs(e[2]) > HEIGHT else "small"


def failure_kinds(rows: list[dict]) -> str:
    """The failures of every table view and of BE's and Ours's executions, by kind of error."""
    kinds = ("wrong face", "height slide", "small")
    lines = [
        "| failures of | all | " + " | ".join(kinds) + " | unoccluded (of the height slides) |",
        "|---|---|---|---|---|---|",
    ]
    groups = {"every table view": [v for v in _views(rows) if not v["ok"]]}
    for m, thresholds in (("BE", "paper"), ("Ours", "paper"), ("Ours", "tuned")):
        groups[f"{m} ({thresholds})"] = [
            r
            for r in rows
            if (r["method"], r["thresholds"], r["split"]) == (m, thresholds, "table")
            and r["executes"]
            and not r["ok"]
        ]
    for label, failed in groups.items():
        kind = [error_kind(r["true_error"]) for r in failed]
        slides = [r for r, k in zip(failed, kind, strict=True) if k == "height slide"]
        unoccluded = sum(r["true_occlusion"] < 0.05 for r in slides)
        lines.append(
            f"| {label} | {len(failed)} | "
            + " | ".join(str(kind.count(k)) for k in kinds)
            + f" | {unoccluded} |"
        )
    return "\n".join(lines)


def physics_change(rows: list[dict], before: list[dict]) -> str:
    """The same table views under an earlier run's physics (`--before`): the tracker is seeded per
    trial, so its estimates match and only the maps' verdicts and the world's outcomes can differ."""
    now = {(v["seed"], v["object"], v["trial"], v["view"]): v for v in _views(rows)}
    then = {(v["seed"], v["object"], v["trial"], v["view"]): v for v in _views(before)}
    keys = sorted(now.keys() & then.keys())
    if not keys:
        return "(no table view in both runs)"
    drift = max(float(np.abs(now[k]["true_error"] - then[k]["true_error"]).max()) for k in keys)
    pairs = [(then[k], now[k]) for k in keys]
    dp = np.array([b["p_success"] - a["p_success"] for a, b in pairs])
    lines = [
        "| views in both runs | success then, failure now | failure then, success now | "
        "failures then | failures now | map's verdict changed | median abs. change of P |",
        "|---|---|---|---|---|---|---|",
        f"| {len(keys)} | {sum(a['ok'] and not b['ok'] for a, b in pairs)} | "
        f"{sum(b['ok'] and not a['ok'] for a, b in pairs)} | {sum(not a['ok'] for a, _ in pairs)} | "
        f"{sum(not b['ok'] for _, b in pairs)} | "
        f"{sum(a['map_accepts'] != b['map_accepts'] for a, b in pairs)} | "
        f"{np.median(np.abs(dp)):.2g} |",
        "",
        f"Largest difference of a true error between the runs: {drift:.3g}. Failures by kind "
        "then / now: "
        + "; ".join(
            f"{k} {sum(not a['ok'] and error_kind(a['true_error']) == k for a, _ in pairs)} / "
            f"{sum(not b['ok'] and error_kind(b['true_error']) == k for _, b in pairs)}"
            for k in ("wrong face", "height slide", "small")
        )
        + ".",
    ]
    return "\n".join(lines)


def perception_failures(rows: list[dict]) -> str:
    """Every failed execution of BE and Ours (paper thresholds) on the table seeds."""
    lines = [
        "| method | seed | object | trial | level | view | occlusion | P | confidence | true error (mm, deg) | kind | map |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m in ("BE", "Ours"):
        for r in rows:
            if (r["method"], r["thresholds"], r["split"]) != (m, "paper", "table"):
                continue
            if not r["executes"] or r["ok"]:
                continue
            e = r["true_error"]
            shown = " ".join(f"{1000 * x:+.0f}" for x in e[:3]) + " / "
            shown += " ".join(f"{np.degrees(x):+.0f}" for x in e[3:])
            lines.append(
                f"| {m} | {r['seed']} | {r['object']} | {r['trial']} | {r['level']:g} | "
                f"{r['view']} | {r['true_occlusion']:.2f} | {r['p_success']:.3f} | "
                f"{r['tracker_confidence']:.2f} | {shown} | {error_kind(e)} | "
                f"{'accepts' if r['map_accepts'] else 'rejects'} |"
            )
    return "\n".join(lines)


def threshold_sweep(rows: list[dict]) -> str:
    """Successes and failures on the table seeds as the thresholds of Ours, VC and GU vary."""
    methods = [m for m in dict.fromkeys(r["method"] for r in rows) if m != "BE"]
    gu = next(m for m in methods if m.startswith("GU"))
    grid = {
        "Ours": (0.5, 0.6, 0.8, 0.9, 0.95, 0.99, 0.999),
        "VC": (0.3, 0.5, 0.6, 0.7, 0.8, 0.9),
        gu: (0.001, 0.01, 0.05, 0.1, 0.3),
    }
    lines = [
        "| method | threshold | executed | successes | failures | abandoned |",
        "|---|---|---|---|---|---|",
    ]
    for m, ts in grid.items():
        trials = {}
        for r in rows:
            if (r["method"], r["thresholds"], r["split"]) == (m, "paper", "table"):
                trials.setdefault((r["seed"], r["object"], r["trial"]), []).append(r)
        tuned = next(r["threshold"] for r in rows if (r["method"], r["thresholds"]) == (m, "tuned"))
        for t in sorted({*ts, tuned}):
            s = f = 0
            for vs in trials.values():
                vs = sorted(vs, key=lambda v: v["view"])
                hit = next((v for v in vs if v["score"] >= t), None)
                if hit is not None:
                    s += hit["ok"]
                    f += not hit["ok"]
            mark = " (tuned)" if t == tuned else ""
            lines.append(f"| {m} | {t:.4g}{mark} | {s + f} | {s} | {f} | {len(trials) - s - f} |")
    return "\n".join(lines)


def perception_report(rows: list[dict], before: list[dict] | None = None) -> str:
    """RESULTS.md's analysis of the perception run (module docstring); with `before` (the rows of
    an earlier run of the same trials), how its views' outcomes changed."""
    seeds = sorted({r["seed"] for r in rows if r["split"] == "table"})
    n = len({(r["seed"], r["object"], r["trial"]) for r in _views(rows)})
    out = [f"Table seeds {', '.join(map(str, seeds))}: {n} trials.", ""]
    first = [v for v in _views(rows) if v["view"] == 1]
    for level in sorted({v["level"] for v in first}):
        occ = np.array([v["true_occlusion"] for v in first if v["level"] == level])
        out.append(
            f"First-view occlusion at level {level:g}, measured from the masks: mean {occ.mean():.3f}, "
            f"range {occ.min():.3f}-{occ.max():.3f} ({len(occ)} trials)."
        )
    per = {}
    for v in first:
        per.setdefault(v["object"], set()).add(v["seed"])
    counts = {o: sum(1 for v in first if v["object"] == o) for o in per}
    out += [
        "Trials per object (seeds): "
        + "; ".join(f"{o} {counts[o]} ({', '.join(map(str, sorted(per[o])))})" for o in per)
        + ".",
        "",
    ]
    out += ["## The scores against the world", "", score_bins(rows)]
    out += ["", "## The tracker's errors", "", error_table(rows)]
    out += ["", "## Failed executions (paper thresholds)", "", perception_failures(rows)]
    out += ["", "## Failures by kind of tracker error", "", failure_kinds(rows)]
    out += ["", "## The threshold sweep (table seeds)", "", threshold_sweep(rows)]
    if before is not None:
        out += ["", "## The same views under the earlier physics", "", physics_change(rows, before)]
    return "\n".join(out)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", choices=("grasp", "ik", "perception"), default="grasp")
    parser.add_argument(
        "--results",
        type=Path,
        help="the CSVs (default results/synthetic for the grasp, results for ik)",
    )
    parser.add_argument("--maps", type=Path, help="the maps (default maps/grasp_cpu for the grasp)")
    parser.add_argument("--also", type=Path, action="append", default=[], help="another run")
    parser.add_argument(
        "--before",
        type=Path,
        help="perception: the folder of an earlier run's trials_grasp.csv (same trials, other physics)",
    )
    args = parser.parse_args(argv)
    if args.task == "perception":
        rows = read_perception(args.results or Path("results"))
        before = read_perception(args.before) if args.before else None
        sys.stdout.write(perception_report(rows, before) + "\n")
        return
    results = args.results or Path({"grasp": "results/synthetic", "ik": "results"}[args.task])
    rows = read_trials(results, args.task)
    default_maps = {"grasp": "maps/grasp_cpu", "ik": "maps/ik_canonical"}[args.task]
    maps = args.maps or Path(default_maps)
    maps = maps if maps.is_dir() else None
    out = ["## Calibration", "", calibration(rows)]
    for other in args.also:
        out.append(f"{other}: {calibration(read_trials(other, args.task))}")
    out += ["", "## The probability at view 1 against BE's outcomes", "", view_one_table(rows)]
    out += ["", "## Ours's failed executions", ""]
    if maps is None:
        out.append(f"({args.maps or default_maps} not found: the map's codes are left out)")
    out.append(failure_traces(rows, maps, args.task))
    sys.stdout.write("\n".join(out) + "\n")


if __name__ == "__main__":
    main()
