"""The floors of muc_ros (README, Layout): a subpackage imports only itself and the floors below it.

Every import counts, inside functions too, and so do the "module:Class" strings of lazy registries.
ros/ holds only modules that touch rclpy or message classes (plus bringup, which starts nodes).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path
from typing import Dict, Iterator, Set, Tuple

PACKAGE = Path(__file__).resolve().parents[1] / "muc_ros"
FLOORS = ("geometry", "viz", "body", "sync", "bag", "encoder", "fusion", "sim", "eval", "train", "core", "ros",
          "bench", "cli")
ROS_EDGE = {"rclpy", "rcl_interfaces", "rosgraph_msgs", "std_msgs", "sensor_msgs", "geometry_msgs",
            "visualization_msgs", "diagnostic_msgs", "builtin_interfaces", "muc_msgs", "tf2_msgs", "hri_msgs"}
NOT_FLOORS = ("__init__.py", "setup.py")  # setup.py belongs to the ROS package that shares this folder
MODULE_STRING = re.compile(r"""["']muc_ros\.(\w+)[\w.]*(?::\w+)?["']""")


def _floor_of(path: Path) -> str:
    return path.relative_to(PACKAGE).with_suffix("").parts[0]


def _imports(path: Path) -> Tuple[Set[str], Set[str]]:
    """(muc_ros subpackages, other top-level packages) that the module at `path` imports."""
    tree = ast.parse(path.read_text(), str(path))
    ours, others = set(), set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{path}: relative import (the project uses absolute imports)"
            names = [node.module or ""]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                ours.update(MODULE_STRING.findall(repr(node.value)))
            continue
        for name in names:
            parts = name.split(".")
            if parts[0] == "muc_ros":
                if len(parts) > 1:
                    ours.add(parts[1])
            else:
                others.add(parts[0])
    return ours, others


def _modules() -> Iterator[Path]:
    for path in sorted(PACKAGE.rglob("*.py")):
        if path.relative_to(PACKAGE).parts[0] in FLOORS + tuple(f"{f}.py" for f in FLOORS):
            yield path


def test_every_subpackage_has_a_floor() -> None:
    floors = {p.name if p.is_dir() else p.stem for p in PACKAGE.iterdir()
              if (p.is_dir() and (p / "__init__.py").exists()) or (p.suffix == ".py" and p.name not in NOT_FLOORS)}
    assert floors <= set(FLOORS), f"subpackages without a floor in FLOORS: {sorted(floors - set(FLOORS))}"


def test_no_import_goes_up_or_sideways() -> None:
    rank: Dict[str, int] = {name: i for i, name in enumerate(FLOORS)}
    wrong = []
    for path in _modules():
        floor = _floor_of(path)
        ours, _ = _imports(path)
        for target in ours - {floor}:
            if target in rank and rank[target] > rank[floor]:
                wrong.append(f"{path.relative_to(PACKAGE.parent)} ({floor}) imports muc_ros.{target}")
    assert not wrong, "imports against the floor order " + " < ".join(FLOORS) + ":\n" + "\n".join(wrong)


def test_ros_holds_only_the_ros_edge() -> None:
    off_edge = []
    for path in sorted((PACKAGE / "ros").rglob("*.py")):
        if path.name in ("__init__.py", "bringup.py"):
            continue
        if not _imports(path)[1] & ROS_EDGE:
            off_edge.append(str(path.relative_to(PACKAGE.parent)))
    assert not off_edge, f"modules in ros/ that touch neither rclpy nor a message package: {off_edge}"


def test_only_ros_imports_rclpy_or_messages() -> None:
    leaks = [str(p.relative_to(PACKAGE.parent)) for p in _modules() if _floor_of(p) != "ros" and _imports(p)[1] & ROS_EDGE]
    assert not leaks, f"rclpy or message packages imported outside ros/: {leaks}"


def test_graph_probes_and_bag_play_start_without_torch() -> None:
    """The processes the graph tests start by the dozen (camera stand-ins, recorders, bag play) need no
    network: importing torch would cost each ~3 s of CPU."""
    import subprocess
    import sys

    code = ("import sys, muc_ros.ros.probe, muc_ros.ros.bag_play, muc_ros.ros.bag_record; "
            "print('torch' in sys.modules)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.stdout.strip() == "False", result.stderr
