"""The package's import graph: no module imports itself back in a circle, the sub-packages (vlnjax.env, .agents,
.models, .train, .report) form a layered order, and nothing in vlnjax/train imports vlnjax/report (presentation sits
above training). Read from the sources with ``ast`` (function-level imports included), so nothing is imported."""

from __future__ import annotations

import ast
import collections
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _modules() -> dict[str, Path]:
    out = {}
    for p in (REPO / "vlnjax").rglob("*.py"):
        parts = list(p.relative_to(REPO).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def import_graph() -> dict[str, set[str]]:
    """{module: the vlnjax modules it imports}; ``from a.b import c`` counts as a.b.c when that is a module."""
    mods = _modules()
    g: dict[str, set[str]] = collections.defaultdict(set)
    for m, p in mods.items():
        pkg = m if p.name == "__init__.py" else m.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(p.read_text(), str(p))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                    base = ".".join(up) + ("." + base if base else "")
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]
            else:
                continue
            g[m].update(t for t in targets if t in mods and t != m)
    return g


def find_cycle(g: dict[str, set[str]]) -> list[str] | None:
    """One cycle of the directed graph as [a, b, ..., a], or None."""
    color: dict[str, int] = {}
    for start in sorted(g):
        if start in color:
            continue
        stack = [(start, iter(sorted(g.get(start, ()))))]
        path = [start]
        color[start] = 1
        while stack:
            u, it = stack[-1]
            v = next(it, None)
            if v is None:
                color[u] = 2
                stack.pop()
                path.pop()
            elif color.get(v) == 1:
                return path[path.index(v):] + [v]
            elif v not in color:
                color[v] = 1
                path.append(v)
                stack.append((v, iter(sorted(g.get(v, ())))))
    return None


def test_find_cycle_finds_one():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


def test_no_module_import_cycle():
    assert find_cycle(import_graph()) is None


def test_subpackages_are_layered():
    g = collections.defaultdict(set)
    for a, bs in import_graph().items():
        for b in bs:
            sa, sb = ".".join(a.split(".")[:2]), ".".join(b.split(".")[:2])
            if sa != sb and sb != "vlnjax":
                g[sa].add(sb)
    assert find_cycle(g) is None, g
    assert g["vlnjax.env"] <= {"vlnjax.fileio"}, g["vlnjax.env"]


def test_train_does_not_import_report():
    bad = sorted(f"{a} -> {b}" for a, bs in import_graph().items() if a.startswith("vlnjax.train")
                 for b in bs if b.startswith("vlnjax.report"))
    assert not bad, bad


QUIET = """
import sys
import vlnjax.train.train
if "mujoco.mjx" in sys.modules or "mujoco" in sys.modules:
    sys.exit(3)  # a graph-only run loaded MuJoCo
import vlnjax.env.robot.physics  # the robot itself: MJX's missing-Warp notice silenced
"""


def test_importing_training_loads_no_mujoco_and_prints_nothing():
    import os
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-c", QUIET], cwd=REPO, capture_output=True, text=True, timeout=300,
                       env=dict(os.environ, JAX_PLATFORMS="cpu"))
    assert r.returncode == 0, (r.returncode, r.stderr)
    assert r.stdout == "" and r.stderr == "", (r.stdout, r.stderr)
