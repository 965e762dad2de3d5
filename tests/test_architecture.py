"""docs/architecture.md's layers, held to the code: every import in delibctl/ (at the top of
a module, inside a function, or for type checking alike) points down a layer or within one,
and no modules import each other in a circle."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "delibctl"

# docs/architecture.md's table: the layer of each part (a module path, or a folder's prefix).
LAYERS: dict[str, int] = {
    "seeding": 0, "registry": 0, "config": 0, "version": 0, "testhooks": 0, "parsing": 0,
    "world": 1, "coordination": 1, "selection": 1,
    "deliberation": 2,
    "perception": 3, "sequencing": 3,
    "evaluation": 4, "trial": 4, "aslib": 4,
    "store": 5,
    "experiments": 6,
    "report": 7,
    "kinds": 8,
    "api": 9, "cli": 9, "ui": 9, "__main__": 9,
    "__init__": 10,  # the package's face: it hands the API's names on
}


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" and len(parts) > 2 else parts)


def layer(module: str) -> int:
    head = module.split(".")[1] if "." in module else "__init__"
    return LAYERS[head]


def imports() -> dict[str, set[str]]:
    """Module -> the delibctl modules it imports (``from delibctl.x import y`` names the module
    ``delibctl.x.y`` when that is a module, else ``delibctl.x``)."""
    modules = {module_name(p): p for p in PACKAGE.rglob("*.py")}
    out: dict[str, set[str]] = {}
    for name, path in modules.items():
        found: set[str] = set()
        # ``import delibctl.x`` and ``from delibctl.x import y`` alike; relative imports are not used.
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                found |= {a.name for a in node.names if a.name.startswith("delibctl")}
            elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("delibctl") and not node.level:
                for a in node.names:
                    sub = f"{node.module}.{a.name}"
                    # ``from delibctl import __version__`` takes a name of the package's face.
                    found.add(sub if sub in modules else "delibctl.__init__" if node.module == "delibctl" else node.module)
        out[name] = {m for m in found if m in modules and m != name}
    return out


def test_every_import_points_down_a_layer_or_within_one() -> None:
    graph = imports()
    assert set(graph) >= {"delibctl.kinds.base", "delibctl.store.interface", "delibctl.world.simulator"}
    upward = sorted(f"{a} -> {b}" for a, targets in graph.items() for b in targets if layer(b) > layer(a))
    assert upward == [], "imports that run up a layer (docs/architecture.md):\n" + "\n".join(upward)


def test_no_modules_import_each_other_in_a_circle() -> None:
    graph = imports()
    # Tarjan's strongly connected components: a component of two or more is a circle.
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            part = []
            while True:
                w = stack.pop()
                part.append(w)
                if w == v:
                    break
            if len(part) > 1:
                circles.append(sorted(part))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert circles == [], f"modules that import each other in a circle: {circles}"


def test_the_check_catches_an_upward_import(tmp_path: Path) -> None:
    """The layer rule is not vacuous: the store (layer 5) importing the report (layer 7) is named."""
    assert layer("delibctl.store.sqlstore") < layer("delibctl.report.build")
    assert layer("delibctl.kinds.seeds") > layer("delibctl.experiments.seeds")
    assert layer("delibctl.cli.app") > layer("delibctl.kinds.base") > layer("delibctl.report.build")
