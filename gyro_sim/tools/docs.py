"""docs/parameters.md written from the schema, so the reference cannot drift from the code.

``python -m gyro_sim.tools.docs`` rewrites it; ``test/test_readme.py`` checks it is current.
"""

from __future__ import annotations

import sys
from pathlib import Path

from gyro_sim.core.parameters import ParameterSpec
from gyro_sim.loop.schema import SCHEMA

NODES = {"shared": "`/**` (every node)", "plant": "`plant_node`", "controller": "`controller_node`",
         "estimator": "`estimator_node`", "recorder": "`recorder_node`", "player": "`player_node`",
         "gyro": "`gyro_node`"}
"""The node (or block) that declares each group's parameters (gyro_node declares every loop group's too)."""

HEADER = """# Parameter reference

Every parameter the nodes declare, from the schema (`gyro_sim/loop/schema.py`); written by
`python -m gyro_sim.tools.docs`, and a test keeps it current. Units are non-dimensional (time in
1/ω0 = 1 ms, length in q0 = 1 µm) unless stated. How to set them (YAML blocks, `-p`, precedence):
[ros.md](ros.md#parameters).

| parameter | node | default | allowed | meaning | run-time change |
|---|---|---|---|---|---|
"""


def row(spec: ParameterSpec) -> str:
    """One table row."""
    change = "no (read-only)" if spec.read_only else "yes, from the next step"
    default = repr(spec.default) if isinstance(spec.default, str) else spec.default
    return (f"| `{spec.name}` | {NODES[spec.group]} | `{default}` | {spec.allowed} | "
            f"{spec.description.replace('|', '&#124;')} | {change} |")


def parameter_reference() -> str:
    """The text of docs/parameters.md."""
    return HEADER + "\n".join(row(s) for s in SCHEMA) + "\n"


def main() -> int:
    """Rewrite docs/parameters.md next to this package's tree."""
    path = Path(__file__).resolve().parents[2] / "docs" / "parameters.md"
    path.write_text(parameter_reference())
    print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
