"""Every muc_msgs message type round-trips through rclpy's CDR serialisation with every field set."""

from __future__ import annotations

import importlib

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from conftest import MSG_DIR

MESSAGE_NAMES = sorted(p.stem for p in MSG_DIR.glob("*.msg"))


def _fill(msg, seed: int):
    """Set every field of `msg` to a non-default value derived from `seed`; return msg."""
    rng = np.random.default_rng(seed)
    for name, type_str in msg.get_fields_and_field_types().items():
        current = getattr(msg, name)
        setattr(msg, name, _value_for(type_str, current, rng, seed))
    return msg


def _value_for(type_str: str, current, rng: np.random.Generator, seed: int):
    base = type_str.split("[")[0].split("<")[0]
    is_seq = type_str.startswith("sequence<") or "[" in type_str
    if type_str.startswith("sequence<"):
        base = type_str[len("sequence<"):].rstrip(">").split(",")[0]
    if is_seq:
        n = len(current) if "[" in type_str and not type_str.endswith("[]") else 3
        if base in ("float", "double"):
            return rng.standard_normal(n).astype(np.float32 if base == "float" else np.float64)
        if base in ("uint32", "int32", "uint8"):
            return rng.integers(0, 200, n).astype({"uint32": np.uint32, "int32": np.int32, "uint8": np.uint8}[base])
        if base == "string":
            return [f"s{seed}_{i}" for i in range(n)]
        module, _, cls = base.partition("/")
        msg_cls = getattr(importlib.import_module(f"{module}.msg"), cls)
        return [_fill(msg_cls(), seed + i + 1) for i in range(n)]
    if base in ("float", "double"):
        return float(rng.standard_normal())
    if base in ("uint32", "int32", "uint8", "uint16", "int64", "uint64"):
        return int(rng.integers(1, 200))
    if base == "string":
        return f"text{seed}"
    if base == "boolean":
        return True
    return _fill(type(current)(), seed + 7)


def _assert_equal(a, b, path: str):
    if hasattr(a, "get_fields_and_field_types"):
        for name in a.get_fields_and_field_types():
            _assert_equal(getattr(a, name), getattr(b, name), f"{path}.{name}")
    elif isinstance(a, (list, tuple)) and a and hasattr(a[0], "get_fields_and_field_types"):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_equal(x, y, f"{path}[{i}]")
    elif isinstance(a, (float, int, str, bool)):
        assert a == pytest.approx(b) if isinstance(a, float) else a == b, path
    else:
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=path)


def test_every_msg_file_is_generated():
    import muc_msgs.msg as generated

    assert MESSAGE_NAMES, "no .msg files found"
    for name in MESSAGE_NAMES:
        assert hasattr(generated, name), f"muc_msgs.msg.{name} missing: rebuild with scripts/setup.sh"


@pytest.mark.parametrize("name", MESSAGE_NAMES)
def test_round_trip_every_field(name):
    import muc_msgs.msg as generated

    original = _fill(getattr(generated, name)(), seed=len(name))
    data = serialize_message(original)
    restored = deserialize_message(data, getattr(generated, name))
    _assert_equal(original, restored, name)
    assert restored != getattr(generated, name)(), "filled message equals the default one: the filler set nothing"


def test_fixed_size_fields_match_smplx():
    from muc_msgs.msg import SmplxParams

    p = SmplxParams()
    sizes = {k: len(getattr(p, k)) for k in ("global_orient", "body_pose", "left_hand_pose", "right_hand_pose",
                                            "jaw_pose", "leye_pose", "reye_pose", "transl")}
    assert sizes == {"global_orient": 3, "body_pose": 63, "left_hand_pose": 45, "right_hand_pose": 45,
                     "jaw_pose": 3, "leye_pose": 3, "reye_pose": 3, "transl": 3}
