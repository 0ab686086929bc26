"""Ctrl-C and SIGTERM end every node cleanly, even in the middle of publishing.

The system the launch file starts (:mod:`tau_haptics_ros.ros.system`: linearizer,
wall_controller, tau_sim in free mode at 1 kHz, forever) runs as real processes; once each
node is publishing (states and commands flowing, the linearizer serving the set-points this
test keeps sending), the three get the signal in a random order within a few ms. Each must
exit with code 0 within the time-out, print no traceback, no FATAL line and no numpy repr.
And every stamp of the run is on tau_sim's clock (the description sets ``use_sim_time`` on
the other two): the nodes' ``/diagnostics`` stamps are simulated seconds, not the epoch.
"""

import random
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from tau_haptics_ros.ros import system
from tau_haptics_ros.ros.conversions import array_to_pose_msg
from tau_haptics_ros.ros.experiment import ros_environment
from tau_haptics_ros.ros.qos import LATCHED

#: Rounds per signal: each node gets the signal this many times.
ROUNDS = {signal.SIGINT: 20, signal.SIGTERM: 2}
#: What each node runs with over the description's parameters: a device that never stops.
EXTRA = {'tau_sim': ['mode:=free', 'duration:=0.0', 'wait_for_subscribers:=1'],
         'wall_controller': [], 'linearizer': []}
EXIT_TIMEOUT = 15.0   # s
#: Two set-points the test alternates between, so the linearizer keeps serving.
POSES = ([0.0, 0.0, -0.001, 0.0, 0.0, 0.0], [0.0, 0.0, 0.001, 0.0, 0.0, 0.0])
FORBIDDEN = ('Traceback', '[FATAL]', 'np.float64', 'context is invalid')


def _round(node, executor, sig, log_dir, k, rng, stamps):
    counts = {'states': 0, 'commands': 0, 'models': 0}
    specs = system.node_specs('pid', 'ideal', sim=True)
    procs, logs = {}, {}
    for spec in specs:
        logs[spec.name] = log_dir / f'{sig.name}_{k}_{spec.name}.log'
        procs[spec.name] = subprocess.Popen(
            system.node_command(spec, EXTRA[spec.name]), env=ros_environment(),
            stdout=open(logs[spec.name], 'w'), stderr=subprocess.STDOUT)
    subs = [node.create_subscription(JointState, 'joint_states',
                                     lambda m: counts.__setitem__('states', counts['states'] + 1),
                                     10),
            node.create_subscription(Float64MultiArray, 'effort_controller/commands',
                                     lambda m: counts.__setitem__('commands',
                                                                  counts['commands'] + 1), 10),
            node.create_subscription(Float64MultiArray, 'linear_model/A',
                                     lambda m: counts.__setitem__('models', counts['models'] + 1),
                                     LATCHED),
            node.create_subscription(DiagnosticArray, '/diagnostics',
                                     lambda m: stamps.extend(
                                         (s.name.split(':')[0], m.header.stamp.sec)
                                         for s in m.status), 50)]
    pub = node.create_publisher(PoseStamped, 'wall_setpoint', 10)
    try:
        deadline = time.monotonic() + 90.0
        sent, i = 0.0, 0
        while time.monotonic() < deadline:
            if time.monotonic() - sent > 0.1:
                msg = PoseStamped(pose=array_to_pose_msg(POSES[i % 2]))
                msg.header.frame_id = 'world'
                pub.publish(msg)
                sent, i = time.monotonic(), i + 1
            executor.spin_once(timeout_sec=0.01)
            if counts['states'] >= 200 and counts['commands'] >= 200 and counts['models'] >= 3:
                break
            dead = [n for n, p in procs.items() if p.poll() is not None]
            assert not dead, (dead, {n: logs[n].read_text() for n in dead})
        assert counts['states'] >= 200 and counts['commands'] >= 200 and \
            counts['models'] >= 3, (counts, {n: p.read_text() for n, p in logs.items()})
        # mid-publishing: a random moment of a period, the nodes in a random order
        time.sleep(rng.uniform(0.0, 0.002))
        order = list(procs)
        rng.shuffle(order)
        for name in order:
            procs[name].send_signal(sig)
            time.sleep(rng.uniform(0.0, 0.003))
        codes = {}
        for name, proc in procs.items():
            try:
                codes[name] = proc.wait(timeout=EXIT_TIMEOUT)
            except subprocess.TimeoutExpired:
                codes[name] = 'hung'
        return codes, {name: path.read_text() for name, path in logs.items()}
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        for sub in subs:
            node.destroy_subscription(sub)
        node.destroy_publisher(pub)


@pytest.mark.timeout(900)     # 22 rounds of three node start-ups (~7 s each here)
def test_every_node_ends_cleanly_on_a_signal_mid_publishing(ros_node, tmp_path):
    executor = SingleThreadedExecutor(context=ros_node.context)
    executor.add_node(ros_node)
    rng = random.Random(7)
    bad = []
    ran = {name: 0 for name in system.NODE_NAMES}
    stamps = []       # (node, /diagnostics stamp s)
    for sig, rounds in ROUNDS.items():
        for k in range(rounds):
            codes, texts = _round(ros_node, executor, sig, tmp_path, k, rng, stamps)
            for name, code in codes.items():
                ran[name] += 1
                found = [w for w in FORBIDDEN if w in texts[name]]
                if code != 0 or found:
                    bad.append((sig.name, k, name, code, found, texts[name][-2000:]))
    executor.shutdown()
    assert not bad, bad
    # one clock: simulated seconds (a round runs a few), where system time is ~1.8e9 s
    assert {name for name, _ in stamps} == set(system.NODE_NAMES), set(stamps)
    assert max(sec for _, sec in stamps) < 1000, sorted(set(stamps))[-5:]
    assert min(ran.values()) == sum(ROUNDS.values())
    assert np.all([ran[n] >= ROUNDS[signal.SIGINT] for n in system.NODE_NAMES])


TEARDOWN_PROBE = """
import os, signal, sys, time
from rclpy.node import Node
from tau_haptics_ros.ros import runner

class Stuck(runner.QuietShutdown, Node):
    def __init__(self):
        super().__init__('stuck_teardown')
        self.create_timer(0.3, lambda: os.kill(os.getpid(), signal.SIGINT))

    def destroy_node(self):
        time.sleep(60.0)          # a teardown that does not come back

runner.TEARDOWN_TIMEOUT = 1.0
sys.exit(runner.run_node(Stuck, 'stuck'))
"""


def test_a_teardown_that_does_not_finish_ends_the_process_with_its_stacks():
    """A node whose teardown hangs (DDS: see run_node) exits with 1, its stacks on stderr."""
    start = time.monotonic()
    done = subprocess.run([sys.executable, '-c', TEARDOWN_PROBE], env=ros_environment(),
                          capture_output=True, text=True, timeout=40.0)
    took = time.monotonic() - start
    assert done.returncode == 1, (done.returncode, done.stderr[-2000:])
    assert 'Timeout' in done.stderr and 'destroy_node' in done.stderr, done.stderr[-2000:]
    assert took < 30.0, took      # not the 60 s the teardown would have taken
