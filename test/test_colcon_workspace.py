"""The repository as a ROS workspace (ws/src/muc_ros): colcon finds both packages, builds muc_ros (plain
and --symlink-install), and the `ros2 run` executables, launch file and config resolve from the install.

The default run builds muc_ros against the muc_msgs that scripts/setup.sh built into the venv (the
underlay), about 10 s a build. Building muc_msgs itself with colcon compiles its type supports
(1.5-5 min on 2 cores), so that case is marked slow, and so is the --symlink-install build (same
package, other install mode, another 10 s): the CMakeLists of muc_msgs is the one setup.sh builds on
every fresh machine, in CI too (`make demo`). `make test-slow` runs them.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO_ROOT

VENV_BIN = Path(sys.executable).parent
COLCON = VENV_BIN / "colcon"

pytestmark = pytest.mark.skipif(not COLCON.exists(), reason="colcon is not installed: run scripts/setup.sh")


@pytest.fixture
def workspace(tmp_path) -> Path:
    """ws/ with the repository as src/muc_ros (a link, as a clone would sit there)."""
    (tmp_path / "ws" / "src").mkdir(parents=True)
    (tmp_path / "ws" / "src" / "muc_ros").symlink_to(REPO_ROOT, target_is_directory=True)
    return tmp_path / "ws"


def _env() -> dict:
    env = dict(os.environ)
    env.update(AMENT_PREFIX_PATH=sys.prefix, CMAKE_PREFIX_PATH=sys.prefix, PATH=f"{VENV_BIN}:{env.get('PATH', '')}",
               COLCON_HOME=str(Path(sys.prefix) / ".colcon"))
    return env


def colcon(ws: Path, *args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([str(COLCON), *args], cwd=ws, env=_env(), capture_output=True, text=True, timeout=timeout)


def in_install(ws: Path, command: str) -> subprocess.CompletedProcess:
    """`command` in bash after `source install/setup.bash`, from another folder (nothing found by chance)."""
    return subprocess.run(["bash", "-c", f"source {ws}/install/setup.bash && {command}"], cwd="/", env=_env(),
                          capture_output=True, text=True, timeout=300)


def test_colcon_list_finds_both_packages_and_their_order(workspace):
    listed = colcon(workspace, "list", "--topological-order")
    assert listed.returncode == 0, listed.stderr
    rows = [line.split("\t") for line in listed.stdout.splitlines()]
    assert [(name, kind) for name, _, kind in rows] == [("muc_msgs", "(ros.ament_cmake)"),
                                                       ("muc_ros", "(ros.ament_python)")]
    # scripts/interfaces (tf2_msgs and hri_msgs for environments without them) stays out: COLCON_IGNORE


@pytest.mark.parametrize("mode", [[], pytest.param(["--symlink-install"], marks=pytest.mark.slow)],
                         ids=["install", "symlink-install"])
def test_colcon_build_installs_the_executables_launch_file_and_config(workspace, mode):
    built = colcon(workspace, "build", "--packages-ignore", "muc_msgs", *mode)  # muc_msgs from the venv underlay
    assert built.returncode == 0, built.stdout + built.stderr
    install = workspace / "install" / "muc_ros"
    for relative in ("lib/muc_ros/fusion_node", "lib/muc_ros/encoder_node", "lib/muc_ros/muc-ros",
                     "share/muc_ros/launch/muc.launch.py", "share/muc_ros/config/muc.yaml", "share/muc_ros/package.xml",
                     "share/ament_index/resource_index/packages/muc_ros"):
        assert (install / relative).exists(), relative
    # what `ros2 run muc_ros fusion_node` runs, from the install
    node = in_install(workspace, f"{install}/lib/muc_ros/fusion_node --help")
    assert node.returncode == 0, node.stderr
    assert "usage: ros2 run muc_ros fusion_node" in node.stdout and "tf.enabled" in node.stdout
    found = in_install(workspace, "python -c 'import muc_ros; from muc_ros.core.share import share_file; "
                                  "print(muc_ros.__file__); print(share_file(\"config/muc.yaml\"))'")
    assert found.returncode == 0, found.stderr
    module, config = found.stdout.split()
    assert str(workspace) in module, f"muc_ros imported from {module}, not from the workspace"
    assert Path(config).read_text() == (REPO_ROOT / "muc_ros" / "config" / "muc.yaml").read_text()
    if not mode:
        assert config == str(install / "share" / "muc_ros" / "config" / "muc.yaml")  # via the ament index


@pytest.mark.slow
def test_colcon_builds_the_whole_workspace(workspace):
    built = colcon(workspace, "build", "--cmake-args", "-DBUILD_TESTING=OFF", timeout=1200)
    assert built.returncode == 0, built.stdout + built.stderr
    found = in_install(workspace, "python -c 'import muc_msgs.msg, muc_ros; print(muc_msgs.msg.__file__)'")
    assert found.returncode == 0, found.stderr
    assert str(workspace / "install" / "muc_msgs") in found.stdout
