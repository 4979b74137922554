"""The package layout: no import cycles (module-level or late imports), one owner per outside dependency,
and the stage packages below the CLI (read from the source with ast, nothing imported)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parent.parent / "jumpcli"


def _module_name(path: Path) -> str:
    parts = path.with_suffix("").relative_to(PKG.parent).parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in PKG.rglob("*.py")}


def _imports(path: Path) -> set[str]:
    """Every module named by an import anywhere in ``path`` (late imports inside functions included)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out.update(f"{node.module}.{a.name}" for a in node.names if f"{node.module}.{a.name}" in MODULES)
    return out


GRAPH = {m: {d for d in _imports(p) if d in MODULES and d != m} for m, p in MODULES.items()}


def _cycles() -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in GRAPH[v]:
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
                found.append(sorted(comp))

    for v in sorted(GRAPH):
        if v not in index:
            visit(v)
    return found


def test_no_import_cycles_even_through_late_imports() -> None:
    assert _cycles() == []


def test_the_cycle_check_finds_a_cycle() -> None:
    """The check itself: two modules importing each other are one component."""
    saved = dict(GRAPH)
    try:
        GRAPH["jumpcli.errors"] = GRAPH["jumpcli.errors"] | {"jumpcli.atomic"}
        assert ["jumpcli.atomic", "jumpcli.errors"] in _cycles()
    finally:
        GRAPH.clear()
        GRAPH.update(saved)


# Each outside dependency and the modules (or package) allowed to import it.
OWNERS = {
    "mujoco": "jumpcli.sim",
    "typer": "jumpcli.cli",
    "yaml": "jumpcli.yamlio",
    "rerun": "jumpcli.report.recording",
    "rich": "jumpcli.report.summary",
    "matplotlib": "jumpcli.report.figures",
    "distributed": "jumpcli.cluster",
    "dask": "jumpcli.cluster",
    "daqp": "jumpcli.control.takeoff",
    "numba": "jumpcli.control.kernels",
}


@pytest.mark.parametrize("dependency", sorted(OWNERS))
def test_one_owner_per_outside_dependency(dependency: str) -> None:
    owner = OWNERS[dependency]
    users = sorted(m for m, p in MODULES.items()
                   if any(d == dependency or d.startswith(dependency + ".") for d in _imports(p)))
    strays = [m for m in users if m != owner and not m.startswith(owner + ".")]
    assert strays == [], f"{dependency} is imported outside {owner}: {strays}"


# The stages, in the order the pipeline runs them; a stage may import the ones before it, never after.
STAGES = ("jumpcli.robots", "jumpcli.sim", "jumpcli.plan", "jumpcli.control", "jumpcli.run", "jumpcli.report")


def _stage(module: str) -> int | None:
    for i, s in enumerate(STAGES):
        if module == s or module.startswith(s + "."):
            return i
    return None


def test_stages_import_only_earlier_stages() -> None:
    """robots and sim know nothing of plans; planning nothing of control, runs or reports; and so on. One
    exception, one module: the simulation builds a motion's terrain (the one plan-stage type below it). What the
    planner predicts of the flight (the landing pose, the tuck) it reads from jumpcli.robots.flight_legs, as the
    flight does."""
    allowed = {("jumpcli.sim", "jumpcli.plan.terrain")}
    bad = []
    for m, deps in GRAPH.items():
        sm = _stage(m)
        if sm is None:
            continue
        for d in deps:
            sd = _stage(d)
            if sd is not None and sd > sm and not any(m.startswith(a) and d == b for a, b in allowed):
                bad.append((m, d))
    assert sorted(bad) == []


def test_plan_imports_nothing_of_control_or_later_stages() -> None:
    """No module under jumpcli/plan imports control, run or report, late imports included."""
    later = ("jumpcli.control", "jumpcli.run", "jumpcli.report")
    bad = sorted((m, d) for m, deps in GRAPH.items() if m.startswith("jumpcli.plan")
                 for d in deps if d.startswith(later))
    assert bad == []
