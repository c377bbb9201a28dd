"""Train one (task, method, design) for several seeds; append one JSON line per run.

Usage:
    python run.py TASK METHOD DESIGN [--seeds 0-4] [--interactions N] [--out FILE]
                  [--cpole-layout boxes] [--mcar-bins 20,20] [--every N]

Seeding: SeedSequence(seed).spawn(2) -> (agent, env); the env is reset once with an
int drawn from its child. Greedy evaluation: every ``--every`` interactions the
greedy policy argmax_a Q(s, a) (ties to the lowest index) is scored exactly from the
true model (toy-text tasks) or by 100 episodes (discretized control tasks); at the
end both, 100 episodes on a separate env seeded 10_000 + k.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from designs import build, parse
from qorl.training import train
from tasks import BUDGET, HERE, TOY, TrueModel, horizon, make_env, optimum, reached
from tasks import split_name


def greedy_table(agent: Any) -> np.ndarray:
    return np.asarray(agent.q).argmax(axis=1)


def mc_eval(env: Any, pi: np.ndarray, episodes: int = 100, base: int = 10_000) -> dict[str, Any]:
    rets, lens, term = [], [], []
    for k in range(episodes):
        s, _ = env.reset(seed=base + k)
        total, n = 0.0, 0
        while True:
            s, r, te, tr, _ = env.step(int(pi[int(s)]))
            total += float(r)
            n += 1
            if te or tr:
                break
        rets.append(total)
        lens.append(n)
        term.append(bool(te))
    return {"mean": float(np.mean(rets)), "std": float(np.std(rets)),
            "min": float(np.min(rets)), "terminated": float(np.mean(term)),
            "mean_len": float(np.mean(lens))}


def run_one(task: str, method: str, dname: str, seed: int, interactions: int, every: int,
            env_kwargs: dict[str, Any], design: dict[str, Any] | None = None) -> dict[str, Any]:
    d = parse(dname) if design is None else design
    base, _ = split_name(task)
    env = make_env(task, **env_kwargs)
    eval_env = make_env(task, **env_kwargs)
    n_s, n_a = env.observation_space.n, env.action_space.n
    ss_agent, ss_env = np.random.SeedSequence(seed).spawn(2)
    agent = build(method, d, n_s, n_a, horizon(task), np.random.default_rng(ss_agent))
    true = TrueModel(task) if base in TOY else None
    j_star = optimum(task) if base in TOY else None
    curve: list[dict[str, Any]] = []
    first_reached: int | None = None

    def on_step(t: int) -> None:
        nonlocal first_reached
        if t % every:
            return
        pi = greedy_table(agent)
        point: dict[str, Any] = {"t": t, "updates": agent.updates}
        if true is not None:
            j = true.policy_return(pi)
            point["exact"] = j
            ok = reached(j, j_star)  # type: ignore[arg-type]
        else:
            ev = mc_eval(eval_env, pi)
            point.update(mc=ev["mean"], term=ev["terminated"])
            ok = control_ok(base, ev)
        point["ok"] = ok
        if ok and first_reached is None:
            first_reached = t
        curve.append(point)

    start = time.perf_counter()
    episodes = train(agent, env, interactions=interactions, max_updates_per_step=(
        0 if method == "q" else 2000), seed=int(ss_env.generate_state(1)[0]), on_step=on_step)
    wall = time.perf_counter() - start
    pi = greedy_table(agent)
    res: dict[str, Any] = {
        "task": task, "method": method, "design": dname, "seed": seed,
        "interactions": interactions, "env_kwargs": env_kwargs,
        "gamma": agent.gamma, "updates": agent.updates,
        "updates_per_interaction": agent.updates / interactions,
        "episodes": len(episodes),
        "train_return_last50": float(np.mean([e.total_reward for e in episodes[-50:]]))
        if episodes else None,
        "mc": mc_eval(eval_env, pi), "first_reached": first_reached, "curve": curve,
        "wall_s": wall, "scale": getattr(agent, "scale", None),
        "pairs_tried": int((np.asarray(agent.model.view().sa_count) > 0).sum())
        if hasattr(agent, "model") else int((agent.counts > 0).sum()),
    }
    if true is not None:
        j = true.policy_return(pi)
        res.update(exact=j, j_star=j_star, ok=reached(j, j_star),  # type: ignore[arg-type]
                   greedy=pi.tolist())
    else:
        res["ok"] = control_ok(base, res["mc"])
    return res


def control_ok(base: str, ev: dict[str, Any]) -> bool:
    if base == "mcar":
        return ev["terminated"] == 1.0 and ev["mean"] >= -150 * 1.0
    if base == "cpole":
        return ev["mean"] >= 475
    raise ValueError(base)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("task")
    p.add_argument("method")
    p.add_argument("design")
    p.add_argument("--seeds", default="0-4")
    p.add_argument("--interactions", type=int)
    p.add_argument("--every", type=int)
    p.add_argument("--out", default=str(HERE / "results" / "runs.jsonl"))
    p.add_argument("--cpole-layout")
    p.add_argument("--mcar-bins")
    a = p.parse_args()
    lo, _, hi = a.seeds.partition("-")
    seeds = range(int(lo), int(hi or lo) + 1)
    kw: dict[str, Any] = {}
    if a.cpole_layout:
        kw["cpole_layout"] = a.cpole_layout
    if a.mcar_bins:
        kw["mcar_bins"] = tuple(int(x) for x in a.mcar_bins.split(","))
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    done = set()
    if out.exists():
        for line in out.read_text().splitlines():
            r = json.loads(line)
            done.add((r["task"], r["method"], r["design"], r["seed"], r["interactions"],
                      json.dumps(r["env_kwargs"], sort_keys=True)))
    jobs = [(t, m, dn, s) for t in a.task.split(",") for m in a.method.split(",")
            for dn in a.design.split(",") for s in seeds]
    for task, method, dname, seed in jobs:
        base, _ = split_name(task)
        n = a.interactions or BUDGET[base]
        every = a.every or max(n // 20, 100)
        key = (task, method, dname, seed, n, json.dumps(kw, sort_keys=True))
        if key in done:
            continue
        res = run_one(task, method, dname, seed, n, every, kw)
        with out.open("a") as f:
            f.write(json.dumps(res) + "\n")
        score = f"exact={res['exact']:.4f}/{res['j_star']:.4f}" if "exact" in res else ""
        print(f"{task} {method} {dname} seed={seed} ok={res['ok']} {score} "
              f"mc={res['mc']['mean']:.3f} term={res['mc']['terminated']:.2f} "
              f"first={res['first_reached']} upd/int={res['updates_per_interaction']:.0f} "
              f"tried={res['pairs_tried']} wall={res['wall_s']:.1f}s", flush=True)


if __name__ == "__main__":
    main()
