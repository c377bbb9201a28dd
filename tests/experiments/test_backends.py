"""Local and Ray backends give identical results for identical seeds; seeding is per run."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from qorl.experiments.backends import RunJob, check_ray_address, parse_address, run_jobs
from qorl.experiments.config import ExperimentConfig, select_methods
from qorl.experiments.runner import all_jobs, load_run, run_one

CONFIG = ExperimentConfig(
    methods=select_methods(["q", "ps+de"]),
    runs=2,
    interactions=1500,
    eval_every=500,
    eval_layouts=3,
    tau=0.1,
    master_seed=11,
)


def _jobs(config: ExperimentConfig, out: Path | None) -> list[RunJob]:
    return [RunJob(config, m, i, None if out is None else str(out)) for m, i in all_jobs(config)]


@pytest.fixture
def local_ray() -> Iterator[None]:
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        yield
    finally:
        ray.shutdown()


def test_run_alone_equals_run_in_an_experiment() -> None:
    # run 1 of ps+de on its own, in a one-method, one-run-more experiment
    alone = run_one(CONFIG.replace(methods=select_methods(["ps+de"]), runs=5), "ps+de", 1)
    within = run_one(CONFIG, "ps+de", 1)
    assert alone.deterministic_view() == within.deterministic_view()
    assert alone.episodes and alone.total_value_updates > 1500
    other = run_one(CONFIG, "ps+de", 0)
    assert other.deterministic_view()["episodes"] != within.deterministic_view()["episodes"]


@pytest.mark.ray
def test_local_and_ray_backends_identical(tmp_path: Path, local_ray: None) -> None:
    local = run_jobs(_jobs(CONFIG, tmp_path / "local"), backend="local", workers=2)
    remote = run_jobs(_jobs(CONFIG, tmp_path / "ray"), backend="ray", workers=2)
    assert [r.deterministic_view() for r in local] == [r.deterministic_view() for r in remote]
    # the driver stored the Ray results; they load back equal
    for r in remote:
        loaded = load_run(tmp_path / "ray", r.method, r.run_index, r.fingerprint)
        assert loaded is not None and loaded.deterministic_view() == r.deterministic_view()
    # a second call resumes everything from disk without running
    seen: list[bool] = []
    again = run_jobs(
        _jobs(CONFIG, tmp_path / "ray"),
        backend="ray",
        workers=2,
        on_result=lambda job, result, loaded: seen.append(loaded),
    )
    assert seen == [True] * 4
    assert [r.deterministic_view() for r in again] == [r.deterministic_view() for r in remote]
    # the address probe accepts a live cluster (a subprocess joins and leaves it)
    import ray

    check_ray_address(ray.get_runtime_context().gcs_address, probe_timeout=60.0)


def test_address_parsing_and_unreachable() -> None:
    assert parse_address("10.0.0.1:6380") == ("10.0.0.1", 6380)
    assert parse_address("ray://head:10002") == ("head", 10002)
    assert parse_address("head") == ("head", 6379)
    with pytest.raises(ValueError, match="bad port"):
        parse_address("head:http")
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(ConnectionError, match="cannot reach the Ray cluster"):
        check_ray_address(f"127.0.0.1:{port}", timeout=2.0)
    with pytest.raises(ValueError, match="--address needs --backend ray"):
        run_jobs([], backend="local", address="127.0.0.1:1")


@pytest.fixture
def silent_listener() -> Iterator[int]:
    """A loopback TCP port that accepts connections and never answers (not Ray)."""
    import socket

    server = socket.socket()
    try:
        server.bind(("127.0.0.1", 0))
        server.listen(16)
        yield int(server.getsockname()[1])
    finally:
        server.close()


def test_tcp_listener_that_is_not_ray_fails_in_bounded_time(silent_listener: int) -> None:
    with pytest.raises(ConnectionError, match="cannot reach the Ray cluster") as info:
        check_ray_address(f"127.0.0.1:{silent_listener}", timeout=2.0, probe_timeout=4.0)
    assert "\n" not in str(info.value)


def test_greedy_table_matches_greedy_action() -> None:
    import gymnasium

    from qorl.experiments.runner import greedy_table, make_run_agent
    from qorl.training import train

    config = CONFIG
    env = gymnasium.make("qorl/CupFinder-v0", **config.env_options)
    try:
        agent = make_run_agent(config, config.method("ps+de"), 189, 6, seed=3)
        train(agent, env, interactions=800, max_updates_per_step=200, seed=1)
    finally:
        env.close()
    table = greedy_table(agent)
    assert table.shape == (189,)
    assert table.tolist() == [agent.greedy_action(s) for s in range(189)]
    assert len(set(table.tolist())) > 1  # learned something beyond all-zero Q
