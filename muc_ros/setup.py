"""ament_python package muc_ros (works with plain pip and with colcon).

This folder is both the ROS package (package.xml, setup.py, setup.cfg, resource/, config/) and the
Python package `muc_ros` itself, so colcon finds it beside `muc_msgs/` at the repository root. The
link `src/muc_ros -> ..` gives setuptools the usual `src` layout of that same folder, which every
install mode understands: pip (editable or not), `colcon build` and `colcon build --symlink-install`
(whose `setup.py develop` can only put a folder that *contains* `muc_ros` on the path).
"""

import glob
import os

from setuptools import find_packages, setup
from setuptools.command.build_py import build_py

PACKAGE = "muc_ros"
HERE = os.path.dirname(os.path.realpath(__file__))  # colcon --symlink-install runs a link to this file
# files of the ROS package that sit in the import package's folder but are not modules of it
NOT_MODULES = ("setup",)


class BuildPyWithoutPackageFiles(build_py):
    """build_py that leaves setup.py out of the installed `muc_ros` package."""

    def find_package_modules(self, package, package_dir):
        modules = super().find_package_modules(package, package_dir)
        return [m for m in modules if not (m[0] == PACKAGE and m[1] in NOT_MODULES)]


def package_data_files() -> list:
    """resource marker, package.xml, config/ and launch/ under share/ as ament expects (paths relative to
    this folder, where pip and colcon run setup.py)."""
    files = [
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ]
    for folder in ("config", "launch"):
        found = sorted(os.path.relpath(p, HERE) for p in glob.glob(os.path.join(HERE, folder, "*"))
                       if os.path.isfile(p))
        if found:
            files.append((f"share/{PACKAGE}/{folder}", found))
    return files


def read_version() -> str:
    with open(os.path.join(HERE, "__init__.py"), encoding="utf-8") as f:
        for line in f:
            if line.startswith("__version__"):
                return line.split("=")[1].strip().strip('"')
    raise RuntimeError("no __version__ in muc_ros/__init__.py")


setup(
    name=PACKAGE,
    version=read_version(),
    package_dir={"": "src"},
    packages=find_packages(where="src"),
    package_data={PACKAGE: ["data/*", "data/**/*"]},
    include_package_data=False,  # package_data lists every file; True also warns that data/ is no package
    data_files=package_data_files(),
    cmdclass={"build_py": BuildPyWithoutPackageFiles},
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="muc_ros developers",
    maintainer_email="muc-ros@example.org",
    description="SMPL-X body fusion from several uncalibrated cameras (MUC) for ROS 2",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "muc-ros = muc_ros.cli.main:main",
            "encoder_node = muc_ros.ros.encoder_node:main",
            "fusion_node = muc_ros.ros.fusion_node:main",
        ],
    },
)
