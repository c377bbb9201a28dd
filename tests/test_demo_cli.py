"""`qorl demo`: any Discrete or discretized Gymnasium task; bad input is one line, exit 2."""

from __future__ import annotations

import subprocess
import sys

import pytest

from qorl.cli import main


def test_demo_runs_in_chunks_and_reports_progress() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "qorl", "demo", "--env", "FrozenLake-v1", "--interactions", "1500"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0] == (
        "qorl demo: ps+de on FrozenLake-v1 (16 states, 4 actions), 1500 interactions, "
        "<= 2000 value updates each, seed 0"
    )
    progress = lines[1:-1]
    assert [int(line.split()[0]) for line in progress] == list(range(150, 1501, 150))
    assert lines[-1] == (
        "greedy policy, 10 episodes: return 1.000 +- 0.000, exact 1.0000, success n/a, "
        "mean length 6.0"
    )


@pytest.mark.parametrize(
    ("argv", "states"),
    [
        (["--env", "CartPole-v1"], 162),  # the default boxes
        (["--env", "MountainCar-v0", "--bins", "5"], 25),
        (["--env", "MountainCar-v0", "--bins", "[4, [-0.01, 0.0, 0.01]]"], 16),
        (["--env", "FrozenLake-v1", "--env-kwargs", '{"map_name": "8x8"}'], 64),
    ],
)
def test_demo_takes_any_discretized_task(
    argv: list[str], states: int, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["demo", *argv, "--interactions", "200", "--eval-episodes", "2"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert f"({states} states," in out[0]
    assert len(out) == 12 and out[-1].startswith("greedy policy, 2 episodes: return")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--env", "NoSuchEnv-v0"], "cannot make env 'NoSuchEnv-v0': "),
        (["--env-kwargs", "{bad"], "--env-kwargs is not valid JSON"),
        (["--env-kwargs", "[1]"], "--env-kwargs must be a JSON object, got '[1]'"),
        (["--env-kwargs", '{"no_such_option": 1}'], "cannot make env 'CliffWalking-v1': "),
        (["--env", "Acrobot-v1"], "is continuous: give bins or edges per dimension (--bins)"),
        (["--env", "Blackjack-v1"], "cannot discretize observation space Tuple("),
        (["--env", "CartPole-v1", "--bins", "6"], "dimension 1 needs finite bounds"),
        (["--env", "Pendulum-v1", "--bins", "3"], "action_space must be gymnasium.spaces.Discrete"),
        (["--env", "FrozenLake-v1", "--bins", "3"], "already discrete"),
        (["--bins", "[1,"], "--bins is not valid JSON"),
        (["--interactions", "-4"], "--interactions must be an integer >= 1, got -4"),
        (["--method", "ps+de+tr"], "needs a task potential"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert (
        main(
            ["demo", *argv, "--interactions", "10"]
            if "--interactions" not in argv
            else ["demo", *argv]
        )
        == 2
    )
    captured = capsys.readouterr()
    assert captured.out == ""
    err = captured.err
    assert err.count("\n") == 1 and err.startswith("qorl demo: error: ")
    assert message in err
