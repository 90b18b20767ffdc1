"""Dependencies one way: the package's layers, checked on the source.

Every `import` of a `pfs_drake` module (at the top of a file or inside a
function: both are dependencies) must point to the same layer or a lower
one, and the modules must form no cycle. The layers, bottom to top:

0. configuration and I/O: the declarations, the YAML reader, the envelope
   checks, the scenario's sections (`pfs_drake.config`), output helpers;
1. model (path, robot, geometry, obstacle motion, contact);
2. offline (skid bound, band, planner, the off-line plan);
3. estimation (sensor, Kalman filter, estimator);
4. prediction (alarm, classifier, distance, occupancy);
5. control (laws, controllers, saturation, allocation, s-t planner);
6. build: `pfs_drake.scenario` (load, check, build the objects of a run);
   then scenes (`pfs_drake.scenes`: imports of recorded scenes, which check
   what they write with the build stage);
7. sim (diagram, simulation, logs, monitors, Meshcat views, plots);
8. verification and campaign (campaign may use verification, not the
   reverse);
9. app (the CLI, replay, figures of the commands).
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "pfs_drake"

# Module (or package) prefix -> layer; the longest matching prefix wins.
LAYERS = {
    "pfs_drake": 0,
    "pfs_drake.declarations": 0,
    "pfs_drake.scenario_yaml": 0,
    "pfs_drake.envelope": 0,
    "pfs_drake.config": 0,
    "pfs_drake.documents": 0,
    "pfs_drake.outputs": 0,
    "pfs_drake.faults_config": 0,
    "pfs_drake.source_config": 0,
    "pfs_drake.st_planner_config": 0,
    "pfs_drake.estimator_config": 0,
    "pfs_drake.plant_config": 0,
    "pfs_drake.trajectory_csv": 0,
    "pfs_drake.model": 1,
    "pfs_drake.validation": 1,
    "pfs_drake.offline": 2,
    "pfs_drake.estimation": 3,
    "pfs_drake.prediction": 4,
    "pfs_drake.control": 5,
    "pfs_drake.scenario": 6,
    "pfs_drake.build": 6,
    "pfs_drake.scenes": 6.5,  # imports of recorded scenes: above the build stage
    "pfs_drake.sim": 7,
    "pfs_drake.verification": 8,
    "pfs_drake.campaign": 8.5,  # above verification: may import it
    "pfs_drake.app": 9,
}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def layer(module: str) -> float:
    best = max(
        (p for p in LAYERS if module == p or module.startswith(p + ".")), key=len
    )
    return LAYERS[best]


def imports(path: Path) -> set[str]:
    """The pfs_drake modules `path` imports (absolute and relative)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    me = module_name(path)
    package = me if path.name == "__init__.py" else me.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("pfs_drake")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.startswith("pfs_drake"):
                found.add(target)
    found.discard(me)
    return found


def graph() -> dict[str, set[str]]:
    return {module_name(p): imports(p) for p in sorted(PACKAGE.rglob("*.py"))}


def test_every_module_has_a_layer():
    unknown = [
        m
        for m in graph()
        if max((p for p in LAYERS if m == p or m.startswith(p + ".")), key=len)
        == "pfs_drake"
        and m != "pfs_drake"
    ]
    assert not unknown, f"give these modules a layer in LAYERS: {unknown}"


def test_no_module_imports_a_higher_layer():
    upward = sorted(
        f"{m} (layer {layer(m):g}) imports {t} (layer {layer(t):g})"
        for m, targets in graph().items()
        for t in targets
        if layer(t) > layer(m)
    )
    assert not upward, "\n".join(upward)


def test_no_import_cycle():
    deps = graph()
    # Only edges to modules of the package (a `from pfs_drake.x import y`
    # where y is a module counts as x: enough for cycles between files).
    known = set(deps)
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles = []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for t in sorted(deps.get(m, ())):
            if t not in known or t == "pfs_drake":
                continue
            if state.get(t) == 1:
                cycles.append(stack[stack.index(t) :] + [t])
            elif t not in state:
                visit(t)
        stack.pop()
        state[m] = 2

    for m in sorted(deps):
        if m not in state:
            visit(m)
    assert not cycles, "\n".join(" -> ".join(c) for c in cycles)


def test_no_module_over_700_lines():
    long = {
        module_name(p): n
        for p in PACKAGE.rglob("*.py")
        if (n := len(p.read_text().splitlines())) > 700
    }
    assert not long, long
