"""Declaring muc_ros.core.params specs on an rclpy node, and QoS profiles from parameters."""

from __future__ import annotations

from typing import Any, Dict, Sequence

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from muc_ros.core.params import ParameterError, ParamSpec


def declare(node: Node, specs: Sequence[ParamSpec]) -> Dict[str, Any]:
    """Declare every spec (description, allowed values, read-only) and return name -> value.

    An integer given for a floating-point parameter is accepted; any other type mismatch raises
    ParameterError naming the parameter (values are checked by params.validate*, not here).
    """
    values = {}
    for spec in specs:
        allowed = ("one of " + ", ".join(spec.choices)) if spec.choices else spec.allowed
        descriptor = ParameterDescriptor(description=spec.description, additional_constraints=allowed,
                                         read_only=True, dynamic_typing=True)
        values[spec.name] = _typed(spec, node.declare_parameter(spec.name, spec.default, descriptor).value)
    return values


def _typed(spec: ParamSpec, value: Any) -> Any:
    expected = type(spec.default)
    if expected is float and type(value) is int:
        return float(value)
    if type(value) is not expected or (expected is list and not all(isinstance(v, str) for v in value)):
        kind = "a list of strings" if expected is list else f"a value of type {expected.__name__}"
        raise ParameterError(spec.name, value, kind + (f" ({spec.allowed})" if spec.allowed else ""))
    return value


def qos(values: Dict[str, Any], prefix: str) -> QoSProfile:
    """QoS profile from `<prefix>.reliability` and `<prefix>.depth` (keep last, volatile)."""
    reliability = (ReliabilityPolicy.BEST_EFFORT if values[f"{prefix}.reliability"] == "best_effort"
                   else ReliabilityPolicy.RELIABLE)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=values[f"{prefix}.depth"], reliability=reliability)
