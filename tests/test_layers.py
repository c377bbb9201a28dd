"""The layers of src/qorl hold: every import (inside functions and TYPE_CHECKING blocks
too) goes from a module to its own layer or to one its layer may import, no modules
import each other in a cycle, nothing imports the facade, and every module is placed.

The layer map is written once, in docs/architecture.md (the table between the
``layer-map`` markers); this test reads it from there. A new module inside an existing
package belongs to that package's layer; a new top-level module or package must be
added to the map.
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
DOC = ROOT / "docs" / "architecture.md"
FACADE = "qorl"


@dataclass(frozen=True)
class Layer:
    name: str
    modules: tuple[str, ...]
    may_import: tuple[str, ...]


def parse_layer_map(text: str) -> list[Layer]:
    """The rows of the markdown table between ``<!-- layer-map -->`` and ``<!-- /layer-map -->``.

    Columns: layer name, modules (in backticks; a package covers its submodules, the
    root package ``qorl`` only itself), layers it may import (comma-separated, or "-").
    """
    match = re.search(r"<!-- layer-map -->(.*?)<!-- /layer-map -->", text, re.S)
    if match is None:
        raise ValueError("no <!-- layer-map --> ... <!-- /layer-map --> block")
    layers = []
    for line in match.group(1).splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 3 or cells[0] in ("layer", "") or set(cells[0]) <= {"-", ":"}:
            continue
        name = cells[0].strip("*")
        modules = tuple(re.findall(r"`([\w.]+)`", cells[1]))
        may = tuple(x.strip() for x in cells[2].split(",") if x.strip() not in ("", "-"))
        layers.append(Layer(name, modules, may))
    return layers


def module_files(src: Path, package: str = FACADE) -> dict[str, Path]:
    """Module name -> file for every ``.py`` file of ``package`` under ``src``."""
    out = {}
    for path in sorted((src / package).rglob("*.py")):
        parts = list(path.relative_to(src).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def imports_of(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """Every module of the package that ``name`` imports, anywhere in the file.

    ``from a.b import c`` counts as an import of ``a.b.c`` if that is a module, else of
    ``a.b``; ``importlib.import_module("a.b")`` with a constant name counts too. A
    target that is not a module of the package is returned as is (and reported).
    """
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    is_package = path.name == "__init__.py"
    root = name.split(".")[0]
    found: set[str] = set()

    def absolute(module: str | None, level: int) -> str:
        if not level:
            return module or ""
        base = name.split(".") if is_package else name.split(".")[:-1]
        base = base[: len(base) - level + 1]
        return ".".join(base + ([module] if module else []))

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            target = absolute(node.module, node.level)
            for alias in node.names:
                full = f"{target}.{alias.name}"
                found.add(full if full in modules else target)
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == "import_module"
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            found.add(node.args[0].value)
    return {m for m in found if m == root or m.startswith(root + ".")} - {name}


def place(module: str, layers: list[Layer]) -> str | None:
    """The layer of ``module``: the one with the longest entry that is the module or a
    package containing it (the root package only contains itself)."""
    best, best_len = None, -1
    for layer in layers:
        for entry in layer.modules:
            covers = module == entry or ("." in entry and module.startswith(entry + "."))
            if covers and len(entry) > best_len:
                best, best_len = layer.name, len(entry)
    return best


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in graph:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return cycles


def layer_problems(src: Path, layers: list[Layer], package: str = FACADE) -> list[str]:
    """Every violation of the layer rules in ``package`` under ``src``, one line each."""
    problems = []
    names = [layer.name for layer in layers]
    for layer in layers:
        problems += [
            f"layer {layer.name!r} may import unknown layer {other!r}"
            for other in layer.may_import
            if other not in names
        ]
    modules = module_files(src, package)
    for layer in layers:
        for entry in layer.modules:
            if not any(m == entry or m.startswith(entry + ".") for m in modules):
                problems.append(f"layer map entry {entry!r} ({layer.name}) matches no module")
    placed = {m: place(m, layers) for m in modules}
    for module, layer_name in placed.items():
        if layer_name is None:
            rel = modules[module].relative_to(src)
            problems.append(
                f"module {module} ({rel}) is in no layer: add it to the layer map in "
                "docs/architecture.md"
            )
    allowed = {layer.name: set(layer.may_import) | {layer.name} for layer in layers}
    graph = {m: imports_of(m, path, modules) for m, path in modules.items()}
    for module, targets in sorted(graph.items()):
        for target in sorted(targets):
            if target == package:
                problems.append(f"{module} imports the facade {package!r}")
                continue
            if target not in modules:
                problems.append(f"{module} imports {target}, which is not a module")
                continue
            src_layer, dst_layer = placed[module], placed[target]
            if src_layer is None or dst_layer is None:
                continue
            if dst_layer not in allowed[src_layer]:
                problems.append(
                    f"{module} ({src_layer}) imports {target} ({dst_layer}): "
                    f"{src_layer} may import only {', '.join(sorted(allowed[src_layer]))}"
                )
    problems += [f"import cycle: {' <-> '.join(c)}" for c in find_cycles(graph)]
    layer_graph = {layer.name: set(layer.may_import) for layer in layers}
    problems += [f"layer cycle: {' <-> '.join(c)}" for c in find_cycles(layer_graph)]
    return problems


# --------------------------------------------------------------------- the real code
def test_the_layer_map_is_in_the_architecture_doc() -> None:
    layers = parse_layer_map(DOC.read_text(encoding="utf-8"))
    names = [layer.name for layer in layers]
    assert len(names) == len(set(names)) and len(names) >= 10
    for lower in ("model", "vision", "exploration", "shaping"):  # the rules of the project
        assert set(next(x for x in layers if x.name == lower).may_import) <= {"base"}
    assert set(next(x for x in layers if x.name == "planning").may_import) == {"base", "model"}
    assert not next(x for x in layers if x.name == "base").may_import
    # the agent contract and the loop core sit low; the real-time learner needs them,
    # not the model, the planners or the agents' parts
    by_name = {x.name: x for x in layers}
    assert set(by_name["contract"].may_import) == {"base"}
    assert set(by_name["loop"].may_import) <= {"base", "contract"}
    assert {"contract", "loop"} <= set(by_name["realtime"].may_import)
    forbidden = {"model", "planning", "exploration", "shaping", "agents", "training"}
    assert not forbidden & set(by_name["realtime"].may_import)
    assert place("qorl.agents.base", layers) == "contract"
    assert place("qorl.agents.registry", layers) == "agents"


def test_layers_hold_in_src_qorl() -> None:
    problems = layer_problems(SRC, parse_layer_map(DOC.read_text(encoding="utf-8")))
    assert not problems, "\n".join(problems)


# ----------------------------------------------------------- the checker can fail
MAP = """
<!-- layer-map -->
| layer | modules | may import |
|---|---|---|
| base | `pkg._types` | - |
| low | `pkg.low` | base |
| high | `pkg.high`, `pkg.tool` | base, low |
| facade | `pkg` | base, low, high |
<!-- /layer-map -->
"""


def _tree(tmp_path: Path, files: dict[str, str]) -> Path:
    for rel, text in {"pkg/__init__.py": "", "pkg/_types.py": "", **files}.items():
        path = tmp_path / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    return tmp_path


def _problems(tmp_path: Path, files: dict[str, str]) -> list[str]:
    return layer_problems(_tree(tmp_path, files), parse_layer_map(MAP), package="pkg")


def test_a_clean_tree_passes(tmp_path: Path) -> None:
    files = {
        "pkg/low/__init__.py": "from pkg._types import X\n",
        "pkg/low/a.py": "from pkg.low import b\n",
        "pkg/low/b.py": "import pkg._types\n",
        "pkg/high.py": "from pkg.low.a import f\n",
        "pkg/tool.py": "def f():\n    from . import high\n",
    }
    assert _problems(tmp_path, files) == []


@pytest.mark.parametrize(
    ("files", "expected"),
    [
        (  # a lower layer imports a higher one, lazily inside a function
            {"pkg/low/__init__.py": "def f():\n    from pkg.high import g\n", "pkg/high.py": ""},
            "pkg.low (low) imports pkg.high (high)",
        ),
        (  # ... or only for the type checker
            {
                "pkg/low/__init__.py": "if TYPE_CHECKING:\n    import pkg.high\n",
                "pkg/high.py": "",
            },
            "pkg.low (low) imports pkg.high (high)",
        ),
        (  # a cycle inside one layer
            {
                "pkg/low/__init__.py": "",
                "pkg/low/a.py": "from pkg.low.b import x\n",
                "pkg/low/b.py": "def f():\n    from pkg.low import a\n",
            },
            "import cycle: pkg.low.a <-> pkg.low.b",
        ),
        (  # the facade
            {"pkg/low/__init__.py": "import pkg\n"},
            "pkg.low imports the facade 'pkg'",
        ),
        ({"pkg/low/__init__.py": "from pkg import something\n"}, "imports the facade"),
        (  # a module nobody placed
            {"pkg/low/__init__.py": "", "pkg/extra.py": ""},
            "module pkg.extra (pkg/extra.py) is in no layer",
        ),
        (  # a stale entry of the map
            {"pkg/low/__init__.py": ""},
            "layer map entry 'pkg.high' (high) matches no module",
        ),
        (  # an import of a module that does not exist
            {"pkg/low/__init__.py": "import importlib\nimportlib.import_module('pkg.gone')\n"},
            "pkg.low imports pkg.gone, which is not a module",
        ),
    ],
)
def test_the_checker_reports(tmp_path: Path, files: dict[str, str], expected: str) -> None:
    files = {"pkg/high.py": "", "pkg/tool.py": "", **files}
    if "stale" in expected or "matches no module" in expected:
        files.pop("pkg/high.py")
    problems = _problems(tmp_path, files)
    assert any(expected in p for p in problems), problems
