"""The package's import structure: no import cycle, and no import from a higher layer.

The layer order is docs/architecture.md's section *Layers* (read from there, so the document and
the check cannot drift apart). Every import counts, also one inside a function or under
TYPE_CHECKING: a lazy import keeps a cycle out of import time, not out of the design.
"""

from __future__ import annotations

import ast
import functools
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "core" / "bimadapt"

@functools.cache
def _modules() -> dict[str, Path]:
    out = {}
    for p in sorted(PACKAGE.rglob("*.py")):
        parts = list(p.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = p
    return out


@functools.cache
def _package_imports() -> dict[str, set[str]]:
    """The package's import graph, parsed once per test session."""
    return _imports(_modules())


def _imports(mods: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the bimadapt modules it imports (the longest existing module of each name)."""

    def resolve(name: str) -> str:
        while name not in mods:
            name = name.rpartition(".")[0]
        return name

    edges: dict[str, set[str]] = {}
    for m, p in mods.items():
        pkg = m if p.name == "__init__.py" else m.rpartition(".")[0]
        found = set()
        for node in ast.walk(ast.parse(p.read_text(), str(p))):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                names = [f"{mod}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            for n in names:
                if n == "bimadapt" or n.startswith("bimadapt."):
                    t = resolve(n)
                    if t != m and not m.startswith(t + "."):  # a package's own __init__ is not an import of it
                        found.add(t)
        edges[m] = found
    return edges


def _layers() -> list[list[str]]:
    text = (ROOT / "docs" / "architecture.md").read_text()
    sec = text.split("## Layers", 1)[1].split("\n## ", 1)[0]
    layers = [re.findall(r"`([\w.]+)`", line.split(". ", 1)[1]) for line in sec.splitlines() if re.match(r"\d+\. ", line)]
    assert layers, "docs/architecture.md: the section Layers lists no layer"
    return layers


def _layer_of(mods, layers) -> dict[str, int]:
    names = {("bimadapt" if n == "bimadapt" else f"bimadapt.{n}"): i for i, row in enumerate(layers) for n in row}
    out = {}
    for m in mods:
        k = m
        while k not in names and "." in k:
            k = k.rpartition(".")[0]
        if k in names and (k != "bimadapt" or m == "bimadapt" or m.count(".") == 1 and m in names):
            out[m] = names[k]
    return out


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]
    for root in sorted(edges):
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(edges.get(w, ())))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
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
    return out


def test_every_module_has_a_layer():
    mods = _modules()
    placed = _layer_of(mods, _layers())
    missing = sorted(m for m in mods if m not in placed)
    assert not missing, f"modules in no layer of docs/architecture.md (section Layers): {missing}"


def test_no_upward_import():
    mods = _modules()
    layer = _layer_of(mods, _layers())
    edges = _package_imports()
    upward = sorted(f"{m} (layer {layer[m] + 1}) imports {t} (layer {layer[t] + 1})"
                    for m, ts in edges.items() for t in ts if m in layer and t in layer and layer[t] > layer[m])
    assert not upward, "imports from a higher layer:\n" + "\n".join(upward)


def test_no_import_cycle():
    cycles = _cycles(_package_imports())
    assert not cycles, f"import cycles: {cycles}"


def test_the_checks_can_fail():
    """The cycle finder and the layer lookup on made-up graphs (so a passing check means something)."""
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []
    layer = _layer_of({"bimadapt": 0, "bimadapt.errors": 0, "bimadapt.model.validate": 0, "bimadapt.model.ifc": 0,
                       "bimadapt.pipeline": 0, "bimadapt.nowhere": 0},
                      [["bimadapt", "errors"], ["model"], ["model.validate"], ["pipeline"]])
    assert layer == {"bimadapt": 0, "bimadapt.errors": 0, "bimadapt.model.ifc": 1, "bimadapt.model.validate": 2,
                     "bimadapt.pipeline": 3}
