"""The README's two commands exist, and the agent its example saves loads again.

That the README's Python example runs and prints what the README shows is checked by
``tests/test_doc_examples.py``.
"""

from __future__ import annotations

from pathlib import Path

import pytest

import qorl
from test_doc_examples import examples, run

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def test_readme_example_saves_an_agent_that_loads(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    saving = [e for e in examples("README.md") if "agent.save(" in e.code]
    assert saving
    namespace: dict[str, object] = {}
    run(saving[0], namespace)
    loaded = qorl.load_agent(tmp_path / "agent.npz")
    agent = namespace["agent"]
    assert isinstance(agent, qorl.Agent)
    assert loaded.steps == agent.steps


def test_readme_commands_are_the_scripts_ci_uses() -> None:
    assert "bash scripts/main.sh" in README and "bash scripts/test.sh" in README
    assert "scripts/test.sh" in (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert (ROOT / "scripts" / "main.sh").exists()
