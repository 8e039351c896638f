"""The modules of etgoa_msgs.mavlink import one another without a circle: each transport needs
only what lies below it, and the one module that picks a transport by URL (open_link) sits on top.

Every import statement counts, also those inside functions: a circle hidden in a function is
still a circle, only one that bites later.
"""
from __future__ import annotations

import ast

from tests.support import ROOT

PACKAGE = "etgoa_msgs.mavlink"
BASE = ROOT / "etgoa_msgs" / "mavlink"
MODULES = {f"{PACKAGE}.{f.stem}": f for f in BASE.glob("*.py") if f.stem != "__init__"}


def imports_of(path) -> set[str]:
    """The modules of this package `path` imports (`from etgoa_msgs.mavlink import etgoa` included)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            out.add(node.module)
            out |= {f"{node.module}.{a.name}" for a in node.names}
    return out & MODULES.keys()


def graph() -> dict[str, set[str]]:
    return {m: imports_of(f) for m, f in MODULES.items()}


def circle(g: dict[str, set[str]]) -> list[str] | None:
    """One import circle of `g` (its modules in order), or None when there is none."""
    done, path = set(), []

    def visit(m):
        if m in path:
            return path[path.index(m):] + [m]
        if m in done:
            return None
        path.append(m)
        for n in sorted(g.get(m, ())):
            found = visit(n)
            if found:
                return found
        path.pop()
        done.add(m)
        return None

    for m in sorted(g):
        found = visit(m)
        if found:
            return found
    return None


def test_the_link_modules_import_without_a_circle():
    assert circle(graph()) is None, " -> ".join(circle(graph()))


def test_the_transports_never_import_the_module_that_picks_them():
    g = graph()
    opener = f"{PACKAGE}.open_link"
    assert g[opener] >= {f"{PACKAGE}.links", f"{PACKAGE}.stream_links"}
    assert not [m for m, deps in g.items() if opener in deps]
    assert f"{PACKAGE}.stream_links" not in g[f"{PACKAGE}.links"]


def test_the_check_finds_a_circle_when_there_is_one():
    g = graph()
    g[f"{PACKAGE}.links"] = g[f"{PACKAGE}.links"] | {f"{PACKAGE}.stream_links"}  # the old lazy import
    assert circle(g) is not None
    assert circle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
    assert circle({"a": {"b"}, "b": {"a"}}) == ["a", "b", "a"]
