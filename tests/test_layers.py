"""The layers import one way only, with no circles — function-level imports included.

The graph is read from the source (``ast``), not from what happens to be imported at run time,
so an import hidden inside a function counts like one at the top of a module.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("analysis", "flapenv", "controllers")

# layer rank: a module may import modules of its own rank or lower, never higher
LAYERS = [
    ("analysis", 0),
    ("flapenv.checks", 1), ("flapenv.jsonio", 1), ("flapenv.cycles", 1), ("flapenv.registry", 1),
    ("flapenv.trim", 1),  # deprecated alias of flapenv.cycles
    ("flapenv.models", 2),
    ("flapenv.studies", 3), ("flapenv.trimming", 3), ("flapenv.reproduce", 3),
    ("flapenv.analyses", 3),  # deprecated alias of flapenv.studies
    ("flapenv.envs", 4), ("flapenv", 4),  # the package itself registers the envs
    ("controllers", 5),
]


def rank(module: str) -> int:
    best = None
    for prefix, r in LAYERS:
        if module == prefix or module.startswith(prefix + "."):
            if best is None or len(prefix) > len(best[0]):
                best = (prefix, r)
    assert best is not None, f"{module} is in no layer"
    return best[1]


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def project_imports(path: Path, name: str):
    """(imported module, line) of every project import in ``path``, relative ones resolved."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            # "from pkg import sub" may name a submodule: count the most specific one that exists
            for a in node.names:
                sub = f"{mod}.{a.name}"
                yield (sub if (ROOT / Path(*sub.split("."))).with_suffix(".py").exists()
                       or (ROOT / Path(*sub.split("."))).is_dir() else mod), node.lineno


def graph():
    edges = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            name = module_name(path)
            edges[name] = [(m, line) for m, line in project_imports(path, name)
                           if m.split(".")[0] in PACKAGES]
    return edges


EDGES = graph()


def test_the_graph_covers_the_packages():
    assert any(m.startswith("analysis.") for m in EDGES)
    assert any(m.startswith("flapenv.models") for m in EDGES)
    assert any(m.startswith("controllers.") for m in EDGES)


def test_no_module_imports_a_higher_layer():
    bad = [f"{src}:{line} imports {dst} (layer {rank(dst)} above {rank(src)})"
           for src, deps in EDGES.items() for dst, line in deps
           if rank(dst) > rank(src) and not dst.startswith(src + ".")]
    assert not bad, "\n".join(bad)


def test_analysis_imports_nothing_from_the_project():
    bad = [f"{src}:{line} imports {dst}" for src, deps in EDGES.items() if src.startswith("analysis")
           for dst, line in deps if not dst.startswith("analysis")]
    assert not bad, "\n".join(bad)


def test_no_import_circles():
    known = set(EDGES)

    def target(m):  # the module file an import resolves to
        while m and m not in known:
            m = m.rpartition(".")[0]
        return m

    adj = {src: sorted({target(d) for d, _ in deps if target(d) and target(d) != src}) for src, deps in EDGES.items()}
    # a package __init__ that re-exports its children is an edge parent -> child only (a
    # child's "from . import sibling" resolves to the sibling, not to the package)
    for src in adj:
        adj[src] = [d for d in adj[src] if not src.startswith(d + ".")]
    state, stack, cycles = {}, [], []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for d in adj.get(n, ()):
            if state.get(d) == 1:
                cycles.append(stack[stack.index(d):] + [d])
            elif d not in state:
                visit(d)
        stack.pop()
        state[n] = 2

    for n in sorted(adj):
        if n not in state:
            visit(n)
    assert not cycles, "import circles:\n" + "\n".join(" -> ".join(c) for c in cycles[:10])


@pytest.mark.parametrize("src", ["flapenv.models", "flapenv.envs"])
def test_physics_and_envs_never_import_controllers(src):
    bad = [f"{s}:{line} imports {d}" for s, deps in EDGES.items() if s.startswith(src)
           for d, line in deps if d.startswith("controllers")]
    assert not bad, "\n".join(bad)
