"""Benchmark: Prioritized Sweeping backups per second vs. a pure-Python baseline.

Builds sparse random stochastic models (2-4 successors per state-action pair, each
seen 1-2 times, 5% terminal records, Gaussian rewards) of 189 x 6 pairs (the robot
task), 10^4 and 10^6 pairs, then in the same run measures

* qorl's :class:`~qorl.planning.prioritized_sweeping.PrioritizedSweeping`
  (numba kernel): backups/s planning from "every pair queued" until the queue is
  empty or the budget is spent, best of ``--repeats``;
* the same algorithm written plainly in Python (heapq with lazy deletion, dicts)
  on the same model, on a smaller budget;
* qorl in the agents' pattern: ``plan(max_updates=2000)`` calls (189 x 6 only);
* the overshoot past ``plan(deadline=...)`` (189 x 6 only);
* bytes per observed transition: the model's arrays / n_transitions, and the
  planner's per-pair arrays separately.

Run: ``.venv/bin/python bench/planning.py`` (``--quick`` skips 10^6 pairs).
Targets: 189 x 6 >= 4e6 backups/s and >= 20x Python; 10^6 pairs >= 1e6 backups/s and
<= 150 bytes per observed transition.

Against other code in the same run: ``--baseline DIR`` (a checkout of another commit,
e.g. a ``git worktree``) runs the qorl measurements (no Python baseline) of this
checkout and of DIR alternately, each in a fresh subprocess with its own ``src`` on
``PYTHONPATH`` and its own numba cache, ``--rounds`` times, and prints both medians
and the ratio this/baseline per measure (> 1: this code is faster; for the deadline
overshoot, lower is better). Nothing is written into DIR.
"""

from __future__ import annotations

import argparse
import heapq
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from qorl.model.tabular import TabularModel
from qorl.planning.prioritized_sweeping import PrioritizedSweeping

GAMMA = 0.95
THETA = 1e-4


def random_model_arrays(n_states: int, n_actions: int, seed: int) -> tuple[np.ndarray, ...]:
    """Experiences (s, a, r, s', terminal) of a sparse random stochastic model."""
    rng = np.random.default_rng(seed)
    n_sa = n_states * n_actions
    k = rng.integers(2, 5, n_sa)  # successors per pair
    sa = np.repeat(np.arange(n_sa, dtype=np.int64), k)
    nxt = rng.integers(0, n_states, sa.size)
    term = rng.random(sa.size) < 0.05
    reps = rng.integers(1, 3, sa.size)  # each successor seen once or twice
    sa, nxt, term = np.repeat(sa, reps), np.repeat(nxt, reps), np.repeat(term, reps)
    rewards = rng.normal(0.0, 1.0, sa.size)
    return sa // n_actions, sa % n_actions, rewards, nxt, term


def build_model(
    n_states: int, n_actions: int, seed: int
) -> tuple[TabularModel, tuple[np.ndarray, ...]]:
    exps = random_model_arrays(n_states, n_actions, seed)
    model = TabularModel(n_states, n_actions)
    model.update_batch(*exps)
    return model, exps


class PythonPS:
    """The baseline: Algorithm 1 with the same propagation rule, in plain Python."""

    def __init__(self, n_states: int, n_actions: int, exps: tuple[np.ndarray, ...]) -> None:
        self.n_actions = n_actions
        self.succ: dict[int, dict[tuple[int, bool], list[float]]] = {}
        self.n: dict[int, int] = {}
        self.rsum: dict[int, float] = {}
        self.pred: dict[int, dict[int, int]] = {}  # s' -> {sa: non-terminal count}
        for s, a, r, s2, t in zip(*(x.tolist() for x in exps), strict=True):
            sa = s * n_actions + a
            rec = self.succ.setdefault(sa, {}).setdefault((s2, t), [0, 0.0])
            rec[0] += 1
            rec[1] += r
            self.n[sa] = self.n.get(sa, 0) + 1
            self.rsum[sa] = self.rsum.get(sa, 0.0) + r
            if not t:
                p = self.pred.setdefault(s2, {})
                p[sa] = p.get(sa, 0) + 1
        self.q = [[0.0] * n_actions for _ in range(n_states)]
        self.v = [0.0] * n_states
        self.v_ref = [0.0] * n_states
        self.prio: dict[int, float] = {}
        self.heap: list[tuple[float, int]] = []
        for sa in self.n:
            self.promote(sa, float("inf"))

    def promote(self, sa: int, p: float) -> None:
        old = self.prio.get(sa)
        if old is None or p > old:
            self.prio[sa] = p
            heapq.heappush(self.heap, (-p, sa))

    def plan(self, max_updates: int) -> int:
        done = 0
        while done < max_updates and self.heap:
            negp, sa = heapq.heappop(self.heap)
            if self.prio.get(sa) != -negp:
                continue  # stale entry
            del self.prio[sa]
            done += 1
            sp, ap = divmod(sa, self.n_actions)
            acc = 0.0
            for (s2, t), (c, _) in self.succ[sa].items():
                if not t:
                    acc += c * self.v[s2]
            qp = (self.rsum[sa] + GAMMA * acc) / self.n[sa]
            row = self.q[sp]
            delta = abs(qp - row[ap])
            row[ap] = qp
            v_new = max(row)
            self.v[sp] = v_new
            if qp == v_new and delta > THETA:
                change = delta
            else:
                change = abs(v_new - self.v_ref[sp])
                if not change > THETA:
                    continue
            self.v_ref[sp] = v_new
            for psa, c in self.pred.get(sp, {}).items():
                p = c / self.n[psa] * change
                if p > 0:
                    self.promote(psa, p)
        return done


@dataclass
class Result:
    label: str
    n_pairs: int
    n_transitions: int
    qorl_rate: float
    qorl_backups: int
    python_rate: float
    python_backups: int
    model_bytes_per_transition: float
    planner_bytes_per_pair: float


def measure(
    n_states: int, n_actions: int, budget: int, python_budget: int, repeats: int, label: str
) -> Result:
    model, exps = build_model(n_states, n_actions, seed=1)
    warm = PrioritizedSweeping(model, GAMMA, THETA)
    warm.plan(max_updates=1000)  # compile outside the timing
    rates, counts = [], []
    for _ in range(repeats):
        ps = PrioritizedSweeping(model, GAMMA, THETA)
        t0 = time.perf_counter()
        done = ps.plan(max_updates=budget)
        dt = time.perf_counter() - t0
        rates.append(done / dt)
        counts.append(done)
    planner_bytes = sum(
        a.nbytes for a in (ps._q, ps._v, ps._v_ref, ps._heap_sa, ps._heap_key, ps._pos, ps._sa_key)
    )
    py = PythonPS(n_states, n_actions, exps)
    t0 = time.perf_counter()
    py_done = py.plan(python_budget)
    py_dt = time.perf_counter() - t0
    if (
        not py.heap and ps.queue_length == 0
    ):  # both finished: they must agree (SPEC bound, both sides)
        gap = float(np.abs(np.array(py.q) - ps.q).max())
        limit = 2 * 2 * GAMMA * THETA / (1 - GAMMA)
        print(
            f"# {label}: both planners ran to an empty queue; max |Q_python - Q_qorl| = {gap:.2e} "
            f"(<= {limit:.2e} required: {'ok' if gap <= limit else 'FAILED'})"
        )
    return Result(
        label,
        n_states * n_actions,
        model.n_transitions,
        max(rates),
        counts[int(np.argmax(rates))],
        py_done / py_dt,
        py_done,
        model.nbytes / model.n_transitions,
        planner_bytes / (n_states * n_actions),
    )


def agent_pattern(repeats: int) -> float:
    """Backups/s with plan(max_updates=2000) calls after model.update + promote, 189 x 6."""
    model, exps = build_model(189, 6, seed=2)
    best = 0.0
    rng = np.random.default_rng(0)
    for _ in range(repeats):
        ps = PrioritizedSweeping(model, GAMMA, 1e-12)  # tiny theta keeps the queue busy
        done = 0
        t0 = time.perf_counter()
        for _ in range(200):
            s, a = int(rng.integers(189)), int(rng.integers(6))
            model.update(s, a, float(rng.normal()), int(rng.integers(189)), False)
            ps.promote(s, a)
            done += ps.plan(max_updates=2000)
        best = max(best, done / (time.perf_counter() - t0))
    return best


def deadline_overshoot(samples: int) -> tuple[float, float, float]:
    """(median, p90, p99) microseconds that plan(deadline=now + 1 ms) returns after the deadline."""
    model, _ = build_model(189, 6, seed=3)
    ps = PrioritizedSweeping(model, GAMMA, 0.0)
    over = []
    for _ in range(samples):
        if ps.queue_length == 0:
            ps = PrioritizedSweeping(model, GAMMA, 0.0)
        deadline = time.perf_counter() + 1e-3
        ps.plan(deadline=deadline)
        over.append((time.perf_counter() - deadline) * 1e6)
    over.sort()
    return (
        statistics.median(over),
        over[int(0.9 * (len(over) - 1))],
        over[int(0.99 * (len(over) - 1))],
    )


def qorl_rates(repeats: int, quick: bool) -> dict[str, float]:
    """The qorl-only measures of one run (what --baseline compares), by name."""
    cases = [(189, 6, 2_000_000, "189x6 backups/s"), (2_000, 5, 2_000_000, "10^4 backups/s")]
    if not quick:
        cases.append((166_667, 6, 3_000_000, "10^6 backups/s"))
    out: dict[str, float] = {}
    for n_s, n_a, budget, name in cases:
        model, _ = build_model(n_s, n_a, seed=1)
        PrioritizedSweeping(model, GAMMA, THETA).plan(max_updates=1000)  # compile
        best = 0.0
        for _ in range(repeats):
            ps = PrioritizedSweeping(model, GAMMA, THETA)
            t0 = time.perf_counter()
            done = ps.plan(max_updates=budget)
            best = max(best, done / (time.perf_counter() - t0))
        out[name] = best
    out["agent pattern backups/s"] = agent_pattern(3)
    out["deadline overshoot median us"] = deadline_overshoot(2000)[0]
    return out


def compare(baseline: Path, rounds: int, repeats: int, quick: bool) -> None:
    """Run qorl_rates for this checkout and ``baseline`` alternately; print the ratios."""
    here = Path(__file__).resolve().parents[1]
    sources = {"this": here / "src", "baseline": baseline.resolve() / "src"}
    for name, src in sources.items():
        if not (src / "qorl" / "__init__.py").exists():
            raise SystemExit(f"bench/planning.py: no qorl package in {src} ({name})")
    results: dict[str, list[dict[str, float]]] = {name: [] for name in sources}
    with tempfile.TemporaryDirectory(prefix="qorl-bench-") as tmp:
        for r in range(rounds):
            order = list(sources) if r % 2 == 0 else list(reversed(sources))
            for name in order:
                env = dict(
                    os.environ,
                    PYTHONPATH=str(sources[name]),
                    PYTHONDONTWRITEBYTECODE="1",
                    NUMBA_CACHE_DIR=str(Path(tmp) / name),
                )
                cmd = [sys.executable, __file__, "--json", "--repeats", str(repeats)]
                if quick:
                    cmd.append("--quick")
                out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
                row = json.loads(out.stdout.strip().splitlines()[-1])
                results[name].append(row)
                print(
                    f"# round {r + 1} {name:<8} "
                    + "  ".join(f"{k}={v:.4g}" for k, v in row.items())
                )
    print(f"{'measure':<30} {'this (median)':>14} {'baseline':>14} {'ratio':>7}  per-round ratios")
    for key in results["this"][0]:
        mine = [row[key] for row in results["this"]]
        theirs = [row[key] for row in results["baseline"]]
        per_round = [a / b for a, b in zip(mine, theirs, strict=True)]
        ratio = statistics.median(mine) / statistics.median(theirs)
        print(
            f"{key:<30} {statistics.median(mine):>14.4g} {statistics.median(theirs):>14.4g} "
            f"{ratio:>6.3f}x  {' '.join(f'{x:.3f}' for x in per_round)}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="skip the 10^6-pair model")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument(
        "--baseline", type=Path, help="compare with the qorl checkout in this folder"
    )
    parser.add_argument("--rounds", type=int, default=3, help="rounds of --baseline runs")
    parser.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.json:
        print(json.dumps(qorl_rates(args.repeats, args.quick)))
        return
    if args.baseline is not None:
        print(
            f"# bench/planning.py --baseline {args.baseline}  "
            f"{time.strftime('%Y-%m-%d %H:%M:%S %Z')}  load average "
            f"{' '.join(f'{x:.2f}' for x in os.getloadavg())} on {os.cpu_count()} CPUs"
        )
        compare(args.baseline, args.rounds, args.repeats, args.quick)
        print(f"# load average at the end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
        return
    print(
        f"# bench/planning.py  {time.strftime('%Y-%m-%d %H:%M:%S %Z')}  python "
        f"{platform.python_version()}"
        f"  {platform.processor() or platform.machine()}"
    )
    print(
        f"# load average at the start: {' '.join(f'{x:.2f}' for x in os.getloadavg())} on "
        f"{os.cpu_count()} CPUs"
    )
    print(
        f"# gamma={GAMMA} theta={THETA}; models: 2-4 successors per pair, 5% terminal, "
        "N(0,1) rewards"
    )
    cases = [
        (189, 6, 2_000_000, 100_000, "189 x 6 (robot)"),
        (2_000, 5, 2_000_000, 100_000, "10^4 pairs"),
    ]
    if not args.quick:
        cases.append((166_667, 6, 3_000_000, 100_000, "10^6 pairs"))
    header = (
        f"{'model':<16} {'pairs':>9} {'transitions':>11} {'qorl backups/s':>15} {'(backups)':>10} "
        f"{'python backups/s':>17} {'ratio':>7} {'model B/transition':>19} {'planner B/pair':>15}"
    )
    print(header)
    for n_s, n_a, budget, py_budget, label in cases:
        r = measure(n_s, n_a, budget, py_budget, args.repeats, label)
        print(
            f"{r.label:<16} {r.n_pairs:>9d} {r.n_transitions:>11d} {r.qorl_rate:>15.3e} "
            f"{r.qorl_backups:>10d} "
            f"{r.python_rate:>17.3e} {r.qorl_rate / r.python_rate:>6.1f}x "
            f"{r.model_bytes_per_transition:>19.1f} "
            f"{r.planner_bytes_per_pair:>15.1f}"
        )
    print(
        "agent pattern (189 x 6, update + promote + plan(max_updates=2000)): "
        f"{agent_pattern(3):.3e} backups/s"
    )
    med, p90, p99 = deadline_overshoot(2000)
    print(
        f"deadline overshoot (189 x 6, plan(deadline=now+1ms), 2000 calls): median {med:.1f} us, "
        f"p90 {p90:.1f} us, p99 {p99:.1f} us"
    )
    print(
        f"# load average at the end: {' '.join(f'{x:.2f}' for x in os.getloadavg())} on "
        f"{os.cpu_count()} CPUs"
    )


if __name__ == "__main__":
    main()
