"""The package's shape: largest modules and functions, and its intra-package import graph.

    python3 benchmarks/code_shape.py [--top N]

Prints the N largest modules (lines) and functions (lines from ``def`` to the last line
of the body), then every intra-package import edge between layers, any import cycle
between modules, and any upward arrow between the three layers: the library
(scenario, results, isjc/, flight/, mavlink/, evaluation/, ...), the engine the commands
and the API share (``isjc_cosim.engine``: flight cache, sources, staging, executors,
store, sweep) and the application layer (``isjc_cosim.app``, ``cli`` and the public
facades ``api``, ``testing``, ``pytest_plugin``).  The library imports neither of the
others, the engine not the application layer.  Exits 1 when there is a cycle or an
upward arrow.
"""

from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "isjc_cosim"
#: the application layer and the public facades above it (they call the commands' parts)
APP = ("isjc_cosim.app", "isjc_cosim.cli", "isjc_cosim.api", "isjc_cosim.testing",
       "isjc_cosim.pytest_plugin")
#: the engine: below the application layer, above the library
ENGINE = ("isjc_cosim.engine",)
#: generator scripts shipped beside the package data: they may call the commands
SCRIPTS = ("isjc_cosim.data",)


def modules() -> dict[str, Path]:
    out = {}
    for p in sorted(ROOT.rglob("*.py")):
        rel = p.relative_to(ROOT.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def imports(name: str, path: Path, known: set[str]) -> set[str]:
    """Intra-package modules ``name`` imports (module level and inside functions)."""
    tree = ast.parse(path.read_text())
    pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[:len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            subs = [f"{mod}.{a.name}" for a in node.names]
            # ``from pkg import module`` depends on the module, not on the package
            targets = subs if all(t in known for t in subs) else [mod] + subs
        else:
            continue
        for t in targets:
            while t and t not in known:
                t = t.rpartition(".")[0]
            if t and t != name and t.startswith("isjc_cosim"):
                found.add(t)
    return found


def is_app(mod: str, layer=APP) -> bool:
    return any(mod == a or mod.startswith(a + ".") for a in layer)


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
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

    sys.setrecursionlimit(10000)
    for v in graph:
        if v not in index:
            visit(v)
    return out


def functions(path: Path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield node.name, node.lineno, node.end_lineno - node.lineno + 1


def import_graph(mods: dict[str, Path] | None = None) -> dict[str, set[str]]:
    """Module -> the intra-package modules it imports."""
    mods = modules() if mods is None else mods
    known = set(mods)
    graph = {n: set(imports(n, p, known)) for n, p in mods.items()}
    for n, deps in graph.items():
        # importing pkg.sub runs pkg/__init__.py first: a package that re-exports its
        # submodules closes a cycle with any of them that imports its importer
        for m in list(deps):
            parts = m.split(".")
            for i in range(2, len(parts)):
                parent = ".".join(parts[:i])
                if parent in known and parent != n and not n.startswith(parent + "."):
                    deps.add(parent)
    return graph


def layer(mod: str) -> int:
    """0 library, 1 engine, 2 application layer."""
    return 2 if is_app(mod) else 1 if is_app(mod, ENGINE) else 0


def upward_arrows(graph: dict[str, set[str]]) -> list[tuple[str, str]]:
    """Imports of a higher layer: a library module importing the engine or the
    application layer, the engine importing the application layer (scripts beside the
    data may)."""
    return sorted((a, b) for a, deps in graph.items() for b in deps
                  if not is_app(a, SCRIPTS) and layer(b) > layer(a))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--top", type=int, default=10)
    args = ap.parse_args()
    mods = modules()
    known = set(mods)
    sizes = sorted(((len(p.read_text().splitlines()), n) for n, p in mods.items()), reverse=True)
    print(f"largest modules (of {len(mods)}):")
    for lines, n in sizes[:args.top]:
        print(f"  {lines:5d}  {n}")
    funcs = sorted(((ln, f"{n}.{f}:{line}") for n, p in mods.items()
                    for f, line, ln in functions(p)), reverse=True)
    print("largest functions:")
    for ln, f in funcs[:args.top]:
        print(f"  {ln:5d}  {f}")
    graph = import_graph(mods)
    up = upward_arrows(graph)
    app_edges = sorted((a, b) for a, deps in graph.items() for b in deps if is_app(a) and not is_app(b))
    print(f"app -> library imports ({len(app_edges)}):")
    for a in sorted({a for a, _ in app_edges}):
        short = [b.removeprefix("isjc_cosim.") or "isjc_cosim" for x, b in app_edges if x == a]
        print(f"  {a.removeprefix('isjc_cosim.')} -> {', '.join(short)}")
    print(f"upward arrows library -> app ({len(up)}):   (library -> engine, app; engine -> app)")
    for a, b in up:
        print(f"  {a} -> {b}")
    cyc = cycles(graph)
    print(f"import cycles ({len(cyc)}):")
    for c in cyc:
        print("  " + " <-> ".join(c))
    return 1 if (up or cyc) else 0


if __name__ == "__main__":
    raise SystemExit(main())
