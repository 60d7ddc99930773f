"""Shared pytest fixtures and helpers."""

from __future__ import annotations

import contextlib
import fcntl
import os
import pathlib
import tempfile
from typing import Iterator

import pytest

REPO_ROOT = pathlib.Path(__file__).resolve().parents[1]
MSG_DIR = REPO_ROOT / "muc_msgs" / "msg"

_domain_counter = [0]
#: ROS domain ids the graph tests use (0, the usual default, stays the users')
TEST_DOMAINS = range(100, 200)


@contextlib.contextmanager
def _claimed_domain() -> Iterator[int]:
    """A ROS domain id that no other test on this machine holds while the block runs.

    Each claim is an exclusive flock on a file named after the domain, so concurrent pytest runs (or
    xdist workers) never share a domain; the search starts at a pid-spread offset to avoid contention.
    """
    _domain_counter[0] += 1
    offset = os.getpid() * 7 + _domain_counter[0]
    for k in range(len(TEST_DOMAINS)):
        domain = TEST_DOMAINS[(offset + k) % len(TEST_DOMAINS)]
        lock = open(pathlib.Path(tempfile.gettempdir()) / f"muc_ros_test_domain_{domain}.lock", "w")
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            lock.close()
            continue
        try:
            yield domain
        finally:
            lock.close()  # releases the flock
        return
    raise RuntimeError(f"every ROS domain in {TEST_DOMAINS} is held by other test runs")


def _graph_env(domain: int) -> dict:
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


@pytest.fixture
def ros_domain_env() -> Iterator[dict]:
    """Environment for a graph test: a ROS domain of its own (_claimed_domain), discovery on localhost."""
    with _claimed_domain() as domain:
        yield _graph_env(domain)


@pytest.fixture
def other_ros_domain_env(ros_domain_env) -> Iterator[dict]:
    """A second environment like ros_domain_env, in another domain (isolation tests)."""
    with _claimed_domain() as domain:
        yield _graph_env(domain)
