"""Benchmarks through the ROS graph: round trips, lockstep simulation, memory of each node.

Every node runs as its own process (``python -m tau_haptics_ros.ros.<node>``), DDS on
loopback, a domain of this run's own (:func:`~tau_haptics_ros.ros.experiment.ros_environment`).

- Round trip: this process publishes a JointState of every joint of TAU and times until the
  command that answers it arrives, through the real ``wall_controller`` (PID, config/pid.yaml,
  holding the first measured position) and through the bare ``echo`` node (namespace
  ``/echo``), interleaved message by message, so both see the same machine load.
- Lockstep: ``tau_sim`` (config/tau_sim.yaml, the paper's push) against the wall controller
  for ``lockstep_s`` of simulated time at 1 kHz; ``missed_steps`` from ``tau_sim/status``.
  The wall controller and tau_sim are the system description's (:mod:`.system`,
  :func:`bench_commands`); the controller is its real-device variant (no ``use_sim_time``),
  as this process plays its device during the round trips.
- Peak resident memory (VmHWM) of each node process, read before it is stopped.
"""

import gc
import json
import os
import pathlib
import sys
import tempfile
import time

import numpy as np
import rclpy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from ..sim.scenario import params_for
from . import system
from .experiment import mechanism_args, ros_environment, start_node, stop_nodes
from .experiment import spin_until as spin
from .qos import LATCHED
from .runner import make_executor

__all__ = ['run_ros_benchmarks', 'bench_commands', 'peak_rss_mb']

#: The bare answering node the round trips are compared with, in namespace ``/echo``.
ECHO_COMMAND = (sys.executable, '-m', 'tau_haptics_ros.ros.echo', '--ros-args',
                '-r', '__ns:=/echo')


def peak_rss_mb(pid):
    """Peak resident set size (VmHWM, MB) of a running process, or None if unreadable."""
    try:
        with open(f'/proc/{pid}/status') as status:
            for line in status:
                if line.startswith('VmHWM:'):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return None


def bench_commands(mech, lockstep_s=10.0):
    """Return the command lines of the benchmark's nodes by name, in start order.

    ``wall_controller`` is the system description's PID for the ideal device without the
    simulator (:func:`.system.node_command`; this process is its device at first), and
    ``tau_sim`` its simulator, each with ``mech``'s URDF (and the controller's joints and
    torque limit), tau_sim's ``lockstep_s`` (s) of simulated time and one subscriber to
    wait for; ``echo`` is :data:`ECHO_COMMAND`.
    """
    per_node = mechanism_args(mech, params_for(mech, 'pid'))
    controller = system.node_spec('wall_controller', 'pid', 'ideal', sim=False)
    sim = system.node_spec('tau_sim', 'pid', 'ideal', sim=True)
    return {
        'wall_controller': system.node_command(controller, per_node['wall_controller']),
        'echo': list(ECHO_COMMAND),
        'tau_sim': system.node_command(sim, [f'duration:={float(lockstep_s)}',
                                             'wait_for_subscribers:=1', *per_node['tau_sim']]),
    }


class _Target:
    """One answering node seen from here: its JointState publisher and command arrivals."""

    def __init__(self, node, prefix):
        self.pub = node.create_publisher(JointState, f'{prefix}/joint_states', 10)
        self.received = 0
        self.arrived = 0.0
        node.create_subscription(Float64MultiArray, f'{prefix}/effort_controller/commands',
                                 self._on_command, 10)

    def _on_command(self, msg):
        self.arrived = time.perf_counter()
        self.received += 1


def _percentiles(samples_s):
    us = 1e6 * np.asarray(samples_s)
    return float(np.percentile(us, 50)), float(np.percentile(us, 99))


def run_ros_benchmarks(mech, round_trips=2000, warmup=200, lockstep_s=10.0, timeout=5.0,
                       log_dir=None, progress=None):
    """Measure round trips, the lockstep run and each node's peak memory; return a dict.

    Parameters
    ----------
    mech : Mechanism
        The mechanism measured: the nodes load its URDF (joint names, torque limit) and the
        states sent are its home configuration.
    round_trips : int
        Round trips timed through each node, after ``warmup`` untimed ones.
    lockstep_s : float
        Simulated seconds of the lockstep run (1 kHz).
    timeout : float
        Longest wait for one answer (s) before the benchmark fails.
    """
    say = progress or (lambda line: None)
    env = ros_environment()
    log_dir = pathlib.Path(log_dir or tempfile.mkdtemp(prefix='tau_bench_'))
    log_dir.mkdir(parents=True, exist_ok=True)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(env['ROS_DOMAIN_ID']))
    node = rclpy.create_node('bench_probe', context=context)
    executor = make_executor('events', context=context)  # the least overhead on our side
    executor.add_node(node)
    out = {'node_executor': os.environ.get('TAU_HAPTICS_EXECUTOR', 'events')}
    procs = {}
    statuses = {}

    sim_progress = []  # (arrival time, simulated time) of tau_sim's statuses once started

    def on_status(key, msg):
        statuses[key] = json.loads(msg.data)
        if key == 'tau_sim' and statuses[key]['started']:
            sim_progress.append((time.monotonic(), statuses[key]['sim_time_s']))
    node.create_subscription(String, 'wall_controller/status',
                             lambda m: on_status('wall_controller', m), LATCHED)
    node.create_subscription(String, 'tau_sim/status', lambda m: on_status('tau_sim', m),
                             LATCHED)

    def spin_until(predicate, limit, what):
        spin(executor, predicate, limit, f'bench: {what} within {limit:.0f} s; logs in {log_dir}',
             step=0.01)

    # the nodes load the mechanism measured (its URDF, joints and torque limit)
    commands = bench_commands(mech, lockstep_s)
    try:
        for name in ('wall_controller', 'echo'):
            procs[name] = start_node(commands[name], log_dir, name, env)
        targets = {'ros': _Target(node, ''), 'echo': _Target(node, '/echo')}
        spin_until(lambda: all(t.pub.get_subscription_count() and
                               node.count_publishers(t.pub.topic_name.replace(
                                   'joint_states', 'effort_controller/commands'))
                               for t in targets.values()), 60.0, 'the nodes did not appear')
        msg = JointState(name=list(mech.joint_names), position=mech.q_home.tolist(),
                         velocity=[0.0] * mech.nv)

        def round_trip(target, k):
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k, 1000)
            msg.header.stamp.nanosec *= 1_000_000
            count = target.received
            start = time.perf_counter()
            target.pub.publish(msg)
            deadline = start + timeout
            while target.received == count:
                executor.spin_once(timeout_sec=timeout)
                if time.perf_counter() > deadline:
                    raise TimeoutError(f'bench: no answer within {timeout} s; logs in {log_dir}')
            return target.arrived - start

        # the first answers can be lost while discovery completes: retry until both answer
        for target in targets.values():
            spin_until(lambda t=target: _answers(t, msg, executor), 30.0, 'no first answer')
        say(f'round trips: {warmup} warm-up and {round_trips} timed through each node')
        gc.collect()
        gc.freeze()  # as the nodes do (runner.run_node): no full collection while timing
        rtt = {'ros': [], 'echo': []}
        for k in range(warmup + round_trips):
            for name, target in targets.items():
                dt = round_trip(target, k)
                if k >= warmup:
                    rtt[name].append(dt)
        for name, key in (('ros', 'ros'), ('echo', 'echo')):
            out[f'{key}_rtt_p50_us'], out[f'{key}_rtt_p99_us'] = _percentiles(rtt[name])
        out['rtt_ratio_p50'] = out['ros_rtt_p50_us'] / out['echo_rtt_p50_us']
        out['rtt_ratio_p99'] = out['ros_rtt_p99_us'] / out['echo_rtt_p99_us']
        out['round_trips'] = round_trips

        say(f'lockstep: tau_sim against the wall controller for {lockstep_s:g} s simulated')
        procs['tau_sim'] = start_node(commands['tau_sim'], log_dir, 'tau_sim', env)
        spin_until(lambda: statuses.get('tau_sim', {}).get('started'), 60.0,
                   'tau_sim did not start')
        spin_until(lambda: statuses.get('tau_sim', {}).get('done'), 60.0 + 30.0 * lockstep_s,
                   'tau_sim did not finish')
        status = statuses['tau_sim']
        out['lockstep_sim_s'] = status['sim_time_s']
        out['lockstep_steps'] = status['steps']
        out['lockstep_missed_steps'] = status['missed_steps']
        # from the first status seen running to the last (statuses come every 100 steps;
        # discovery may hide the first ones, so not from the start)
        (t0, s0), (t1, s1) = sim_progress[0], sim_progress[-1]
        out['lockstep_rtf'] = (s1 - s0) / (t1 - t0) if t1 > t0 and s1 > s0 else None
        for name, (proc, _) in procs.items():
            out[f'peak_rss_mb_{name}'] = peak_rss_mb(proc.pid)
    finally:
        stop_nodes(list(procs.values()))
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    return out


def _answers(target, msg, executor):
    count = target.received
    target.pub.publish(msg)
    deadline = time.monotonic() + 0.5
    while target.received == count and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return target.received > count
