"""MarkerSpec -> rclpy visualization_msgs/MarkerArray, the plain way (one Python object per point).

The nodes publish muc_ros.viz.cdr's bytes instead; this is the reference those bytes are tested
against and the baseline the marker benchmark compares with.
"""

from __future__ import annotations

from typing import Sequence

from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from muc_ros.geometry.types import NS_PER_S
from muc_ros.viz.markers import MarkerSpec



def plain_marker(spec: MarkerSpec) -> Marker:
    m = Marker()
    sec, nanosec = divmod(spec.stamp_ns, NS_PER_S)
    m.header.stamp = Time(sec=sec, nanosec=nanosec)
    m.header.frame_id = spec.frame_id
    m.ns, m.id, m.type, m.action = spec.ns, spec.id, spec.type, spec.action
    m.pose.orientation.w = 1.0
    m.scale.x, m.scale.y, m.scale.z = (float(v) for v in spec.scale)
    m.color = ColorRGBA(r=float(spec.color[0]), g=float(spec.color[1]), b=float(spec.color[2]), a=float(spec.color[3]))
    sec, nanosec = divmod(spec.lifetime_ns, NS_PER_S)
    m.lifetime = Duration(sec=sec, nanosec=nanosec)
    m.frame_locked = spec.frame_locked
    m.points = [Point(x=x, y=y, z=z) for x, y, z in spec.points.tolist()]
    m.colors = [ColorRGBA(r=r, g=g, b=b, a=a) for r, g, b, a in spec.colors.tolist()]
    return m


def plain_marker_array(specs: Sequence[MarkerSpec]) -> MarkerArray:
    return MarkerArray(markers=[plain_marker(s) for s in specs])
