"""Agents: the contract, a hand-computed Q-learning update, learning small tasks,
same-seed determinism, save/load round trips, bad input."""

from __future__ import annotations

import copy
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import qorl
from qorl.agents.base import Agent
from qorl.agents.model_based import ModelBasedAgent
from qorl.agents.q_learning import QLearningAgent, unbiased_step
from qorl.agents.registry import DEFAULT_TAU, METHODS, make_agent
from qorl.evaluation import evaluate
from qorl.planning.prioritized_sweeping import PrioritizedSweeping
from qorl.training import train

#: FrozenLake 4x4: Phi = 6 - Manhattan distance to the goal (15).
FROZEN_PHI = np.array([6.0 - (abs(3 - s // 4) + abs(3 - s % 4)) for s in range(16)])


def frozen_lake() -> gym.Env:
    return gym.make("FrozenLake-v1", is_slippery=False)


def agent_for(
    method: str, n_states: int, n_actions: int, seed: int, phi: np.ndarray | None = None
) -> Agent:
    potential = (FROZEN_PHI if phi is None else phi) if method == "ps+de+tr" else None
    return make_agent(method, n_states, n_actions, seed=seed, potential=potential)


def test_registry_names_and_defaults() -> None:
    assert METHODS == ("q", "dyna", "ps", "ps+de", "ps+de+tr")
    q = make_agent("Q-Learning", 4, 2, seed=0)
    # the library defaults: scale-free (inf / 0 until a non-zero reward is seen), and
    # gamma 0.99 without an env's time limit
    assert isinstance(q, QLearningAgent) and q.alpha == 0.3 and q.gamma == 0.99
    assert q.explorer.tau == np.inf and q.get_config()["tau"] == "auto"
    dyna = make_agent("DYNA", 4, 2)
    assert isinstance(dyna, ModelBasedAgent) and dyna.planner_name == "vi"
    assert dyna.planner.theta == 0.0 and dyna.exploration_name == "boltzmann"
    assert dyna.get_config()["theta"] == dyna.get_config()["q_init"] == "auto"
    de = make_agent("PS+DE", 4, 2)
    assert isinstance(de, ModelBasedAgent) and de.planner_name == "ps"
    assert de.explorer.epsilon == 0.0 and de.explorer.nu == 0.1  # type: ignore[union-attr]
    # the paper's values as numbers
    paper = make_agent("ps+de", 4, 2, gamma=0.95, tau=DEFAULT_TAU, epsilon=0.02, theta=1e-4)
    assert paper.get_config()["tau"] == 0.02 and paper.get_config()["epsilon"] == 0.02
    tr = make_agent("ps+de+tr", 4, 2, potential=np.zeros(4))
    assert isinstance(tr, ModelBasedAgent) and tr.shaping is not None
    assert qorl.make_agent is make_agent


def test_registry_errors() -> None:
    with pytest.raises(ValueError, match="q, dyna, ps, ps\\+de, ps\\+de\\+tr"):
        make_agent("sarsa", 4, 2)
    with pytest.raises(ValueError, match="potential"):
        make_agent("ps+de+tr", 4, 2)
    with pytest.raises(ValueError, match="potential"):
        make_agent("ps", 4, 2, potential=np.zeros(4))
    with pytest.raises(ValueError, match="alpha"):
        make_agent("ps", 4, 2, alpha=0.1)
    with pytest.raises(ValueError, match="tau"):
        make_agent("q", 4, 2, tau=0.0)
    with pytest.raises(ValueError, match="gamma"):
        make_agent("ps", 4, 2, gamma=1.5)
    with pytest.raises(ValueError, match="theta"):
        make_agent("dyna", 4, 2, theta=-1.0)
    with pytest.raises(ValueError, match="n_states"):
        make_agent("ps", 0, 2)


@pytest.mark.parametrize("method", METHODS)
def test_agent_contract(method: str) -> None:
    agent = agent_for(method, 16, 4, seed=0)
    assert (agent.n_states, agent.n_actions) == (16, 4)
    assert agent.q.shape == (16, 4) and agent.q.dtype == np.float64 and not agent.q.any()
    assert agent.steps == 0 and agent.updates == 0
    a = agent.act(3)
    assert 0 <= a < 4 and agent.steps == 1
    assert agent.greedy_action(3) == 0  # all zero: lowest index
    agent.observe(3, a, 1.0, 4, False)
    done = agent.plan(max_updates=10)
    assert isinstance(done, int) and 0 <= done <= 10
    assert agent.updates == (1 if method == "q" else done)
    with pytest.raises(ValueError):
        agent.q[0, 0] = 1.0


def test_q_learning_update_by_hand() -> None:
    agent = QLearningAgent(3, 2, alpha=0.5, alpha_schedule="constant", gamma=0.9, q_init=0.0)
    agent.observe(1, 0, 2.0, 2, True)  # terminal: Q = 0 + 0.5 (2 - 0) = 1
    assert agent.q[1, 0] == pytest.approx(1.0)
    agent.observe(0, 1, 1.0, 1, False)  # Q = 0 + 0.5 (1 + 0.9 * 1 - 0) = 0.95
    assert agent.q[0, 1] == pytest.approx(0.95)
    agent.observe(0, 1, 0.0, 1, False)  # Q = 0.95 + 0.5 (0 + 0.9 - 0.95) = 0.925
    assert agent.q[0, 1] == pytest.approx(0.925)
    assert agent.updates == 3 and agent.plan(max_updates=100) == 0


def test_the_unbiased_step_replaces_the_initial_value_and_tends_to_alpha() -> None:
    # alpha_n = alpha / (1 - (1 - alpha)^n): 1, 1 / (1 + (1 - alpha)), ... -> alpha
    assert unbiased_step(0.5, 1) == 1.0 and unbiased_step(1.0, 7) == 1.0
    assert unbiased_step(0.5, 2) == pytest.approx(0.5 / 0.75)
    assert unbiased_step(0.3, 500) == pytest.approx(0.3, abs=1e-15)
    agent = QLearningAgent(3, 2, alpha=0.5, gamma=0.9, q_init=7.0, exploration="boltzmann")
    agent.observe(1, 0, 2.0, 2, True)  # the first update: Q = its target, 2
    assert agent.q[1, 0] == pytest.approx(2.0)
    agent.observe(1, 0, 4.0, 2, True)  # step 2/3: Q = 2 + 2/3 (4 - 2)
    assert agent.q[1, 0] == pytest.approx(2.0 + 4.0 / 3.0)
    # after n updates Q is the weighted mean of the targets, weights (1 - alpha)^(n - k)
    for _ in range(3):
        agent.observe(1, 0, 0.0, 2, True)
    weights = 0.5 ** np.arange(4, -1, -1)
    targets = np.array([2.0, 4.0, 0.0, 0.0, 0.0])
    assert agent.q[1, 0] == pytest.approx(weights @ targets / weights.sum())
    assert agent.q[0, 0] == 7.0  # never updated: still its initial value
    with pytest.raises(ValueError, match="alpha_schedule"):
        QLearningAgent(3, 2, alpha_schedule="decaying")


def test_model_based_agent_applies_shaping_to_the_model() -> None:
    phi = np.array([1.0, 3.0, 10.0])
    agent = make_agent("ps+de+tr", 3, 1, gamma=0.5, potential=phi, seed=0)
    assert isinstance(agent, ModelBasedAgent)
    agent.observe(0, 0, 1.0, 1, False)  # r + 0.5 * 3 - 1 = 1.5
    agent.observe(1, 0, 0.0, 2, True)  # 0 + 0 - 3 = -3 (Phi(terminal) = 0)
    assert agent.model.transitions(0, 0)[2].tolist() == [1.5]
    assert agent.model.transitions(1, 0)[2].tolist() == [-3.0]
    agent.plan()
    assert agent.q[0, 0] == pytest.approx(1.5 + 0.5 * -3.0)


def test_ps_agent_promotes_on_act_and_observe() -> None:
    agent = make_agent("ps", 3, 2, seed=0)
    assert isinstance(agent, ModelBasedAgent)
    a = agent.act(1)
    assert agent.planner.priority(1, a) == np.inf  # type: ignore[union-attr]
    agent.plan()  # (1, a) not observed yet: dropped, no backup
    assert agent.updates == 0
    agent.observe(1, a, 1.0, 2, True)
    assert agent.planner.priority(1, a) == np.inf  # type: ignore[union-attr]
    assert agent.plan(max_updates=1) == 1 and agent.q[1, a] == 1.0


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("seed", [0, 1])
def test_learns_frozen_lake(method: str, seed: int) -> None:
    """Stated level: after 2000 interactions the greedy policy reaches the goal of the
    non-slippery 4x4 FrozenLake in the optimal 6 steps."""
    env = frozen_lake()
    agent = agent_for(method, 16, 4, seed)
    records = train(agent, env, interactions=2000, seed=seed)
    assert records and records[-1].interactions <= 2000
    result = evaluate(agent, env, seed=[0], max_steps=100).episodes[0]
    assert result.terminated and result.total_reward == 1.0 and result.length == 6


@pytest.mark.parametrize("method", METHODS[1:])
def test_model_based_learn_cliff_walking(method: str) -> None:
    """Stated level: after 2000 interactions the greedy policy walks the optimal 13-step
    path along the cliff (return -13). Q-learning is not expected to get there this fast."""
    env = gym.make("CliffWalking-v1", max_episode_steps=500)
    phi = np.array([-(abs(11 - s % 12) + abs(3 - s // 12)) / 4.0 for s in range(48)])
    agent = agent_for(method, 48, 4, seed=0, phi=phi)
    train(agent, env, interactions=2000, seed=0)
    result = evaluate(agent, env, seed=[0], max_steps=100).episodes[0]
    assert result.terminated and result.length == 13 and result.total_reward == -13.0


def run_steps(
    agent: Agent, env: gym.Env, n: int, state: int, budget: int = 2000
) -> tuple[list[int], int]:
    """Drive ``agent`` for ``n`` steps from ``state`` (env already reset).

    Returns the actions and the last state.
    """
    actions = []
    for _ in range(n):
        a = agent.act(state)
        s2, r, term, trunc, _ = env.step(a)
        agent.observe(state, a, float(r), int(s2), bool(term))
        agent.plan(max_updates=budget)
        actions.append(a)
        state = int(s2) if not (term or trunc) else int(env.reset()[0])
    return actions, state


@pytest.mark.parametrize("method", METHODS)
def test_same_seed_same_trajectory(method: str) -> None:
    runs = []
    for _ in range(2):
        env = gym.make("FrozenLake-v1", is_slippery=True)
        agent = agent_for(method, 16, 4, seed=7)
        records = train(agent, env, interactions=600, seed=3)
        actions, _ = run_steps(agent, env, 200, int(env.reset(seed=4)[0]))
        runs.append(
            (
                [(r.interactions, r.total_reward, r.value_updates) for r in records],
                actions,
                agent.q.copy(),
            )
        )
    assert runs[0][0] == runs[1][0] and runs[0][1] == runs[1][1]
    np.testing.assert_array_equal(runs[0][2], runs[1][2])
    other = agent_for(method, 16, 4, seed=8)  # a different seed does differ
    env = gym.make("FrozenLake-v1", is_slippery=True)
    train(other, env, interactions=600, seed=3)
    assert run_steps(other, env, 200, int(env.reset(seed=4)[0]))[0] != runs[0][1]


@pytest.mark.parametrize("method", METHODS)
def test_save_load_continues_identically(method: str, tmp_path: Path) -> None:
    env = gym.make("FrozenLake-v1", is_slippery=True)
    agent = agent_for(method, 16, 4, seed=11)
    state = int(env.reset(seed=5)[0])
    _, state = run_steps(agent, env, 300, state)
    path = tmp_path / "agent.qorl"
    agent.save(path)
    loaded = qorl.load_agent(path)
    assert type(loaded) is type(agent)
    np.testing.assert_array_equal(loaded.q, agent.q)
    assert (loaded.steps, loaded.updates) == (agent.steps, agent.updates)
    env_copy = copy.deepcopy(env)
    a1, _ = run_steps(agent, env, 300, state)
    a2, _ = run_steps(loaded, env_copy, 300, state)
    assert a1 == a2
    np.testing.assert_array_equal(loaded.q, agent.q)
    assert loaded.updates == agent.updates and loaded.steps == agent.steps


def _full_state(agent: Agent) -> dict[str, np.ndarray]:
    """Every array the agent saves, plus its RNG state, for exact comparisons."""
    arrays = agent.state_dict()
    arrays["rng"] = np.array(str(agent.rng.bit_generator.state))
    return arrays


@pytest.mark.parametrize("method", METHODS)
def test_save_load_mid_queue_continues_identically(method: str, tmp_path: Path) -> None:
    """Saved with planning unfinished (PS: a non-empty queue; VI: mid-sweep) and with
    directed-exploration counters in use; the loaded agent matches the original in
    every saved array after each of 150 further steps of 3 backups each."""
    env = gym.make("CliffWalking-v1", is_slippery=True, max_episode_steps=100)  # -1 per step
    phi = np.array([-(abs(11 - s % 12) + abs(3 - s // 12)) / 4.0 for s in range(48)])
    agent = agent_for(method, 48, 4, seed=21, phi=phi)
    _, state = run_steps(agent, env, 200, int(env.reset(seed=2)[0]), budget=3)
    if isinstance(agent, ModelBasedAgent):
        if isinstance(agent.planner, PrioritizedSweeping):
            assert agent.planner.queue_length > 0  # saved mid-queue
        else:
            assert 0 < agent.planner._pos < agent.model.n_observed  # saved mid-sweep
        if agent.exploration_name == "directed":
            assert agent.explorer.step == 200 and agent.explorer.counts.sum() == 200  # type: ignore[union-attr]
    path = tmp_path / "mid.qorl"
    agent.save(path)
    loaded = qorl.load_agent(path)
    env_copy = copy.deepcopy(env)
    for _ in range(150):
        before = _full_state(agent)
        assert before.keys() == _full_state(loaded).keys()
        for key, value in _full_state(loaded).items():
            np.testing.assert_array_equal(value, before[key], err_msg=key)
        a1, state1 = run_steps(agent, env, 1, state, budget=3)
        a2, state2 = run_steps(loaded, env_copy, 1, state, budget=3)
        assert a1 == a2 and state1 == state2
        state = state1
    assert (loaded.steps, loaded.updates) == (agent.steps, agent.updates)


def test_load_rejects_corrupt_and_foreign_files(tmp_path: Path) -> None:
    junk = tmp_path / "junk.qorl"
    junk.write_bytes(b"\x00garbage" * 10)
    with pytest.raises(ValueError, match="junk.qorl"):
        qorl.load_agent(junk)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, x=np.zeros(3))
    with pytest.raises(ValueError, match="foreign.npz"):
        qorl.load_agent(foreign)
    with pytest.raises(ValueError, match="missing.qorl"):
        qorl.load_agent(tmp_path / "missing.qorl")
    # a real file with a damaged array
    good = tmp_path / "good.qorl"
    make_agent("ps", 4, 2, seed=0).save(good)
    with np.load(good) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["planner.q"] = np.zeros((3, 3))
    bad = tmp_path / "bad.qorl"
    with open(bad, "wb") as f:
        np.savez(f, **arrays)
    with pytest.raises(ValueError, match="bad.qorl"):
        qorl.load_agent(bad)
    arrays = {k: v for k, v in arrays.items() if k != "planner.q"}
    arrays["header"] = np.array(str(arrays["header"]).replace('"version": 1', '"version": 99'))
    with open(bad, "wb") as f:
        np.savez(f, **arrays)
    with pytest.raises(ValueError, match="version 99"):
        qorl.load_agent(bad)


def _self_loop(edges: np.ndarray) -> np.ndarray:
    out = edges.copy()
    out[0, 4] = 0  # column SUCC: record 0 is its own successor (a cycle)
    return out


def _stale_probability(p: np.ndarray) -> np.ndarray:
    out = p.copy()
    out[0] *= 0.5
    return out


CORRUPTIONS: list[tuple[str, object]] = [
    ("model.sa_count", lambda v: v - 2),  # negative counts
    ("model.edge_reward_sum", lambda v: np.where(np.arange(v.size) == 0, np.nan, v)),
    ("model.sa_reward_sum", lambda v: v + np.inf),
    ("model.edges", _self_loop),  # would hang the planner's kernels
    ("model.pred_prob", _stale_probability),
    ("model.observed", lambda v: v[::-1][:-1]),  # one observed pair missing
    ("model.version", lambda v: v * 0 - 1),
    ("planner.updates", lambda v: v * 0 - 3),
    ("planner.heap_key", lambda v: v[::-1] * 0 - 1.0),
    ("explorer.step", lambda v: v * 0 - 1),
    ("explorer.counts", lambda v: v * 0),  # counts that contradict last_tried
    ("counters", lambda v: v * 0 - 1),
    ("potential", None),  # dropped: the loaded agent would silently learn unshaped
]


@pytest.mark.parametrize(("key", "mutate"), CORRUPTIONS, ids=[c[0] for c in CORRUPTIONS])
def test_load_rejects_damaged_arrays(key: str, mutate: object, tmp_path: Path) -> None:
    """A file whose zip checksums are fine but whose arrays contradict each other."""
    agent = make_agent("ps+de+tr", 30, 3, seed=0, potential=np.arange(30.0))
    rng = np.random.default_rng(0)
    for _ in range(300):  # a random stream of experiences: ~300 distinct records
        s = int(rng.integers(30))
        agent.observe(
            s, agent.act(s), float(rng.normal()), int(rng.integers(30)), bool(rng.random() < 0.1)
        )
        agent.plan(max_updates=3)
    assert isinstance(agent, ModelBasedAgent) and agent.planner.queue_length > 0  # type: ignore[union-attr]
    assert int(agent.model._sizes[2]) > 0  # a CSR predecessor snapshot exists
    good = tmp_path / "good.qorl"
    agent.save(good)
    with np.load(good) as data:
        arrays = {k: data[k] for k in data.files}
    assert key in arrays
    if mutate is None:
        del arrays[key]
    else:
        arrays[key] = mutate(arrays[key])  # type: ignore[operator]
    bad = tmp_path / "damaged.qorl"
    with open(bad, "wb") as f:
        np.savez(f, **arrays)
    with pytest.raises(ValueError, match="damaged.qorl"):
        qorl.load_agent(bad)
    np.testing.assert_array_equal(qorl.load_agent(good).q, agent.q)


@pytest.mark.parametrize("method", METHODS)
def test_bad_experience_raises_and_leaves_agent_untouched(method: str, tmp_path: Path) -> None:
    agent = agent_for(method, 16, 4, seed=0)
    agent.observe(0, 1, 0.5, 4, False)
    agent.plan()
    before_q = agent.q.copy()
    before = (agent.steps, agent.updates)
    model_before = agent.model.state_dict() if isinstance(agent, ModelBasedAgent) else None
    for args, word in [
        ((16, 0, 0.0, 1, False), "state"),
        ((0, 4, 0.0, 1, False), "action"),
        ((0, 0, float("nan"), 1, False), "reward"),
        ((0, 0, float("inf"), 1, False), "reward"),
        ((0, 0, 0.0, -1, False), "next_state"),
        ((0, 0, 0.0, 1, None), "terminated"),
    ]:
        with pytest.raises(ValueError, match=word):
            agent.observe(*args)
    with pytest.raises(ValueError, match="state"):
        agent.act(-1)
    with pytest.raises(ValueError, match="max_updates"):
        agent.plan(max_updates=-5)
    np.testing.assert_array_equal(agent.q, before_q)
    assert (agent.steps, agent.updates) == before
    if model_before is not None:
        assert isinstance(agent, ModelBasedAgent)
        after = agent.model.state_dict()
        for key in model_before:
            np.testing.assert_array_equal(model_before[key], after[key])


@pytest.mark.parametrize("method", ["q", "dyna", "ps", "ps+de"])
def test_record_action_reproduces_the_side_effects_of_act(method: str) -> None:
    """record_action(s, a) does what act(s) does, minus drawing the choice."""
    acting = qorl.make_agent(method, n_states=5, n_actions=3, seed=7)
    replaying = qorl.make_agent(method, n_states=5, n_actions=3, seed=7)
    rng_state = replaying.rng.bit_generator.state
    for s in [0, 1, 1, 4, 2, 0]:
        a = acting.act(s)
        replaying.record_action(s, a)
        acting.observe(s, a, 0.5, (s + 1) % 5, False)
        replaying.observe(s, a, 0.5, (s + 1) % 5, False)
    assert replaying.steps == acting.steps == 6
    assert replaying.rng.bit_generator.state == rng_state  # no random number drawn
    for key, value in acting.explorer.state_dict().items():
        np.testing.assert_array_equal(replaying.explorer.state_dict()[key], value)
    assert acting.plan() == replaying.plan()
    np.testing.assert_array_equal(acting.q, replaying.q)
    with pytest.raises(ValueError, match="action"):
        replaying.record_action(0, 3)


def test_q_init_sets_untried_values_and_shaping_equivalence() -> None:
    """q_init fixes the value of never-tried pairs; with q_init = -Phi the shaped agent
    plans exactly the values of the unshaped one minus Phi (Ng et al. 1999; Wiewiora 2003)."""
    phi = np.array([0.0, 2.0, 5.0, 1.0])
    plain = make_agent("ps+de", n_states=4, n_actions=2, seed=0, q_init=0.0)
    shaped = make_agent("ps+de+tr", n_states=4, n_actions=2, seed=0, potential=phi, q_init=-phi)
    experiences = [
        (0, 0, 0.0, 1, False),
        (1, 1, 0.0, 2, False),
        (2, 0, 1.0, 3, True),
        (1, 0, -1.0, 1, False),
        (0, 1, 0.0, 2, False),
    ]
    for s, a, r, s2, term in experiences:
        for agent in (plain, shaped):
            agent.observe(s, a, r, s2, term)
            agent.plan()
    np.testing.assert_allclose(shaped.q, plain.q - phi[:, None], atol=1e-3)
    # never-tried pairs keep their initial value
    assert shaped.q[3, 0] == -1.0 and plain.q[3, 1] == 0.0
    q = make_agent("q", n_states=4, n_actions=2, q_init=1.0)
    assert np.all(q.q == 1.0)
    with pytest.raises(ValueError, match="q_init"):
        make_agent("ps", n_states=4, n_actions=2, q_init=np.zeros(3))
    with pytest.raises(ValueError, match="q_init"):
        make_agent("dyna", n_states=4, n_actions=2, q_init=float("nan"))
