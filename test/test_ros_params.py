"""Node parameters: validation messages, muc_ros/config/muc.yaml documents them all, bringup layout, exit codes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from muc_ros.core.layout import ENCODER, FUSION, NodeEntry, read_layout
from muc_ros.core.param_file import ParamFileError, node_parameters
from muc_ros.core.params import (ENCODER_PARAMS, FUSION_PARAMS, ParameterError, expand_topic_name, topic_name_error,
                                  validate, validate_fusion)
from muc_ros.ros.probe import ProcessGroup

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
    ("slop", -1.0, ["slop", "from 0 to 10"]),
    ("queue_size", 0, ["queue_size", "from 1 to"]),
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


@pytest.mark.graph
@pytest.mark.parametrize("node, args, word", [
    ("fusion_node", ["-p", "min_views:=0"], "min_views"),
    ("fusion_node", ["-p", "slop:=fast"], "slop"),
    ("encoder_node", ["-p", "camera_id:=cam0", "-p", "backend:=magic"], "backend"),
    ("encoder_node", ["-p", "camera_id:=cam0", "-p", "box_source:=topic"], "box_source"),
    ("fusion_node", ["-p", "view_topics:=[bad name!]"], "view_topics"),
])
def test_node_with_invalid_parameter_exits_non_zero_naming_it(node, args, word, ros_domain_env):
    proc = subprocess.run([sys.executable, "-m", f"muc_ros.ros.{node}", "--ros-args", *args],
                          capture_output=True, text=True, timeout=60, env=ros_domain_env)
    assert proc.returncode == 2, proc.stderr
    assert word in proc.stderr and "allowed" in proc.stderr and "Traceback" not in proc.stderr


# --- one validation path: types, ROS names, parameter files as rclpy reads them ------------------

@pytest.mark.parametrize("name, value, words", [
    ("smoothing.enabled", "false", "got 'false' (a string), allowed: true or false"),
    ("smoothing.enabled", 1, "got 1 (an integer), allowed: true or false"),
    ("slop", True, "got True (a bool), allowed: a number"),
    ("slop", float("nan"), "allowed: a number"),
    ("queue_size", 2.0, "got 2.0 (a float), allowed: an integer"),
    ("device", 0, "got 0 (an integer), allowed: cpu, cuda"),
    ("view_topics", "cam0/view_estimate", "got 'cam0/view_estimate' (a string), allowed: a non-empty list"),
    ("view_topics", ["cam0/view", 3], "allowed: a non-empty list"),
    ("view_topics", ["bad name!"], "'bad name!' contains ' '"),
    ("view_topics", ["cam0/view", "/cam0/view"], "'cam0/view' and '/cam0/view' are both /cam0/view"),
])
def test_values_are_checked_by_type_not_by_truthiness(name, value, words):
    with pytest.raises(ParameterError, match=None) as err:
        validate_fusion({**defaults(FUSION_PARAMS), name: value, "min_views": 1})
    assert err.value.name == name and words in str(err.value), str(err.value)


def test_an_integer_is_a_number_and_relative_names_follow_the_namespace():
    values = validate_fusion({**defaults(FUSION_PARAMS), "slop": 1, "view_topics": ["a/v", "/a/v"]}, namespace="/ns")
    assert values["slop"] == 1.0 and type(values["slop"]) is float
    assert expand_topic_name("a/v", "/ns") == "/ns/a/v" and expand_topic_name("~/v", "/ns", "n") == "/ns/n/v"


NAMES = ["cam0/view_estimate", "/cam0/view_estimate", "~/view", "view", "_private/x", "a//b", "a/", "",
         "bad name!", "0cam/view", "cam/0view", "c~am", "~view", "caf\u00e9", "a-b", "/", "~", "a.b"]


def test_topic_name_rules_are_rcl_s():
    """rcl checks a name as given, then the name expanded (a subscription to 'a//b' fails there)."""
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.validate_full_topic_name import validate_full_topic_name
    from rclpy.validate_topic_name import validate_topic_name

    for name in NAMES:
        try:
            rcl_ok = validate_topic_name(name) and validate_full_topic_name(expand_topic_name(name, "/ns", "node"))
        except InvalidTopicNameException:
            rcl_ok = False
        assert (topic_name_error(name) == "") == rcl_ok, name


def test_live_parameters_are_the_issue_s_list_and_numbers_have_ranges():
    live = {s.name for s in FUSION_PARAMS if s.live}
    assert live == {"slop", "queue_size", "max_wait", "min_views", "min_period", "smoothing.enabled",
                    "smoothing.min_cutoff", "smoothing.beta", "smoothing.d_cutoff", "mesh_rate", "marker_rate",
                    "marker_face_stride", "fusion_mode"}
    for spec in FUSION_PARAMS + ENCODER_PARAMS:
        if spec.kind in (int, float):
            assert spec.low is not None and spec.high is not None, spec.name
            assert spec.validate(spec.default) == spec.default


def test_param_file_sections_as_rclpy_applies_them(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("fusion_node:\n  ros__parameters:\n    slop: 0.05\n"
                 "/**:\n  ros__parameters:\n    slop: 0.01\n    use_sim_time: true\n"
                 "/cam0/encoder_node:\n  ros__parameters:\n    camera_id: cam0\n"
                 "/*/fusion_node:\n  ros__parameters:\n    queue_size: 3\n"
                 "/ns:\n  fusion_node:\n    ros__parameters:\n      fusion_mode: jrn\n")
    # every matching section, in file order, the later one winning
    assert node_parameters(f, "/fusion_node") == {"slop": 0.01, "use_sim_time": True}
    assert node_parameters(f, "/ns/fusion_node") == {"slop": 0.01, "use_sim_time": True, "queue_size": 3,
                                                     "fusion_mode": "jrn"}
    for text, words in [("[1, 2]\n", "expected a ROS 2 parameter file"),
                        ("/fusion_node:\n  slop: 1\n", "entry '/fusion_node/slop' has no 'ros__parameters'"),
                        ("/fusion_node:\n  ros__parameters:\n    slop:\n", "parameter 'slop': got None"),
                        ("/fusion_node:\n  ros__parameters:\n    view_topics: [a, 1]\n", "one type"),
                        ("/fusion_*:\n  ros__parameters:\n    slop: 1.0\n", "token 'fusion_*' is not a name"),
                        ("/fusion_node: {ros__parameters: {a: 1}\n", "cannot read")]:
        f.write_text(text)
        with pytest.raises(ParamFileError) as err:
            node_parameters(f, "/fusion_node")
        assert str(f) in str(err.value) and words in str(err.value), str(err.value)


@pytest.mark.graph
def test_param_file_reader_agrees_with_an_rclpy_node(tmp_path, ros_domain_env):
    """The same files through a real rclpy node (which declares whatever the file gives it)."""
    files = {
        "plain": "/fusion_node:\n  ros__parameters:\n    slop: 0.05\n    smoothing: {enabled: true, beta: 2}\n",
        "wild": "/**:\n  ros__parameters:\n    use_sim_time: true\n    slop: 0.01\n"
                "/fusion_node:\n  ros__parameters:\n    slop: 0.03\n    view_topics: [a/v, b/v]\n",
        "nested": "/ns:\n  fusion_node:\n    ros__parameters:\n      queue_size: 7\n",
        "patterns": "/**/fusion_node:\n  ros__parameters:\n    queue_size: 9\n    slop: 0.5\n"
                    "/*:\n  ros__parameters:\n    queue_size: 4\n/*/fusion_node:\n  ros__parameters:\n    slop: 0.7\n"
                    "/**:\n  ros__parameters:\n    min_views: 2\n",
        "no_slash": "fusion_node:\n  ros__parameters:\n    fusion_mode: jrn\n",
    }
    # one process, one rclpy context per file and namespace (a process each would cost seconds apiece)
    node_code = (
        "import sys, json, rclpy\nfrom rclpy.context import Context\nfrom rclpy.node import Node\n"
        "for path, namespace in json.loads(sys.argv[1]):\n"
        "    ctx = Context()\n"
        "    rclpy.init(args=['--ros-args', '--params-file', path], context=ctx)\n"
        "    n = Node('fusion_node', namespace=namespace, context=ctx,\n"
        "             automatically_declare_parameters_from_overrides=True)\n"
        "    print(json.dumps({k: p.value for k, p in n._parameters.items()\n"
        "                      if k != 'start_type_description_service' and (k != 'use_sim_time' or p.value)},\n"
        "                     default=list))\n"
        "    n.destroy_node(); rclpy.shutdown(context=ctx)\n")
    cases = []
    for label, text in files.items():
        (tmp_path / f"{label}.yaml").write_text(text)
        cases += [(str(tmp_path / f"{label}.yaml"), namespace) for namespace in ("/", "/ns")]
    proc = subprocess.run([sys.executable, "-c", node_code, json.dumps(cases)], capture_output=True, text=True,
                          timeout=120, env=ros_domain_env)
    assert proc.returncode == 0, proc.stderr
    rclpy_views = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
    assert len(rclpy_views) == len(cases)
    for (path, namespace), rclpy_view in zip(cases, rclpy_views):
        fqn = "/fusion_node" if namespace == "/" else "/ns/fusion_node"
        assert node_parameters(path, fqn) == rclpy_view, (path, namespace)


@pytest.mark.graph
def test_slop_changes_live_and_the_next_sets_follow_it(tmp_path, ros_domain_env):
    config = tmp_path / "fusion.yaml"
    config.write_text(yaml.safe_dump({"/fusion_node": {"ros__parameters": {
        "view_topics": ["cam0/view_estimate", "cam1/view_estimate"], "min_views": 2, "slop": 0.02,
        "max_wait": 5.0, "min_period": 0.09, "fusion_mode": "average", "mesh_rate": 0.0, "marker_rate": 0.0,
        "queue_size": 100,
        "qos.depth": 100}}}))
    client = Path(__file__).parent / "procs" / "live_params_client.py"
    with ProcessGroup(tmp_path) as g:
        g.start("fusion", [sys.executable, "-m", "muc_ros.ros.fusion_node", "--ros-args", "--params-file",
                           str(config)], ros_domain_env)
        g.wait_for("fusion", "fusing 2 views", 60)
        g.start("client", [sys.executable, str(client)], ros_domain_env)
        assert g.wait("client", 120) == 0, g.output("client")
        assert g.stop("fusion") == 0, g.output("fusion")
    report = json.loads(g.output("client").strip().splitlines()[-1])
    assert report["accepted"] == {"successful": True, "reason": ""}
    assert [r["successful"] for r in report["refused"]] == [False] * 4
    assert "min_views" in report["refused"][2]["reason"] and "1 to 2" in report["refused"][2]["reason"]
    assert "got True (a bool)" in report["refused"][1]["reason"]
    assert report["slop_range"] == [[0.0, 10.0]] and not report["slop_read_only"]
    assert report["queue_size_range"] == [[1, 10000, 1]]
    fused = set(report["fused"])
    assert fused.isdisjoint(report["phase_a"])  # 40 ms apart, slop 20 ms: no set
    assert set(report["phase_b"]) <= fused  # slop 60 ms from the next set on (frames 100 ms apart: min_period 90 ms)
