"""No import cycle in the package: the modules of twin_runtime, twin_numerics, twin_spec,
aeromovel_twin and antistall_twin, read with ``ast`` (every import statement counts, also those
inside functions: a lazy import still makes two modules depend on each other), form a graph
without strongly connected components of more than one module. A module importing its own
package (an ancestor's ``__init__``) is not counted: Python loads the parent first anyway."""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("twin_runtime", "twin_numerics", "twin_spec", "aeromovel_twin", "antistall_twin")


def _modules():
    mods = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
            mods[name.removesuffix(".__init__")] = path
    return mods


def _imports(name, path, mods):
    is_pkg = path.name == "__init__.py"
    targets = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            targets += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_pkg else name.split(".")[:-1]
                base = base[:len(base) - (node.level - 1)]
                prefix = ".".join(base + ([node.module] if node.module else []))
            else:
                prefix = node.module
            targets += [prefix] + [f"{prefix}.{a.name}" for a in node.names]
    deps = set()
    for t in targets:
        while t and t not in mods:
            t = t.rpartition(".")[0]
        if t and t != name and not name.startswith(t + "."):
            deps.add(t)
    return deps


def import_cycles(mods):
    """The strongly connected components (Tarjan) of more than one module, each sorted."""
    graph = {m: _imports(m, p, mods) for m, p in mods.items()}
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


def test_the_package_has_no_import_cycle():
    cycles = import_cycles(_modules())
    assert not cycles, "modules that import each other (directly or round a loop): " + \
        "; ".join(" <-> ".join(c) for c in cycles)


def test_the_cycle_finder_finds_a_lazy_import_cycle(tmp_path, monkeypatch):
    """The checker itself: two modules of a package, one importing the other inside a function."""
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from . import b\n")
    (pkg / "b.py").write_text("def f():\n    from .a import x\n")
    (pkg / "c.py").write_text("import pkg\nfrom pkg import b\n")
    mods = {"pkg": pkg / "__init__.py", "pkg.a": pkg / "a.py", "pkg.b": pkg / "b.py",
            "pkg.c": pkg / "c.py"}
    assert import_cycles(mods) == [["pkg.a", "pkg.b"]]
