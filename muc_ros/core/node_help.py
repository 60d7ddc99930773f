"""`encoder_node --help` / `fusion_node --help` (`ros2 run muc_ros fusion_node --help`): what the node
does, how to start it and every parameter with its default and allowed values; no rclpy needed."""

from __future__ import annotations

import sys
from typing import Optional, Sequence

from muc_ros.core.params import ParamSpec


def wants_help(args: Optional[Sequence[str]]) -> bool:
    """-h / --help among the node's own arguments (those before --ros-args; None = sys.argv)."""
    tokens = list(sys.argv[1:] if args is None else args)
    own = tokens[:tokens.index("--ros-args")] if "--ros-args" in tokens else tokens
    return "-h" in own or "--help" in own


def node_help(node: str, summary: str, specs: Sequence[ParamSpec]) -> str:
    """The help page: the module docstring `summary`, then one line per parameter."""
    width = max(len(s.name) for s in specs)
    lines = [summary.strip(), "", f"usage: ros2 run muc_ros {node} [--ros-args [-p NAME:=VALUE] [--params-file FILE] "
             "[-r FROM:=TO] ...]", "", "parameters:"]
    for spec in specs:
        allowed = ("one of " + ", ".join(spec.choices)) if spec.choices else spec.allowed
        lines.append(f"  {spec.name:<{width}}  {spec.description} (default {spec.default!r}"
                     + (f"; {allowed}" if allowed else "") + ")")
    return "\n".join(lines)
