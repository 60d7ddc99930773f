"""Launch the muc_ros rig: one encoder node per camera entry of the parameter file, and the fusion node.

    ros2 launch muc_ros muc.launch.py
    ros2 launch muc_ros muc.launch.py params_file:=my_rig.yaml namespace:=robot1 use_sim_time:=true
    ros2 launch muc_ros muc.launch.py backend:=landmarks

The same job as `muc-ros run` (muc_ros.ros.bringup), from the same file: every `/<ns>/encoder_node`
entry starts an encoder node in <ns>, the `fusion_node` entry the fusion node (muc_ros.core.layout).
`namespace` puts the whole rig under it, with the file's entries rewritten to match; `backend` sets
every encoder's backend and the fusion node's `encoder` (so the fusion checkpoint made for that
backend's tokens is picked) over the file's values.
"""

import tempfile
from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch_ros.actions import Node

from muc_ros.core.layout import ENCODER, ground_truth_remap, join_namespace, layout_of, namespaced_params, \
    read_params_file
from muc_ros.core.share import share_file

ARGUMENTS = (
    ("params_file", str(share_file("config/muc.yaml")), "ROS 2 parameter file of the rig (muc_ros's config/muc.yaml)"),
    ("namespace", "", "outer namespace of the whole rig ('' = none)"),
    ("use_sim_time", "false", "use /clock (e.g. from 'muc-ros bag play --clock') for every node"),
    ("backend", "", "encoder backend of every camera (simulated, landmarks, smplerx; '' = the file's)"),
    ("log_level", "info", "ROS log level of every node"),
)


def _is_true(text: str) -> bool:
    if text.lower() not in ("true", "false"):
        raise ValueError(f"use_sim_time: got '{text}', expected true or false")
    return text.lower() == "true"


def _params_file_for(path: Path, data: dict, outer: str) -> str:
    """The file itself, or (under an outer namespace) a copy with its entries rewritten to match."""
    if not outer.strip("/"):
        return str(path)
    import yaml

    handle = tempfile.NamedTemporaryFile("w", prefix="muc_ros_launch_", suffix=".yaml", delete=False)
    with handle:
        yaml.safe_dump(namespaced_params(data, outer), handle, sort_keys=False)
    return handle.name


def rig_nodes(context, *args, **kwargs):
    """The Node actions for the parameter file named by the launch arguments (read at launch time)."""
    config = context.launch_configurations
    path = Path(config["params_file"])
    data = read_params_file(path)
    outer = config["namespace"]
    params_file = _params_file_for(path, data, outer)
    common = {"use_sim_time": _is_true(config["use_sim_time"])}
    backend = config["backend"]
    nodes = []
    for entry in layout_of(data, f"params_file {path}"):
        overrides = dict(common)
        if backend:
            overrides["backend" if entry.kind == ENCODER else "encoder"] = backend
        remaps = [tuple(ground_truth_remap(outer).split(":="))] if entry.kind == ENCODER else []
        nodes.append(Node(package="muc_ros", executable=entry.kind, name=entry.kind,
                          namespace=join_namespace(outer, entry.namespace), parameters=[params_file, overrides],
                          remappings=remaps, ros_arguments=["--log-level", config["log_level"]], output="screen",
                          emulate_tty=True))
    return nodes


def generate_launch_description():
    return LaunchDescription([DeclareLaunchArgument(name, default_value=default, description=description)
                              for name, default, description in ARGUMENTS] + [OpaqueFunction(function=rig_nodes)])
