"""The ``main`` of every node: ``--help``, init, spin, guaranteed shutdown.

The executor: rclpy's C++ ``EventsExecutor`` by default, which serves a 1 kHz
subscription-to-publication loop with about half the latency of the Python
``SingleThreadedExecutor`` (measured by ``python -m tau_haptics_ros bench``); the
environment variable ``TAU_HAPTICS_EXECUTOR=single`` selects the latter. Objects built at
start are frozen out of the garbage collector before spinning (``gc.freeze``).
"""

import gc
import os
import sys

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

__all__ = ['run_node', 'make_executor', 'EXECUTORS']

#: Executors a node can spin in, by the name ``TAU_HAPTICS_EXECUTOR`` gives.
EXECUTORS = ('events', 'single')


def make_executor(kind=None, context=None):
    """Return an executor: ``kind`` 'events' or 'single' (default: TAU_HAPTICS_EXECUTOR)."""
    kind = kind or os.environ.get('TAU_HAPTICS_EXECUTOR', 'events')
    if kind not in EXECUTORS:
        raise ValueError(f'TAU_HAPTICS_EXECUTOR: expected one of {EXECUTORS}, got {kind!r}')
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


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
    executor = None
    try:
        try:
            node = node_factory()
        except (KeyboardInterrupt, ExternalShutdownException):
            raise
        except Exception as err:  # a bad parameter or file: refuse to start, say why
            print(f'{argv[0]}: refused to start: {type(err).__name__}: {err}', file=sys.stderr)
            return 2
        # what start-up built lives as long as the node: out of the cyclic collector's way,
        # or one full collection (~0.1 s over the ~130 000 objects of Pinocchio, numpy,
        # python-control) stalls the 1 kHz loop for a hundred periods
        gc.collect()
        gc.freeze()
        executor = make_executor()
        executor.add_node(node)
        if isinstance(executor, SingleThreadedExecutor):
            executor.spin()
        else:
            # spin_once in a loop, not spin(): rclpy 7.1.6's EventsExecutor.spin() serves no
            # callback and ignores shutdown when called from a node process's main thread
            while rclpy.ok():
                try:
                    executor.spin_once(timeout_sec=0.1)
                except Exception:
                    # a callback that was running when a signal shut the context down
                    # cannot publish any more: that is the shutdown, not an error
                    if rclpy.ok():
                        raise
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0
