"""No import circle among the project's modules.

Every import statement counts, also the ones inside functions (a lazy import
hides a circle from the interpreter, not from the design).
"""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("harness", "fmu_src")


def project_modules():
    mods = {"build_fmu": ROOT / "build_fmu.py"}
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).glob("*.py")):
            mods[pkg if f.stem == "__init__" else f"{pkg}.{f.stem}"] = f
    return mods


def import_graph():
    """{module: {imported project module, ...}} from every import statement."""
    mods = project_modules()
    graph = {}
    for name, path in mods.items():
        pkg = name.rpartition(".")[0]
        targets = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                cands = [[a.name] for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    base = ".".join(name.split(".")[:-node.level] + ([base] if base else []))
                cands = [[f"{base}.{a.name}", base] for a in node.names]
            else:
                continue
            for options in cands:
                for c in options:
                    # the FMU sources import their siblings by bare name (pythonfmu packs them flat)
                    hit = c if c in mods else (f"{pkg}.{c}" if pkg and f"{pkg}.{c}" in mods else None)
                    if hit:
                        if hit != name:
                            targets.add(hit)
                        break
        graph[name] = targets
    return graph


def cycles(graph):
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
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


def test_the_walker_sees_a_circle():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(g) == [["a", "b", "c"]]
    real = import_graph()
    assert "harness.simulate" in real["harness.sweep"] and "build_fmu" in real["harness.simulate"]
    assert "fmu_src.truckcab_model" in real["fmu_src.truckcab_fmu"]      # a bare sibling import


def test_no_import_circle():
    g = import_graph()
    assert cycles(g) == []
