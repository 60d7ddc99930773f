"""ament_python package muc_ros (works with plain pip and with colcon)."""

import glob
import os

from setuptools import find_packages, setup

PACKAGE = "muc_ros"


def package_data_files() -> list:
    """Install the resource marker, package.xml and config/ under share/ as ament expects."""
    files = [
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ]
    configs = sorted(glob.glob("config/*"))
    if configs:
        files.append((f"share/{PACKAGE}/config", configs))
    return files


def read_version() -> str:
    here = os.path.dirname(os.path.abspath(__file__))
    with open(os.path.join(here, PACKAGE, "__init__.py"), encoding="utf-8") as f:
        for line in f:
            if line.startswith("__version__"):
                return line.split("=")[1].strip().strip('"')
    raise RuntimeError("no __version__ in muc_ros/__init__.py")


setup(
    name=PACKAGE,
    version=read_version(),
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={PACKAGE: ["data/*", "data/**/*"]},
    include_package_data=True,
    data_files=package_data_files(),
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="muc_ros developers",
    maintainer_email="muc-ros@example.org",
    description="SMPL-X body fusion from several uncalibrated cameras (MUC) for ROS 2",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "muc-ros = muc_ros.cli.main:main",
            "encoder_node = muc_ros.ros.encoder_node:main",
            "fusion_node = muc_ros.ros.fusion_node:main",
        ],
    },
)
