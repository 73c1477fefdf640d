"""docs/architecture.md names only what exists: every file of its module tree, every dotted
name in backticks, and every name it lists as a module's stable API."""
import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOC = (ROOT / "docs" / "architecture.md").read_text()


def _tree_files():
    """(path, line) of every .py/.c/.h file the module tree names, resolved against its folder."""
    block = DOC.split("```", 2)[1]
    folder, out = Path("."), []
    for line in block.splitlines():
        if not line.strip():
            continue
        if not line.startswith(" "):
            head = line.split()[0]
            folder = Path(head) if head.endswith("/") else Path(".")
            names = [head] if not head.endswith("/") else []
        else:
            names = []
        names += re.findall(r"(?<![\w/.])([\w/]+\.(?:py|c|h))(/\.h)?\b", line)
        for n in names:
            stem, h = (n, "") if isinstance(n, str) else n
            for f in [stem] + ([stem[:-2] + ".h"] if h else []):
                out.append((f if "/" in f else str(folder / f), line.strip()))
    return out


def _lookup(parts):
    """The object parts names: the longest importable module prefix, then attributes."""
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:]:
            if attr.endswith("*"):
                if not any(name.startswith(attr[:-1]) for name in dir(obj)):
                    raise AttributeError(".".join(parts))
                return obj
            obj = getattr(obj, attr)
        return obj
    raise ImportError(".".join(parts))


def _resolve(dotted: str):
    """The object a dotted name means: in harness or fmu_src (`frequency.analyze` is
    harness.frequency.analyze), else a library's (`subprocess.run`)."""
    parts = dotted.split(".")
    tops = [[]] if parts[0] in ("harness", "fmu_src") else [["harness"], ["fmu_src"], []]
    for top in tops:
        try:
            return _lookup(top + parts)
        except (ImportError, AttributeError):
            continue
    raise AttributeError(dotted)


def test_the_tree_names_files_that_exist():
    files = _tree_files()
    assert len(files) > 50, "the module tree was not found in docs/architecture.md"
    missing = [f"{f} ({line})" for f, line in files if not (ROOT / f).is_file()]
    assert not missing, missing


def test_every_module_of_the_packages_is_in_the_tree():
    named = {f for f, _ in _tree_files()}
    actual = {str(p.relative_to(ROOT)) for top in ("harness", "fmu_src")
              for p in (ROOT / top).rglob("*") if p.suffix in (".py", ".c", ".h") and "__pycache__" not in p.parts
              and p.relative_to(ROOT).parts[1:] != ("__init__.py",)}
    assert not actual - named, sorted(actual - named)


DOTTED = sorted(set(re.findall(r"`((?:[a-z_][a-z0-9_]*\.)+[A-Za-z_][A-Za-z0-9_]*\*?)`", DOC)) - {"build_fmu.py"})


@pytest.mark.parametrize("dotted", [d for d in DOTTED if not d.endswith((".py", ".c", ".h", ".md"))])
def test_a_dotted_name_exists(dotted):
    assert _resolve(dotted) is not None


def test_the_stable_names_exist():
    lists = re.findall(r"`(harness[\w.]*)` \(([^)]*)\)", DOC)
    assert len(lists) >= 5
    checked = 0
    for module, names in lists:
        mod = importlib.import_module(module)
        for name in re.findall(r"`(\w+)`", names):
            assert hasattr(mod, name), f"{module}.{name}"
            checked += 1
    assert checked >= 12
