"""The house as structure: one package per floor, and a package imports only the floors below it.

    floor 0  mission_specs, etgoa_msgs   the shared contract: what a mission is, how the parts talk
    floor 1  companion, sitl_sim         the onboard agent and the vehicle; never each other
    floor 2  etgoa                       the tools: the `etgoa` command, experiments, ground station, dashboard
    floor 3  bench                       benchmarks over everything

Packages on one floor never import each other: that is what keeps the truth (the simulator) out of
the agent, and what lets the companion install and run on a vehicle without the simulator or the
tools. Checked two ways: statically, every import statement of a package (also those inside
functions) must name its own package or a lower floor; at run time, every module imports in a fresh
interpreter in which every other package of ours cannot be imported at all.
"""
from __future__ import annotations

import ast
import subprocess
import sys

import pytest

from tests.support import ROOT

FLOORS = {"mission_specs": 0, "etgoa_msgs": 0, "companion": 1, "sitl_sim": 1, "etgoa": 2, "bench": 3}
OURS = (*FLOORS, "tests")


def allowed_for(package: str) -> tuple[str, ...]:
    """The packages of ours `package` may import: itself and every package on a lower floor."""
    return (package, *(p for p, f in FLOORS.items() if f < FLOORS[package]))


def modules_of(package: str) -> list[tuple[str, object]]:
    base = ROOT / package
    out = []
    for f in sorted(base.rglob("*.py")):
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
    return names


def allowed(name: str, rules: tuple[str, ...]) -> bool:
    top = name.split(".")[0]
    return top not in OURS or top in rules


def violations(package: str) -> list[str]:
    bad = []
    for module, path in modules_of(package):
        for line, name in imported_names(path, module):
            if not allowed(name, allowed_for(package)):
                bad.append(f"{path.relative_to(ROOT)}:{line}: imports {name} (floor {FLOORS.get(name.split('.')[0], '-')}"
                           f" from floor {FLOORS[package]})")
    return bad


@pytest.mark.parametrize("package", sorted(FLOORS))
def test_every_import_statement_names_a_lower_floor(package):
    bad = violations(package)
    assert not bad, "\n".join(bad)


def test_every_package_of_ours_has_a_floor():
    """A new top-level package must be placed in the house before it can be imported by anything."""
    tops = {p.name for p in ROOT.iterdir() if (p / "__init__.py").exists()}
    assert tops == set(OURS), f"packages without a floor: {sorted(tops - set(OURS))}"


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


@pytest.mark.parametrize("package", ["mission_specs", "etgoa_msgs", "companion", "sitl_sim", "etgoa"])
def test_every_module_imports_with_the_floors_above_and_beside_blocked(package):
    forbidden = [p for p in OURS if p not in allowed_for(package)]
    modules = [m for m, _ in modules_of(package) if not m.endswith("__main__")]
    code = BLOCKER.format(forbidden=forbidden, modules=modules)
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stderr[-2000:]
    assert f"imported {len(modules)}" in out.stdout


@pytest.mark.parametrize("package,planted", [
    ("companion", "from sitl_sim.world import DeliveryWorld"),  # the truth leaking into the agent
    ("sitl_sim", "import companion.core"),  # the simulator leaning on the product it tests
    ("mission_specs", "from etgoa_msgs.mavlink import links"),  # one ground-floor package on the other
    ("etgoa_msgs", "from companion import feed"),  # the wire contract inside the agent
    ("companion", "from etgoa.experiments import runner"),  # a floor importing the tools above it
])
def test_the_rule_catches_a_planted_violation(tmp_path, package, planted):
    """The static check can fail: a module importing sideways or upward, also inside a function, is caught."""
    f = tmp_path / "planted.py"
    f.write_text(f"def f():\n    {planted}\n")
    names = imported_names(f, f"{package}.planted")
    assert not all(allowed(n, allowed_for(package)) for _, n in names)
