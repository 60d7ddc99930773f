"""Node parameters: validation messages, muc_ros/config/muc.yaml documents them all, bringup layout, exit codes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from muc_ros.core.params import ENCODER_PARAMS, FUSION_PARAMS, ParameterError, validate, validate_fusion
from muc_ros.core.layout import ENCODER, FUSION, NodeEntry, read_layout

CONFIG = Path(__file__).resolve().parents[1] / "muc_ros" / "config" / "muc.yaml"


def defaults(specs):
    return {s.name: s.default for s in specs}


def lookup(params: dict, dotted: str):
    value = params
    for part in dotted.split("."):
        value = value[part]
    return value


@pytest.mark.parametrize("entry, specs", [("/**/encoder_node", ENCODER_PARAMS), ("/fusion_node", FUSION_PARAMS)])
def test_config_documents_every_parameter_with_its_default(entry, specs):
    params = yaml.safe_load(CONFIG.read_text())[entry]["ros__parameters"]
    text = CONFIG.read_text()
    for spec in specs:
        if spec.name == "camera_id":
            continue  # per camera, below
        assert lookup(params, spec.name) == spec.default, spec.name
        assert f"{spec.name.split('.')[-1]}:" in text


def test_config_values_validate():
    data = yaml.safe_load(CONFIG.read_text())
    validate_fusion({**defaults(FUSION_PARAMS), **flatten(data["/fusion_node"]["ros__parameters"])})
    shared = flatten(data["/**/encoder_node"]["ros__parameters"])
    for cam in ("cam0", "cam1", "cam2", "cam3"):
        validate(ENCODER_PARAMS, {**defaults(ENCODER_PARAMS), **shared,
                                  **data[f"/{cam}/encoder_node"]["ros__parameters"]})


def flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


@pytest.mark.parametrize("name, value, words", [
    ("fusion_mode", "mean", ["fusion_mode", "jrn+srn", "median", "average"]),
    ("slop", -1.0, ["slop", ">= 0"]),
    ("queue_size", 0, ["queue_size", ">= 1"]),
    ("view_topics", ["a", "a"], ["view_topics", "unique"]),
    ("min_views", 5, ["min_views", "1 to 4"]),
    ("camera_ids", ["a", "b"], ["camera_ids", "4 ids"]),
    ("qos.reliability", "sometimes", ["qos.reliability", "best_effort"]),
])
def test_invalid_fusion_parameter_names_it_and_the_allowed_values(name, value, words):
    values = defaults(FUSION_PARAMS)
    values[name] = value
    with pytest.raises(ParameterError) as err:
        validate_fusion(values)
    assert err.value.name == name
    for w in words:
        assert w in str(err.value)


def test_reference_camera_must_be_one_of_the_ids():
    values = {**defaults(FUSION_PARAMS), "camera_ids": ["a", "b", "c", "d"], "reference_camera": "z"}
    with pytest.raises(ParameterError, match="reference_camera.*a, b, c, d"):
        validate_fusion(values)


def test_encoder_needs_a_camera_id_and_a_known_backend():
    with pytest.raises(ParameterError, match="camera_id"):
        validate(ENCODER_PARAMS, defaults(ENCODER_PARAMS))
    with pytest.raises(ParameterError, match="backend.*simulated"):
        validate(ENCODER_PARAMS, {**defaults(ENCODER_PARAMS), "camera_id": "c", "backend": "magic"})


def test_bringup_layout_from_the_config():
    layout = read_layout(CONFIG)
    assert layout == [NodeEntry(ENCODER, f"/cam{i}") for i in range(4)] + [NodeEntry(FUSION, "/")]


def test_bringup_refuses_a_config_without_fusion(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("/cam0/encoder_node:\n  ros__parameters:\n    camera_id: cam0\n")
    with pytest.raises(ValueError, match="fusion_node"):
        read_layout(bad)
    bad.write_text("fusion_node: {}\n")
    with pytest.raises(ValueError, match="ros__parameters"):
        read_layout(bad)


@pytest.mark.parametrize("node, args, word", [
    ("fusion_node", ["-p", "min_views:=0"], "min_views"),
    ("fusion_node", ["-p", "slop:=fast"], "slop"),
    ("encoder_node", ["-p", "camera_id:=cam0", "-p", "backend:=magic"], "backend"),
    ("encoder_node", ["-p", "camera_id:=cam0", "-p", "box_source:=topic"], "box_source"),
])
def test_node_with_invalid_parameter_exits_non_zero_naming_it(node, args, word, ros_domain_env):
    proc = subprocess.run([sys.executable, "-m", f"muc_ros.ros.{node}", "--ros-args", *args],
                          capture_output=True, text=True, timeout=60, env=ros_domain_env)
    assert proc.returncode == 2, proc.stderr
    assert word in proc.stderr and "allowed" in proc.stderr
