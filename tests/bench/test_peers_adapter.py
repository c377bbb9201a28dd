"""The peers benchmark's adapter and helpers, without torch or Stable-Baselines3.

A stub with SB3's ``predict`` API stands in for a trained model; it is wrapped as a
qorl ``Policy`` and run through ``qorl.evaluate`` like an SB3 model in
``bench/peers.py``.
"""

from __future__ import annotations

import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from qorl.evaluation import TablePolicy, evaluate

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))

from _peers.adapter import PeerPolicy, identity, one_hot, tabulate  # noqa: E402
from _peers.discretize import CARTPOLE_BOXES, EdgesDiscretizer, uniform_edges  # noqa: E402
from _peers.methods import TextbookQLearning, budget, find_method, methods_for  # noqa: E402
from _peers.tasks import TASKS, optimal_return, toy_threshold  # noqa: E402
from _peers.zoo import sb3_kwargs, zoo_entry  # noqa: E402


class StubModel:
    """SB3-like: ``predict(batch, deterministic)`` from a fixed table over one-hot inputs."""

    def __init__(self, logits: np.ndarray) -> None:
        self.logits = logits
        self.calls = 0

    def probs(self, batch: np.ndarray) -> np.ndarray:
        z = np.exp(batch @ self.logits)
        return z / z.sum(axis=1, keepdims=True)

    def predict(
        self, observation: np.ndarray, *args: Any, deterministic: bool = False, **kwargs: Any
    ) -> tuple[np.ndarray, None]:
        self.calls += 1
        assert deterministic, "the adapter must never use the model's own sampling"
        return np.argmax(np.atleast_2d(observation) @ self.logits, axis=1), None


def _frozenlake() -> gym.Env[Any, Any]:
    return gym.make("FrozenLake-v1", is_slippery=True)


def _stub(n_states: int = 16, n_actions: int = 4, seed: int = 3) -> StubModel:
    return StubModel(np.random.default_rng(seed).normal(size=(n_states, n_actions)) * 2)


def test_one_hot_is_what_flatten_observation_feeds_the_model() -> None:
    env = _frozenlake()
    wrapped = gym.wrappers.FlattenObservation(_frozenlake())
    transform = one_hot(env.observation_space)
    obs, _ = env.reset(seed=5)
    flat, _ = wrapped.reset(seed=5)
    assert transform(obs).dtype == np.float32
    np.testing.assert_array_equal(transform(obs), flat)
    assert transform(obs).argmax() == obs and transform(obs).sum() == 1
    with pytest.raises(ValueError, match="Discrete"):
        one_hot(gym.spaces.Box(0, 1, (2,)))


def test_greedy_policy_through_evaluate_matches_the_models_argmax() -> None:
    env = _frozenlake()
    model = _stub()
    policy = PeerPolicy(model, 4, transform=one_hot(env.observation_space))
    summary = evaluate(policy, env, seed=100, episodes=20)
    assert summary.policy == "callable" and len(summary.episodes) == 20
    # the same episodes from the table of the model's argmax, state by state
    table = TablePolicy(np.argmax(model.logits, axis=1), 4)
    reference = evaluate(table, _frozenlake(), seed=100, episodes=20)
    assert [e.total_reward for e in summary.episodes] == [
        e.total_reward for e in reference.episodes
    ]
    assert [e.length for e in summary.episodes] == [e.length for e in reference.episodes]


def test_tabulated_policies_equal_the_callable_and_give_the_exact_return() -> None:
    model = _stub()
    for mode in ("greedy", "behaviour"):
        env = _frozenlake()
        policy = PeerPolicy(
            model,
            4,
            mode=mode,
            transform=one_hot(env.observation_space),
            probabilities=model.probs,
        )
        table = tabulate(policy, 16)
        via_callable = evaluate(policy, env, seed=7, episodes=30)
        via_table = evaluate(table, _frozenlake(), seed=7, episodes=30)
        # same seeds, same rng stream, same sampling rule: identical episodes
        assert via_callable.episodes == via_table.episodes, mode
        assert via_callable.exact_return is None
        assert via_table.exact_return is not None
    probs = tabulate(
        PeerPolicy(
            model,
            4,
            mode="behaviour",
            transform=one_hot(gym.spaces.Discrete(16)),
            probabilities=model.probs,
        ),
        16,
    ).probabilities()
    np.testing.assert_allclose(probs, model.probs(np.eye(16, dtype=np.float32)))


def test_behaviour_policy_samples_with_the_given_rng_only() -> None:
    model = _stub(seed=1)
    policy = PeerPolicy(
        model,
        4,
        mode="behaviour",
        transform=one_hot(gym.spaces.Discrete(16)),
        probabilities=model.probs,
    )
    draws = [policy(3, np.random.default_rng(0)) for _ in range(5)]
    assert len(set(draws)) == 1  # same rng state, same action
    rng = np.random.default_rng(11)
    counts = np.bincount([policy(3, rng) for _ in range(4000)], minlength=4) / 4000
    np.testing.assert_allclose(counts, model.probs(np.eye(16)[[3]])[0], atol=0.03)


def test_box_observations_pass_through_and_bad_models_are_refused() -> None:
    class Box:
        def predict(self, obs: np.ndarray, deterministic: bool = False) -> tuple[Any, None]:
            return (np.asarray(obs)[:, 0] > 0).astype(int), None

    env = gym.make("CartPole-v1")
    policy = PeerPolicy(Box(), 2, transform=identity)
    summary = evaluate(policy, env, seed=0, episodes=3)
    assert all(e.length >= 1 for e in summary.episodes)

    class Wild:
        def predict(self, obs: np.ndarray, deterministic: bool = False) -> tuple[Any, None]:
            return np.full(len(obs), 7), None

    with pytest.raises(ValueError, match="outside"):
        PeerPolicy(Wild(), 2)(np.zeros(4), np.random.default_rng(0))
    with pytest.raises(ValueError, match="probabilities"):
        PeerPolicy(Box(), 2, mode="behaviour")
    with pytest.raises(ValueError, match="mode"):
        PeerPolicy(Box(), 2, mode="sampled")


def test_discretizer_gives_gymnasiums_states_and_the_162_boxes() -> None:
    edges = uniform_edges((-1.2, -0.07), (0.6, 0.07), (20, 20))
    env = EdgesDiscretizer(gym.make("MountainCar-v0"), edges)
    reference = gym.wrappers.DiscretizeObservation(gym.make("MountainCar-v0"), bins=20)
    assert env.observation_space == reference.observation_space == gym.spaces.Discrete(400)
    rng = np.random.default_rng(0)
    samples = rng.uniform((-1.5, -0.1), (0.9, 0.1), size=(2000, 2))  # some outside the bounds
    samples[:4] = [(-1.2, -0.07), (0.6, 0.07), (-0.3, 0.0), (0.6, -0.07)]
    for x in samples:
        assert env.observation(x) == reference.observation(x.astype(np.float32)), x
    boxes = EdgesDiscretizer(gym.make("CartPole-v1"), CARTPOLE_BOXES)
    assert boxes.observation_space == gym.spaces.Discrete(162)
    # strides 54, 18, 3, 1; the angle 0 lies on an edge, so in the box above it (3)
    assert boxes.observation(np.zeros(4)) == 1 * 54 + 1 * 18 + 3 * 3 + 1
    assert boxes.observation(np.array([-9.0, -9.0, -1.0, -9.0])) == 0
    assert boxes.observation(np.array([9.0, 9.0, 1.0, 9.0])) == 161
    with pytest.raises(ValueError, match="entries"):
        EdgesDiscretizer(gym.make("MountainCar-v0"), ((0.0,),))
    with pytest.raises(ValueError, match="increasing"):
        EdgesDiscretizer(gym.make("MountainCar-v0"), ((0.0, 0.0), ()))


def test_zoo_entries_become_sb3_keywords() -> None:
    entry = zoo_entry("ppo", "CartPole-v1")
    assert entry is not None
    kwargs, settings = sb3_kwargs(entry)
    assert settings == {"n_envs": 8, "normalize": False, "policy": "MlpPolicy", "n_timesteps": 1e5}
    assert kwargs["learning_rate"](1.0) == pytest.approx(1e-3)
    assert kwargs["learning_rate"](0.25) == pytest.approx(2.5e-4)
    assert kwargs["n_steps"] == 32 and "n_envs" not in kwargs
    dqn, _ = sb3_kwargs(zoo_entry("dqn", "MountainCar-v0") or {})
    assert dqn["policy_kwargs"] == {"net_arch": [256, 256]}
    assert zoo_entry("dqn", "Taxi-v4") is None


def test_methods_and_budgets_per_task() -> None:
    cup = [m.name for m in methods_for(TASKS["cupfinder"])]
    assert "ps+de+tr" in cup and "paper:ps+de+tr" in cup and cup[-2:] == ["dqn", "ppo"]
    taxi = [m.name for m in methods_for(TASKS["taxi"])]
    assert "ps+de+tr" not in taxi and not any(n.startswith("paper:") for n in taxi)
    cart = TASKS["cartpole"]
    assert budget(cart, find_method(cart, "ppo")) == 100_000  # the zoo's n_timesteps
    assert budget(cart, find_method(cart, "dqn")) == 50_000
    assert budget(cart, find_method(cart, "ps")) == cart.qorl_budget
    grid = TASKS["taxi"].grid(1000)
    assert grid[0] == 100 and grid[-1] == 1000 and grid == sorted(set(grid))


def test_textbook_q_learning_update_and_policies() -> None:
    agent = TextbookQLearning(3, 2, np.random.default_rng(0))
    agent.observe(0, 1, 1.0, 2, terminated=True)
    assert agent.q[0, 1] == pytest.approx(0.1)  # alpha * (r - 0)
    agent.q[2] = [0.0, 2.0]
    agent.observe(1, 0, 0.0, 2, terminated=False)
    assert agent.q[1, 0] == pytest.approx(0.1 * 0.99 * 2.0)
    assert agent.greedy_policy().tolist() == [1, 0, 1]
    probs = agent.action_probabilities()
    np.testing.assert_allclose(probs.sum(axis=1), 1.0)
    assert probs[0, 1] == pytest.approx(0.95) and probs[0, 0] == pytest.approx(0.05)


def test_optimal_return_of_frozenlake_and_threshold() -> None:
    env = gym.make("FrozenLake-v1", is_slippery=False)
    opt = optimal_return(env, 100)
    assert opt["optimal_return"] == pytest.approx(1.0)
    assert toy_threshold(-13.0) == pytest.approx(-13.65)
    assert toy_threshold(0.8) == pytest.approx(0.76)


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(ROOT / "bench" / "peers.py"), *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_adapter_modules_import_without_torch_or_sb3() -> None:
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]); "
        "import _peers.adapter, _peers.tasks, _peers.methods, _peers.report, _peers.run; "
        "print(sorted({'torch', 'stable_baselines3'} & set(sys.modules)))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, str(ROOT / "bench")], capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_cli_bad_values_and_missing_sb3_exit_2_with_one_line(tmp_path: Path) -> None:
    bad = _cli("--methods", "nope", "--out", str(tmp_path))
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "nope" in bad.stderr
    bad = _cli("--tasks", "pong", "--out", str(tmp_path))
    assert bad.returncode == 2 and "pong" in bad.stderr
    bad = _cli("--jobs", "0", "--out", str(tmp_path))
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "'0'" in bad.stderr
    listed = _cli("--list", "--tasks", "taxi", "--out", str(tmp_path))
    assert listed.returncode == 0 and "0 stored, 31 to run" in listed.stdout
    if importlib.util.find_spec("stable_baselines3") is None:
        missing = _cli("--methods", "dqn", "--tasks", "taxi", "--out", str(tmp_path))
        assert missing.returncode == 2
        assert missing.stderr.count("\n") == 1 and "pip install torch==2.13.0" in missing.stderr
        assert not (tmp_path / "runs").exists()


def test_a_short_run_is_stored_and_reported(tmp_path: Path) -> None:
    """One textbook Q-learning run on CliffWalking through the CLI, then the report."""
    from _peers import report

    done = _cli(
        "--tasks", "cliffwalking", "--methods", "textbook-q", "--seeds", "1",
        "--out", str(tmp_path), "--no-progress",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    record = json.loads(
        (tmp_path / "runs" / "cliffwalking" / "textbook-q" / "seed_0.json").read_text()
    )
    assert record["interactions"] == record["budget"] == TASKS["cliffwalking"].peer_budget
    points = [e["point"] for e in record["evaluations"]]
    assert points == TASKS["cliffwalking"].grid(record["budget"])
    assert all(e["greedy"]["exact_return"] is not None for e in record["evaluations"])
    summary = report.summarize(tmp_path)
    row = summary["tasks"]["cliffwalking"]["methods"]["textbook-q"]
    assert row["seeds"] == 1 and row["updates"]["median"] == record["budget"]
    assert (tmp_path / "table.md").read_text().startswith("### cliffwalking")
    assert (tmp_path / "curves.png").stat().st_size > 0
    again = _cli(
        "--tasks", "cliffwalking", "--methods", "textbook-q", "--seeds", "1",
        "--out", str(tmp_path), "--no-progress",
    )  # fmt: skip
    assert again.returncode == 0 and "1 runs stored, 0 to run" in again.stdout


def test_goal_verdicts_and_ppo_gradient_steps() -> None:
    from _peers.report import _interactions_verdict, _updates

    assert _interactions_verdict(1000.0, 20_000.0, 30_000, "threshold")[0] is True
    assert _interactions_verdict(5000.0, 20_000.0, 30_000, "threshold")[0] is False
    assert _interactions_verdict(math.inf, 20_000.0, 30_000, "threshold")[0] is False
    met, text = _interactions_verdict(1000.0, math.inf, 30_000, "threshold")
    assert met is True and ">= 30.0x" in text
    assert _interactions_verdict(9000.0, math.inf, 30_000, "threshold")[0] is None
    # PPO runs recorded SB3's epoch counter: 10 epochs x ceil(2048 / 64) minibatches
    ppo = {"method": "ppo", "updates": 10, "settings": {"zoo": None}}
    assert _updates(ppo) == 320
    zoo = {"method": "ppo", "updates": 20, "settings": {"zoo": {"n_steps": 16, "n_envs": 16}}}
    assert _updates(zoo) == 20 * 4
    assert _updates({**ppo, "updates_unit": "optimizer steps"}) == 10
    assert _updates({"method": "dqn", "updates": 7, "settings": {}}) == 7


def test_measures_of_a_record() -> None:
    from _peers.report import measures

    task = TASKS["taxi"]

    def row(point: int, exact: float) -> dict[str, Any]:
        return {
            "point": point,
            "interactions": point,
            "updates": point,
            "greedy": {"exact_return": exact, "mean_return": exact, "mean_length": 10.0},
        }

    record = {
        "method": "ps",
        "family": "qorl",
        "seed": 0,
        "budget": 1000,
        "interactions": 1000,
        "updates": 5000,
        "train_wall_s": 2.0,
        "train_cpu_s": 1.0,
        "peak_rss_mb": 100.0,
        "rss_before_training_mb": 90.0,
        "fingerprint": "x",
        "evaluations": [row(100, -50.0), row(300, 7.6), row(1000, 7.0)],
    }
    m = measures(task, record, {"threshold": 7.5335, "higher_is_better": True})
    assert m["to_threshold"] == 300  # the first point reaching it, even if it drops later
    assert m["final_score"] == 7.0 and m["cpu_s_per_10k"] == pytest.approx(10.0)


def test_the_stand_in_discretizer_gives_qorls_states() -> None:
    library = pytest.importorskip("qorl.envs.discretize")
    rng = np.random.default_rng(1)
    for env_id, edges in (
        ("CartPole-v1", CARTPOLE_BOXES),
        ("MountainCar-v0", uniform_edges((-1.2, -0.07), (0.6, 0.07), (20, 20))),
    ):
        ours = EdgesDiscretizer(gym.make(env_id), edges)
        theirs = library.discretize(gym.make(env_id), [list(e) for e in edges])
        assert theirs.observation_space == ours.observation_space
        space = gym.make(env_id).observation_space
        low = np.maximum(space.low, -4.0) * 1.1
        high = np.minimum(space.high, 4.0) * 1.1
        for x in rng.uniform(low, high, size=(500, len(edges))).astype(np.float32):
            assert ours.observation(x) == theirs.observation(x), (env_id, x)
