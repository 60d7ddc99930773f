"""tf2_msgs and hri_msgs as installed (the real packages, or scripts/interfaces built by setup.sh) have
the real packages' type names and RIHS01 type hashes, so /tf and /humans/... talk to a full ROS install."""

from __future__ import annotations

import json

import pytest
from rosbags.typesys import Stores, get_typestore

from muc_ros.bag.typestore import share_prefixes

#: RIHS01 of hri_msgs/msg/IdsList as ros4hri/hri_msgs defines it (humble-devel and later, REP-155),
#: computed from its msg/IdsList.msg with rosidl; the rosbags store has no hri_msgs to compare with
HRI_IDS_LIST_RIHS01 = "RIHS01_7e0812d1ac945c98fd3e393568d581ad0ab567f37b24eff633eab778c1bfe62d"


def installed_hash(msgtype: str) -> str:
    """The hash rosidl generated for `pkg/msg/Type` into share/<pkg>/msg/<Type>.json."""
    package, _, name = msgtype.split("/")
    for prefix in share_prefixes():
        path = prefix / "share" / package / "msg" / f"{name}.json"
        if path.is_file():
            hashes = json.loads(path.read_text(encoding="utf-8"))["type_hashes"]
            return next(h["hash_string"] for h in hashes if h["type_name"] == msgtype)
    pytest.fail(f"no share/{package}/msg/{name}.json under {share_prefixes()}: run scripts/setup.sh")


def test_tf_message_hash_is_the_real_tf2_msgs_one():
    # rosbags' Jazzy store carries the real tf2_msgs definitions: an independent oracle
    assert installed_hash("tf2_msgs/msg/TFMessage") == get_typestore(Stores.ROS2_JAZZY).hash_rihs01(
        "tf2_msgs/msg/TFMessage")


def test_ids_list_hash_is_the_real_hri_msgs_one():
    assert installed_hash("hri_msgs/msg/IdsList") == HRI_IDS_LIST_RIHS01


def test_python_classes_import_with_the_real_fields():
    from hri_msgs.msg import IdsList
    from tf2_msgs.msg import TFMessage

    assert IdsList.get_fields_and_field_types() == {"header": "std_msgs/Header", "ids": "sequence<string>"}
    assert TFMessage.get_fields_and_field_types() == {"transforms": "sequence<geometry_msgs/TransformStamped>"}
