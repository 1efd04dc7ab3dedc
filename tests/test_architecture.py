"""The package's layers: no import cycles (function-level imports included), no upward imports, and every
document a file cites exists in the repository."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "osdbench"

#: each subpackage's layer (docs/design.md): a module may import only from its own package or a lower layer
LAYERS = {
    "plumbing": 0,
    "core": 1,
    "speed": 2,
    "simulators": 3,
    "filters": 3,
    "method": 4,
    "data": 4,
    "training": 5,
    "jobs": 6,
    "cli": 7,
}


def module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imports_of(path: Path, modules: set[str], root: Path = ROOT) -> set[str]:
    """The osdbench modules ``path`` imports anywhere in its body (``from a import b`` counts as a.b when b
    is a module, else as a)."""
    name = module_name(path, root)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            for a in node.names:
                found.add(f"{target}.{a.name}" if f"{target}.{a.name}" in modules else target)
    return {m for m in found if m in modules and m != name}


def graph() -> dict[str, set[str]]:
    files = [p for p in PACKAGE.rglob("*.py")]
    modules = {module_name(p) for p in files}
    return {module_name(p): imports_of(p, modules) for p in files}


def layer(module: str) -> tuple[str, int] | None:
    parts = module.split(".")
    if len(parts) < 2:
        return None  # osdbench/__init__.py (a version string)
    return parts[1], LAYERS[parts[1]]


def test_every_subpackage_has_a_layer():
    for p in PACKAGE.iterdir():
        if p.is_dir() and (p / "__init__.py").exists() and p.name != "configs":
            assert p.name in LAYERS, f"osdbench/{p.name}/ has no layer in tests/test_architecture.py (and docs)"


def test_no_upward_or_sideways_imports():
    bad = []
    for src, deps in graph().items():
        here = layer(src)
        for dst in deps:
            there = layer(dst)
            if here is None or there is None or here[0] == there[0]:
                continue
            if there[1] >= here[1]:
                bad.append(f"{src} ({here[0]}, layer {here[1]}) imports {dst} ({there[0]}, layer {there[1]})")
    assert not bad, "\n".join(bad)


def test_no_import_cycles():
    g = graph()
    index, low, stack, on_stack, cycles = {}, {}, [], set(), []

    def visit(v):  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in g[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in g:
        if v not in index:
            visit(v)
    assert not cycles, f"import cycles: {cycles}"


def test_the_checker_sees_a_cycle(tmp_path):
    """The cycle and layer rules are live: a function-level import from core into jobs is found."""
    src = (PACKAGE / "core" / "state.py").read_text()
    modules = set(graph())
    fake = tmp_path / "osdbench" / "core"
    fake.mkdir(parents=True)
    (fake / "state.py").write_text(src + "\n\ndef _f():\n    from osdbench.jobs import sweep\n")
    deps = imports_of(fake / "state.py", modules, root=tmp_path)
    assert "osdbench.jobs.sweep" in deps


#: a cited document: docs/....md, a top-level *.md, or reports/....md, written in code, configs or docs
_CITED = re.compile(r"(?<![\w./-])((?:docs|reports)/[\w./-]+\.md|[A-Z][A-Z_]+\.md)")


def _sources():
    for pattern in ("osdbench/**/*.py", "tests/*.py", "tools/*.py", "configs/**/*.yaml", "docs/*.md", "*.md"):
        for path in ROOT.glob(pattern):
            if path.name != "test_architecture.py":  # its examples of the pattern are not citations
                yield path


def test_every_cited_document_exists():
    missing = []
    for path in _sources():
        for m in _CITED.finditer(path.read_text(errors="replace")):
            cited = m.group(1).rstrip(".")
            candidates = [ROOT / cited, path.parent / cited]
            if not any(c.exists() for c in candidates):
                missing.append(f"{path.relative_to(ROOT)} cites {cited}")
    assert not missing, "\n".join(sorted(set(missing)))


@pytest.mark.parametrize("text, cited", [("see docs/design.md §4", "docs/design.md"),
                                         ("(DESIGN.md §3)", "DESIGN.md"), ("reports/parity.md.", "reports/parity.md")])
def test_the_citation_pattern_finds_documents(text, cited):
    assert [m.group(1).rstrip(".") for m in _CITED.finditer(text)] == [cited]
