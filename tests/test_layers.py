"""The import graph of the project's packages: no cycles between files, the layering of
docs/DESIGN.md ("Layers"), JAX only in ``agents`` (and the runner that calls it), SQL only in ``db``.

Every import counts, also those inside functions (a lazy import that hides a cycle is still a
cycle); only ``if TYPE_CHECKING:`` blocks are left out.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("agents", "analysis", "db", "studies", "sweeper")

# sweeper's wings, highest first: a wing imports only wings below it (and its own modules);
# the top-level modules (errors, config, the cli shim, the Python API) sit where the table says
WINGS = ("commands", "show", "stages", "cost", "execution", "state")
MAY_IMPORT = {
    "commands": {"commands", "show", "stages", "cost", "execution", "state", "top"},
    "show": {"show", "execution", "state", "top"},
    "stages": {"stages", "execution", "state", "top"},
    "cost": {"cost", "execution", "state", "top"},
    "execution": {"execution", "state", "top"},
    "state": {"state", "top"},
    "top": {"top"},
}
# the one module of sweeper that calls the JAX trainer (it imports agents' JAX code)
JAX_OK = ("agents.", "sweeper.execution.runner")


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def imports_of(path: Path, name: str) -> set[str]:
    """Every module ``path`` imports (absolute names; relative ones resolved), TYPE_CHECKING left out."""
    tree = ast.parse(path.read_text(), str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set = set()  # names, and (pkg.name, pkg) pairs for ``from pkg import name``

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _type_checking(child):
                for stmt in child.orelse:
                    visit(stmt)
                continue
            if isinstance(child, ast.Import):
                out.update(a.name for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    base = ".".join(
                        package.split(".")[: len(package.split(".")) - child.level + 1]
                        + ([base] if base else [])
                    )
                # ``from pkg import module`` depends on the module; ``from module import name`` on the module
                out.update((f"{base}.{a.name}", base) for a in child.names)
            visit(child)

    visit(tree)
    return out


def project_graph() -> dict[str, set[str]]:
    files = {module_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}
    graph = {}
    for name, path in files.items():
        deps = set()
        for m in imports_of(path, name):
            if isinstance(
                m, tuple
            ):  # (pkg.name, pkg): the submodule where it is one, else the module
                m = m[0] if m[0] in files else m[1]
            if m in files and m != name:
                deps.add(m)
        graph[name] = deps
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def dfs(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in state:
                found = dfs(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = dfs(node)
            if found:
                return found
    return None


def _wing(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "sweeper":
        return None
    if module in (
        "sweeper.cli",
        "sweeper.api",
    ):  # the old entry point, and the Python API: beside the commands
        return "commands"
    return parts[1] if len(parts) >= 2 and parts[1] in WINGS else "top"


@pytest.mark.integration
def test_no_import_cycles_between_the_projects_files():
    cycle = find_cycle(project_graph())
    assert cycle is None, " -> ".join(cycle)


def test_the_cycle_finder_finds_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_sweeper_wings_import_only_downwards():
    bad = []
    for module, deps in project_graph().items():
        wing = _wing(module)
        if wing is None:
            continue
        for dep in deps:
            other = _wing(dep)
            if other is not None and other not in MAY_IMPORT[wing]:
                bad.append(f"{module} ({wing}) imports {dep} ({other})")
    assert not bad, "\n".join(sorted(bad))


@pytest.mark.integration
def test_the_lower_packages_never_import_the_sweeper_or_the_analysis():
    bad = [
        f"{m} imports {d}"
        for m, deps in project_graph().items()
        for d in deps
        if m.split(".")[0] in ("agents", "studies", "db")
        and d.split(".")[0] in ("sweeper", "analysis")
    ]
    bad += [
        f"{m} imports {d}"
        for m, deps in project_graph().items()
        for d in deps
        if m.split(".")[0] == "studies" and d.split(".")[0] in ("agents", "db")
    ]
    assert not bad, "\n".join(bad)


@pytest.mark.integration
@pytest.mark.parametrize(
    "library,allowed",
    [("jax", JAX_OK), ("flax", JAX_OK), ("optax", JAX_OK), ("sqlalchemy", ("db.",))],
)
def test_jax_only_in_agents_and_sql_only_in_db(library, allowed):
    files = {module_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}

    def names(path, name):
        return {m[1] if isinstance(m, tuple) else m for m in imports_of(path, name)}

    bad = [
        name
        for name, path in files.items()
        if any(m == library or m.startswith(library + ".") for m in names(path, name))
        and not (name + ".").startswith(allowed)
        and name not in allowed
    ]
    assert not bad, f"{library} imported by {bad}"


def test_the_python_api_never_prints():
    """``sweeper.api`` reports through return values and ``warnings``: no print, no console of the commands."""
    path = ROOT / "sweeper" / "api.py"
    tree = ast.parse(path.read_text(), str(path))
    prints = [
        n.lineno
        for n in ast.walk(tree)
        if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id == "print"
    ]
    assert not prints, f"print() in sweeper/api.py at lines {prints}"
    streams = [
        n.lineno
        for n in ast.walk(tree)
        if isinstance(n, ast.Attribute) and n.attr in ("stdout", "stderr")
    ]
    assert not streams, f"sys.stdout / sys.stderr in sweeper/api.py at lines {streams}"
    consoles = sorted(
        m
        for m in imports_of(path, "sweeper.api")
        if not isinstance(m, tuple) and m.startswith("sweeper.show.console")
    )
    consoles += sorted(
        m[0]
        for m in imports_of(path, "sweeper.api")
        if isinstance(m, tuple) and m[0].startswith("sweeper.show.console")
    )
    assert not consoles, consoles


def test_the_python_api_imports_nothing_of_the_commands():
    """``sweeper.api`` and everything it imports, lazily inside functions too, stay off
    ``sweeper.commands``: the work both call lives below the commands, which only parse and print."""
    graph = project_graph()
    seen, todo = set(), ["sweeper.api"]
    while todo:
        module = todo.pop()
        if module in seen:
            continue
        seen.add(module)
        todo.extend(graph.get(module, ()))
    reached = sorted(
        m for m in seen if m == "sweeper.commands" or m.startswith("sweeper.commands.")
    )
    assert not reached, f"sweeper.api reaches {reached}"


def test_the_import_walk_sees_lazy_imports(tmp_path):
    path = tmp_path / "m.py"
    path.write_text("def f():\n    from sweeper.commands import sweep\n")
    assert ("sweeper.commands.sweep", "sweeper.commands") in imports_of(path, "m")


def test_sweeper_keeps_at_most_8_top_level_modules_and_its_wings_say_what_they_import():
    top = [p.name for p in (ROOT / "sweeper").glob("*.py")]
    assert len(top) <= 8, top
    for wing in WINGS:
        doc = (
            ast.get_docstring(ast.parse((ROOT / "sweeper" / wing / "__init__.py").read_text()))
            or ""
        )
        assert "May import:" in doc, wing
