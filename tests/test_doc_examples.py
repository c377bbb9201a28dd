"""The Python examples of the docs run as written and print what the docs show.

Convention for every document in :data:`DOCS` (write new examples the same way):

* Every fenced ```` ```python ```` block is run, on its own (a fresh namespace), in an
  empty temporary working directory.
* If the block prints anything, it must be followed directly (only blank lines
  between) by a fenced ```` ```output ```` block holding exactly what it prints; the
  test compares the two. Trailing whitespace at line ends and blank lines at the end
  do not count. ``...`` in the output block matches any text, also across lines
  (doctest's ELLIPSIS): use it for what legitimately varies from run to run, such as
  wall-clock times, and for nothing else.
* A block that prints nothing needs no output block; an output block after a block
  that prints nothing fails, as does a ```` ```output ```` block that follows no
  Python or command block.
* A fenced ```` ```bash ```` block of one ``qorl ...`` command line followed directly by
  an ```` ```output ```` block is run too (``python -m qorl ...`` of this checkout, in
  the same kind of temporary directory), and what it prints (stdout, then stderr) is
  compared the same way. Other bash blocks (set-up commands) are not run.
* Show printed values in the output block, not as ``# comments`` after the ``print``
  (comments are not checked).

To check another document, add it to :data:`DOCS`.
"""

from __future__ import annotations

import contextlib
import difflib
import doctest
import io
import re
import shlex
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]

#: The documents whose examples are run and whose shown output is checked.
DOCS: tuple[str, ...] = (
    "README.md",
    "docs/core.md",
    "docs/cupfinder.md",
    "docs/your-task.md",
    "docs/defaults.md",
    "docs/exploration.md",
)

_FENCE = re.compile(r"^```([^\n`]*)\n(.*?)^```[ \t]*$", re.S | re.M)


@dataclass(frozen=True)
class Example:
    """One ```python block (or ``qorl`` command) of a document and the ```output block
    after it, if any."""

    doc: str
    line: int
    """Line number of the opening fence (1-based)."""
    code: str
    output: str | None
    kind: str = "python"
    """``"python"`` or ``"command"`` (a ``qorl ...`` line of a ```bash block)."""

    @property
    def name(self) -> str:
        return f"{self.doc}:{self.line}"


def examples(doc: str, root: Path = ROOT) -> list[Example]:
    """The examples of ``doc`` (a path relative to ``root``), in order.

    Raises ValueError for an ```output block that does not follow a ```python block.
    """
    text = (root / doc).read_text(encoding="utf-8")
    blocks = [(m.group(1).strip(), m.group(2), m.start(), m.end()) for m in _FENCE.finditer(text)]
    found: list[Example] = []
    for i, (info, body, start, _) in enumerate(blocks):
        line = text.count("\n", 0, start) + 1
        previous_runs = (
            i > 0
            and blocks[i - 1][0] in ("python", "bash")
            and not text[blocks[i - 1][3] : start].strip()
        )
        if info == "output" and not previous_runs:
            raise ValueError(f"{doc}:{line}: an ```output block must follow a ```python block")
        if info not in ("python", "bash"):
            continue
        output = None
        if i + 1 < len(blocks):
            nxt_info, nxt_body, nxt_start, _ = blocks[i + 1]
            if nxt_info == "output" and not text[blocks[i][3] : nxt_start].strip():
                output = nxt_body
        if info == "bash":
            if output is None:
                continue  # set-up commands: not run
            if len(body.strip().splitlines()) != 1 or not body.strip().startswith("qorl "):
                raise ValueError(
                    f"{doc}:{line}: a ```bash block with an ```output block must be one "
                    f"'qorl ...' command line"
                )
            found.append(Example(doc, line, body.strip(), output, kind="command"))
            continue
        found.append(Example(doc, line, body, output))
    return found


def run(example: Example, namespace: dict[str, object] | None = None) -> str:
    """Execute ``example`` (in ``namespace``, default a fresh one); return what it printed."""
    if example.kind == "command":
        argv = shlex.split(example.code)
        done = subprocess.run(
            [sys.executable, "-m", "qorl", *argv[1:]], capture_output=True, text=True, timeout=600
        )
        return done.stdout + done.stderr
    buffer = io.StringIO()
    if namespace is None:
        namespace = {}
    namespace.setdefault("__name__", "__doc_example__")
    with np.printoptions(), contextlib.redirect_stdout(buffer):
        exec(compile(example.code, example.name, "exec"), namespace)
    return buffer.getvalue()


def _normalise(text: str) -> str:
    return "\n".join(line.rstrip() for line in text.strip("\n").splitlines()) + "\n"


def matches(shown: str, printed: str) -> bool:
    """True if ``printed`` is ``shown`` up to trailing whitespace and ``...`` wildcards."""
    checker = doctest.OutputChecker()
    return checker.check_output(_normalise(shown), _normalise(printed), doctest.ELLIPSIS)


def check(example: Example, printed: str) -> None:
    """Fail with a readable diff unless ``printed`` is what ``example`` shows."""
    if example.output is None:
        assert not printed, (
            f"{example.name} prints output but is not followed by an ```output block "
            f"showing it:\n{printed}"
        )
        return
    if not matches(example.output, printed):
        diff = "\n".join(
            difflib.unified_diff(
                _normalise(example.output).splitlines(),
                _normalise(printed).splitlines(),
                "shown in the doc",
                "printed",
                lineterm="",
            )
        )
        pytest.fail(f"{example.name}: the shown output differs from what it prints:\n{diff}")


ALL = [example for doc in DOCS for example in examples(doc)]


def test_every_doc_has_examples() -> None:
    for doc in DOCS:
        assert any(e.kind == "python" for e in examples(doc)), f"{doc} has no ```python example"


@pytest.mark.parametrize("example", ALL, ids=[e.name for e in ALL])
def test_example_prints_what_the_doc_shows(
    example: Example, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    check(example, run(example))


# ------------------------------------------------------------ the harness itself
def _example(code: str, output: str | None) -> Example:
    return Example("doc.md", 1, code, output)


def test_harness_compares_the_output_and_allows_only_explicit_wildcards() -> None:
    shown = "x = 3\nwall ... s\n"
    assert matches(shown, "x = 3\nwall 1.25 s\n")
    assert matches(shown, "x = 3   \nwall 1.25 s\n\n")  # trailing whitespace does not count
    assert not matches(shown, "x = 4\nwall 1.25 s\n")
    assert not matches("x = 3\n", "x = 3\ny = 4\n")
    with pytest.raises(pytest.fail.Exception, match="differs"):
        check(_example("print(4)", "3\n"), "4\n")
    with pytest.raises(AssertionError, match="not followed by an ```output block"):
        check(_example("print(4)", None), "4\n")
    with pytest.raises(pytest.fail.Exception, match="differs"):
        check(_example("pass", "3\n"), "")
    check(_example("pass", None), "")
    check(_example("print(3)", "3\n"), "3\n")


def test_harness_pairs_blocks(tmp_path: Path) -> None:
    doc = tmp_path / "doc.md"
    doc.write_text(
        "text\n\n```python\nprint(1)\n```\n\n```output\n1\n```\n\n"
        "```python\nx = 2\n```\nbetween\n```output\n2\n```\n",
        encoding="utf-8",
    )
    with pytest.raises(ValueError, match="must follow a ```python block"):
        examples("doc.md", tmp_path)
    doc.write_text(
        "```python\nprint(1)\n```\n\n```output\n1\n```\n```bash\necho\n```\n```python\nx=2\n```\n"
        "```bash\nqorl --version\n```\n```output\nqorl ...\n```\n",
        encoding="utf-8",
    )
    found = examples("doc.md", tmp_path)
    assert [(e.line, e.code, e.output, e.kind) for e in found] == [
        (1, "print(1)\n", "1\n", "python"),
        (11, "x=2\n", None, "python"),
        (14, "qorl --version", "qorl ...\n", "command"),
    ]
    doc.write_text("```bash\npip install qorl\n```\n```output\nok\n```\n", encoding="utf-8")
    with pytest.raises(ValueError, match="one 'qorl ...' command line"):
        examples("doc.md", tmp_path)
