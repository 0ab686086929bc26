"""The ``main`` of every node: ``--help``, init, spin, guaranteed shutdown."""

import sys

import rclpy
from rclpy.executors import ExternalShutdownException

__all__ = ['run_node']


def run_node(node_factory, doc, args=None):
    """Create a node with ``node_factory()`` and spin it until shutdown.

    ``--help`` / ``-h`` before any ``--ros-args`` prints ``doc`` and returns 0 without
    starting ROS, so ``ros2 run tau_haptics_ros <node> --help`` documents the node. A node
    that cannot be created (an invalid parameter, a missing file) is reported on stderr with
    the reason, and 2 is returned.
    """
    argv = list(sys.argv if args is None else args)
    user_args = argv[1:argv.index('--ros-args')] if '--ros-args' in argv else argv[1:]
    if '--help' in user_args or '-h' in user_args:
        print(doc.strip())
        print('\nRun: ros2 run tau_haptics_ros <node> --ros-args --params-file <file>.yaml')
        return 0
    rclpy.init(args=argv)
    node = None
    try:
        try:
            node = node_factory()
        except (KeyboardInterrupt, ExternalShutdownException):
            raise
        except Exception as err:  # a bad parameter or file: refuse to start, say why
            print(f'{argv[0]}: refused to start: {type(err).__name__}: {err}', file=sys.stderr)
            return 2
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0
