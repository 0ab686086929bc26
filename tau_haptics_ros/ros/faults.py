"""Faults over the real ROS graph, and how long the wall takes to come back.

Each scenario runs tau_sim (lockstep, forever), the wall controller (and the linearizer for
the LQR) as processes on loopback, and this process as the user: it publishes the latched
wall set-point (the TCP at home) and pushes the TCP with 5 N along z on ``tcp_wrench``
throughout. The scenario then breaks something mid-contact:

``sim_restart``
    tau_sim is killed (SIGKILL) and started again: a new device at home, its clock at 0.
``controller_restart``
    the wall controller is killed and started again; the device holds the last command.
``linearizer_late``
    the LQR starts with no linearizer (it waits, PIDs holding the set-point under the
    push meanwhile), the linearizer comes 2 s later and the LQR takes over.
``controller_stall``
    the wall controller is frozen (SIGSTOP) for 0.5 s and until tau_sim's lockstep has
    timed out ``STALL_MISSES`` times (commands lost), then it runs again (SIGCONT).

The wall is *held* when every actuated joint is within ``HOLD_TOL`` of the wall set-point
for ``HOLD_STATES`` states in a row (under the push), each while the controller process
running then reports itself ready and holding (statuses carry their process id: a
restarted node's subscribers first hear the latched status of its dead predecessor).
Recovery time is measured from the end of the fault (the restarted process started, the
linearizer started, SIGCONT) to the first state of the held run, in wall time and in the
device's simulated time. Every command seen is checked against the torque limit.
Everything on the graph is recorded to a rosbag2 per scenario
(``<out>/faults/<scenario>_bag``).
"""

import os
import pathlib
import shutil
import signal
import time

import numpy as np
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from .. import kinematics
from ..bag import visual_messages, write_bag
from ..control.config import load_params
from ..mechanism import Mechanism
from ..resources import urdf_path
from ..sim.scenario import params_for
from . import system
from .experiment import (NodeStatuses, Recorder, graph_node, mechanism_args, ros_environment,
                         start_node, stop_nodes)
from .experiment import spin_until as spin

__all__ = ['SCENARIOS', 'fault_commands', 'run_fault', 'run_faults', 'HOLD_TOL',
           'HOLD_STATES']

SCENARIOS = ('sim_restart', 'controller_restart', 'linearizer_late', 'controller_stall')
HOLD_TOL = 1e-4        # rad: every actuated joint this close to the wall set-point ...
HOLD_STATES = 100      # ... for this many states in a row (0.1 s of device time)
PUSH = (0.0, 0.0, 5.0, 0.0, 0.0, 0.0)   # N, N m: the user's push at the TCP
STATE_TIMEOUT = 0.1    # s: the wall controller's watchdog in these runs
#: s: its watchdog where the fault is not the device's silence: a gap in a lockstep run is
#: the machine's load, and a safe state there (gravity only, under the push) measured the
#: load, not the PIDs holding (one CI run: no state for 0.124 s, 7.1e-4 rad instead of 1.5e-4)
LOAD_STATE_TIMEOUT = {'linearizer_late': 5.0}
STALL_MISSES = 10      # lockstep time-outs the frozen controller causes at least
# joint_states subscribers: the controller, and this process's monitor and recorder
# (the push comes from this process, not from tau_sim's scripted disturbance)
SIM_ARGS = ('duration:=0.0', 'command_timeout:=0.02', 'wait_for_subscribers:=3',
            'disturbance.start_times:=[0.0]',
            'disturbance.wrenches:=[0.0,0.0,0.0,0.0,0.0,0.0]')


class _User(NodeStatuses):
    """The test's side of the graph: set-point, push, and what the device and controller do.

    Only the statuses of the processes running now count (see NodeStatuses).
    """

    def __init__(self, node, mech):
        self.node = node
        self.mech = mech
        q_wall = kinematics.inverse_kinematics(mech, mech.tcp_home)   # the wall: home
        self.q_wall = q_wall[mech.actuated_idx]
        self.index = None
        # (wall s, stamp s, max |q - q_wall| rad, the running controller's status then)
        self.states = []
        self.commands = []        # (wall s, torques)
        self.sim_statuses = []    # (wall s, status) of the running tau_sim
        node.create_subscription(JointState, '/joint_states', self._on_state, 1000)
        node.create_subscription(Float64MultiArray, '/effort_controller/commands',
                                 self._on_command, 1000)
        super().__init__(node, mech.tcp_home)
        self.wrench_pub = node.create_publisher(WrenchStamped, '/tcp_wrench', 10)
        self.push = WrenchStamped()
        self.push.header.frame_id = 'world'
        f, m = self.push.wrench.force, self.push.wrench.torque
        f.x, f.y, f.z, m.x, m.y, m.z = PUSH
        self.last_push = 0.0

    def _noted(self, name):
        if name == 'tau_sim' and self.current(name):
            self.sim_statuses.append((time.monotonic(), self.status[name]))

    def _on_state(self, msg):
        if self.index is None:
            self.index = [list(msg.name).index(n) for n in self.mech.actuated_joints]
        q = np.array([msg.position[i] for i in self.index])
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        self.states.append((time.monotonic(), stamp, float(np.abs(q - self.q_wall).max()),
                            self.current('wall_controller')))

    def _on_command(self, msg):
        self.commands.append((time.monotonic(), np.array(msg.data)))

    def tick(self):
        now = time.monotonic()
        if now - self.last_push > 0.02:      # keep pushing (a restarted device hears it too)
            self.wrench_pub.publish(self.push)
            self.last_push = now

    def held_since(self, since):
        """Index of the first state after ``since`` (wall s) that starts a held run, or None.

        Held: ``HOLD_STATES`` states in a row within ``HOLD_TOL`` of the wall, each while the
        running controller said it was ready and holding (not the device holding a dead
        controller's command, nor the PIDs of an LQR still waiting for its model).
        """
        run = 0
        for i, (wall, _, dev, status) in enumerate(self.states):
            if wall < since:
                continue
            holding = status.get('ready') and status.get('mode') == 'holding'
            run = run + 1 if dev < HOLD_TOL and holding else 0
            if run >= HOLD_STATES:
                return i - HOLD_STATES + 1
        return None

    def sim_status_before(self, wall):
        """Return the running tau_sim's last status that arrived before ``wall`` (s), or {}."""
        before = [status for w, status in self.sim_statuses if w < wall]
        return before[-1] if before else {}


def fault_commands(scenario, mech, params=None):
    """Return the controller, the nodes' command lines and the controller's parameters.

    Returns ``(kind, commands, flat)``: the scenario's controller (``'pid'`` for
    ``controller_stall``, else ``'lqr'``), the command line of each node by name in start
    order (the same command restarts a node) and the flat parameters the controller runs
    with. Each command is the system description's (:func:`.system.node_command`: the
    variant ``kind``, ideal, with tau_sim) with the scenario's parameters after the
    description's: ``mech``'s URDF (and the controller's joints and torque limit), the
    controller's watchdog, tau_sim's forever-running lockstep (:data:`SIM_ARGS`).
    ``params`` (a parameter file) replaces the controller's file where it is of the
    scenario's controller.
    """
    kind = 'pid' if scenario == 'controller_stall' else 'lqr'
    watchdog = LOAD_STATE_TIMEOUT.get(scenario, STATE_TIMEOUT)
    given = None if params is None else load_params(params)
    if given is not None and given['controller'] == kind:
        files, flat = [str(params)], given
    else:
        files, flat = None, params_for(mech, kind)
    per_node = mechanism_args(mech, flat)
    specs = {spec.name: spec for spec in system.node_specs(kind, 'ideal', sim=True)}
    commands = {
        'linearizer': system.node_command(specs['linearizer'], per_node['linearizer']),
        'wall_controller': system.node_command(
            specs['wall_controller'], [f'state_timeout:={watchdog}',
                                       *per_node['wall_controller']], files=files),
        'tau_sim': system.node_command(specs['tau_sim'], [*SIM_ARGS, *per_node['tau_sim']]),
    }
    return kind, commands, flat


def run_fault(scenario, out_dir, progress=None, timeout=90.0, urdf=None, params=None):
    """Run one fault scenario (see the module text); return its measurements.

    ``urdf``: the mechanism (default the installed TAU), shared by the three nodes, the
    wall at the TCP's home; ``params``: a controller parameter file, used by the scenarios
    of its controller (the others take the installed file, with the URDF's joints).

    Returns
    -------
    dict
        ``recovery_wall_s``, ``recovery_sim_s`` (from the end of the fault to the first
        state of the held run), ``first_answer_s`` (wall s from the first state after the
        fault to the first command after it), ``max_deviation_rad`` (largest joint
        distance from the wall set-point in the whole run), ``max_abs_torque`` (N m, over
        every command seen),
        ``torque_limit``, ``controller_status`` (the controller's status at the end of
        the held run), ``final_controller_status`` and ``sim_status`` (the last ones
        heard), ``held_steps`` and ``held_until_s`` (see
        :func:`_held_alone`; the two controller faults only), ``pids`` (node name -> the
        pids of its processes in start order) and the bag path.
    """
    if scenario not in SCENARIOS:
        raise ValueError(f'scenario {scenario!r}, expected one of {SCENARIOS}')
    say = progress or (lambda line: None)
    out_dir = pathlib.Path(out_dir) / 'faults'
    out_dir.mkdir(parents=True, exist_ok=True)
    log_dir = out_dir / f'logs_{scenario}'
    log_dir.mkdir(exist_ok=True)
    bag_path = out_dir / f'{scenario}_bag'
    if bag_path.exists():
        shutil.rmtree(bag_path)
    env = ros_environment()
    mech = Mechanism.from_urdf(urdf or urdf_path())
    kind, commands, flat = fault_commands(scenario, mech, params)

    with graph_node('fault_user', env) as (node, executor):
        recorder = Recorder(node)
        user = _User(node, mech)
        procs = {}
        pids = {}         # node name -> the pids of its processes, in start order

        def start(name):
            pids.setdefault(name, [])
            procs[name] = start_node(commands[name], log_dir, f'{name}_{len(pids[name]) + 1}',
                                     env)
            pids[name].append(procs[name][0].pid)
            user.pids[name] = pids[name][-1]

        def spin_until(predicate, limit, what):
            # the user keeps pushing while the graph is served
            spin(executor, predicate, limit,
                 f'{scenario}: {what} within {limit:.0f} s; node logs in {log_dir}', step=0.005,
                 tick=user.tick)

        def held_after(since, what):
            spin_until(lambda: user.held_since(since) is not None, timeout, what)
            return user.held_since(since)

        try:
            if scenario != 'linearizer_late':
                start('linearizer')
            start('wall_controller')
            start('tau_sim')
            if scenario == 'linearizer_late':
                # 2 s of states, and the status of the controller running them: discovery
                # matches each topic on its own, so the latched status can come later than
                # 2 s of states on a loaded machine (seen once in 20 runs)
                spin_until(lambda: (user.states and time.monotonic() - user.states[0][0] > 2.0
                                    and user.current('wall_controller')),
                           timeout, 'tau_sim did not run, or the controller reported no status')
                waiting = dict(user.current('wall_controller'))
                before = max(s[2] for s in user.states)     # held by the PIDs, under the push
                say(f'{scenario}: no linearizer for 2 s ({len(user.states)} states): controller '
                    f'mode {waiting.get("mode")}, largest deviation {before:.2e} rad')
                fault_end = time.monotonic()
                start('linearizer')
                spin_until(lambda: user.current('wall_controller').get('ready'), timeout,
                           'the LQR was not designed after the linearizer started')
                ready_after = time.monotonic() - fault_end
                hold_from = fault_end
            else:
                spin_until(lambda: len(user.states) > 300, timeout, 'tau_sim did not run')
                held = held_after(user.states[-1][0], 'the wall was not held before the fault')
                say(f'{scenario}: holding the wall under the push at {user.states[held][1]:.3f} s')
                fault_start, fault_end = _break(scenario, procs, start, spin_until, user)
                waiting = None
                spin_until(lambda: user.commands and user.commands[-1][0] >= fault_end, timeout,
                           'no command after the fault')
                hold_from = fault_end
            held = held_after(hold_from, 'the wall was not held again after the fault')
            status_held = user.states[held + HOLD_STATES - 1][3]
            gap = {}
            if scenario in ('controller_restart', 'controller_stall'):
                gap = _held_alone(user, fault_start, fault_end)
            first = next(i for i, s in enumerate(user.states) if s[0] >= fault_end)
            answered = next((w for w, _ in user.commands if w >= user.states[first][0]), None)
            wall_recovery = user.states[held][0] - fault_end
            sim_recovery = user.states[held][1] - user.states[first][1]
            say(f'{scenario}: the wall is held again {wall_recovery:.2f} s (wall) / '
                f'{sim_recovery:.3f} s (device time) after the fault ended')
            # let the latest statuses arrive
            spin(executor, lambda: False, 0.3, step=0.01, tick=user.tick)
        finally:
            stop_nodes(list(procs.values()))
    write_bag(bag_path, recorder.messages + visual_messages(recorder.messages, mech))
    torques = np.array([c for _, c in user.commands])
    result = {
        'scenario': scenario, 'controller': kind,
        'recovery_wall_s': wall_recovery, 'recovery_sim_s': sim_recovery,
        'max_deviation_rad': max(s[2] for s in user.states),
        'max_abs_torque': float(np.abs(torques).max()),
        'torque_limit': float(flat['torque_limit']),
        'first_answer_s': None if answered is None else answered - user.states[first][0],
        'commands': len(torques), 'states': len(user.states),
        'controller_status': status_held,
        'final_controller_status': user.current('wall_controller'),
        'sim_status': user.current('tau_sim'), 'pids': pids, 'bag': str(bag_path)}
    result.update(gap)
    if waiting is not None:
        result['waiting_status'] = waiting
        result['deviation_while_waiting_rad'] = before
        result['ready_after_linearizer_s'] = ready_after
    return result


def _break(scenario, procs, start, spin_until, user):
    """Do the scenario's damage; return the wall times (s) at which the fault began and ended."""
    if scenario in ('sim_restart', 'controller_restart'):
        name = 'tau_sim' if scenario == 'sim_restart' else 'wall_controller'
        proc, _ = procs[name]
        began = time.monotonic()
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        # take in what the dead process sent, so that it is not counted after the fault
        drained = time.monotonic()
        spin_until(lambda: time.monotonic() - drained > 0.3, 5.0, '')
        start(name)
        return began, time.monotonic()
    proc, _ = procs['wall_controller']            # controller_stall

    def missed():
        return user.current('tau_sim').get('missed_steps', 0)
    before = missed()
    frozen = time.monotonic()
    os.kill(proc.pid, signal.SIGSTOP)
    # frozen for 0.5 s, and until the device has lost STALL_MISSES commands (on a loaded
    # machine tau_sim may run less often than its time-out)
    spin_until(lambda: time.monotonic() - frozen > 0.5 and missed() >= before + STALL_MISSES,
               30.0, f'tau_sim did not miss {STALL_MISSES} steps while the controller was frozen')
    os.kill(proc.pid, signal.SIGCONT)
    return frozen, time.monotonic()


def _held_alone(user, began, ended):
    """Count the device's lockstep time-outs in a row that began with the fault (its statuses).

    While no controller answers, the device times out on every state and says so at once
    (a status per miss), so the steps it took with an answer (steps - missed) stand still;
    the run ends where they move on again. Everything here is the device's own account:
    what this process hears of the controllers depends on its own end of discovery.

    Returns ``held_steps`` (time-outs in the run) and ``held_until_s`` (wall s from the end
    of the fault, e.g. the restarted process started, to the status of the run's last
    time-out).
    """
    before = user.sim_status_before(began).get('missed_steps', 0)
    after = [(w, st) for w, st in user.sim_statuses if w >= began]
    start = next(i for i, (_, st) in enumerate(after) if st['missed_steps'] > before)
    first = after[start][1]
    answered = first['steps'] - first['missed_steps']
    last_wall, last = after[start]
    for wall, status in after[start:]:
        if status['steps'] - status['missed_steps'] != answered:
            break
        last_wall, last = wall, status
    return {'held_steps': last['missed_steps'] - before, 'held_until_s': last_wall - ended}


def run_faults(out_dir, scenarios=SCENARIOS, progress=None, urdf=None, params=None):
    """Run several fault scenarios one after the other; return their results by name."""
    return {name: run_fault(name, out_dir, progress, urdf=urdf, params=params)
            for name in scenarios}
