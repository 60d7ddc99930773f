"""Start nodes, spin them, stop cleanly on Ctrl-C / SIGTERM; refuse bad configuration with exit code 2."""

from __future__ import annotations

import sys
import threading
from typing import Callable, List, Optional, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from muc_ros.encoder.base import EncoderUnavailable

EXIT_BAD_CONFIG = 2
#: what a node raises at start for a configuration it cannot run (parameters, model files, backends)
CONFIG_ERRORS = (ValueError, EncoderUnavailable, FileNotFoundError)


TORCH_THREADS_ENV = "MUC_ROS_TORCH_THREADS"


def set_torch_threads() -> None:
    """One torch thread per node process unless $MUC_ROS_TORCH_THREADS says otherwise.

    The networks here are small: with several threads, a thread descheduled by the other processes
    of a busy machine stalls every parallel op (measured: callbacks delayed by hundreds of ms, views
    piling up in the DDS queues), while one thread costs a few ms at most.
    """
    import os

    import torch

    value = os.environ.get(TORCH_THREADS_ENV, "1")
    if not value.isdigit() or int(value) < 1:
        raise SystemExit(f"{TORCH_THREADS_ENV}: got {value!r}, expected an integer >= 1")
    torch.set_num_threads(int(value))


def spin_each(nodes: List[Node]) -> None:
    """Spin every node on an executor of its own until rclpy shuts down; re-raises a node's error."""
    errors: List[BaseException] = []

    def spin(node: Node) -> None:
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        try:
            executor.spin()
        except ExternalShutdownException:
            pass
        except BaseException as exc:  # a node's error or Ctrl-C: stop the others, raise it in the main thread
            errors.append(exc)
            rclpy.try_shutdown()
        finally:
            executor.shutdown()

    threads = [threading.Thread(target=spin, args=(node,), name=node.get_name(), daemon=True) for node in nodes[1:]]
    for thread in threads:
        thread.start()
    spin(nodes[0])
    for thread in threads:
        thread.join()
    if errors:
        raise errors[0]


def run_nodes(make_nodes: Callable[[], List[Node]], args: Optional[Sequence[str]], prog: str) -> int:
    """rclpy.init(args), make the nodes, spin them until shutdown; returns the exit status.

    Each node has a SingleThreadedExecutor of its own, so its callbacks run one at a time; several
    nodes in one process spin in a thread each, so a slow encoder does not hold up the fusion node.
    rclpy's MultiThreadedExecutor is not used: on this 2-core machine its dispatch loop busy-polls
    its task list (measured: a whole core for one fusion node taking 4 x 30 Hz views, falling seconds
    behind and losing views), where a SingleThreadedExecutor takes a quarter of a core.
    """
    set_torch_threads()
    rclpy.init(args=list(args) if args is not None else None)
    nodes: List[Node] = []
    try:
        try:
            nodes = make_nodes()
        except CONFIG_ERRORS as exc:
            if not rclpy.ok():
                return 0  # stopped during start-up; the error is a consequence
            print(f"{prog}: {exc}", file=sys.stderr)
            return EXIT_BAD_CONFIG
        if not rclpy.ok():
            return 0  # Ctrl-C / SIGTERM while the nodes were starting
        spin_each(nodes)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise
        # Ctrl-C / SIGTERM arrived while starting: rclpy is shutting down, as asked
    finally:
        for node in nodes:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0
