"""The honesty boundary as structure: what each package may import, checked two ways.

The companion must run on a vehicle without the simulator, and the simulator must not lean on
the agent. Statically, every import statement in a package (also those inside functions) must
name an allowed package; at run time, every module imports in a fresh interpreter in which the
forbidden packages cannot be imported at all.
"""
from __future__ import annotations

import ast
import subprocess
import sys

import pytest

from tests.support import ROOT

OURS = ("companion", "sitl_sim", "etgoa", "bench", "tests", "mission_specs")
SHARED = ("etgoa.model", "etgoa.mavlink", "etgoa.ports")
# package -> the project packages it may import (third-party packages are always allowed)
ALLOWED = {
    "companion": ("companion", *SHARED),
    "sitl_sim": ("sitl_sim", *SHARED),
    "etgoa.model": ("etgoa.model",),
    "etgoa.mavlink": ("etgoa.mavlink",),
    "etgoa.ports": ("etgoa.ports",),
}


def modules_of(package: str) -> list[tuple[str, object]]:
    base = ROOT.joinpath(*package.split("."))
    files = [base.with_suffix(".py")] if base.with_suffix(".py").exists() else sorted(base.rglob("*.py"))
    out = []
    for f in files:
        rel = f.relative_to(ROOT).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        out.append((".".join(parts), f))
    return out


def imported_names(path, module: str) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text())
    is_pkg = path.name == "__init__.py"
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")[: len(module.split(".")) - node.level + (1 if is_pkg else 0)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            names.append((node.lineno, target))
            names += [(node.lineno, f"{target}.{a.name}") for a in node.names if target in ("etgoa",)]
    return names


def allowed(name: str, rules: tuple[str, ...]) -> bool:
    if name.split(".")[0] not in OURS:
        return True
    if name == "etgoa":  # the namespace package itself holds no code
        return True
    return any(name == r or name.startswith(r + ".") for r in rules)


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_every_import_statement_stays_inside_the_boundary(package):
    bad = []
    for module, path in modules_of(package):
        for line, name in imported_names(path, module):
            if not allowed(name, ALLOWED[package]):
                bad.append(f"{path.relative_to(ROOT)}:{line}: imports {name}")
    assert not bad, "\n".join(bad)


BLOCKER = """
import importlib.abc, sys
FORBIDDEN = {forbidden!r}
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if any(name == f or name.startswith(f + ".") for f in FORBIDDEN):
            raise ImportError(f"{{name}} is outside the boundary")
        return None
sys.meta_path.insert(0, Block())
import importlib
for m in {modules!r}:
    importlib.import_module(m)
print("imported", len({modules!r}))
"""


@pytest.mark.parametrize("package", ["companion", "sitl_sim", "etgoa.model", "etgoa.mavlink"])
def test_every_module_imports_with_the_rest_of_the_project_blocked(package):
    forbidden = ["companion", "sitl_sim", "bench", "tests", "mission_specs", "etgoa.experiments",
                 "etgoa.commands", "etgoa.cli", "etgoa.processes", "etgoa.feed_view", "etgoa.dashboard"]
    forbidden = [f for f in forbidden if not allowed(f, ALLOWED[package])]
    if package in ("etgoa.model", "etgoa.mavlink"):
        forbidden += [s for s in SHARED if s != package]
    modules = [m for m, _ in modules_of(package) if not m.endswith("__main__")]
    code = BLOCKER.format(forbidden=forbidden, modules=modules)
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert f"imported {len(modules)}" in out.stdout


def test_the_rule_catches_a_forbidden_import(tmp_path):
    """The static check itself can fail: a companion module importing the simulator is caught."""
    f = tmp_path / "agent.py"
    f.write_text("def f():\n    from sitl_sim.world import DeliveryWorld\n")
    names = imported_names(f, "companion.agent")
    assert not all(allowed(n, ALLOWED["companion"]) for _, n in names)
