"""The import graph flows one way: core ← laws ← loop ← ros ← nodes ← bag ← gyro_node ← graph ← montecarlo ← tools.

Parsed with ``ast`` from the source tree, so an upward import fails here before it can
hide behind a lazy import at run time.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("gyro_sim", "gyro_controller", "gyro_estimator")

# Lowest layer first; a module may import its own layer and the layers before it.
LAYERS: list[tuple[str, tuple[str, ...]]] = [
    ("core", ("gyro_sim", "gyro_sim.core")),
    ("laws", ("gyro_controller", "gyro_controller.laws", "gyro_controller.parameters",
              "gyro_estimator", "gyro_estimator.adaptive", "gyro_estimator.parameters")),
    ("loop", ("gyro_sim.loop",)),
    ("ros", ("gyro_sim.ros",)),
    ("nodes", ("gyro_sim.plant_node", "gyro_controller.controller_node", "gyro_estimator.estimator_node")),
    ("bag", ("gyro_sim.bag",)),
    ("live", ("gyro_sim.gyro_node",)),
    ("graph", ("gyro_sim.graph",)),
    ("montecarlo", ("gyro_sim.montecarlo",)),
    ("tools", ("gyro_sim.tools",)),
]
MATH_LAYERS = {"core", "laws", "loop"}
NODE_MODULES = {"gyro_sim.plant_node", "gyro_controller.controller_node", "gyro_estimator.estimator_node",
                "gyro_sim.bag.recorder_node", "gyro_sim.bag.player_node", "gyro_sim.gyro_node"}
OFFLINE_MODULES = ("gyro_sim.bag.reader", "gyro_sim.bag.recover", "gyro_sim.bag.simulated", "gyro_sim.tools.analyze",
                   "gyro_sim.tools.plots", "gyro_sim.tools.simulate", "gyro_sim.montecarlo.run",
                   "gyro_sim.montecarlo.report", "gyro_sim.tools.montecarlo")
"""Read bags, draw figures, run Monte Carlo studies (a Dask worker need not have ROS): no rclpy."""


def module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def layer_of(module: str) -> int:
    """Index of the most specific layer prefix of ``module``."""
    best, length = -1, -1
    for i, (_, prefixes) in enumerate(LAYERS):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and len(p) > length:
                best, length = i, len(p)
    if best < 0:
        raise AssertionError(f"{module} is in no layer; add it to LAYERS")
    return best


def imports(path: Path) -> list[tuple[int, str]]:
    """(line, imported module) of every import in a file, lazy ones inside functions included."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.lineno, node.module))
    return found


def sources() -> list[Path]:
    return sorted(p for pkg in PACKAGES for p in (REPO / pkg).rglob("*.py"))


def violations(modules: list[tuple[Path, str]]) -> list[str]:
    """What breaks the rules, for (file, module name) pairs."""
    bad = []
    for path, mod in modules:
        here = layer_of(mod)
        for line, target in imports(path):
            top = target.split(".")[0]
            where = f"{path.name}:{line}: {mod} imports {target}"
            if top in PACKAGES:
                there = layer_of(target)
                if there > here:
                    bad.append(f"{where} (upward: {LAYERS[here][0]} → {LAYERS[there][0]})")
                if {mod.split(".")[0], top} == {"gyro_controller", "gyro_estimator"}:
                    bad.append(f"{where} (controller and estimator are siblings)")
            if LAYERS[here][0] in MATH_LAYERS and top in ("rclpy", "rosbags", "matplotlib"):
                bad.append(f"{where} (the math never imports {top})")
            if mod in NODE_MODULES and (top == "matplotlib" or target.startswith("gyro_sim.tools")):
                bad.append(f"{where} (a ROS node imports figures or a CLI)")
    return bad


def test_every_import_flows_downward():
    files = sources()
    assert len(files) > 30
    assert violations([(p, module_name(p)) for p in files]) == []


def import_cycles(modules: dict[str, Path]) -> list[list[str]]:
    """Cycles among ``modules`` (name → file), imports under ``if TYPE_CHECKING:`` and inside functions included."""
    edges = {m: sorted({t for _, t in imports(p) if t in modules and t != m}) for m, p in modules.items()}
    cycles, state = [], dict.fromkeys(modules, 0)  # 0 new, 1 on the path, 2 done

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for t in edges[m]:
            if state[t] == 1:
                cycles.append(path[path.index(t):] + [t])
            elif state[t] == 0:
                visit(t, path + [t])
        state[m] = 2

    for m in sorted(modules):
        if state[m] == 0:
            visit(m, [m])
    return cycles


def test_no_module_imports_itself_round_a_cycle():
    """No import cycle among the sources, counting imports under ``TYPE_CHECKING`` and inside functions."""
    assert import_cycles({module_name(p): p for p in sources()}) == []


def test_an_upward_import_is_caught(tmp_path):
    """The checker itself: a core module that imports the graph runner and matplotlib is reported twice."""
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from gyro_sim.graph import run_graph\n    import matplotlib\n")
    found = violations([(probe, "gyro_sim.core.probe")])
    assert len(found) == 2 and "upward: core → graph" in found[0] and "never imports matplotlib" in found[1]
    node = tmp_path / "node.py"
    node.write_text("from gyro_sim.tools.plots import plot_control\n")
    assert "imports figures or a CLI" in violations([(node, "gyro_sim.plant_node")])[-1]


def test_offline_modules_load_without_rclpy():
    """Each offline module, imported in turn in one fresh process, leaves rclpy unloaded (checked after each)."""
    code = ("import importlib, json, sys\n"
            f"for name in {list(OFFLINE_MODULES)!r}:\n"
            "    importlib.import_module(name)\n"
            "    print(json.dumps([name, [m for m in sys.modules if m.split('.')[0] == 'rclpy']]))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert out.returncode == 0, out.stderr
    loaded = dict(json.loads(line) for line in out.stdout.splitlines())
    assert list(loaded) == list(OFFLINE_MODULES)
    assert {name: mods for name, mods in loaded.items() if mods} == {}
