"""The ``main`` of every node: ``--help``, init, spin, guaranteed shutdown.

The executor: rclpy's C++ ``EventsExecutor`` by default, which serves a 1 kHz
subscription-to-publication loop with about half the latency of the Python
``SingleThreadedExecutor`` (measured by ``python -m tau_haptics_ros bench``); the
environment variable ``TAU_HAPTICS_EXECUTOR=single`` selects the latter. Objects built at
start are frozen out of the garbage collector before spinning (``gc.freeze``), and a node
freezes again what a later phase builds (:func:`freeze_garbage`: the wall controller after
a design, the device at its start): a full collection over python-control's and scipy's
objects of one LQR design stalled the 1 kHz loop for 130-140 ms (measured).

Scheduling: a node that declares the scheduling parameters (:func:`declare_scheduling`)
runs every thread of its process, its DDS threads included, at the priority they ask for once
its executor exists, as a real device's control loop runs above the other work of its
computer: ``niceness`` (-20..19, Linux per-thread nice; 0, the default, leaves it) and
``realtime_priority`` (1..99: ``SCHED_FIFO`` at that priority, as ros2_control's controller
manager asks for 50; 0, the default, none). FIFO suits a loop that leaves the CPU idle most
of each period: a FIFO thread that keeps a CPU busy for most of a second is throttled by the
kernel (``sched_rt_runtime_us``: 50 ms of every second go to normal tasks), which stalls the
loop for 50 ms; niceness has no such stall. Where the process may not (no
``CAP_SYS_NICE``, an ``ulimit -r`` / ``-e`` too low), the node runs on at normal priority
and says why: the outcome is the node's ``scheduling`` attribute (see
:func:`set_scheduling`), which its status reports.
"""

import faulthandler
import functools
import gc
import os
import signal
import sys
import threading

import rclpy
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

__all__ = ['run_node', 'make_executor', 'EXECUTORS', 'SCHEDULING_PARAMETERS',
           'REALTIME_PRIORITY_RANGE', 'NICENESS_RANGE', 'declare_scheduling',
           'set_scheduling', 'node_scheduling', 'reapply_scheduling', 'freeze_garbage', 'unset',
           'QuietShutdown']

#: s: the longest a spinning node takes to see a stop request (SIGINT, SIGTERM).
STOP_POLL = 0.1
#: s the teardown (executor, node, context) may take before the process dumps every
#: thread's Python stack to stderr and exits with 1 (faulthandler: it needs no GIL)
TEARDOWN_TIMEOUT = 10.0
#: Executors a node can spin in, by the name ``TAU_HAPTICS_EXECUTOR`` gives.
EXECUTORS = ('events', 'single')


def unset(parameter):
    """Tell whether a typed parameter declared without a default was given no value.

    ``parameter`` is what ``node.get_parameter_or(name, None)`` returns: None, or a
    Parameter of type NOT_SET where the name was declared by type and not overridden.
    """
    return parameter is None or parameter.type_ == Parameter.Type.NOT_SET


class QuietShutdown:
    """Node mixin: a callback that a shutdown interrupts ends quietly (Ctrl-C, SIGTERM).

    rclpy's signal handler invalidates the context at once, so a timer or subscription
    callback running then fails in its next publish ("publisher's context is invalid"),
    or Python raises KeyboardInterrupt in the middle of it; the EventsExecutor logs either as
    FATAL with a traceback. Every callback of
    ``create_timer`` and ``create_subscription`` is wrapped: an exception raised while the
    context is shut down, or a KeyboardInterrupt, is the shutdown, not an error, and is
    dropped (the context shut down if it is not yet); any other is raised.
    Use as ``class MyNode(QuietShutdown, Node)``.
    """

    def create_timer(self, timer_period_sec, callback, *args, **kwargs):
        """Create a timer whose callback ends quietly at shutdown (see the class text)."""
        return super().create_timer(timer_period_sec, self._quiet(callback), *args, **kwargs)

    def create_subscription(self, msg_type, topic, callback, *args, **kwargs):
        """Create a subscription whose callback ends quietly at shutdown."""
        return super().create_subscription(msg_type, topic, self._quiet(callback), *args,
                                           **kwargs)

    def _quiet(self, callback):
        context = self.context

        @functools.wraps(callback)     # rclpy reads the callback's signature through it
        def call(*args):
            try:
                return callback(*args)
            except KeyboardInterrupt:
                # Ctrl-C: rclpy's handler shuts the context down and chains to Python's,
                # which raises here, mid-callback; the spin loop ends on the shutdown
                context.try_shutdown()
                return None
            except Exception:
                if context.ok():
                    raise
                return None            # shut down mid-callback: nothing to publish to
        return call


def make_executor(kind=None, context=None):
    """Return an executor: ``kind`` 'events' or 'single' (default: TAU_HAPTICS_EXECUTOR)."""
    kind = kind or os.environ.get('TAU_HAPTICS_EXECUTOR', 'events')
    if kind not in EXECUTORS:
        raise ValueError(f'TAU_HAPTICS_EXECUTOR: expected one of {EXECUTORS}, got {kind!r}')
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


#: The parameters a node declares to ask for a scheduling priority (0: none).
SCHEDULING_PARAMETERS = ('realtime_priority', 'niceness')
#: The values each takes, both ends included.
REALTIME_PRIORITY_RANGE = (0, 99)
NICENESS_RANGE = (-20, 19)


def declare_scheduling(node):
    """Declare ``realtime_priority`` (0..99) and ``niceness`` (-20..19) on ``node``, read-only.

    Both default to 0: normal scheduling.
    """
    node.declare_parameter('realtime_priority', 0, ParameterDescriptor(
        description='SCHED_FIFO priority of every thread of the process, 1..99 (Linux); '
                    '0: none', read_only=True,
        integer_range=[IntegerRange(from_value=REALTIME_PRIORITY_RANGE[0],
                                    to_value=REALTIME_PRIORITY_RANGE[1], step=1)]))
    node.declare_parameter('niceness', 0, ParameterDescriptor(
        description='nice value of every thread of the process, -20 (first) .. 19 (Linux); '
                    '0: as started', read_only=True,
        integer_range=[IntegerRange(from_value=NICENESS_RANGE[0], to_value=NICENESS_RANGE[1],
                                    step=1)]))


def set_scheduling(realtime_priority=0, niceness=0):
    """Run every thread of this process at a niceness and/or ``SCHED_FIFO`` priority (Linux).

    Threads already there are skipped, so calling it again catches only threads started
    since. Zero for both asks for nothing.

    Returns
    -------
    dict
        ``realtime_priority``, ``niceness`` (as asked); ``granted`` (bool: every thread runs
        so); ``threads`` (how many); ``reason`` (why not, or None).
    """
    priority, nice = int(realtime_priority), int(niceness)
    out = {'realtime_priority': priority, 'niceness': nice, 'granted': False, 'threads': 0,
           'reason': None}
    if not (priority or nice):
        out['reason'] = 'not asked for (realtime_priority 0, niceness 0)'
        return out
    if not (hasattr(os, 'sched_setscheduler') and hasattr(os, 'setpriority')):
        out['reason'] = 'this OS sets no per-thread priority here (Linux only)'
        return out
    try:
        threads = [int(tid) for tid in os.listdir('/proc/self/task')]
    except OSError:
        threads = [threading.get_native_id()]     # the calling thread only
    wanted = os.sched_param(priority)
    for tid in threads:
        try:
            if nice and os.getpriority(os.PRIO_PROCESS, tid) != nice:
                os.setpriority(os.PRIO_PROCESS, tid, nice)      # a thread's own nice value
            if priority and (os.sched_getscheduler(tid) != os.SCHED_FIFO
                             or os.sched_getparam(tid).sched_priority != priority):
                os.sched_setscheduler(tid, os.SCHED_FIFO, wanted)
        except ProcessLookupError:
            continue                            # a thread that has ended since the listing
        except PermissionError as err:
            asked = ' and '.join(([f'SCHED_FIFO at priority {priority}'] if priority else [])
                                 + ([f'niceness {nice}'] if nice else []))
            out['reason'] = (f'{asked} refused ({err.strerror}): it needs CAP_SYS_NICE or '
                             f'rtprio / nice limits (ulimit -r, -e) that allow it; running at '
                             f'normal priority')
            return out
        out['threads'] += 1
    out['granted'] = True
    return out


def node_scheduling(node):
    """Apply ``node``'s scheduling parameters (:func:`set_scheduling`); None if none asked."""
    if not node.has_parameter('realtime_priority'):
        return None
    asked = {name: node.get_parameter(name).value for name in SCHEDULING_PARAMETERS}
    return set_scheduling(**asked) if any(asked.values()) else None


def reapply_scheduling(node):
    """Bring the threads started since ``node``'s scheduling was granted under it too.

    DDS starts threads as it matches peers; a node calls this once they have matched (the
    device at its start, the controller at its first state). Nothing if nothing was granted.
    """
    if node.scheduling and node.scheduling['granted']:
        node.scheduling = node_scheduling(node)


def _apply_scheduling(node):
    node.scheduling = node_scheduling(node)
    outcome = node.scheduling
    if outcome is None:
        return
    if outcome['granted']:
        node.get_logger().info(f"realtime_priority {outcome['realtime_priority']}, niceness "
                               f"{outcome['niceness']} on {outcome['threads']} threads")
    else:
        node.get_logger().warning(outcome['reason'])
    report = getattr(node, 'on_scheduling', None)
    if report is not None:
        report()


def freeze_garbage():
    """Move every object alive now out of the cyclic collector's reach (``gc.freeze``).

    For what a node keeps from a phase of its life (a design, a start): a full collection
    then scans only what the loop itself allocates since. Nothing is collected here, so it
    costs no pause; garbage frozen with it stays (a design's temporaries: kilobytes).
    """
    gc.freeze()


def run_node(node_factory, doc, args=None):
    """Create a node with ``node_factory()`` and spin it until shutdown.

    ``--help`` / ``-h`` before any ``--ros-args`` prints ``doc`` and returns 0 without
    starting ROS, so ``ros2 run tau_haptics_ros <node> --help`` documents the node. A node
    that cannot be created (an invalid parameter, a missing file) is reported on stderr with
    the reason, and 2 is returned.

    SIGINT (Ctrl-C) and SIGTERM end the node cleanly with 0: this process' own handlers
    only ask the spin loop to stop (rclpy's are not installed: they invalidate the context
    at once and let Python raise KeyboardInterrupt in the middle of a callback, which then
    fails to publish, or in the middle of pybind11's argument conversion, which turns it into
    a RuntimeError: measured, 1 to 3 of 3 nodes per Ctrl-C). The callback running finishes,
    the loop stops within ``STOP_POLL`` s, and the node, executor and context are shut down
    in order. A teardown that has not finished after ``TEARDOWN_TIMEOUT`` s ends the process
    with 1 and every thread's stack on stderr: Fast DDS 2.14's participant teardown can wait
    for ever, spinning with the GIL held, on a discovery callback that peers leaving at the
    same moment started (measured: 3 of 233 rounds of ``test_ros_shutdown`` on a loaded
    machine, in ``DomainParticipant::set_listener``; README, "Clean life cycle").
    """
    argv = list(sys.argv if args is None else args)
    user_args = argv[1:argv.index('--ros-args')] if '--ros-args' in argv else argv[1:]
    if '--help' in user_args or '-h' in user_args:
        print(doc.strip())
        print('\nRun: ros2 run tau_haptics_ros <node> --ros-args --params-file <file>.yaml')
        return 0
    stop = threading.Event()
    main = threading.current_thread() is threading.main_thread()    # (signals: main only)
    previous = {sig: signal.signal(sig, lambda signum, frame: stop.set())
                for sig in (signal.SIGINT, signal.SIGTERM)} if main else {}
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    executor = None
    try:
        try:
            node = node_factory()
        except (KeyboardInterrupt, ExternalShutdownException):
            raise
        except Exception as err:  # a bad parameter or file: refuse to start, say why
            if stop.is_set():
                return 0          # a signal during start-up: a shutdown, not a refusal
            print(f'{argv[0]}: refused to start: {type(err).__name__}: {err}', file=sys.stderr)
            return 2
        # what start-up built lives as long as the node: out of the cyclic collector's way,
        # or one full collection (~0.1 s over the ~130 000 objects of Pinocchio, numpy,
        # python-control) stalls the 1 kHz loop for a hundred periods
        gc.collect()
        gc.freeze()
        executor = make_executor()
        executor.add_node(node)
        _apply_scheduling(node)      # after the executor: its threads too
        # spin_once in a loop, not spin(): rclpy 7.1.6's EventsExecutor.spin() serves no
        # callback and ignores shutdown when called from a node process's main thread; and
        # the loop is where a signal's stop request is seen
        while rclpy.ok() and not stop.is_set():
            executor.spin_once(timeout_sec=STOP_POLL)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        faulthandler.dump_traceback_later(TEARDOWN_TIMEOUT, exit=True)
        try:
            if executor is not None:
                executor.shutdown()
            if node is not None:
                node.destroy_node()
            if rclpy.ok():
                rclpy.shutdown()
        finally:
            faulthandler.cancel_dump_traceback_later()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0
