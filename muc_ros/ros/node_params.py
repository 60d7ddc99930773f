"""muc_ros.core.params specs on an rclpy node: declared with descriptors (ranges included), checked
at start and on every live change by the same ParamSpec rules; QoS profiles from parameters."""

from __future__ import annotations

import sys
from typing import Any, Callable, Dict, List, Sequence

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from muc_ros.core.params import ParameterError, ParamSpec

_INT64_MAX = 2**63 - 1


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The spec as rcl_interfaces/ParameterDescriptor: description, allowed values in words, the
    numeric range (so `ros2 param describe` and rqt show the limits), read-only unless live.

    dynamic_typing: rclpy would refuse an integer for a float parameter; ParamSpec.validate takes it
    (and refuses every other type), so the type rule is the spec's alone.
    """
    d = ParameterDescriptor(description=spec.description, additional_constraints=spec.allowed_text(),
                            read_only=not spec.live, dynamic_typing=True)
    if spec.kind is float and spec.low is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                     to_value=float(spec.high if spec.high is not None else sys.float_info.max),
                                                     step=0.0)]
    elif spec.kind is int and spec.low is not None:
        d.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high if spec.high is not None
                                                                                 else _INT64_MAX), step=1)]
    return d


def declare(node: Node, specs: Sequence[ParamSpec]) -> Dict[str, Any]:
    """Declare every spec and return name -> value, each checked by its spec (ParameterError).

    The full descriptor (ranges, read-only) is set once the value has passed the spec, so a bad value
    is reported by the spec's rules, in its words, and never by an rclpy exception.
    """
    values = {}
    for spec in specs:
        plain = ParameterDescriptor(description=spec.description, dynamic_typing=True)
        values[spec.name] = spec.validate(node.declare_parameter(spec.name, spec.default, plain).value)
        node.set_descriptor(spec.name, descriptor(spec))
    return values


def on_live_change(specs: Sequence[ParamSpec], current: Callable[[], Dict[str, Any]],
                   check_all: Callable[[Dict[str, Any]], Dict[str, Any]],
                   apply: Callable[[Dict[str, Any]], None]) -> Callable[[List[Parameter]], SetParametersResult]:
    """An add_on_set_parameters_callback callback: the changed values are checked by their specs, then
    all values together by check_all (the start-up rules), then apply(values) takes them or raises
    ValueError; on any error the change is refused with the reason and the node keeps the old values.
    Parameters not in specs (rclpy's own, e.g. use_sim_time) are left to rclpy."""
    by_name = {spec.name: spec for spec in specs}

    def callback(parameters: List[Parameter]) -> SetParametersResult:
        values = dict(current())
        try:
            for parameter in parameters:
                spec = by_name.get(parameter.name)
                if spec is None:
                    continue
                if not spec.live:  # rclpy refuses read-only ones first; kept for a descriptor overridden by hand
                    raise ParameterError(spec.name, parameter.value, "no change while the node runs (read-only)")
                values[spec.name] = spec.validate(parameter.value)
            apply(check_all(values))
        except ValueError as exc:  # ParameterError, or apply's reason why the values cannot be used now
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    return callback


def qos(values: Dict[str, Any], prefix: str) -> QoSProfile:
    """QoS profile from `<prefix>.reliability` and `<prefix>.depth` (keep last, volatile)."""
    reliability = (ReliabilityPolicy.BEST_EFFORT if values[f"{prefix}.reliability"] == "best_effort"
                   else ReliabilityPolicy.RELIABLE)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=values[f"{prefix}.depth"], reliability=reliability)
