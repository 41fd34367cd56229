"""The package layout tells the pipeline and stays that way.

- One package per stage; a lower layer never imports a higher one, not even lazily inside a
  function (ground floor → vehicle → mission → dynamics → plan → export | plant → verify →
  report → batch → cli; export and plant are siblings and do not import each other).
- No import cycles between modules.
- Every package's `__init__` says what its stage takes and gives.
- No function or method longer than MAX_LINES: a stage reads as named steps.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "amplan"
MAX_LINES = 80
LAYERS = {  # top-level part of a module name → rank (equal rank, different part: no imports)
    "__init__": 0, "errors": 0, "atomic": 0, "yamlio": 0, "schema": 0, "rotations": 0,
    "text": 0, "inputfile": 0, "console": 0,
    # below every stage too (issue 14): a mission output folder's lock and replacement order
    # (`amplan verify` may take the lock as well), worker processes that end with their client
    "mission_folder": 0, "workers": 0,
    "vehicle": 1, "mission": 2, "dynamics": 3, "plan": 4, "export": 5, "plant": 5,
    "verify": 6, "report": 7, "batch": 8, "cli": 9,
}


def _modules() -> dict[str, Path]:
    out = {}
    for p in sorted(PKG.rglob("*.py")):
        parts = p.relative_to(PKG.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


MODULES = _modules()


def _imports(name: str, path: Path) -> set[str]:
    """Every amplan module `name` imports, at module level or inside functions."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    is_pkg = path.name == "__init__.py"
    here = name.split(".") if is_pkg else name.split(".")[:-1]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[: len(here) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            targets = [mod] + [f"{mod}.{a.name}" for a in node.names]
        else:
            continue
        for t in targets:
            if t in MODULES and t != name:
                out.add(t)
    # `from .x import y` where y is a name, not a module: keep only real modules
    return out


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _part(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def test_every_module_has_a_layer():
    assert sorted({_part(m) for m in MODULES} - set(LAYERS)) == []


def test_lower_layers_never_import_higher_ones():
    bad = []
    for m, deps in GRAPH.items():
        a = _part(m)
        for d in deps:
            b = _part(d)
            if LAYERS[b] > LAYERS[a] or (LAYERS[b] == LAYERS[a] and a != b and LAYERS[a] > 0):
                bad.append(f"{m} (layer {a}) imports {d} (layer {b})")
    assert bad == []


def test_no_import_cycles():
    # package __init__ re-exports are edges too; a package importing its own submodules is not
    # a cycle unless a submodule imports the package's other submodules back through it
    state: dict[str, int] = {}
    cycles = []

    def visit(m: str, stack: list[str]):
        state[m] = 1
        for d in sorted(GRAPH[m]):
            if d == m.rsplit(".", 1)[0] and m.startswith(d + "."):
                continue  # a submodule importing its own package (relative `from . import x`)
            if state.get(d) == 1:
                cycles.append(" → ".join(stack[stack.index(d):] + [d]) if d in stack else f"{m} → {d}")
            elif d not in state:
                visit(d, stack + [d])
        state[m] = 2

    for m in sorted(GRAPH):
        if m not in state:
            visit(m, [m])
    # a package's __init__ importing its submodules is fine
    real = [c for c in cycles if not all(x.startswith(c.split(" → ")[0]) for x in c.split(" → "))]
    assert real == []


@pytest.mark.parametrize("pkg", sorted(m for m, p in MODULES.items() if p.name == "__init__.py"))
def test_package_init_says_what_its_stage_takes_and_gives(pkg):
    doc = ast.get_docstring(ast.parse(MODULES[pkg].read_text(encoding="utf-8")))
    assert doc, f"{pkg}/__init__.py has no docstring"
    if pkg != "amplan":
        first = " ".join(doc.split("\n\n")[0].split())
        assert "takes" in first and "gives" in first, first


def test_no_function_longer_than_the_limit():
    long = []
    for m, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_LINES:
                    long.append(f"{m}.{node.name}: {n} lines")
    assert long == []
