"""Choose the defaults of ``rmax`` (m) and ``mbie-eb`` (beta / B) by the rule of
docs/defaults.md ("Optimism planned through the model"), on task variants and seeds
that bench/exploration.py does not use.

Usage: .venv/bin/python docs/investigations/optimism/choose_defaults.py [--seeds 10] [--out DIR]
Writes DIR/select.json (every run) and prints the table and the winner per method.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import TimeLimit

import qorl
from qorl.envs.exploration import ResetChainEnv, RiverSwimEnv, SixArmsEnv, optimal_gain

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT / "bench"))
from exploration import PLAN_BUDGET  # noqa: E402

STEPS = 5000
CANDIDATES: dict[str, tuple[tuple[str, float], ...]] = {
    "rmax": (("known_count", 2), ("known_count", 4), ("known_count", 8), ("known_count", 16)),
    "mbie-eb": (("bonus_per_bound", 0.3), ("bonus_per_bound", 1.0), ("bonus_per_bound", 3.0)),
}
VARIANTS = ("riverswim8", "sixarms", "chain30", "chain70")


def make_env(variant: str, seed: int) -> gym.Env[Any, Any]:
    if variant == "riverswim8":
        env: gym.Env[Any, Any] = RiverSwimEnv(n_states=8)
    elif variant == "sixarms":
        env = SixArmsEnv()
    else:
        env = ResetChainEnv(int(variant[5:]), layout_seed=seed)
    return TimeLimit(env, max_episode_steps=STEPS)


def run(variant: str, method: str, setting: tuple[str, float], seed: int) -> float:
    """Cumulative reward / optimum, or 1/0 far end reached (chains)."""
    env = make_env(variant, seed)
    name, value = setting
    agent = qorl.make_agent(method, env=env, seed=seed, **{name: value})
    state, _ = env.reset(seed=seed)
    far = int(env.observation_space.n) - 1  # type: ignore[attr-defined]
    total, reached = 0.0, False
    for _ in range(STEPS):
        action = agent.act(state)
        nxt, reward, terminated, _, _ = env.step(action)
        agent.observe(state, action, float(reward), int(nxt), bool(terminated))
        agent.plan(max_updates=PLAN_BUDGET)
        total += float(reward)
        reached = reached or nxt == far
        state = int(nxt)
    if variant.startswith("chain"):
        return float(reached)
    return total / (optimal_gain(env.unwrapped.mdp) * STEPS)  # type: ignore[attr-defined]


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--methods", default="mbie-eb,rmax")
    parser.add_argument("--out", type=Path, default=Path("/tmp/optimism_select"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    seeds = range(1000, 1000 + args.seeds)
    records: list[dict[str, Any]] = []
    for method in args.methods.split(","):
        scores: dict[float, list[float]] = {}
        for setting in CANDIDATES[method]:
            means = []
            for variant in VARIANTS:
                values = [run(variant, method, setting, s) for s in seeds]
                records.append(
                    {"method": method, "setting": setting, "variant": variant, "scores": values}
                )
                means.append(float(np.mean(values)))
                print(f"{method} {setting} {variant}: {means[-1]:.3f}", flush=True)
            scores[setting[1]] = means
            (args.out / "select.json").write_text(json.dumps(records, indent=1))
        best = max(scores, key=lambda k: (min(scores[k]), -k))
        print(f"{method}: min over variants { ({k: round(min(v), 3) for k, v in scores.items()}) }")
        print(f"{method}: chosen {CANDIDATES[method][0][0]} = {best}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
