"""One run of one method: train on CupFinder with THE training loop, evaluate, record.

:func:`run_one` builds the agent (:func:`qorl.make_agent`) and the environment
(``gymnasium.make("qorl/CupFinder-v0", ...)``), hands both to
:func:`qorl.training.train` (the one training loop of the project) and hooks into it:

* ``on_episode``: every finished training episode becomes one row of
  ``runs/<method>/run_<i>.episodes.csv``, appended and flushed as it happens;
* ``on_step``: every ``eval_every`` interactions two frozen policies of the agent are
  evaluated on the held-out layouts with :func:`qorl.evaluation.evaluate` (no
  learning; CupFinder runs them in compiled code): the *greedy* policy (argmax Q) and
  the *behaviour* policy, the stochastic policy the agent acts with
  (``agent.action_probabilities()``); one row of ``run_<i>.evaluations.csv``.

The behaviour policy's action draws come from evaluate's own stream (a function of the
held-out seeds only), never from the agent's or the training env's generator, so
adding this evaluation changed nothing else a run produces.

When the run is complete an atomic marker ``run_<i>.done.json`` (written to a
temporary file, then ``os.replace``) records the run's totals and the config
fingerprint. Resume = a run whose marker exists with the same fingerprint is loaded
from disk instead of being run again; any other run is redone from scratch (its
partial files are overwritten), which gives the same result because runs are seeded
deterministically (:func:`qorl.experiments.config.run_seed_sequence`).

The held-out evaluations run inside a training callback, whose time the training loop
leaves out of the episode wall times, so ``wall_seconds`` is the learner's own time
(acting, model updates, planning, environment steps).
"""

from __future__ import annotations

import csv
import json
import os
import time
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import IO, Any

from qorl.envs.cupfinder.codec import TaskSpec, task_spec
from qorl.experiments.config import ExperimentConfig, MethodSpec, run_seed_sequence
from qorl.tensorboard import TensorBoardCallback
from qorl.training import EpisodeRecord, train

EPISODE_COLUMNS: tuple[str, ...] = (
    "episode",
    "interactions",
    "actions",
    "total_reward",
    "terminated",
    "truncated",
    "value_updates",
    "wall_seconds",
)
EVALUATION_COLUMNS: tuple[str, ...] = (
    "interactions",
    "value_updates",
    "mean_actions",
    "success_rate",
    "eval_seconds",
    "behaviour_mean_actions",
    "behaviour_success_rate",
)


#: A finished training episode is stored as the training loop's own record, except
#: that ``wall_seconds`` excludes the time spent in held-out evaluations.
EpisodeRow = EpisodeRecord


@dataclass(frozen=True)
class EvaluationRow:
    """One held-out evaluation of the greedy and of the behaviour policy."""

    interactions: int
    """Real interactions of the run when the evaluation was made."""
    value_updates: int
    """Cumulative value updates at that moment."""
    mean_actions: float
    """Mean actions-to-target over the held-out layouts (a failure counts as the cap)."""
    success_rate: float
    """Fraction of held-out layouts on which the target was reached within the cap."""
    eval_seconds: float
    """Wall time of this evaluation (both policies)."""
    behaviour_mean_actions: float = float("nan")
    """As ``mean_actions``, for the behaviour policy (the agent's own stochastic action
    selection, frozen)."""
    behaviour_success_rate: float = float("nan")
    """As ``success_rate``, for the behaviour policy."""


@dataclass(frozen=True)
class RunResult:
    """Everything one run produced (also what ``run_<i>.done.json`` + CSVs hold)."""

    method: str
    run_index: int
    fingerprint: str
    interactions: int
    """Real interactions made (= the config's ``interactions``)."""
    total_value_updates: int
    wall_seconds: float
    """Training wall time (evaluations excluded)."""
    eval_seconds: float
    """Total wall time spent in held-out evaluations."""
    episodes: tuple[EpisodeRow, ...]
    evaluations: tuple[EvaluationRow, ...]

    @property
    def final_evaluation(self) -> EvaluationRow | None:
        """The evaluation at the end of the run (None if there is none)."""
        return self.evaluations[-1] if self.evaluations else None

    def deterministic_view(self) -> dict[str, Any]:
        """The result without wall times: equal for equal seeds on any backend."""
        return {
            "method": self.method,
            "run_index": self.run_index,
            "fingerprint": self.fingerprint,
            "interactions": self.interactions,
            "total_value_updates": self.total_value_updates,
            "episodes": [
                {k: v for k, v in asdict(e).items() if k != "wall_seconds"} for e in self.episodes
            ],
            "evaluations": [
                {k: v for k, v in asdict(e).items() if k != "eval_seconds"}
                for e in self.evaluations
            ],
        }


# --------------------------------------------------------------------- storage
def run_paths(out_dir: str | Path, method: str, run_index: int) -> dict[str, Path]:
    """The files of one run: ``episodes``, ``evaluations`` (CSV) and ``done`` (JSON)."""
    base = Path(out_dir) / "runs" / method / f"run_{run_index:03d}"
    return {
        "episodes": base.with_name(base.name + ".episodes.csv"),
        "evaluations": base.with_name(base.name + ".evaluations.csv"),
        "done": base.with_name(base.name + ".done.json"),
    }


def _format(value: Any) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return repr(value)  # shortest repr: round-trips exactly
    return str(value)


class _CsvAppender:
    """A CSV file written row by row and flushed after each row."""

    def __init__(self, path: Path, columns: Sequence[str]) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._columns = tuple(columns)
        self._file: IO[str] = path.open("w", newline="", encoding="utf-8")
        self._writer = csv.writer(self._file)
        self._writer.writerow(self._columns)
        self._file.flush()

    def write(self, row: Any) -> None:
        self._writer.writerow([_format(getattr(row, c)) for c in self._columns])
        self._file.flush()

    def close(self) -> None:
        self._file.close()


def _parse_rows(path: Path, cls: type[Any]) -> list[Any]:
    types = {f.name: f.type for f in fields(cls)}
    rows = []
    with path.open(newline="", encoding="utf-8") as fh:
        for raw in csv.DictReader(fh):
            values: dict[str, Any] = {}
            for key, text in raw.items():
                kind = types[key]
                if kind in ("int", int):
                    values[key] = int(text)
                elif kind in ("float", float):
                    values[key] = float(text)
                elif kind in ("bool", bool):
                    values[key] = text == "1"
                else:  # pragma: no cover - all fields are typed above
                    values[key] = text
            rows.append(cls(**values))
    return rows


def write_run(out_dir: str | Path, result: RunResult) -> None:
    """Write a complete run (CSVs, then the done marker) -- used when the run was
    computed elsewhere (e.g. on a Ray cluster node) and returned to the driver."""
    paths = run_paths(out_dir, result.method, result.run_index)
    episodes = _CsvAppender(paths["episodes"], EPISODE_COLUMNS)
    for e in result.episodes:
        episodes.write(e)
    episodes.close()
    evaluations = _CsvAppender(paths["evaluations"], EVALUATION_COLUMNS)
    for v in result.evaluations:
        evaluations.write(v)
    evaluations.close()
    _write_done(paths["done"], result)


def _write_done(path: Path, result: RunResult) -> None:
    marker = {
        "method": result.method,
        "run_index": result.run_index,
        "fingerprint": result.fingerprint,
        "interactions": result.interactions,
        "total_value_updates": result.total_value_updates,
        "wall_seconds": result.wall_seconds,
        "eval_seconds": result.eval_seconds,
    }
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(marker, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def load_run(
    out_dir: str | Path, method: str, run_index: int, fingerprint: str
) -> RunResult | None:
    """The finished run stored under ``out_dir``, or None if it is missing, unfinished
    or was made with different settings (another fingerprint)."""
    paths = run_paths(out_dir, method, run_index)
    try:
        marker = json.loads(paths["done"].read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if marker.get("fingerprint") != fingerprint:
        return None
    try:
        episodes = _parse_rows(paths["episodes"], EpisodeRow)
        evaluations = _parse_rows(paths["evaluations"], EvaluationRow)
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return RunResult(
        method=method,
        run_index=run_index,
        fingerprint=fingerprint,
        interactions=int(marker["interactions"]),
        total_value_updates=int(marker["total_value_updates"]),
        wall_seconds=float(marker["wall_seconds"]),
        eval_seconds=float(marker["eval_seconds"]),
        episodes=tuple(episodes),
        evaluations=tuple(evaluations),
    )


# ------------------------------------------------------------------- building
def make_env(config: ExperimentConfig) -> Any:
    """The training environment ``gymnasium.make("qorl/CupFinder-v0", **env_kwargs)``."""
    import gymnasium

    import qorl.envs  # noqa: F401  (registers the environment)

    return gymnasium.make("qorl/CupFinder-v0", **config.env_options)


def make_eval_env(config: ExperimentConfig) -> Any:
    """The held-out evaluation environment: a bare :class:`CupFinderEnv` with the
    config's env options (episodes are capped by ``eval_max_steps``)."""
    from qorl.envs.cupfinder import CupFinderEnv

    return CupFinderEnv(**config.env_options)


def task_of(config: ExperimentConfig) -> TaskSpec:
    """The :class:`qorl.envs.cupfinder.TaskSpec` (sizes, horizon, Phi) of the config's
    env options (its ``memory``)."""
    return task_spec(config.env_options.get("memory", 0))


def make_run_agent(
    config: ExperimentConfig, spec: MethodSpec, n_states: int, n_actions: int, seed: Any
) -> Any:
    """The agent of ``spec`` via :func:`qorl.make_agent` with the config's gamma and the
    method's tau (its own, else the config's)."""
    from qorl.agents.registry import make_agent

    potential = task_of(config).potential if spec.transformed_reward else None
    return make_agent(
        spec.agent_name,
        n_states,
        n_actions,
        seed=seed,
        gamma=config.gamma,
        tau=config.method_tau(spec.name),
        potential=potential,
        **spec.kwargs,
    )


def check_methods_buildable(config: ExperimentConfig) -> None:
    """Construct each method's agent once (cheap) so that a bad setting fails in the
    driver with a ``ValueError`` naming it, not later inside a worker."""
    try:
        task = task_of(config)
    except ValueError as exc:
        raise ValueError(f"env option: {exc}") from None
    for spec in config.methods:
        try:
            make_run_agent(config, spec, task.n_observations, task.n_actions, seed=0)
        except TypeError as exc:  # e.g. an unknown keyword argument
            raise ValueError(f"method {spec.name!r}: {exc}") from None


def evaluate_agent(config: ExperimentConfig, agent: Any, env: Any) -> tuple[Any, Any]:
    """The greedy and the behaviour policy of ``agent`` on the held-out layouts, each a
    :class:`qorl.evaluation.EvaluationSummary` (``env``: :func:`make_eval_env`)."""
    from qorl.evaluation import evaluate

    seeds = config.eval_seeds()
    cap = config.eval_max_steps
    greedy = evaluate(agent, env, policy="greedy", seed=seeds, max_steps=cap)
    behaviour = evaluate(agent, env, policy="behaviour", seed=seeds, max_steps=cap)
    return greedy, behaviour


def greedy_table(agent: Any) -> Any:
    """The greedy policy as a table, ``argmax_a Q(s, a)`` per state (ties -> lowest
    index, as ``agent.greedy_action``); evaluate_policy runs a table in compiled code."""
    import numpy as np

    return np.argmax(np.asarray(agent.q), axis=1).astype(np.int64)


def evaluate_greedy(config: ExperimentConfig, policy: Any) -> tuple[float, float]:
    """(mean actions, success rate) of ``policy`` (a controller, a callable or a
    greedy table) on the held-out layouts."""
    from qorl.envs.cupfinder import evaluate_policy

    result = evaluate_policy(
        policy, config.eval_seeds(), max_steps=config.eval_max_steps, **config.env_options
    )
    return float(result.mean_actions), float(result.success_rate)


def scripted_reference(config: ExperimentConfig) -> dict[str, Any]:
    """The scripted controller on the held-out layouts: the yardstick of both criteria.

    It has a memory of its own and reads the memoryless observation, so it runs without
    the env's ``memory`` option (which changes only the observation, not the episodes).
    """
    from qorl.envs.cupfinder import ScriptedController, evaluate_policy

    options = {k: v for k, v in config.env_options.items() if k != "memory"}
    result = evaluate_policy(
        ScriptedController(),
        config.eval_seeds(),
        max_steps=config.eval_max_steps,
        **options,
    )
    return {
        "mean_actions": float(result.mean_actions),
        "success_rate": float(result.success_rate),
        "actions_to_target": [int(a) for a in result.actions_to_target],
        "eval_seeds": [config.eval_seed_base, config.eval_layouts],
    }


# ---------------------------------------------------------------------- a run
def tensorboard_callback(root: str | Path, method: str, run_index: int) -> TensorBoardCallback:
    """The TensorBoard callback of one run: event files in ``root/<method>/run_<i>``."""
    return TensorBoardCallback(Path(root) / method.replace("+", "_") / f"run_{run_index}")


def run_one(
    config: ExperimentConfig,
    method: str,
    run_index: int,
    out_dir: str | Path | None = None,
    tensorboard_dir: str | Path | None = None,
) -> RunResult:
    """Train run ``run_index`` of ``method`` and return its records.

    With ``tensorboard_dir``, TensorBoard scalars go to ``<dir>/<method>/run_<i>``
    (:class:`qorl.tensorboard.TensorBoardCallback`, held-out results as ``heldout/*``).

    With ``out_dir`` the episode/evaluation rows are appended to the run's CSVs as they
    happen and the done marker is written at the end; without it nothing is written.
    The result depends only on ``config`` (minus ``runs``), ``method`` and
    ``run_index``.
    """
    spec = config.method(method)
    fingerprint = config.run_fingerprint(method)
    agent_seed, env_seed = run_seed_sequence(config.master_seed, spec.seed_name, run_index).spawn(2)
    env = make_env(config)
    eval_env = make_eval_env(config)
    task = task_of(config)
    task.check_sizes(int(env.observation_space.n), int(env.action_space.n))
    agent = make_run_agent(config, spec, task.n_observations, task.n_actions, agent_seed)
    reset_seed = int(env_seed.generate_state(1)[0])

    episodes: list[EpisodeRow] = []
    evaluations: list[EvaluationRow] = []
    eval_clock = [0.0]
    writers: dict[str, _CsvAppender] = {}
    if out_dir is not None:
        paths = run_paths(out_dir, method, run_index)
        paths["done"].unlink(missing_ok=True)
        writers["episodes"] = _CsvAppender(paths["episodes"], EPISODE_COLUMNS)
        writers["evaluations"] = _CsvAppender(paths["evaluations"], EVALUATION_COLUMNS)

    def evaluate(interactions: int) -> None:
        start = time.perf_counter()
        greedy, behaviour = evaluate_agent(config, agent, eval_env)
        seconds = time.perf_counter() - start
        eval_clock[0] += seconds
        row = EvaluationRow(
            interactions,
            int(agent.updates),
            greedy.mean_length,
            float(greedy.success_rate),
            seconds,
            behaviour.mean_length,
            float(behaviour.success_rate),
        )
        evaluations.append(row)
        if board is not None:
            board.log_scalars(
                {
                    "heldout/mean_actions": row.mean_actions,
                    "heldout/success_rate": row.success_rate,
                    "heldout/behaviour_mean_actions": row.behaviour_mean_actions,
                    "heldout/behaviour_success_rate": row.behaviour_success_rate,
                },
                interactions,
            )
        if writers:
            writers["evaluations"].write(row)

    def on_step(interactions: int) -> None:
        if config.eval_every and interactions % config.eval_every == 0:
            evaluate(interactions)

    def on_episode(record: EpisodeRecord) -> None:
        row = record  # train's wall_seconds already excludes the evaluations (callbacks)
        episodes.append(row)
        if writers:
            writers["episodes"].write(row)

    board = (
        None
        if tensorboard_dir is None
        else tensorboard_callback(tensorboard_dir, method, run_index)
    )
    start = time.perf_counter()
    try:
        train(
            agent,
            env,
            interactions=config.interactions,
            max_updates_per_step=spec.planning_budget,
            seed=reset_seed,
            on_episode=on_episode,
            on_step=on_step,
            callbacks=None if board is None else [board],
        )
        wall = time.perf_counter() - start - eval_clock[0]
        if not evaluations or evaluations[-1].interactions != config.interactions:
            evaluate(config.interactions)  # the final policy is always evaluated
    finally:
        env.close()
        eval_env.close()
        for writer in writers.values():
            writer.close()
        if board is not None:
            board.close()

    result = RunResult(
        method=method,
        run_index=run_index,
        fingerprint=fingerprint,
        interactions=config.interactions,
        total_value_updates=int(agent.updates),
        wall_seconds=wall,
        eval_seconds=eval_clock[0],
        episodes=tuple(episodes),
        evaluations=tuple(evaluations),
    )
    if out_dir is not None:
        _write_done(run_paths(out_dir, method, run_index)["done"], result)
    return result


def all_jobs(config: ExperimentConfig) -> list[tuple[str, int]]:
    """Every (method, run index) of the experiment, method-major."""
    return [(m.name, i) for m in config.methods for i in range(config.runs)]


def write_combined(out_dir: str | Path, results: Iterable[RunResult]) -> None:
    """``episodes.csv`` and ``evaluations.csv``: every row of every run, with
    ``method`` and ``run`` columns (atomic replace)."""
    out = Path(out_dir)
    results = list(results)
    for name, columns, attr in (
        ("episodes.csv", EPISODE_COLUMNS, "episodes"),
        ("evaluations.csv", EVALUATION_COLUMNS, "evaluations"),
    ):
        tmp = out / (name + ".tmp")
        with tmp.open("w", newline="", encoding="utf-8") as fh:
            writer = csv.writer(fh)
            writer.writerow(("method", "run", *columns))
            for r in results:
                for row in getattr(r, attr):
                    writer.writerow(
                        (r.method, r.run_index, *(_format(getattr(row, c)) for c in columns))
                    )
        os.replace(tmp, out / name)
