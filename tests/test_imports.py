"""The package's import graph has no cycles, function-level imports included, and the simulator
layer imports nothing above it (DESIGN: sim <- env <- algo/curriculum/nn <- checkpoint/registry <-
trainer <- evaluate/export/reproduce <- deploy <- cli)."""

from __future__ import annotations

import ast
from pathlib import Path

import acemsl

ROOT = Path(acemsl.__file__).parent


def _modules() -> dict[str, Path]:
    out = {}
    for p in ROOT.rglob("*.py"):
        parts = p.relative_to(ROOT.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = p
    return out


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for name, path in mods.items():
        for node in ast.walk(ast.parse(path.read_text())):  # every import, at any depth
            targets = []
            if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "acemsl":
                subs = [f"{node.module}.{a.name}" for a in node.names if f"{node.module}.{a.name}" in mods]
                targets = subs if subs and len(subs) == len(node.names) else [node.module, *subs]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names if a.name.split(".")[0] == "acemsl"]
            for t in targets:
                while t not in mods and "." in t:
                    t = t.rsplit(".", 1)[0]
                # a package's own __init__ re-exporting its submodules is not an edge back up
                if t in mods and t != name and not name.startswith(t + "."):
                    graph[name].add(t)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_no_import_cycles():
    assert _cycles(_graph()) == []


def test_the_simulator_imports_nothing_above_it():
    above = ("acemsl.env", "acemsl.algo", "acemsl.trainer", "acemsl.train", "acemsl.registry", "acemsl.checkpoint",
             "acemsl.evaluate", "acemsl.export", "acemsl.deploy", "acemsl.cli")
    bad = {m: sorted(t for t in ts if t.startswith(above)) for m, ts in _graph().items() if m.startswith("acemsl.sim")}
    assert {m: ts for m, ts in bad.items() if ts} == {}


def test_the_graph_sees_function_level_imports():
    # acemsl.trainer imports the Ray collector inside a function: the graph must hold that edge
    assert "acemsl.distributed" in _graph()["acemsl.trainer"]
