"""The README's Python examples run as written, and its two commands exist."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
BLOCKS = re.findall(r"```python\n(.*?)```", README, re.S)


def test_readme_has_a_python_example() -> None:
    assert BLOCKS


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_example_runs(index: int, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {"__name__": "__readme__"}
    exec(compile(BLOCKS[index], f"README example {index}", "exec"), namespace)
    if "agent" in namespace and (tmp_path / "agent.npz").exists():
        import qorl

        loaded = qorl.load_agent(tmp_path / "agent.npz")
        assert loaded.steps == namespace["agent"].steps  # type: ignore[attr-defined]


def test_readme_commands_are_the_scripts_ci_uses() -> None:
    assert "bash scripts/main.sh" in README and "bash scripts/test.sh" in README
    assert "scripts/test.sh" in (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert (ROOT / "scripts" / "main.sh").exists()
