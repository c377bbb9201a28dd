"""The simulated training loop: one agent, one Gymnasium env, a budget of interactions.

This is the one simulated loop, used by the tests, the CLI, the experiments and the
benches: a thin driver of the loop core (:class:`qorl.loop.core.LoopCore`) with the
env as executor. Per real interaction (the paper's Algorithm 1, simulated):

    a = agent.act(s)
    s', r, terminated, truncated = env.step(a)
    agent.observe(s, a, r, s', terminated)
    agent.plan(max_updates=max_updates_per_step)      # paper: at most 2000
    callbacks see the transition

The run: a loop the caller holds
--------------------------------
A :class:`TrainingRun` is the loop of one agent on one env: the observation the next
interaction starts from, the unfinished episode's actions and reward, the episode
index, the interactions and the learner's seconds so far (:class:`LoopState`,
``run.state``). Each ``run.train(n)`` *continues* it: no reset, the unfinished
episode goes on, episode indices, interaction counts and ``wall_seconds`` keep
counting (as Stable-Baselines3's ``learn(reset_num_timesteps=False)``). So training can
be split into chunks, the agent saved between them, and evaluation interleaved.

``train(agent, env, ...)`` does the same without a run in hand: it keeps the agent's
run on each env *on the agent* (never in a module global), so

    train(agent, env, interactions=1000, seed=0)
    train(agent, env, interactions=1000, seed=0)

gives exactly what ``train(agent, env, interactions=2000, seed=0)`` gives. A new run
starts (``env.reset(seed=seed)``, episode 0) when the agent has no run on the env yet,
when another run (another agent's, or a new one) has stepped the env since, or with
``reset=True``. The env is reset once with ``seed`` and afterwards without a seed, so
one seed fixes the whole stream of episodes; continuing a run with a *different* seed
is refused (ValueError; pass ``reset=True``). :func:`loop_state` shows the agent's
run on an env, :func:`forget_loop` makes the next call on an env start anew.

A run can only continue if nothing else stepped or reset the env in between: evaluate
on a separate env (``qorl.evaluate`` resets the env it is given). Outside use is
detected through public API only: the identity and state of the env's random
generator (``env.unwrapped.np_random``), which every seeded reset and every random
step or reset advances, and the run that last stepped the env (each run marks the
unwrapped env it steps with a weak reference to itself, the attribute
``qorl_training_run``). It is then refused with a ValueError. What cannot be seen
this way: steps or resets outside any run of an env that draws no random number in
them (a deterministic env; a time limit's step counter is private to Gymnasium's
``TimeLimit``). If a call raises (an exception in the env, the agent or a callback, or
Ctrl-C), its run is dropped and the next call starts a new one. A run kept on an agent
lives as long as the agent; it is not saved with the agent.

Callbacks
---------
The one hook protocol of both loops (:class:`qorl.loop.steps.Callback`, in the
spirit of Stable-Baselines3's callbacks): ``on_training_start(agent, env, state)``,
``on_step(agent, transition)`` after every interaction (a :class:`Transition`: s, a,
r, s', terminated, truncated, info, with the interaction's counters and its planning
work), ``on_episode(agent, record)`` after every finished episode and
``on_training_end(agent, state)``. ``on_step`` or ``on_episode`` returning ``False``
stops the call after the current interaction (the run stays continuable). The
functions ``on_step(n)`` and ``on_episode(record)`` are a shorthand kept from the
first version of this API. Time spent in callbacks (an evaluation, writing logs) is
*not* counted in ``EpisodeRecord.wall_seconds``.
"""

from __future__ import annotations

import time
import weakref
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from qorl._validation import check_bool, check_discrete_env, check_nonnegative_int
from qorl.agents.base import Agent
from qorl.loop.core import LoopCore, Outcome
from qorl.loop.steps import Callback, EpisodeRecord, LoopState, Transition, callback_list

#: The attribute of an unwrapped env that names the run which last stepped it.
RUN_MARK = "qorl_training_run"
#: The attribute of an agent that holds its runs, one per env (weakly keyed).
_AGENT_RUNS = "_qorl_training_runs"


def _check_agent(agent: Agent, env: gym.Env[Any, Any]) -> None:
    n_s, n_a = check_discrete_env(env)
    if not isinstance(agent, Agent):
        raise ValueError(f"agent must be a qorl Agent, got {type(agent).__name__}")
    if (agent.n_states, agent.n_actions) != (n_s, n_a):
        raise ValueError(
            f"agent has n_states={agent.n_states}, n_actions={agent.n_actions} but the env "
            f"has {n_s} observations and {n_a} actions"
        )


def _check_budget(max_updates_per_step: int | None) -> int | None:
    if max_updates_per_step is None:
        return None
    return check_nonnegative_int("max_updates_per_step", max_updates_per_step)


class _EnvExecutor:
    """The loop core's executor in simulation: the Gymnasium env, which executes at once."""

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        self.env = env
        self._outcome: Outcome | None = None

    def execute(self, state: int, action: int) -> None:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._outcome = Outcome(int(obs), float(reward), bool(terminated), bool(truncated), info)

    def poll(self, timeout: float) -> Outcome | None:
        outcome, self._outcome = self._outcome, None
        return outcome


class _StepFunction(Callback):
    def __init__(self, fn: Callable[[int], None]) -> None:
        self.fn = fn

    def on_step(self, agent: Agent, transition: Transition) -> bool | None:
        self.fn(transition.interaction)
        return None


class _EpisodeFunction(Callback):
    def __init__(self, fn: Callable[[EpisodeRecord], None]) -> None:
        self.fn = fn

    def on_episode(self, agent: Agent, record: EpisodeRecord) -> bool | None:
        self.fn(record)
        return None


def _env_clock(env: gym.Env[Any, Any]) -> tuple[Any, ...]:
    """What changes when anyone resets ``env`` with a seed or draws from its random
    generator: the identity and state of ``env.unwrapped.np_random`` (public API)."""
    rng = getattr(getattr(env, "unwrapped", env), "np_random", None)
    if isinstance(rng, np.random.Generator):
        return (id(rng), rng.bit_generator.state)
    return ()


class TrainingRun:
    """The training loop of ``agent`` on ``env`` (checked as in :func:`train`),
    continued by each :meth:`train` call; ``seed`` seeds the reset that starts it (the
    env is reset once with it, at the first interaction, and afterwards without a
    seed). See the module docstring for what continuing means and how outside use of
    the env is detected."""

    def __init__(self, agent: Agent, env: gym.Env[Any, Any], *, seed: int | None = None) -> None:
        _check_agent(agent, env)
        if seed is not None:
            check_nonnegative_int("seed", seed)
        self.agent = agent
        self.env = env
        self.seed = None if seed is None else int(seed)
        self._state: LoopState | None = None
        self._clock: tuple[Any, ...] = ()

    @property
    def state(self) -> LoopState | None:
        """Where the run stands, or None before its first interaction (or after a call
        that raised: the next one starts anew)."""
        return self._state

    def last_on_env(self) -> bool:
        """True if no other run has stepped the env since this one did."""
        mark = _mark_of(self.env)
        return mark is not None and mark() is self

    def train(
        self,
        interactions: int,
        *,
        max_updates_per_step: int | None = 2000,
        callbacks: Callback | Sequence[Callback] | None = None,
        on_episode: Callable[[EpisodeRecord], None] | None = None,
        on_step: Callable[[int], None] | None = None,
        reset: bool = False,
    ) -> list[EpisodeRecord]:
        """Run ``interactions`` more real interactions; return the episodes that
        finished during this call (parameters as :func:`train`; ``reset``: start the
        run anew, with a reset seeded by its seed). ValueError if the env was used
        outside this run since its last call."""
        n = check_nonnegative_int("interactions", interactions)
        if check_bool("reset", reset):
            self._state = None
        budget = _check_budget(max_updates_per_step)
        hooks = callback_list(callbacks)
        if on_step is not None:
            hooks.append(_StepFunction(on_step))
        if on_episode is not None:
            hooks.append(_EpisodeFunction(on_episode))
        records: list[EpisodeRecord] = []
        if not n:
            return records
        agent, env = self.agent, self.env
        state = self._state
        if state is not None and (not self.last_on_env() or _env_clock(env) != self._clock):
            raise ValueError(
                "the env was stepped or reset outside train since the last call, so its "
                "episode cannot continue; evaluate on a separate env, or pass reset=True"
            )
        self._state = None  # kept again below only if this call completes
        try:
            _mark(env, self)
            if state is None:
                observation, _ = env.reset(seed=self.seed)
                state = LoopState(self.seed, int(observation), 0, 0, 0, 0.0, 0.0)
            core = LoopCore(
                agent, _EnvExecutor(env), hooks, clock=time.perf_counter, max_updates=budget
            )
            core.start(env, state)
            obs = state.observation
            assert obs is not None
            for _ in range(int(n)):
                outcome, record = core.step(obs)
                if record is not None:
                    records.append(record)
                    obs = int(env.reset()[0])
                else:
                    obs = outcome.obs
                if core.stop:
                    break
            end = core.state(obs, self.seed)
            core.end(end)
        except BaseException:
            _unmark(env, self)
            raise
        self._state = end
        self._clock = _env_clock(env)
        return records


def _mark_of(env: gym.Env[Any, Any]) -> weakref.ref[TrainingRun] | None:
    try:
        mark = vars(getattr(env, "unwrapped", env)).get(RUN_MARK)
    except TypeError:  # an env without a __dict__: never continued
        return None
    return mark if isinstance(mark, weakref.ref) else None


def _mark(env: gym.Env[Any, Any], run: TrainingRun) -> None:
    try:
        vars(getattr(env, "unwrapped", env))[RUN_MARK] = weakref.ref(run)
    except TypeError:
        pass


def _unmark(env: gym.Env[Any, Any], run: TrainingRun | None = None) -> None:
    mark = _mark_of(env)
    if mark is not None and (run is None or mark() is run):
        del vars(getattr(env, "unwrapped", env))[RUN_MARK]


class _Runs(weakref.WeakKeyDictionary[Any, TrainingRun]):
    """An agent's runs, one per env. A copy or a pickle of the agent has none: its
    next ``train`` call starts a new run."""

    def __reduce__(self) -> tuple[type[_Runs], tuple[()]]:
        return (_Runs, ())

    def __copy__(self) -> _Runs:
        return _Runs()

    def __deepcopy__(self, memo: Any) -> _Runs:
        return _Runs()


def _runs_of(agent: Agent) -> _Runs | None:
    """The agent's runs (created on first use; None if it cannot hold them)."""
    try:
        table = vars(agent).setdefault(_AGENT_RUNS, _Runs())
    except TypeError:
        return None
    return table if isinstance(table, _Runs) else None


def _run_of(agent: Agent, env: gym.Env[Any, Any]) -> TrainingRun | None:
    runs = _runs_of(agent)
    try:
        return None if runs is None else runs.get(env)
    except TypeError:  # an env that cannot be weakly referenced or hashed
        return None


def loop_state(agent: Agent, env: gym.Env[Any, Any]) -> LoopState | None:
    """Where ``agent``'s training run on ``env`` stands, or None if the next
    :func:`train` call would start a new one."""
    run = _run_of(agent, env)
    if run is None or not run.last_on_env():
        return None
    return run.state


def forget_loop(env: gym.Env[Any, Any]) -> None:
    """Make the next :func:`train` call on ``env`` (by any agent) start a new run."""
    _unmark(env)


def train(
    agent: Agent,
    env: gym.Env[Any, Any],
    *,
    interactions: int,
    max_updates_per_step: int | None = 2000,
    seed: int | None = None,
    reset: bool = False,
    callbacks: Callback | Sequence[Callback] | None = None,
    on_episode: Callable[[EpisodeRecord], None] | None = None,
    on_step: Callable[[int], None] | None = None,
) -> list[EpisodeRecord]:
    """Train ``agent`` on ``env`` for ``interactions`` more real steps; return the
    episodes that finished during this call.

    Parameters
    ----------
    agent, env:
        A qorl agent and an env with ``Discrete`` observation and action spaces of the
        agent's sizes (for continuous sensors see :func:`qorl.envs.discretize.discretize`).
    interactions:
        Real interactions to run in this call (0: nothing happens, not even a reset).
    max_updates_per_step:
        Planning budget after each step (the paper's 2000; None: plan until the planner
        stops by itself).
    seed:
        Seed of the reset that starts a new run (see the module docstring).
    reset:
        Start a new run even if ``agent`` has one on ``env`` to continue.
    callbacks:
        A :class:`Callback` or a sequence of them, called in order.
    on_step, on_episode:
        Shorthand hooks: ``on_step(n)`` after the loop's n-th interaction,
        ``on_episode(record)`` after each finished episode (after the callbacks).

    An episode still running when the call ends is recorded by the call that ends it.
    The run is kept on the agent (:class:`TrainingRun` is the same loop held by the
    caller).
    """
    _check_agent(agent, env)
    n = check_nonnegative_int("interactions", interactions)
    _check_budget(max_updates_per_step)
    if seed is not None:
        check_nonnegative_int("seed", seed)
    check_bool("reset", reset)
    callback_list(callbacks)
    if not n:
        return []
    run = None if reset else _run_of(agent, env)
    if run is not None and run.state is not None and run.last_on_env():
        if seed is not None and seed != run.seed:
            raise ValueError(
                f"this agent's training loop on this env started with seed {run.seed} "
                f"and would continue; pass reset=True to start a new one with seed {seed}"
            )
    else:
        run = TrainingRun(agent, env, seed=seed)
        runs = _runs_of(agent)
        if runs is not None:
            try:
                runs[env] = run
            except TypeError:
                pass
    return run.train(
        n,
        max_updates_per_step=max_updates_per_step,
        callbacks=callbacks,
        on_episode=on_episode,
        on_step=on_step,
    )


__all__ = [
    "Callback",
    "EpisodeRecord",
    "LoopState",
    "TrainingRun",
    "Transition",
    "check_discrete_env",
    "forget_loop",
    "loop_state",
    "train",
]
