"""``run_node``: the ``main()`` of every node executable (``ros2 run pneumatic_twins <executable>``).

Each node module ends with::

    def main(args=None):
        run_node(AeromovelPlantNode, "aeromovel_plant", args)

Under a sourced ROS 2 Jazzy this runs the node on rclpy (:mod:`twin_runtime.backends.rclpy_backend`). Where
rclpy cannot be imported it prints one line and exits 2; the same node then runs in-process with
``pneumatic-twins run <graph>`` (the local backend).
"""
from __future__ import annotations

import sys

from .backends.rclpy_backend import RCLPY_MISSING, check_node_arguments

__all__ = ["run_node", "RCLPY_MISSING"]


def run_node(cls, name: str, args=None) -> None:
    """Build ``cls(node)`` on an ``rclpy.node.Node`` called ``name``, spin, exit with its status.
    An argument that is not a ROS argument: one line naming it, exit 2 (rclpy would ignore it)."""
    status = check_node_arguments(name, sys.argv if args is None else list(args))
    if status is not None:
        sys.exit(status)
    try:
        import rclpy  # noqa: F401
    except ImportError:
        print(RCLPY_MISSING, file=sys.stderr)
        sys.exit(2)
    from .backends.rclpy_backend import spin_node
    status = spin_node(cls, name, args)
    sys.exit(status)
