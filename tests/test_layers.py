"""The layers (docs/internals.md, "Layers"): imports run one way, faces -> workflows -> storage / engine.

- engine imports nothing of gripdesign outside engine; store imports engine and store only;
  workflows import engine, store and workflows; plugin (the faces) may import any layer.
- No module imports another module's private name (``from m import _x`` or ``m._x``), outside
  the tests.
- Nothing in the repository refers to a design file outside it: the project explains itself.
"""
from __future__ import annotations

import ast
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("engine", "store", "workflows", "plugin")
ALLOWED = {"engine": {"engine"}, "store": {"engine", "store"}, "workflows": {"engine", "store", "workflows"},
           "plugin": set(LAYERS) | {"templates", "examples"}}


def _modules():
    for layer in LAYERS:
        for path in sorted((ROOT / layer).rglob("*.py")) if (ROOT / layer).is_dir() else []:
            if "freecad" in path.parts:  # the workbench runs inside FreeCAD and talks to the CLI
                continue
            yield layer, path


def _imports(tree: ast.AST):
    """(imported module, names) of every import statement of a module, at any depth."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, []
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module, [a.name for a in node.names]


@pytest.mark.parametrize("layer,path", list(_modules()), ids=lambda v: str(v).split("gripdesign/")[-1])
def test_imports_run_one_way(layer, path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for module, names in _imports(tree):
        parts = module.split(".")
        if parts[0] != "gripdesign" or len(parts) < 2:
            continue
        assert parts[1] in ALLOWED[layer], f"{path.relative_to(ROOT)} imports {module}"
        if parts[-1].startswith("_"):  # a module's own private extension (engine._qkernel, the C kernel)
            continue
        private = [n for n in names if n.startswith("_") and not n.startswith("__")]
        assert not private, f"{path.relative_to(ROOT)} imports private {private} from {module}"


def _own_private_names(tree: ast.AST) -> set[str]:
    """The private names a module defines itself: its functions and classes, and self._x attributes."""
    own = {n.name for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    own |= {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name)
            and n.value.id == "self"}
    return {n for n in own if n.startswith("_")}


DOCUMENTED = {"os._exit"}  # the standard library's own public API despite the underscore (a forked child's exit)


def test_no_module_reaches_into_another_modules_private_names():
    """``x._name`` (x not self or cls) where the module does not define ``_name`` itself: another
    module's private function, or another class's private member (DOCUMENTED aside)."""
    found = []
    for _, path in _modules():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        own = _own_private_names(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__") \
                    and not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")) \
                    and node.attr not in own and ast.unparse(node) not in DOCUMENTED:
                found.append(f"{path.relative_to(ROOT)}:{node.lineno} {ast.unparse(node)}")
    assert found == []


def test_nothing_points_outside_the_repository():
    names = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    outside = ("../" + "shared", "DESIGN" + ".md")  # spelled apart so this file does not match itself
    hits = []
    for name in names:
        path = ROOT / name
        if not path.is_file() or path.suffix in (".png", ".stl", ".step", ".glb", ".npy", ".parquet", ".so"):
            continue
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        hits += [f"{name}: {w}" for w in outside if w in text]
    assert hits == []
