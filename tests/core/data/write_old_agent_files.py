"""Write the agent files of older qorl versions in this folder and what they must do next.

Run with the code of qorl 0.1.0 before the qorl version was recorded in agent files
(commit 8c3c8fe), e.g. from a checkout of it, for ``agent_v1_*``:

    PYTHONPATH=<checkout>/src python tests/core/data/write_old_agent_files.py

and with the code of qorl 0.2.0 (commit 3c26ad7) for ``agent_0.2.0_q`` (Q-learning
before its optimism and unbiased step):

    PYTHONPATH=<checkout>/src python tests/core/data/write_old_agent_files.py 0.2.0

and with the code of qorl 0.3.0 (commit 112b7ef) for ``agent_0.3.0_*`` (directed
exploration's ``"auto"`` bonus before its factor was recorded: 0.05 S for every agent):

    PYTHONPATH=<checkout>/src python tests/core/data/write_old_agent_files.py 0.3.0

For each method it trains a small agent on a fixed random stream of experiences,
saves it as ``agent_v1_<method>.qorl``, then runs 40 more steps and writes the
actions it chose, its Q table and its counters to ``agent_v1_<method>.json``.
``tests/core/test_persistence.py`` loads the files with today's code and checks that
the agents continue exactly so.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import qorl

HERE = Path(__file__).resolve().parent
N_STATES, N_ACTIONS = 12, 3
PHI = [float(s % 4) for s in range(N_STATES)]


def stream(seed: int, n: int) -> list[tuple[float, int, bool]]:
    """(reward, next state, terminated) of n steps, independent of the agent."""
    rng = np.random.default_rng(seed)
    return [
        (float(rng.normal()), int(rng.integers(N_STATES)), bool(rng.random() < 0.1))
        for _ in range(n)
    ]


def run(agent: qorl.Agent, steps: list[tuple[float, int, bool]], state: int) -> tuple[list, int]:
    actions = []
    for reward, nxt, terminated in steps:
        action = agent.act(state)
        actions.append(action)
        agent.observe(state, action, reward, nxt, terminated)
        agent.plan(max_updates=3)
        state = 0 if terminated else nxt
    return actions, state


def main(prefix: str = "agent_v1") -> None:
    methods = {"agent_v1": ("q", "dyna", "ps+de+tr"), "agent_0.3.0": ("q", "ps+de")}.get(
        prefix, ("q",)
    )
    for method in methods:
        potential = np.array(PHI) if method == "ps+de+tr" else None
        agent = qorl.make_agent(method, N_STATES, N_ACTIONS, seed=5, potential=potential)
        _, state = run(agent, stream(1, 60), 0)
        name = method.replace("+", "_")
        agent.save(HERE / f"{prefix}_{name}.qorl")
        actions, _ = run(agent, stream(2, 40), state)
        expected = {
            "method": method,
            "start_state": state,
            "actions": actions,
            "q": agent.q.tolist(),
            "steps": agent.steps,
            "updates": agent.updates,
        }
        (HERE / f"{prefix}_{name}.json").write_text(json.dumps(expected, indent=1) + "\n")


if __name__ == "__main__":
    import sys

    main("agent_v1" if len(sys.argv) < 2 else f"agent_{sys.argv[1]}")
