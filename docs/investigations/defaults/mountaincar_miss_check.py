"""PS+DE on MountainCar 40 x 40: the evaluation episodes that miss the flag.

``bench/tasks.py`` (seeds 0-4, qorl 0.4.0) has PS+DE's final greedy policy reach the
flag in 98 or 99 of the 100 evaluation episodes in two seeds. This retrains those
runs exactly as the bench does (ten chunks, the bench's seeds), replays the same
100 evaluation episodes with the greedy policy, and compares the episodes that miss
with those that reach the flag: their start positions, and how often the agent had
tried the greedy action of the cells they pass through during training::

    .venv/bin/python docs/investigations/defaults/mountaincar_miss_check.py
"""

from __future__ import annotations

import numpy as np
from _bench import B

import qorl
from qorl.training import train

TASK = {t.name: t for t in B.TASKS}["mountaincar40"]


def main() -> None:
    for seed in (3, 4):
        env, eval_env = B.make_env(TASK), B.make_env(TASK)
        agent = qorl.make_agent("ps+de", env=env, seed=seed)
        done = 0
        for chunk in range(10):
            size = TASK.interactions * (chunk + 1) // 10 - done
            train(agent, env, interactions=size, seed=seed)
            done += size
        counts = agent.explorer.counts  # times each action was tried in each cell
        policy = agent.greedy_policy()
        rows = []
        for k in range(100):
            obs, _ = eval_env.reset(seed=10_000 * (seed + 1) + k)
            start = float(eval_env.unwrapped.state[0])
            tried, reached = [], False
            for _ in range(200):
                a = int(policy[obs])
                tried.append(int(counts[obs, a]))
                obs, _, terminated, truncated, _ = eval_env.step(a)
                if terminated:
                    reached = True
                    break
                if truncated:
                    break
            rows.append((reached, start, min(tried), float(np.median(tried))))
        missed = [r for r in rows if not r[0]]
        hit = [r for r in rows if r[0]]
        print(
            f"seed {seed}: {len(hit)}/100 reach the flag; missed episodes start at "
            f"{[round(r[1], 3) for r in missed]}, fewest tries of a greedy action on "
            f"their path {[r[2] for r in missed]}; episodes that reach it: starts "
            f"{min(r[1] for r in hit):.3f}..{max(r[1] for r in hit):.3f}, fewest tries "
            f"median {np.median([r[2] for r in hit]):.0f} (min {min(r[2] for r in hit)})"
        )


if __name__ == "__main__":
    main()
