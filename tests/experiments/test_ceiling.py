"""The ceiling: the policy search's pieces, its files, and how reproduce evaluates it."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from qorl.envs.cupfinder import ScriptedController
from qorl.evaluation import TablePolicy, evaluate
from qorl.experiments.ceiling import (
    CEILING_SEEDS_NOTE,
    export,
    layout_pool,
    load_ceiling,
    measure,
    policy_gradient_batch,
    probabilities,
    scripted_prior,
    search,
)
from qorl.experiments.config import ExperimentConfig
from qorl.experiments.reproduction import CEILING_DIR, ceiling_reference


def test_scripted_prior_softens_the_rules() -> None:
    table = scripted_prior(0, 0.7)
    assert table.shape == (189, 6) and np.allclose(table.sum(axis=1), 1.0)
    for s in (0, 20, 17, 100, 188):
        assert table[s, ScriptedController().act(s)] == 0.7
    assert scripted_prior(6).shape == (216, 6)


def test_policy_gradient_batch_accumulates_only_visited_states() -> None:
    pool = layout_pool([3 * 2**32 + k for k in range(4)], {"perception": "geometry"})
    pi = probabilities(np.log(scripted_prior(0)))
    grad = np.zeros_like(pi)
    baseline = np.zeros(189)
    layouts = np.array([0, 1, 2, 3, 0, 1], dtype=np.int64)
    rng = np.random.default_rng(0)
    total, ok = policy_gradient_batch(
        pi, pool.starts, pool.obstacles, pool.targets, pool.params, layouts, rng, 60, 0,
        baseline, 0.5, grad,
    )  # fmt: skip
    assert 6 <= total <= 6 * 60 and 0 <= ok <= 6
    visited = baseline != 0.0
    assert visited.any() and not grad[~visited].any()
    # each row's gradient of log-softmax sums to zero
    assert np.allclose(grad.sum(axis=1), 0.0, atol=1e-9)
    # a table that never reaches the cup (always turn left) is measured as the cap
    turning = np.zeros((189, 6))
    turning[:, 2] = 1.0
    assert measure(turning, pool, 1, 40, 0) == (40.0, 0.0)


def test_search_writes_a_resumable_checkpoint_and_a_table(tmp_path: Path) -> None:
    log = io.StringIO()
    kwargs = dict(pool_size=20, validation_size=5, batch=10, validate_every=1, log=log)
    meta = search(tmp_path, minutes=0.001, **kwargs)  # type: ignore[arg-type]
    first = meta["iterations"]
    assert first >= 1 and (tmp_path / "checkpoint.npz").exists()
    again = search(tmp_path, minutes=0.001, **kwargs)  # type: ignore[arg-type]
    assert again["iterations"] > first  # continued, not restarted
    table, stored = load_ceiling(tmp_path / "ceiling.npz")
    assert table.shape == (189, 6) and np.allclose(table.sum(axis=1), 1.0)
    assert stored["iterations"] == again["iterations"]
    export(tmp_path, tmp_path / "exported.npz", memory=0, cpu_seconds=1.5)
    exported, info = load_ceiling(tmp_path / "exported.npz")
    assert info["cpu_seconds"] == 1.5 and exported.shape == (189, 6)
    assert "validation" in log.getvalue()


def test_stored_ceilings_and_their_evaluation() -> None:
    files = sorted(CEILING_DIR.glob("ceiling*.npz"))
    assert files, CEILING_SEEDS_NOTE
    for path in files:
        table, meta = load_ceiling(path)
        n = 216 if meta.get("memory") else 189
        assert table.shape == (n, 6) and np.allclose(table.sum(axis=1), 1.0)
    config = ExperimentConfig(eval_layouts=3)
    ceiling = ceiling_reference(config)
    assert ceiling is not None and ceiling["file"] == "ceiling_memoryless.npz"
    table, _ = load_ceiling(CEILING_DIR / "ceiling_memoryless.npz")
    from qorl.envs.cupfinder import CupFinderEnv

    direct = evaluate(TablePolicy(table), CupFinderEnv(), seed=config.eval_seeds(), max_steps=500)
    assert ceiling["behaviour"]["mean_actions"] == direct.mean_length
    memory = config.replace(env_kwargs=(("memory", 6), ("perception", "geometry")))
    assert ceiling_reference(memory)["file"] == "ceiling_memory6.npz"  # type: ignore[index]
    assert ceiling_reference(config.replace(env_kwargs=(("perception", "camera"),))) is None
