"""launch/muc.launch.py, loaded with minimal stand-ins for `launch` and `launch_ros` (not installable here).

The stand-ins take exactly the keyword arguments of the real classes that the file uses (launch 3.4,
launch_ros 0.26, Jazzy), so a misspelt or invented argument fails here as it would in `ros2 launch`.
"""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path
from typing import Any, Dict, List, Optional

import pytest
import yaml

from conftest import REPO_ROOT
from muc_ros.core.layout import read_layout

LAUNCH_FILE = REPO_ROOT / "muc_ros" / "launch" / "muc.launch.py"
CONFIG = REPO_ROOT / "muc_ros" / "config" / "muc.yaml"


class LaunchDescription:
    def __init__(self, initial_entities: Optional[List[Any]] = None, *, deprecated_reason: Optional[str] = None):
        self.entities = list(initial_entities or [])


class DeclareLaunchArgument:
    def __init__(self, name: str, *, default_value: Optional[str] = None, description: Optional[str] = None,
                 choices: Optional[List[str]] = None):
        self.name, self.default_value, self.description = name, default_value, description


class OpaqueFunction:
    def __init__(self, *, function, args=None, kwargs=None):
        self.function = function


class Node:
    def __init__(self, *, executable, package=None, name=None, namespace=None, exec_name=None, parameters=None,
                 remappings=None, ros_arguments=None, arguments=None, output="log", emulate_tty=False,
                 respawn=False, respawn_delay=None, prefix=None, env=None, additional_env=None):
        self.executable, self.package, self.name, self.namespace = executable, package, name, namespace
        self.parameters, self.remappings, self.ros_arguments = parameters, remappings, ros_arguments


@pytest.fixture
def launch_module(monkeypatch):
    """muc.launch.py imported with the stand-ins in sys.modules."""
    launch = types.ModuleType("launch")
    launch.LaunchDescription = LaunchDescription
    actions = types.ModuleType("launch.actions")
    actions.DeclareLaunchArgument, actions.OpaqueFunction = DeclareLaunchArgument, OpaqueFunction
    launch_ros = types.ModuleType("launch_ros")
    ros_actions = types.ModuleType("launch_ros.actions")
    ros_actions.Node = Node
    for name, module in {"launch": launch, "launch.actions": actions, "launch_ros": launch_ros,
                         "launch_ros.actions": ros_actions}.items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location("muc_launch_under_test", LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def nodes_for(module, **overrides: str) -> List[Node]:
    """Run the launch description's OpaqueFunction with the declared defaults and `overrides`."""
    description = module.generate_launch_description()
    arguments = {e.name: e.default_value for e in description.entities if isinstance(e, DeclareLaunchArgument)}
    arguments.update(overrides)
    (opaque,) = [e for e in description.entities if isinstance(e, OpaqueFunction)]
    return opaque.function(types.SimpleNamespace(launch_configurations=arguments))


def test_declares_the_arguments_with_the_installed_config_as_default(launch_module):
    description = launch_module.generate_launch_description()
    declared = {e.name: e for e in description.entities if isinstance(e, DeclareLaunchArgument)}
    assert set(declared) == {"params_file", "namespace", "use_sim_time", "backend", "log_level"}
    assert Path(declared["params_file"].default_value).resolve() == CONFIG.resolve()
    assert all(e.description for e in declared.values())


def test_starts_the_nodes_muc_ros_run_starts(launch_module):
    nodes = nodes_for(launch_module)
    assert [(n.executable, n.namespace) for n in nodes] == [(e.kind, e.namespace) for e in read_layout(CONFIG)]
    encoders = [n for n in nodes if n.executable == "encoder_node"]
    assert [n.namespace for n in encoders] == ["/cam0", "/cam1", "/cam2", "/cam3"]
    for node in nodes:
        assert node.package == "muc_ros" and node.name == node.executable
        assert Path(node.parameters[0]).resolve() == CONFIG.resolve()
        assert node.parameters[1] == {"use_sim_time": False}
    assert all(n.remappings == [("ground_truth", "/ground_truth")] for n in encoders)
    assert nodes[-1].executable == "fusion_node" and nodes[-1].remappings == []


def test_namespace_moves_the_rig_and_rewrites_the_file_entries(launch_module):
    nodes = nodes_for(launch_module, namespace="robot1", use_sim_time="true", backend="landmarks")
    assert [n.namespace for n in nodes] == ["/robot1/cam0", "/robot1/cam1", "/robot1/cam2", "/robot1/cam3", "/robot1"]
    rewritten: Dict[str, Any] = yaml.safe_load(Path(nodes[0].parameters[0]).read_text())
    assert rewritten["/robot1/cam2/encoder_node"]["ros__parameters"]["camera_id"] == "cam2"
    assert "/**/encoder_node" in rewritten and "/robot1/fusion_node" in rewritten
    assert nodes[0].remappings == [("ground_truth", "/robot1/ground_truth")]
    assert nodes[0].parameters[1] == {"use_sim_time": True, "backend": "landmarks"}
    assert nodes[-1].parameters[1] == {"use_sim_time": True, "encoder": "landmarks"}
    Path(nodes[0].parameters[0]).unlink()


def test_a_bad_use_sim_time_is_refused_with_its_name(launch_module):
    with pytest.raises(ValueError, match="use_sim_time: got 'yes'"):
        nodes_for(launch_module, use_sim_time="yes")



def test_muc_ros_run_takes_the_outer_namespace_out_of_the_forwarded_arguments():
    from muc_ros.ros.bringup import split_namespace

    assert split_namespace(["--ros-args", "-r", "__ns:=/robot1", "-p", "use_sim_time:=true"]) == (
        "/robot1", ["--ros-args", "-p", "use_sim_time:=true"])
    assert split_namespace(["--ros-args", "--remap", "__ns:=/r"]) == ("/r", [])
    assert split_namespace(["--ros-args", "-r", "fused_body:=body"]) == ("", ["--ros-args", "-r", "fused_body:=body"])
