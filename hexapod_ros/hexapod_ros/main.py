"""The Jazzy main pattern for every node of the graph."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable

import rclpy
from hexapod.errors import HexapodError
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation

RCLError = rclpy_implementation.RCLError
from rclpy.node import Node


#: s, how long a Python thread may hold the GIL while another waits for it (the interpreter's
#: default is 5 ms). Nodes with a thread of their own on a deadline (the driver's reader thread
#: closing the length loop, the virtual device's physics, the trajectory pacer) share the GIL with
#: the executor; a shorter interval bounds how long such a thread waits behind a callback.
GIL_SWITCH_INTERVAL = float(os.environ.get("HEXAPOD_GIL_SWITCH_INTERVAL", "0.0005"))


def run_node(make_node: Callable[[], Node], args: list[str] | None = None) -> int:
    """Init rclpy, build the node, spin until Ctrl-C or shutdown, clean up.

    A configuration error of the user (a bad design file, an invalid
    parameter, a parameter of the wrong type or outside its declared range)
    is printed as one line and gives exit code 2, no traceback.
    A node with a ``finished`` attribute (an rclpy Future) ends the process
    when that future completes (e.g. a trajectory that reached its duration).
    """
    sys.setswitchinterval(GIL_SWITCH_INTERVAL)
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        finished = getattr(node, "finished", None)
        if finished is None:
            rclpy.spin(node)
        else:
            rclpy.spin_until_future_complete(node, finished)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        # Ctrl-C shuts the context down from the signal handler; an executor that was about to
        # build its next wait set then fails on the invalid context: that is the shutdown too.
        if rclpy.ok():
            raise
    except (HexapodError, ParameterException) as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
