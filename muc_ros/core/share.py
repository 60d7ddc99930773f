"""Files that muc_ros installs to share/muc_ros (config/, launch/), found wherever muc_ros runs from."""

from __future__ import annotations

from pathlib import Path

PACKAGE = "muc_ros"
#: the ROS package folder is the Python package folder (muc_ros/setup.py), so a source checkout, an
#: editable install or colcon --symlink-install have config/ and launch/ right beside the modules
PACKAGE_FOLDER = Path(__file__).resolve().parents[1]


def share_file(relative: str) -> Path:
    """`relative` (e.g. 'config/muc.yaml') in the package folder, else in the installed
    share/muc_ros (colcon or ament install, via the ament index); FileNotFoundError naming both."""
    beside = PACKAGE_FOLDER / relative
    if beside.is_file():
        return beside
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:  # no ament_index_python: nothing else to look in
        installed = None
    else:
        try:
            installed = Path(get_package_share_directory(PACKAGE)) / relative
        except PackageNotFoundError:
            installed = None
    if installed is not None and installed.is_file():
        return installed
    raise FileNotFoundError(f"{relative}: not in {PACKAGE_FOLDER} nor in share/{PACKAGE} of any prefix on "
                            "AMENT_PREFIX_PATH (source the workspace's install/setup.bash)")
