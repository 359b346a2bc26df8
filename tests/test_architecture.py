"""The shape of the house, read from the source with ``ast``: packages import one way, no import circles (function-local
imports included), function-local imports only for heavy optional libraries, no private name imported across
modules, no module over 500 lines."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("measurement", "scenarios", "tracking")
MAX_LINES = 500

LAZY_ALLOWED = ("rerun", "matplotlib", "dask", "distributed", "tqdm", "psutil", "fcntl", "optiland", "rayoptics",
                "xarray", "pyarrow", "yaml", "jsonschema", "shlex", "inspect", "subprocess", "shutil", "resource",
                "signal")
"""Top-level names a function may import locally: heavy or optional libraries (and a few stdlib modules used only
on one rare path)."""

LAYERS = {"scenarios": set(), "measurement": set(), "tracking": {"scenarios", "measurement"}}
"""Which project packages each package may import: scenarios and measurement never import each other or tracking."""


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


MODULES = _modules()


def _imports(name: str, path: Path):
    """(target module, imported names, function-local?, line) of every project import in a module."""
    tree = ast.parse(path.read_text(), filename=str(path))
    is_pkg = path.name == "__init__.py"
    package = name if is_pkg else name.rpartition(".")[0]
    local_nodes = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for sub in ast.walk(node):
                if isinstance(sub, (ast.Import, ast.ImportFrom)):
                    local_nodes.add(id(sub))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, (), id(node) in local_nodes, node.lineno
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([base] if base else []))
            yield base, tuple(a.name for a in node.names), id(node) in local_nodes, node.lineno


def _resolve(target: str) -> str | None:
    while target and target not in MODULES:
        target = target.rpartition(".")[0]
    return target or None


def _graph() -> dict[str, set[str]]:
    graph = {m: set() for m in MODULES}
    for name, path in MODULES.items():
        for target, names, _, _ in _imports(name, path):
            for t in [target] + [f"{target}.{n}" for n in names]:
                mod = _resolve(t)
                if mod and mod != name and not MODULES[mod].name == "__init__.py":
                    graph[name].add(mod)
    return graph


def _cycles(graph):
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


def test_no_import_circles():
    cycles = _cycles(_graph())
    assert not cycles, "import circles: " + "; ".join(" <-> ".join(c) for c in cycles)


def test_packages_import_one_way():
    bad = []
    for name, path in MODULES.items():
        pkg = name.split(".")[0]
        for target, _, _, line in _imports(name, path):
            top = target.split(".")[0]
            if top in PACKAGES and top != pkg and top not in LAYERS[pkg]:
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {target}")
    assert not bad, "\n".join(bad)


def test_function_local_imports_only_for_heavy_optional_libraries():
    bad = []
    for name, path in MODULES.items():
        for target, _, local, line in _imports(name, path):
            if local and target.split(".")[0] not in LAZY_ALLOWED:
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {target} inside a function")
    assert not bad, "\n".join(bad)


def test_private_names_stay_private():
    bad = []
    for name, path in MODULES.items():
        for target, names, _, line in _imports(name, path):
            if target.split(".")[0] in PACKAGES:
                for n in names:
                    if n.startswith("_") and not n.startswith("__"):
                        bad.append(f"{path.relative_to(ROOT)}:{line} imports {target}.{n}")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("name", sorted(MODULES))
def test_module_size(name):
    n = len(MODULES[name].read_text().splitlines())
    assert n <= MAX_LINES, f"{MODULES[name].relative_to(ROOT)} has {n} lines (at most {MAX_LINES}: one idea a module)"


def test_the_circle_check_finds_a_circle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == [["a", "b", "c"]]


ROLES = ("models", "methods", "filters", "metrics", "studies", "views", "cli", "testing")
"""The roles inside ``tracking``, lowest first (``docs/ARCHITECTURE.md``): a module imports only from its own role or
the roles below it."""

BASE = ("errors", "io", "registry", "console")
"""Modules of ``tracking`` below every role (the exception type, atomic file writing, the registry type, the
terminal streams that survive a closed or non-UTF-8 stdout / stderr); they import no role."""


def _role(module: str) -> str | None:
    """The role of a ``tracking`` module (``"base"`` for :data:`BASE`, ``"root"`` for the package itself)."""
    parts = module.split(".")
    if parts[0] != "tracking":
        return None
    if len(parts) == 1:
        return "root"
    return "base" if parts[1] in BASE else parts[1]


def _rank(role: str) -> int:
    return -1 if role == "base" else ROLES.index(role)


def test_every_tracking_module_has_a_role():
    unknown = sorted(m for m in MODULES if _role(m) not in (None, "root", "base") + ROLES)
    assert not unknown, f"modules of tracking outside the roles {ROLES} and {BASE}: {unknown}"


def _role_violations(modules) -> list[str]:
    bad = []
    for name, path in modules.items():
        role = _role(name)
        if role in (None, "root"):
            continue
        where = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
        for target, names, _, line in _imports(name, path):
            if target == "tracking":
                # the package root holds the lazy public API: only its version, or the plugin on top, read it
                if set(names) <= {"__version__"} and names or role == "testing":
                    continue
                bad.append(f"{where}:{line} ({role}) imports the package root tracking")
                continue
            for t in [target] + [f"{target}.{n}" for n in names]:
                mod = _resolve(t)
                other = _role(mod) if mod else None
                if other in (None, "root"):
                    continue
                if _rank(other) > _rank(role):
                    bad.append(f"{where}:{line} ({role}) imports {mod} ({other})")
    return sorted(set(bad))


def test_roles_import_downwards_only():
    bad = _role_violations(MODULES)
    assert not bad, "imports against the role order " + " ← ".join(ROLES) + ":\n" + "\n".join(bad)


def test_the_role_check_finds_an_upward_import(tmp_path):
    path = tmp_path / "gate.py"
    path.write_text("from tracking.metrics.consistency import nees\nfrom tracking.models.vehicle import NX\n")
    bad = _role_violations({"tracking.filters.gate": path})
    assert len(bad) == 1 and "(filters) imports tracking.metrics.consistency (metrics)" in bad[0]


MAX_TUPLE = 4
"""A function returns at most this many values as a bare tuple; more is a NamedTuple or a dataclass that names them."""

WIDE_TUPLES_PENDING: set[tuple[str, str]] = set()
"""(module, function) pairs allowed a wide tuple while they are being rewritten; each entry must still be an
offender (so the list only shrinks). Empty: the observation models' kernels return lists of named rows."""


def _wide_returns(modules) -> set[tuple[str, str, int, int]]:
    out = set()
    for path in modules:
        tree = ast.parse(path.read_text(), filename=str(path))
        for fn in ast.walk(tree):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for node in ast.walk(fn):
                    if isinstance(node, ast.Return) and isinstance(node.value, ast.Tuple) and \
                            len(node.value.elts) > MAX_TUPLE:
                        where = path.relative_to(ROOT).as_posix() if path.is_relative_to(ROOT) else str(path)
                        out.add((where, fn.name, node.lineno, len(node.value.elts)))
    return out


def test_no_function_returns_a_tuple_of_more_than_four():
    wide = _wide_returns(MODULES.values())
    bad = sorted(w for w in wide if w[:2] not in WIDE_TUPLES_PENDING)
    assert not bad, "\n".join(f"{p}:{line} {fn} returns a tuple of {n}: name them (NamedTuple)"
                              for p, fn, line, n in bad)
    stale = WIDE_TUPLES_PENDING - {w[:2] for w in wide}
    assert not stale, f"no longer returning a wide tuple, remove from WIDE_TUPLES_PENDING: {sorted(stale)}"


def test_the_tuple_check_counts_the_values(tmp_path):
    path = tmp_path / "m.py"
    path.write_text("def f():\n    return 1, 2, 3, 4\n\n\ndef g():\n    return (1, 2, 3, 4, 5)\n")
    assert {(fn, n) for _, fn, _, n in _wide_returns([path])} == {("g", 5)}
