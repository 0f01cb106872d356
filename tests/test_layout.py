"""The package's layering: every import points down (or sideways within a layer), and nothing circles.

Read from the source with `ast`, lazy imports inside functions included, so a new module that
reaches up (data importing models, say) fails here rather than in a newcomer's head.
"""

from __future__ import annotations

import ast
from pathlib import Path

import mjlearn

PACKAGE = Path(mjlearn.__file__).parent
# Lowest first. A module may import from its own layer or any lower one.
LAYERS = (
    ("mjlearn.errors", "mjlearn.core"),
    ("mjlearn.robots",),
    ("mjlearn.data",),  # datasets, their metadata, log importers and history windows: no physics
    ("mjlearn.sim", "mjlearn.suite"),  # the only code that steps physics; the tasks and their costs
    (
        "mjlearn.controllers",
        "mjlearn.mpc.dynamics",  # what planners (and the LQR on a fitted model) predict through
        "mjlearn.gym.spaces",  # the normalised interface, which controllers.sb3 flies too
        "mjlearn.data.export",  # writes the task's termination beside the data
    ),
    ("mjlearn.models", "mjlearn.mpc.planners", "mjlearn.calibration", "mjlearn.gym"),
    ("mjlearn.mpc", "mjlearn.evaluation"),
    ("mjlearn.policies",),
    ("mjlearn.experiments",),
    ("mjlearn.bench", "mjlearn.cli", "mjlearn.__main__"),
)


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def layer(name: str) -> int | None:
    """The layer of a module: that of the longest matching prefix in LAYERS (None if none matches)."""
    best, rank = "", None
    for index, members in enumerate(LAYERS):
        for prefix in members:
            if (name == prefix or name.startswith(prefix + ".")) and len(prefix) > len(best):
                best, rank = prefix, index
    return rank


def imports(path: Path) -> set[str]:
    """mjlearn modules imported anywhere in a file (`from mjlearn.x import y` counts as mjlearn.x.y when
    that is a module, else mjlearn.x)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names if alias.name.startswith("mjlearn.")}
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("mjlearn"):
            for alias in node.names:
                candidate = f"{node.module}.{alias.name}"
                is_module = (PACKAGE.parent / Path(*candidate.split("."))).with_suffix(".py").is_file() or (
                    PACKAGE.parent / Path(*candidate.split(".")) / "__init__.py"
                ).is_file()
                found.add(candidate if is_module else node.module)
    return {name for name in found if name != "mjlearn"}


def graph() -> dict[str, set[str]]:
    return {module_name(path): imports(path) for path in PACKAGE.rglob("*.py")}


def test_every_module_has_a_layer():
    unplaced = sorted(name for name in graph() if name != "mjlearn" and layer(name) is None)
    assert not unplaced, f"add these modules to LAYERS: {unplaced}"


def test_imports_point_down_only():
    upward = []
    for module, targets in graph().items():
        if module == "mjlearn":
            continue
        for target in targets:
            if layer(target) is not None and layer(module) is not None and layer(target) > layer(module):
                upward.append(f"{module} (layer {layer(module)}) imports {target} (layer {layer(target)})")
    assert not upward, "\n".join(sorted(upward))


def test_no_import_circles():
    edges = graph()
    state: dict[str, str] = {}
    cycles = []

    def visit(node: str, path: list[str]) -> None:
        state[node] = "visiting"
        for target in sorted(edges.get(node, ())):
            if state.get(target) == "visiting":
                cycles.append(" -> ".join([*path[path.index(target) :], target]))
            elif target in edges and target not in state:
                visit(target, [*path, target])
        state[node] = "done"

    for node in sorted(edges):
        if node not in state:
            visit(node, [node])
    assert not cycles, "\n".join(cycles)


def test_only_entry_points_at_the_package_top():
    """Every module lives in the package of its layer; the top holds only the entry points and errors."""
    loose = sorted(
        p.name for p in PACKAGE.glob("*.py") if p.name not in {"__init__.py", "__main__.py", "errors.py"}
    )
    assert not loose, f"move these into the package of their layer: {loose}"
