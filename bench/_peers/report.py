"""Stored runs -> per-run measures, CSV, summary JSON, markdown table, figure.

Per run (:func:`measures`):

* ``to_threshold``: interactions at the first evaluation whose score meets the task's
  threshold (None: not within the budget). The score is the exact return of the
  greedy policy on toy-text tasks, the mean return of the greedy policy on the Box
  tasks, and on CupFinder the held-out mean actions-to-target of the behaviour policy
  (lower is better; threshold 2 x the scripted controller's mean);
* CupFinder also ``to_criterion``: the training criterion of ``qorl reproduce``
  (``qorl.experiments.analysis.training_criterion``, K = 50, F = 2) on the run's
  training episodes;
* ``final_score`` (the score at the end of the budget), ``final_return`` (the mean
  held-out return of the scored policy at the end), ``updates``, training wall and CPU
  seconds per 10k interactions, peak resident memory.

Per task and method (:func:`summarize`): medians and ranges over seeds; a run that
never reached the threshold counts as infinitely late, so a median is finite only
if at least half of the runs reached it. The ratio column divides a method's median
interactions-to-threshold by the best SB3 method's (the SB3 method with the lowest
median). The goal for qorl: its best method's median <= 1/10 of the best SB3
method's, with a final score (median) no worse.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from _peers.methods import Method, methods_for
from _peers.tasks import TASKS, Task, optimal_return, toy_threshold
from _stats import rate_with_interval

CRITERION_WINDOW = 50
CRITERION_FACTOR = 2.0


# ------------------------------------------------------------------ thresholds
def thresholds(out: Path, names: Sequence[str]) -> dict[str, dict[str, Any]]:
    """The threshold of each task in ``names`` (computed once, cached in
    ``OUT/thresholds.json``)."""
    path = out / "thresholds.json"
    cached: dict[str, dict[str, Any]] = {}
    if path.exists():
        cached = json.loads(path.read_text("utf-8"))
    changed = False
    for task in (TASKS[n] for n in names):
        if task.name in cached:
            continue
        changed = True
        if task.kind == "toy":
            env = task.make(tabular=True)
            horizon = int(env.spec.max_episode_steps)
            opt = optimal_return(env, horizon)
            cached[task.name] = {
                "score": "exact return of the greedy policy",
                "higher_is_better": True,
                "threshold": toy_threshold(opt["optimal_return"]),
                "optimal": opt,
                "horizon": horizon,
            }
        elif task.kind == "box":
            cached[task.name] = {
                "score": f"mean return of the greedy policy over {task.eval_episodes} episodes",
                "higher_is_better": True,
                "threshold": task.threshold,
            }
        else:
            from qorl.experiments.config import ExperimentConfig
            from qorl.experiments.runner import scripted_reference

            ref = scripted_reference(ExperimentConfig())
            cached[task.name] = {
                "score": "held-out mean actions-to-target of the behaviour policy",
                "higher_is_better": False,
                "threshold": CRITERION_FACTOR * ref["mean_actions"],
                "scripted_mean_actions": ref["mean_actions"],
                "scripted_success_rate": ref["success_rate"],
            }
    if changed:
        out.mkdir(parents=True, exist_ok=True)
        _write(path, json.dumps(cached, indent=2))
    return cached


def _write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


# ----------------------------------------------------------------- per run
def _policy(task: Task) -> str:
    return "behaviour" if task.kind == "cupfinder" else "greedy"


def score(task: Task, evaluation: dict[str, Any]) -> float:
    """The task's score of one evaluation row."""
    if task.kind == "toy":
        return float(evaluation["greedy"]["exact_return"])
    if task.kind == "box":
        return float(evaluation["greedy"]["mean_return"])
    return float(evaluation["behaviour"]["mean_length"])


def _meets(value: float, threshold: float, higher: bool) -> bool:
    return value >= threshold - 1e-9 if higher else value <= threshold + 1e-9


def measures(task: Task, record: dict[str, Any], threshold: dict[str, Any]) -> dict[str, Any]:
    """What the table reports for one run."""
    higher = bool(threshold["higher_is_better"])
    thr = float(threshold["threshold"])
    to_threshold = None
    for row in record["evaluations"]:
        if _meets(score(task, row), thr, higher):
            to_threshold = int(row["interactions"])
            break
    last = record["evaluations"][-1]
    n = max(int(record["interactions"]), 1)
    out: dict[str, Any] = {
        "task": task.name,
        "method": record["method"],
        "family": record["family"],
        "seed": record["seed"],
        "budget": record["budget"],
        "to_threshold": to_threshold,
        "final_score": score(task, last),
        "final_return": float(last[_policy(task)]["mean_return"]),
        "updates": _updates(record),
        "wall_s_per_10k": record["train_wall_s"] / n * 1e4,
        "cpu_s_per_10k": record["train_cpu_s"] / n * 1e4,
        "peak_rss_mb": float(record["peak_rss_mb"]),
        "rss_before_training_mb": float(record["rss_before_training_mb"]),
        "discretizer": record.get("discretizer"),
        "fingerprint": record["fingerprint"],
    }
    if task.kind == "cupfinder":
        from qorl.experiments.analysis import training_criterion

        eps = np.asarray(record["episodes"], dtype=np.float64).reshape(-1, 3)
        out["to_criterion"] = training_criterion(
            eps[:, 0].astype(np.int64),
            eps[:, 1],
            CRITERION_FACTOR * float(threshold["scripted_mean_actions"]),
            CRITERION_WINDOW,
        )
        tail = eps[-CRITERION_WINDOW:, 1]
        out["final_train_actions"] = float(tail.mean()) if tail.size else None
    return out


def _updates(record: dict[str, Any]) -> int:
    """Value updates, or gradient (optimizer) steps for SB3. PPO runs recorded before
    ``updates_unit`` existed hold SB3's ``_n_updates``, which counts PPO's epochs: they
    are converted with the run's n_steps, n_envs and batch size."""
    n = int(record["updates"])
    if record["method"] != "ppo" or "updates_unit" in record:
        return n
    zoo = record["settings"].get("zoo") or {}
    n_steps = int(zoo.get("n_steps", 2048))  # SB3 2.x defaults where the zoo has none
    n_envs = int(zoo.get("n_envs", 1))
    batch = int(zoo.get("batch_size", 64))
    return n * -(-n_steps * n_envs // batch)


def load_runs(out: Path) -> list[dict[str, Any]]:
    """Every stored run record under ``OUT/runs`` (current or not)."""
    records = []
    for path in sorted((out / "runs").glob("*/*/seed_*.json")):
        try:
            records.append(json.loads(path.read_text("utf-8")))
        except ValueError:
            continue
    return records


# ----------------------------------------------------------------- summary
def _median(values: Sequence[float | None]) -> float:
    xs = [math.inf if v is None else float(v) for v in values]
    return float(np.median(xs)) if xs else math.nan


def _range(values: Sequence[float | None]) -> tuple[float, float]:
    xs = [math.inf if v is None else float(v) for v in values]
    return (min(xs), max(xs)) if xs else (math.nan, math.nan)


def summarize(
    out: Path, include_stale: bool = False, seeds: dict[str, int] | None = None
) -> dict[str, Any]:
    """Per task and method: seeds, medians, ranges, ratios, the goal check.

    Only runs with the current fingerprint count, unless ``include_stale`` (then the
    others count too, and their methods are marked ``stale``); with ``seeds`` (per
    family, e.g. ``{"qorl": 5, "textbook": 5, "sb3": 3}``) only seeds below it."""
    from _peers.run import fingerprint

    records = load_runs(out)
    limits = thresholds(out, sorted({r["task"] for r in records if r["task"] in TASKS}))
    per_run = []
    for record in records:
        task = TASKS.get(record["task"])
        if task is None:
            continue
        method = next((m for m in methods_for(task) if m.name == record["method"]), None)
        if method is None or (seeds is not None and record["seed"] >= seeds[method.family]):
            continue
        stale = record["fingerprint"] != fingerprint(
            task, method, record.get("cap"), record.get("versions")
        )
        if stale and not include_stale:
            continue  # a run of other settings or code: not reported
        per_run.append({**measures(task, record, limits[task.name]), "stale": stale})
    tasks: dict[str, Any] = {}
    for task in (t for t in TASKS.values() if t.name in limits):
        rows: dict[str, Any] = {}
        for method in methods_for(task):
            runs = [r for r in per_run if r["task"] == task.name and r["method"] == method.name]
            if runs:
                rows[method.name] = _method_summary(method, runs)
        if rows:
            tasks[task.name] = {"threshold": limits[task.name], "methods": rows}
            tasks[task.name].update(_goal(task, rows, limits[task.name]))
    return {"tasks": tasks, "runs": per_run}


def _method_summary(method: Method, runs: list[dict[str, Any]]) -> dict[str, Any]:
    keys = ["to_threshold", "final_score", "final_return", "updates"]
    keys += ["wall_s_per_10k", "cpu_s_per_10k", "peak_rss_mb"]
    if "to_criterion" in runs[0]:
        keys += ["to_criterion", "final_train_actions"]
    out: dict[str, Any] = {
        "label": method.label,
        "family": method.family,
        "seeds": len(runs),
        "budget": runs[0]["budget"],
        "reached": sum(r["to_threshold"] is not None for r in runs),
        "discretizer": runs[0]["discretizer"],
        "stale": any(r["stale"] for r in runs),
    }
    for key in keys:
        values = [r[key] for r in runs]
        out[key] = {"median": _median(values), "range": _range(values), "per_seed": values}
    if "to_criterion" in runs[0]:
        out["reached_criterion"] = sum(r["to_criterion"] is not None for r in runs)
    return out


def _goal(task: Task, rows: dict[str, Any], threshold: dict[str, Any]) -> dict[str, Any]:
    sb3 = {k: v for k, v in rows.items() if v["family"] == "sb3"}
    qorl = {k: v for k, v in rows.items() if v["family"] == "qorl"}
    if not sb3 or not qorl:
        return {"best_sb3": None, "best_qorl": None, "goal": None}
    best_sb3 = min(
        sb3,
        key=lambda k: (
            sb3[k]["to_threshold"]["median"],
            _signed(sb3[k]["final_score"]["median"], threshold),
        ),
    )
    best_qorl = min(
        qorl,
        key=lambda k: (
            qorl[k]["to_threshold"]["median"],
            _signed(qorl[k]["final_score"]["median"], threshold),
        ),
    )
    s_med = sb3[best_sb3]["to_threshold"]["median"]
    q_med = qorl[best_qorl]["to_threshold"]["median"]
    for row in rows.values():
        med = row["to_threshold"]["median"]
        row["ratio_to_best_sb3"] = med / s_med if math.isfinite(s_med) else None
    higher = bool(threshold["higher_is_better"])
    q_final = qorl[best_qorl]["final_score"]["median"]
    s_final = max(v["final_score"]["median"] for v in sb3.values())
    if not higher:
        s_final = min(v["final_score"]["median"] for v in sb3.values())
    final_ok = q_final >= s_final - 1e-9 if higher else q_final <= s_final + 1e-9
    s_budget = max(v["budget"] for v in sb3.values())
    met, verdict = _interactions_verdict(q_med, s_med, s_budget, "threshold")
    verdict += "; final score: " + ("no worse" if final_ok else "worse than SB3's best")
    out = {
        "best_sb3": best_sb3,
        "best_qorl": best_qorl,
        "best_sb3_final": s_final,
        "goal": verdict,
        "goal_met": None if met is None else bool(met and final_ok),
    }
    if task.kind == "cupfinder":  # the second measure: the training criterion
        q_crit = min(v["to_criterion"]["median"] for v in qorl.values())
        s_crit = min(v["to_criterion"]["median"] for v in sb3.values())
        met_c, text = _interactions_verdict(q_crit, s_crit, s_budget, "training criterion")
        out["goal_criterion"] = text
        out["goal_criterion_met"] = met_c
    return out


def _interactions_verdict(
    q_med: float, s_med: float, s_budget: int, what: str
) -> tuple[bool | None, str]:
    """Is qorl's median <= 1/10 of SB3's? None: SB3 never reached it and its budget is
    under 10x qorl's median, so it cannot be told."""
    if not math.isfinite(q_med):
        return False, f"not met: qorl's best method does not reach the {what}"
    if not math.isfinite(s_med):
        factor = s_budget / q_med
        met = True if factor >= 10 else None
        return met, (
            f"interactions ({what}): {'met' if met else 'undecided'}, SB3 does not reach "
            f"it within {s_budget:,} interactions (>= {factor:.1f}x qorl's {q_med:,.0f})"
        )
    met = q_med <= s_med / 10
    return met, (
        f"interactions ({what}): {'met' if met else 'not met'} "
        f"({s_med / q_med:.1f}x fewer, goal 10x)"
    )


def _signed(value: float, threshold: dict[str, Any]) -> float:
    return -value if threshold["higher_is_better"] else value


# ---------------------------------------------------------------- outputs
def _fmt_int(x: float) -> str:
    if x is None or not math.isfinite(x):
        return "—"
    return f"{x:,.0f}"


def _fmt(x: float | None, digits: int = 2) -> str:
    if x is None or not math.isfinite(x):
        return "—"
    return f"{x:.{digits}f}"


def _span(stat: dict[str, Any], fmt: Any) -> str:
    lo, hi = stat["range"]
    if lo == hi:
        return fmt(lo)
    return f"{fmt(lo)}–{fmt(hi) if math.isfinite(hi) else 'not reached'}"


def table(summary: dict[str, Any]) -> str:
    """The markdown tables: one per task."""
    lines = []
    for name, data in summary["tasks"].items():
        thr = data["threshold"]
        sense = ">=" if thr["higher_is_better"] else "<="
        lines.append(f"### {name}: {thr['score']} {sense} {thr['threshold']:.4g}")
        lines.append("")
        cup = name == "cupfinder"
        head = "| method | budget | seeds | reached [95% Wilson] | to threshold: median (range) |"
        head += " ratio to best SB3 | final score | final return |"
        if cup:
            head += " to training criterion: median (reached) | last-50 training actions |"
        head += " updates | CPU s/10k | wall s/10k | peak MB |"
        lines.append(head)
        lines.append("|" + "---|" * head.count(" |"))
        for row in data["methods"].values():
            ratio = row.get("ratio_to_best_sb3")
            cells = [
                row["label"] + (" †" if row["stale"] else ""),
                f"{row['budget']:,}",
                str(row["seeds"]),
                rate_with_interval(row["reached"], row["seeds"]),
                f"{_fmt_int(row['to_threshold']['median'])} "
                f"({_span(row['to_threshold'], _fmt_int)})",
                "—" if ratio is None or not math.isfinite(ratio) else f"{ratio:.2f}",
                f"{_fmt(row['final_score']['median'], 3)} "
                f"({_span(row['final_score'], lambda x: _fmt(x, 3))})",
                _fmt(row["final_return"]["median"], 2),
            ]
            if cup:
                cells.append(
                    f"{_fmt_int(row['to_criterion']['median'])} "
                    f"({rate_with_interval(row['reached_criterion'], row['seeds'])})"
                )
                cells.append(_fmt(row["final_train_actions"]["median"], 1))
            cells += [
                f"{row['updates']['median']:.3g}",
                _fmt(row["cpu_s_per_10k"]["median"], 2),
                _fmt(row["wall_s_per_10k"]["median"], 2),
                _fmt(row["peak_rss_mb"]["median"], 0),
            ]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
        if any(row["stale"] for row in data["methods"].values()):
            lines.append(
                "† measured with other code or settings than the installed ones (a stale "
                "fingerprint; shown because of --stale)."
            )
            lines.append("")
        if data.get("goal"):
            lines.append(
                f"Best qorl method: {data['best_qorl']}; best SB3 method: {data['best_sb3']}. "
                f"Goal: {data['goal']}."
                + (
                    f" Training criterion: {data['goal_criterion']}."
                    if "goal_criterion" in data
                    else ""
                )
            )
            lines.append("")
    return "\n".join(lines)


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    if not rows:
        return
    columns = list(dict.fromkeys(k for r in rows for k in r))
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns)
        writer.writeheader()
        for r in rows:
            writer.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in columns})
    os.replace(tmp, path)


def evaluation_rows(out: Path, runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per evaluation of the runs in ``runs`` (the summary's)."""
    keep = {(r["task"], r["method"], r["seed"]) for r in runs}
    rows = []
    for record in load_runs(out):
        if (record["task"], record["method"], record["seed"]) not in keep:
            continue
        for ev in record["evaluations"]:
            for mode in ("greedy", "behaviour"):
                if mode in ev:
                    rows.append(
                        {
                            "task": record["task"],
                            "method": record["method"],
                            "seed": record["seed"],
                            "point": ev["point"],
                            "interactions": ev["interactions"],
                            "updates": ev["updates"],
                            "policy": mode,
                            "mean_return": ev[mode]["mean_return"],
                            "exact_return": ev[mode]["exact_return"],
                            "mean_length": ev[mode]["mean_length"],
                            "success_rate": ev[mode]["success_rate"],
                        }
                    )
    return rows


def report(out: Path, include_stale: bool = False, seeds: dict[str, int] | None = None) -> str:
    """Write ``runs.csv``, ``evaluations.csv``, ``summary.json``, ``table.md``,
    ``curves.png`` (see :func:`summarize`); return the table."""
    summary = summarize(out, include_stale, seeds)
    write_csv(out / "runs.csv", summary["runs"])
    write_csv(out / "evaluations.csv", evaluation_rows(out, summary["runs"]))
    _write(out / "summary.json", json.dumps(_clean(summary), indent=1))
    text = table(summary)
    _write(out / "table.md", text + "\n")
    if summary["tasks"]:
        from _peers.figure import plot

        plot(out, summary, out / "curves.png")
    return text


def _clean(value: Any) -> Any:
    """JSON-safe: non-finite floats (a median of unreached runs) become None."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


def timing_report(out: Path) -> str:
    """The timing-only pass as a markdown table (also ``OUT/timing/timing.md``)."""
    lines = [
        "| task | method | interactions | CPU s/10k | wall s/10k | updates | peak MB |",
        "|---|---|---|---|---|---|---|",
    ]
    for path in sorted((out / "timing").glob("*/*.json")):
        r = json.loads(path.read_text("utf-8"))
        n = max(int(r["interactions"]), 1)
        lines.append(
            f"| {r['task']} | {r['method']} | {n:,} | {r['train_cpu_s'] / n * 1e4:.2f} | "
            f"{r['train_wall_s'] / n * 1e4:.2f} | {r['updates']:.3g} | {r['peak_rss_mb']:.0f} |"
        )
    text = "\n".join(lines)
    (out / "timing").mkdir(parents=True, exist_ok=True)
    _write(out / "timing" / "timing.md", text + "\n")
    return text
