"""ROS 2 parameter files (`--params-file`) read the way an rclpy node reads them, without rclpy.

Offline replay runs where no ROS is installed (and must not load rclpy), yet takes the same files as
the live node, so this applies exactly what rcl (Jazzy) gives a node: every section whose name
matches the node's fully qualified name ('/fusion_node', '/**', '/**/fusion_node', '/*', nested as
`ns: node:`; '*' is one name token, '**' any number), in file order, a later value winning; each a
`ros__parameters` mapping whose nested keys join with '.'. Values keep their YAML types (bool, int,
float, str, lists of one of those); ParamSpec.validate judges them. test_ros_params compares this
with a real rclpy node on the same files.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Dict, Iterator, List, Tuple

import yaml

from muc_ros.core.params import ParameterError

_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*|\*\*?")  # what rcl takes as one token of a node name pattern
PARAMETERS_KEY = "ros__parameters"


class ParamFileError(ValueError):
    """A parameter file that cannot be read or is not in the ROS 2 format; names the file."""


def node_parameters(path: Path | str, node_fqn: str) -> Dict[str, Any]:
    """name -> value of every parameter the file gives the node `node_fqn` (e.g. '/fusion_node')."""
    path = Path(path)
    values: Dict[str, Any] = {}
    for key, params in _sections(path):
        if _matches(key, node_fqn):
            values.update(params)
    return values


def _sections(path: Path) -> List[Tuple[str, Dict[str, Any]]]:
    """(node name with a leading '/', flattened parameters) of every section, in file order."""
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ParamFileError(f"{path}: cannot read the parameter file ({exc})") from None
    if not isinstance(data, dict):
        raise ParamFileError(f"{path}: expected a ROS 2 parameter file, a mapping of node names to "
                             f"'{PARAMETERS_KEY}'")
    return list(_walk(path, data, ""))


def _walk(path: Path, tree: Dict[Any, Any], prefix: str) -> Iterator[Tuple[str, Dict[str, Any]]]:
    for key, body in tree.items():
        name = f"{prefix}/{str(key).strip('/')}"
        bad = [t for t in name.strip("/").split("/") if not _TOKEN.fullmatch(t)]
        if bad:
            raise ParamFileError(f"{path}: node name '{name}': token '{bad[0]}' is not a name (letters, digits, '_') "
                                 f"nor a wildcard ('*', '**')")
        if not isinstance(body, dict) or not body:
            raise ParamFileError(f"{path}: entry '{name}' has no '{PARAMETERS_KEY}' (expected node name: "
                                 f"{{{PARAMETERS_KEY}: {{name: value}}}})")
        if PARAMETERS_KEY in body:
            if len(body) > 1:
                raise ParamFileError(f"{path}: entry '{name}' holds {sorted(map(str, body))}; expected only "
                                     f"'{PARAMETERS_KEY}'")
            params = body[PARAMETERS_KEY]
            if not isinstance(params, dict):
                raise ParamFileError(f"{path}: '{name}/{PARAMETERS_KEY}' is not a mapping of names to values")
            yield name, _flatten(path, params, "")
        else:
            yield from _walk(path, body, name)  # a namespace level: `ns: node: ros__parameters`


def _flatten(path: Path, tree: Dict[Any, Any], prefix: str) -> Dict[str, Any]:
    out: Dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flatten(path, value, name + "."))
        elif value is None or (isinstance(value, list) and len({type(v) for v in value}) > 1):
            raise ParamFileError(f"{path}: parameter '{name}': got {value!r}, expected a value or a list of "
                                 f"values of one type")
        else:
            out[name] = value
    return out


def _matches(pattern: str, name: str) -> bool:
    """rcl's node-name patterns: '*' one name token, '**' any number of them, else the name itself."""
    regex = ""
    for part in pattern.strip("/").split("/"):
        regex += "(?:/[^/]+)*" if part == "**" else "/[^/]+" if part == "*" else "/" + re.escape(part)
    return re.fullmatch(regex, name) is not None


def parameter_argument(text: str) -> Tuple[str, Any]:
    """'name:=value' (as after --ros-args -p) -> (name, value), the value read as YAML like rcl does."""
    name, sep, value = text.partition(":=")
    if not sep or not name:
        raise ParameterError(text, text, "name:=value, e.g. fusion_mode:=average")
    try:
        return name, yaml.safe_load(value) if value else ""
    except yaml.YAMLError as exc:
        raise ParameterError(name, value, f"a YAML value ({str(exc).splitlines()[0]})") from None
