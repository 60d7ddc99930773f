"""package.xml declares a rosdep key for every library the code imports, so `rosdep install` is complete."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

from catkin_pkg.package import parse_package

from conftest import REPO_ROOT

PACKAGE_DIR = REPO_ROOT / "muc_ros"

#: top-level module -> rosdep key (ROS packages: their own name; Python libraries: rosdistro's
#: rosdep/python.yaml keys, checked there). None = no key of its own, brought by another key.
ROSDEP_KEYS = {
    "numpy": "python3-numpy",
    "yaml": "python3-yaml",
    "torch": "python3-torch",
    "cv2": "python3-opencv",
    "tqdm": "python3-tqdm",
    "matplotlib": "python3-matplotlib",
    "rosbags": "python3-rosbags-pip",
    "mcap": "mcap-ros2-support",      # no key for mcap itself: mcap-ros2-support's pip rule installs it
    "zstandard": "mcap-ros2-support",  # a dependency of mcap
    "mediapipe": "python3-mediapipe-pip",
    "google": None,                    # protobuf, mediapipe's own dependency (its person detector's graph config)
    "setuptools": None,                # the ament_python build itself
    "smplx": None,                     # benchmarks only (research licence, test oracle), never a dependency
}
#: imports of the package itself and of the standard library
OWN = {"muc_ros"}


def imported_top_levels() -> set:
    """Top-level names of every module imported anywhere in muc_ros (module level or inside functions)."""
    names = set()
    for path in PACKAGE_DIR.rglob("*.py"):
        if "src" in path.relative_to(PACKAGE_DIR).parts[:1]:
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names.update(alias.name.split(".")[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return {n for n in names if n not in sys.stdlib_module_names and n not in OWN}


def declared_keys(package) -> dict:
    """rosdep key -> condition ('' when unconditional) over build, exec and test dependencies."""
    deps = package.build_depends + package.exec_depends + package.test_depends + package.buildtool_depends
    return {d.name: d.condition or "" for d in deps}


def test_every_import_has_a_rosdep_key_in_package_xml():
    package = parse_package(str(PACKAGE_DIR / "package.xml"))
    keys = declared_keys(package)
    missing = []
    for module in sorted(imported_top_levels()):
        key = ROSDEP_KEYS.get(module, module)  # ROS packages (rclpy, *_msgs, ...) are their own key
        if key is not None and key not in keys:
            missing.append(f"{module} (key {key})")
    assert not missing, f"muc_ros/package.xml lacks keys for: {', '.join(missing)}"


def test_mediapipe_is_optional_behind_an_environment_condition():
    package = parse_package(str(PACKAGE_DIR / "package.xml"))
    (dep,) = [d for d in package.exec_depends if d.name == "python3-mediapipe-pip"]
    dep.evaluate_condition({})
    assert dep.evaluated_condition is False  # plain `rosdep install` leaves it out
    dep.evaluate_condition({"MUC_ROS_LANDMARKS": "1"})
    assert dep.evaluated_condition is True


def test_msgs_package_lists_what_its_messages_use():
    package = parse_package(str(REPO_ROOT / "muc_msgs" / "package.xml"))
    used = set()
    for msg in (REPO_ROOT / "muc_msgs" / "msg").glob("*.msg"):
        for line in msg.read_text(encoding="utf-8").splitlines():
            field_type = line.split("#")[0].split()[:1]
            if field_type and "/" in field_type[0]:
                used.add(field_type[0].split("/")[0])
    used.discard("muc_msgs")
    assert used <= set(declared_keys(package)), used - set(declared_keys(package))
