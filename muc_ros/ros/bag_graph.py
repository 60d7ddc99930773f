"""What bag play and record share on the rclpy side: message classes by name, QoS both ways, signals."""

from __future__ import annotations

import importlib
import signal
import threading
from typing import Dict, Sequence, Type

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from muc_ros.bag.typestore import normalise_type_name
from muc_ros.geometry.types import NS_PER_S

_INFINITE_NS = 2147483647 * NS_PER_S + 4294967295  # what rmw reports for "no limit"
_INFINITE = QosTime(sec=2147483647, nsec=4294967295)


def message_class(msgtype: str) -> Type:
    """'pkg/msg/Type' -> the installed rclpy message class; ValueError naming what is missing."""
    package, _, name = normalise_type_name(msgtype).split("/")
    try:
        module = importlib.import_module(f"{package}.msg")
        return getattr(module, name)
    except (ImportError, AttributeError):
        raise ValueError(f"message type {msgtype} is not installed for rclpy (no Python module {package}.msg "
                         f"with {name}); install or build the package '{package}'") from None


def publisher_qos(profiles: Sequence[Qos], default_depth: int = 10) -> QoSProfile:
    """The QoS to replay a topic with: the recorded offered profiles' common denominator.

    Reliable unless some recorded publisher was best effort; transient-local only if every one was.
    """
    reliable = not profiles or all(p.reliability == QosReliability.RELIABLE for p in profiles)
    latched = bool(profiles) and all(p.durability == QosDurability.TRANSIENT_LOCAL for p in profiles)
    depth = max([p.depth for p in profiles if p.depth > 0] or [default_depth])
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def subscription_qos(offered: Sequence[QoSProfile], depth: int = 100) -> QoSProfile:
    """What a recorder subscribes with so it matches every publisher (rosbag2's adaptive QoS)."""
    reliable = bool(offered) and all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    latched = bool(offered) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


#: what rclcpp::ClockQoS is, and rclpy's TimeSource subscribes /clock with: keep last 1, best effort
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)

_POLICIES = {"history": HistoryPolicy, "reliability": ReliabilityPolicy, "durability": DurabilityPolicy,
             "liveliness": LivelinessPolicy}
_DURATIONS = ("deadline", "lifespan", "liveliness_lease_duration")
_VALUES = ("depth", "avoid_ros_namespace_conventions")


def qos_overrides(path: str) -> Dict[str, QoSProfile]:
    """A `--qos-profile-overrides-path` file, as ros2 bag reads it: topic -> {history: keep_last,
    depth: 10, reliability: reliable, durability: transient_local, deadline: {sec: 1, nsec: 0}, ...}.

    ValueError naming the file, the topic and the key for anything else."""
    import yaml

    try:
        with open(path, encoding="utf-8") as f:
            data = yaml.safe_load(f) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"QoS overrides {path}: cannot read it ({exc})") from None
    if not isinstance(data, dict):
        raise ValueError(f"QoS overrides {path}: expected topic names mapped to QoS profiles")
    profiles = {}
    for topic, entry in data.items():
        where = f"QoS overrides {path}, topic {topic}"
        if not isinstance(entry, dict):
            raise ValueError(f"{where}: expected a mapping of QoS policies")
        values = {}
        for key, value in entry.items():
            if key in _POLICIES:
                try:
                    values[key] = _POLICIES[key].get_from_short_key(str(value))
                except KeyError:
                    allowed = ", ".join(k for k in _POLICIES[key].short_keys())
                    raise ValueError(f"{where}: {key} '{value}', allowed: {allowed}") from None
            elif key in _DURATIONS:
                if not (isinstance(value, dict) and set(value) == {"sec", "nsec"}):
                    raise ValueError(f"{where}: {key} needs both sec and nsec, got {value!r}")
                values[key] = Duration(seconds=value["sec"], nanoseconds=value["nsec"])
            elif key in _VALUES:
                if (isinstance(value, bool) != (key == "avoid_ros_namespace_conventions")
                        or (key == "depth" and (not isinstance(value, int) or value < 0))):
                    raise ValueError(f"{where}: {key} {value!r} is not valid")
                values[key] = value
            else:
                raise ValueError(f"{where}: unknown key '{key}' (allowed: {', '.join([*_POLICIES, *_DURATIONS, *_VALUES])})")
        profiles["/" + str(topic).lstrip("/")] = QoSProfile(**{"history": HistoryPolicy.KEEP_LAST, "depth": 10, **values})
    return profiles


def _qos_time(d: Duration) -> QosTime:
    ns = int(d.nanoseconds)
    if ns <= 0 or ns >= _INFINITE_NS:
        return _INFINITE
    sec, nsec = divmod(ns, NS_PER_S)
    return QosTime(sec=sec, nsec=nsec)


def _enum(target, policy, default):
    """rclpy policy enum -> the rosbags enum member of the same name (rosbags' default otherwise)."""
    name = getattr(policy, "name", "").upper()
    return target.__members__.get(name, default)


def bag_qos(profile: QoSProfile) -> Qos:
    """An rclpy QoSProfile (e.g. a publisher's, from get_publishers_info_by_topic) -> rosbag2 Qos."""
    return Qos(
        history=_enum(QosHistory, profile.history, QosHistory.UNKNOWN),
        depth=int(profile.depth),
        reliability=_enum(QosReliability, profile.reliability, QosReliability.UNKNOWN),
        durability=_enum(QosDurability, profile.durability, QosDurability.UNKNOWN),
        deadline=_qos_time(profile.deadline),
        lifespan=_qos_time(profile.lifespan),
        liveliness=_enum(QosLiveliness, profile.liveliness, QosLiveliness.UNKNOWN),
        liveliness_lease_duration=_qos_time(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


class StopFlag:
    """Set by SIGINT / SIGTERM (handlers installed while in a `with` block), so loops end cleanly."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self._old = {}

    def __enter__(self) -> "StopFlag":
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, lambda *_: self.event.set())
        return self

    def __exit__(self, *exc) -> None:
        for sig, handler in self._old.items():
            signal.signal(sig, handler)

    @property
    def stopped(self) -> bool:
        return self.event.is_set()

    def wait(self, seconds: float) -> bool:
        """Sleep up to `seconds`; True when stopped meanwhile."""
        return self.event.wait(max(0.0, seconds))

