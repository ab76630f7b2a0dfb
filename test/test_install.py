"""The install layout that `ros2 run gyro_loop <node>` relies on, found via ament_index."""

import os
import xml.etree.ElementTree as ET
from pathlib import Path

from ament_index_python.packages import get_package_prefix, get_package_share_directory, get_packages_with_prefixes

EXECUTABLES = {"plant_node", "controller_node", "estimator_node", "gyro_run"}


def test_ament_index_finds_package_executables_and_config():
    assert "gyro_loop" in get_packages_with_prefixes()
    prefix = Path(get_package_prefix("gyro_loop"))
    lib = prefix / "lib" / "gyro_loop"
    found = {p.name for p in lib.iterdir() if p.is_file() and os.access(p, os.X_OK)}
    assert EXECUTABLES <= found, found
    share = Path(get_package_share_directory("gyro_loop"))
    assert ET.parse(share / "package.xml").getroot().findtext("name") == "gyro_loop"
    assert (share / "config" / "abc.yaml").is_file()
    tree = Path(__file__).resolve().parents[1] / "config"
    shipped = {p.relative_to(tree) for p in tree.rglob("*") if p.is_file()}
    installed = {p.relative_to(share / "config") for p in (share / "config").rglob("*") if p.is_file()}
    assert shipped <= installed, sorted(shipped - installed)  # config/gyros/ was left out (issue 35)
    assert ET.parse(share / "package.xml").getroot().get("format") == "3"
