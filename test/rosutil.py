"""Helpers of the ROS tests: nodes as real processes, DDS on loopback, bounded waits."""

import contextlib
import os
import subprocess
import sys
import time

import rclpy


def node_env():
    """Environment for node processes: DDS confined to loopback, this run's domain."""
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))
    env['PYTHONUNBUFFERED'] = '1'
    return env


@contextlib.contextmanager
def node_process(module, *ros_args, log_path=None):
    """Run ``python -m <module> --ros-args ...`` as a separate process for the block."""
    cmd = [sys.executable, '-m', module, '--ros-args', *ros_args]
    log = open(log_path, 'w') if log_path else subprocess.DEVNULL
    proc = subprocess.Popen(cmd, env=node_env(), stdout=log, stderr=subprocess.STDOUT)
    try:
        yield proc
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        if log_path:
            log.close()


def spin_until(node, predicate, timeout):
    """Spin ``node`` until ``predicate()`` is true or ``timeout`` seconds pass; return it."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        rclpy.spin_once(node, timeout_sec=0.05)
    return predicate()
