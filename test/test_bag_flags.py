"""ros2 bag habits without DDS: topic selection, the playback clock, remaps, QoS override files, flag
names, `bag info`'s ROS Distro line, a closed pipe, and what `muc-ros --help` imports."""

from __future__ import annotations

import subprocess
import sys

import pytest
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

from muc_ros.cli.bag import add_parser
from muc_ros.cli.main import build_parser, split_ros_args
from muc_ros.core.playback_clock import PlaybackClock
from muc_ros.core.topic_filter import TopicFilter
from muc_ros.ros.bag_graph import qos_overrides
from muc_ros.ros.bag_play import parse_remaps

NS = 1_000_000_000
TOPICS = ["/cam0/image", "/cam0/view_estimate", "/cam1/view_estimate", "/fused_body", "/clock", "/_hidden/x"]


def test_topic_filter_follows_rosbag2s_rules():
    assert TopicFilter(all=True).select(TOPICS) == TOPICS[:-1]  # hidden topics never
    assert TopicFilter(topics=["fused_body"]).select(TOPICS) == ["/fused_body"]
    # --regex matches a part of the name (regex_search); --topics and --regex add up
    assert TopicFilter(regex="view_est", topics=["/clock"]).select(TOPICS) == [
        "/cam0/view_estimate", "/cam1/view_estimate", "/clock"]
    # exclusions work on top of everything, --all included
    assert TopicFilter(all=True, exclude_regex="^/cam0", exclude_topics=["/clock"]).select(TOPICS) == [
        "/cam1/view_estimate", "/fused_body"]
    assert TopicFilter().select(TOPICS) == [] and not TopicFilter().selects_anything
    with pytest.raises(ValueError, match="--exclude-regex: '\\(' is not a regular expression"):
        TopicFilter(all=True, exclude_regex="(")


def test_playback_clock_runs_at_the_rate_between_messages_and_restarts_each_pass():
    clock = PlaybackClock(start_ns=100 * NS, rate=2.0)
    assert clock.now_ns(5.0) == 100 * NS  # before the first pass: the bag's start
    clock.start_pass(100 * NS, wall_s=10.0)
    assert clock.due_wall_s(101 * NS) == pytest.approx(10.5)  # 1 s of bag at rate 2
    assert clock.now_ns(10.25) == 100 * NS + NS // 2
    clock.start_pass(100 * NS, wall_s=20.0)  # --loop: the clock jumps back to the start
    assert clock.now_ns(20.0) == 100 * NS
    with pytest.raises(ValueError, match="rate"):
        PlaybackClock(0, 0.0)


def test_remap_rules():
    assert parse_remaps(["cam0/image:=/left/image", "/a:=b"]) == {"/cam0/image": "/left/image", "/a": "/b"}
    with pytest.raises(ValueError, match="'cam0/image' is not of the form old_topic:=new_topic"):
        parse_remaps(["cam0/image"])


def test_qos_override_file_as_ros2_bag_reads_it(tmp_path):
    path = tmp_path / "qos.yaml"
    path.write_text("/cam0/image:\n  reliability: best_effort\n  depth: 3\n"
                    "fused_body:\n  durability: transient_local\n  deadline: {sec: 1, nsec: 500}\n")
    profiles = qos_overrides(str(path))
    assert profiles["/cam0/image"].reliability == ReliabilityPolicy.BEST_EFFORT and profiles["/cam0/image"].depth == 3
    assert profiles["/fused_body"].durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert profiles["/fused_body"].deadline.nanoseconds == NS + 500
    path.write_text("/a:\n  reliability: sometimes\n")
    with pytest.raises(ValueError, match="topic /a: reliability 'sometimes', allowed: .*best_effort"):
        qos_overrides(str(path))
    path.write_text("/a:\n  deadline: {sec: 1}\n")
    with pytest.raises(ValueError, match="deadline needs both sec and nsec"):
        qos_overrides(str(path))


@pytest.mark.parametrize("argv, expected", [
    (["play", "b", "-r", "2", "-l", "--start-offset", "1.5", "--clock", "100", "-m", "a:=b", "-d", "0.5"],
     {"rate": 2.0, "loop": True, "start_offset": 1.5, "clock": 100.0, "remap": ["a:=b"], "delay": 0.5}),
    (["play", "b", "--clock"], {"clock": 40.0}),  # ros2 bag play's default frequency
    (["play", "b", "--start", "2", "--duration", "3"], {"start_offset": 2.0, "playback_duration": 3.0}),
    (["record", "--topics", "/a", "-s", "mcap", "-o", "out", "-d", "60", "-b", "1024", "-e", "cam", "-x", "img",
      "--exclude-topics", "/b", "--use-sim-time"],
     {"topics": ["/a"], "output": "out", "max_bag_duration": 60.0, "max_bag_size": 1024, "regex": "cam",
      "exclude_regex": "img", "exclude_topics": ["/b"], "use_sim_time": True}),
    (["record", "-a", "--exclude-regex", "img"], {"all": True, "exclude_regex": "img"}),
])
def test_ros2_bag_flag_names_parse(argv, expected):
    args = build_parser().parse_args(["bag", *argv])
    assert {k: getattr(args, k) for k in expected} == expected
    assert args.takes_ros_args


@pytest.mark.parametrize("argv", [["play", "b", "--clock", "0"], ["play", "b", "-r", "-1"],
                                  ["record", "-a", "-b", "100"], ["play", "b", "--clock", "5", "--clock-topics-all"]])
def test_bad_flag_values_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        build_parser().parse_args(["bag", *argv])
    assert exit_info.value.code == 2


def test_ros_args_are_split_off_for_the_node():
    assert split_ros_args(["bag", "play", "b", "--ros-args", "-r", "__node:=p"]) == (
        ["bag", "play", "b"], ["--ros-args", "-r", "__node:=p"])
    assert split_ros_args(["run"]) == (["run"], [])
    assert callable(add_parser)


def _cli(*args: str, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "muc_ros.cli.main", *args], capture_output=True, text=True,
                          timeout=120, **kwargs)


def test_ros_args_refused_by_a_command_without_a_node(tmp_path):
    result = _cli("bag", "info", str(tmp_path), "--ros-args", "-r", "a:=b")
    assert result.returncode == 2 and "takes no --ros-args" in result.stderr


def test_help_and_bag_info_import_neither_torch_nor_rclpy(tmp_path):
    from test_bag_split import T0, _write

    _write(tmp_path / "bag", [T0, T0 + NS])
    probe = ("import sys, runpy\nsys.argv = ['muc-ros'] + sys.argv[1:]\n"
             "try:\n    runpy.run_module('muc_ros.cli.main', run_name='__main__')\nexcept SystemExit:\n    pass\n"
             "print('LOADED', ' '.join(m for m in ('torch', 'rclpy', 'numpy', 'cv2', 'mcap') if m in sys.modules))")
    help_run = subprocess.run([sys.executable, "-c", probe, "--help"], capture_output=True, text=True, timeout=120)
    assert "usage: muc-ros" in help_run.stdout
    help_loaded = help_run.stdout.strip().splitlines()[-1].split()[1:]
    assert set(help_loaded) <= {"numpy"}, f"muc-ros --help imports {help_loaded}"
    info_run = subprocess.run([sys.executable, "-c", probe, "bag", "info", str(tmp_path / "bag")], capture_output=True,
                              text=True, timeout=120)
    loaded = info_run.stdout.strip().splitlines()[-1].split()[1:]
    assert "ROS Distro:        jazzy" in info_run.stdout
    assert "torch" not in loaded and "rclpy" not in loaded, loaded


def test_bag_info_into_a_closed_pipe_is_quiet(tmp_path):
    from test_bag_split import T0, _write

    _write(tmp_path / "bag", [T0, T0 + NS])
    proc = subprocess.Popen([sys.executable, "-m", "muc_ros.cli.main", "bag", "info", str(tmp_path / "bag")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader is gone before anything is written (`| head` that has had enough)
    _, err = proc.communicate(timeout=120)
    assert err == b"", err.decode()
    assert proc.returncode == 141
