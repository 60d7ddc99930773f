"""Which nodes a muc_ros parameter file starts, and that file under an outer namespace (no rclpy).

`muc-ros run` and `launch/muc.launch.py` both read the layout here: every entry named
`/<namespace>/encoder_node` (no wildcard) is one encoder node, the `fusion_node` entry the fusion node;
wildcard entries (`/**/encoder_node`, `/**`) only hold shared values.

ROS matches a parameter file's entries against a node's fully qualified name, so a rig started under
an outer namespace (`robot1`: `/robot1/cam0/encoder_node`) no longer matches `/cam0/encoder_node`.
`namespaced_params` rewrites the entries for it, as nav2_common's RewrittenYaml does.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, List

ENCODER = "encoder_node"
FUSION = "fusion_node"
#: the ground truth is one topic for the whole rig (muc-ros sim writes /ground_truth), not one per camera
GROUND_TRUTH_TOPIC = "ground_truth"


@dataclass(frozen=True)
class NodeEntry:
    kind: str       # ENCODER or FUSION
    namespace: str  # "/" or "/cam0"


def read_params_file(path: Path) -> Dict[str, Any]:
    """The parameter file as a dict (node name -> {'ros__parameters': ...}); ValueError on a bad file."""
    import yaml

    try:
        data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"config {path}: cannot read it ({exc})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"config {path}: expected a ROS 2 parameter file (node name -> ros__parameters)")
    for key, body in data.items():
        if not isinstance(body, dict) or "ros__parameters" not in body:
            raise ValueError(f"config {path}: entry '{key}' has no 'ros__parameters'")
    return data


def layout_of(data: Dict[str, Any], source: str = "config") -> List[NodeEntry]:
    """The nodes a parameter file (read_params_file) asks for, encoders first; ValueError when it does
    not name exactly one fusion node."""
    nodes = []
    for key in data:
        name = str(key).strip("/")
        namespace, _, node = name.rpartition("/")
        if "*" in name or node not in (ENCODER, FUSION):
            continue
        nodes.append(NodeEntry(node, "/" + namespace))
    fusion = sum(n.kind == FUSION for n in nodes)
    if fusion != 1:
        raise ValueError(f"{source}: expected exactly one '{FUSION}' entry, found {fusion}")
    return sorted(nodes, key=lambda n: (n.kind != ENCODER, n.namespace))


def read_layout(path: Path) -> List[NodeEntry]:
    """layout_of(read_params_file(path)); raises ValueError on a bad file."""
    return layout_of(read_params_file(path), f"config {path}")


def join_namespace(outer: str, inner: str) -> str:
    """'/robot1' + '/cam0' -> '/robot1/cam0'; '' or '/' as outer leaves inner as it is."""
    parts = [p for p in (outer.strip("/"), inner.strip("/")) if p]
    return "/" + "/".join(parts)


def namespaced_params(data: Dict[str, Any], outer: str) -> Dict[str, Any]:
    """The parameter file with every absolute node entry moved under `outer` ('/cam0/encoder_node' ->
    '/robot1/cam0/encoder_node'); wildcard entries, which match any namespace, stay as they are."""
    if not outer.strip("/"):
        return data
    rewritten = {}
    for key, body in data.items():
        name = str(key)
        rewritten[name if "*" in name else join_namespace(outer, name)] = body
    return rewritten


def ground_truth_remap(outer: str) -> str:
    """The remap rule that points every encoder's `ground_truth` at the rig's one topic."""
    return f"{GROUND_TRUTH_TOPIC}:={join_namespace(outer, GROUND_TRUTH_TOPIC)}"
