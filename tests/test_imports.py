"""No import circle among the project's modules, and imports point one way.

Every import statement counts, also the ones inside functions (a lazy import
hides a circle from the interpreter, not from the design).  The direction is
docs/architecture.md's: fmu_src (what ships inside the FMUs) imports nothing
of harness; harness's core (its top-level modules) imports none of its
subpackages, except the command line, which dispatches to all of them; the
subpackages do not import one another.
"""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("harness", "fmu_src")


def project_modules():
    mods = {"build_fmu": ROOT / "build_fmu.py"}
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            parts = f.relative_to(ROOT).with_suffix("").parts
            mods[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f
    return mods


def import_graph():
    """{module: {imported project module, ...}} from every import statement."""
    mods = project_modules()
    graph = {}
    for name, path in mods.items():
        pkg = name if path.name == "__init__.py" else name.rpartition(".")[0]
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
    assert "harness.simulate" in real["harness.sweep"] and "harness.build" in real["harness.fmu_file"]
    assert "harness.sweep.study" in real["harness.sweep"]                # a package's own submodule
    assert "fmu_src.truckcab_model" in real["fmu_src.truckcab_fmu"]      # a bare sibling import


def test_no_import_circle():
    g = import_graph()
    assert cycles(g) == []


# modules that keep a path users scripted against: each is the moved module itself (sys.modules)
ALIASES = {"harness.road": "fmu_src.road_profiles", "harness.study": "harness.sweep.study",
           "harness.sweep_plots": "harness.sweep.plots", "harness.ssp": "harness.active.ssp"}
# the top of the graph: it dispatches to every part
TOP = {"harness.cli", "build_fmu"}


def subpackage(module):
    """The harness subpackage a module belongs to (harness.paper, ...), or None for the core."""
    parts = module.split(".")
    if parts[0] != "harness" or len(parts) < 2:
        return None
    sub = ".".join(parts[:2])
    return sub if (ROOT / "harness" / parts[1]).is_dir() else None


def test_fmu_src_imports_nothing_of_harness():
    g = import_graph()
    offenders = {m: sorted(t for t in ts if not t.startswith("fmu_src")) for m, ts in g.items()
                 if m.startswith("fmu_src")}
    assert {m: t for m, t in offenders.items() if t} == {}


def test_core_imports_no_subpackage_and_subpackages_not_each_other():
    g = import_graph()
    bad = []
    for m, ts in g.items():
        if m in TOP or m in ALIASES:
            continue
        home = subpackage(m)
        for t in ts:
            there = subpackage(t)
            if there is not None and there != home:
                bad.append(f"{m} -> {t}")
    assert bad == []


def test_the_direction_check_sees_a_wrong_arrow():
    assert subpackage("harness.paper.nonlinear") == "harness.paper"
    assert subpackage("harness.frequency") is None and subpackage("fmu_src.truckcab_model") is None
    g = import_graph()
    assert "harness.active.cosim" in g["harness.active"]          # an arrow inside a subpackage
    assert "harness.paper.reproduce" in g["harness.cli"]          # the command line reaches every part


def test_aliases_are_the_moved_modules():
    import importlib
    for old, new in ALIASES.items():
        assert importlib.import_module(old) is importlib.import_module(new)


def test_every_package_is_installed():
    """A wheel (not only an editable install) carries every subpackage: pyproject's find
    patterns match each folder with an __init__.py."""
    import sys
    from setuptools import find_packages
    if sys.version_info >= (3, 11):
        import tomllib
    else:                                   # pragma: no cover
        import tomli as tomllib
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]["find"]
    found = set(find_packages(str(ROOT), include=cfg["include"]))
    packages = {".".join(p.parent.relative_to(ROOT).parts) for pkg in PACKAGES
                for p in (ROOT / pkg).rglob("__init__.py")}
    assert packages and packages <= found
