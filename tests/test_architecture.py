"""The package's import graph: no cycles between jaxnav's modules (imports inside functions
count too), the library never imports the command line, and no module imports another one's
private names."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent / "jaxnav"


def _modules() -> dict[str, Path]:
    mods = {}
    for p in ROOT.rglob("*.py"):
        parts = p.relative_to(ROOT.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        mods[name] = p
    return mods


def _imports(name: str, path: Path, mods) -> list[tuple[str, str]]:
    """``(module, imported name or "")`` for every import of a jaxnav module in ``path``."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(a.name, "") for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            for a in node.names:
                sub = f"{base}.{a.name}"
                out.append((sub, "") if sub in mods else (base, a.name))
    return [(m, n) for m, n in out if m.split(".")[0] == "jaxnav"]


def _graph():
    mods = _modules()
    graph = {m: set() for m in mods}
    private = []
    for m, p in mods.items():
        for target, imported in _imports(m, p, mods):
            while target not in mods:
                target = target.rpartition(".")[0]
            if target != m:
                graph[m].add(target)
            if imported.startswith("_") and not imported.startswith("__") and target != m:
                private.append(f"{m} imports {target}.{imported}")
    return graph, private


def _cycles(graph) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, comps, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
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
                comps.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return comps


def test_the_walk_sees_the_package():
    graph, _ = _graph()
    assert {"jaxnav.cli", "jaxnav.sim.step", "jaxnav.pipelines.registry"} <= set(graph)
    assert "jaxnav.sim.driver" in graph["jaxnav.sim.api"]
    assert "jaxnav.pipelines" in graph["jaxnav.sim.api"]


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles():
    graph, _ = _graph()
    assert _cycles(graph) == []


def test_the_library_does_not_import_the_command_line():
    graph, _ = _graph()
    assert [m for m, deps in graph.items() if "jaxnav.cli" in deps] == []


def test_no_private_names_imported_across_modules():
    _, private = _graph()
    assert private == []
