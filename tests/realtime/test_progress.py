"""The live progress display of ``qorl learn``: latency, backups per action, idle time used."""

from __future__ import annotations

import pytest

import qorl
from qorl.loop.callbacks import ProgressDisplay as _Display
from qorl.loop.core import NO_INFO
from qorl.loop.steps import StepMetrics, Transition

_AGENT = qorl.make_agent("q", 4, 2, seed=0)


def _metrics(step: int, latency: float | None, backups: int, utilisation: float) -> Transition:
    """The transition of a real-time step as the learner reports it."""
    m = StepMetrics(
        step=step,
        episode=0,
        latency=latency,
        backups=backups,
        planning=0.0,
        action=0.01,
        utilisation=utilisation,
        delivery=None,
        updates=10 * step,
        reward=0.0,
    )
    return Transition(0, 0, 0.0, 0, False, False, NO_INFO, step + 1, 0, backups, 0.0, m)


def test_the_display_text_shows_latency_backups_and_idle_time() -> None:
    display = _Display("none", total=10, initial=0)
    assert display.text() == "lat - | 0 backups/act | idle used 0%"
    for k in range(100):
        # latencies 0.1 .. 10.0 ms; one step without a latency (an episode ended)
        display.on_step(
            _AGENT, _metrics(k, None if k == 50 else (k + 1) * 1e-4, backups=200, utilisation=0.25)
        )
    lat_ms = [(k + 1) * 0.1 for k in range(100) if k != 50]
    p50 = sorted(lat_ms)[len(lat_ms) // 2]
    text = display.text()
    assert text.startswith(f"lat p50 {p50:.2f} p99 ")
    assert text.endswith(" ms | 200 backups/act | idle used 25%")
    assert 9.5 <= float(text.split(" p99 ")[1].split(" ms")[0]) <= 10.0


def test_lines_mode_prints_every_hundred_steps(capsys: pytest.CaptureFixture[str]) -> None:
    display = _Display("lines", total=300, initial=0)
    for k in range(250):
        display.on_step(_AGENT, _metrics(k, 2e-4, backups=7, utilisation=0.5))
    display.close()
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 2
    assert lines[0] == (
        "[learn] step 100 ep 0 | lat p50 0.20 p99 0.20 ms | 7 backups/act | "
        "idle used 50% | 990 updates"
    )
    assert lines[1].startswith("[learn] step 200 ep 0 |")


def test_bar_mode_shows_the_same_numbers(capsys: pytest.CaptureFixture[str]) -> None:
    display = _Display("bar", total=5, initial=0)
    for k in range(5):
        display.on_step(_AGENT, _metrics(k, 3e-4, backups=11, utilisation=0.75))
    display.bar.set_postfix_str(display.text())
    display.bar.refresh()
    display.close()
    err = capsys.readouterr().err
    assert "5/5" in err and "11 backups/act" in err and "idle used 75%" in err
