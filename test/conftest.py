"""Shared pytest fixtures and helpers."""

from __future__ import annotations

import os
import pathlib

import pytest

REPO_ROOT = pathlib.Path(__file__).resolve().parents[1]
MSG_DIR = REPO_ROOT / "msg_defs" / "muc_msgs" / "msg"

_domain_counter = [0]


@pytest.fixture
def ros_domain_env() -> dict:
    """Environment for a graph test: a ROS domain of its own, discovery limited to localhost.

    Domains are spread by pytest-xdist worker and pid so parallel runs never share one.
    """
    _domain_counter[0] += 1
    domain = 100 + (os.getpid() * 7 + _domain_counter[0]) % 100
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(domain),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        PYTHONUNBUFFERED="1",
        # UDP on loopback: Fast DDS's shared-memory transport was seen to lose reliable samples when a
        # subscriber process stalls for a moment on this 2-core machine
        FASTDDS_BUILTIN_TRANSPORTS="UDPv4",
    )
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env
