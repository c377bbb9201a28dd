"""The runner: records written as episodes finish, the done marker, what resume reuses."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

import qorl.experiments.runner as runner
from qorl.experiments.config import ExperimentConfig, select_methods
from qorl.experiments.runner import load_run, run_one, run_paths

CONFIG = ExperimentConfig(
    methods=select_methods(["q"]),
    runs=1,
    interactions=3000,
    eval_every=1000,
    eval_layouts=2,
    tau=0.1,
    master_seed=5,
)


def test_episodes_are_on_disk_as_they_finish(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    paths = run_paths(tmp_path, "q", 0)
    seen: list[tuple[int, bool]] = []
    real_train = runner.train

    def spying_train(agent: Any, env: Any, *, on_episode: Any, **kwargs: Any) -> Any:
        def hook(record: Any) -> None:
            on_episode(record)
            lines = paths["episodes"].read_text().splitlines()
            seen.append((len(lines) - 1, paths["done"].exists()))

        return real_train(agent, env, on_episode=hook, **kwargs)

    monkeypatch.setattr(runner, "train", spying_train)
    result = run_one(CONFIG, "q", 0, tmp_path)
    assert len(result.episodes) >= 3
    # after the k-th episode, k rows are in the file and the run is not yet marked done
    assert seen == [(k, False) for k in range(1, len(result.episodes) + 1)]
    assert paths["done"].exists()
    assert [v.interactions for v in result.evaluations] == [1000, 2000, 3000]


def test_resume_reuses_only_finished_runs_with_the_same_settings(tmp_path: Path) -> None:
    result = run_one(CONFIG, "q", 0, tmp_path)
    fingerprint = CONFIG.run_fingerprint("q")
    loaded = load_run(tmp_path, "q", 0, fingerprint)
    assert loaded is not None and loaded.deterministic_view() == result.deterministic_view()
    assert loaded.wall_seconds == result.wall_seconds  # floats round-trip exactly
    # other settings (another tau) -> not reused
    assert load_run(tmp_path, "q", 0, CONFIG.replace(tau=0.2).run_fingerprint("q")) is None
    # a run without its done marker (interrupted) -> not reused
    run_paths(tmp_path, "q", 0)["done"].unlink()
    assert load_run(tmp_path, "q", 0, fingerprint) is None
