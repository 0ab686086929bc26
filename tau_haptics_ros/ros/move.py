"""The move experiment over ROS 2: a far wall set-point approached, held and pushed.

The three nodes run as processes on loopback as in :func:`.experiment.run_ros_experiment`
(tau_sim in lockstep on the ideal or the realistic device, the wall at home or at another
start pose and the device at rest there), with
tau_sim's push moved to ``t2`` (:func:`~tau_haptics_ros.sim.move.move_timeline`). This
process is the driver: once the simulated time on ``/clock`` passes ``t1`` it publishes the
far set-point on ``wall_setpoint``, once. Where the LQR's gains at the new pose come from:

``redesign``
    the linearizer re-linearises at the set-point and the LQR is re-designed on its model
    (some periods after the set-point: the approach starts on home's gains);
``schedule``
    no linearizer: the wall controller's ``gain_schedule`` file gives K at the new pose at
    once (and at home at the start);
the PIDs are designed at their set-point by the wall controller.

Everything is recorded into a rosbag2; :func:`move_record_from_bag` rebuilds the record
the offline metrics (:func:`~tau_haptics_ros.sim.move.move_metrics`) measure, from the bag
alone.
"""

import json

import numpy as np
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from .. import kinematics
from ..bag import read_messages, record_from_bag
from ..resources import config_path
from ..sim.move import GAINS, move_push, move_timeline
from . import system
from .conversions import array_to_pose_msg
from .experiment import run_ros_experiment, sim_push_args

__all__ = ['SetpointDriver', 'run_ros_move', 'move_record_from_bag']

#: The driver's /clock: only the newest message matters (volatile, a queue of one).
LATEST = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                    durability=DurabilityPolicy.VOLATILE, reliability=ReliabilityPolicy.RELIABLE)


class SetpointDriver:
    """Publish a wall set-point once, when the simulated time passes ``t1`` (s).

    Called by :func:`run_ros_experiment` after each callback (its ``during``). The time is
    the latest ``/clock`` (tau_sim's, one per state) heard on a subscription of its own
    with a queue of one (created at the first call, seconds before tau_sim starts): the
    recorder's deep queues lag the device by tens of periods on a loaded machine, this one
    by what one callback takes. ``sent_at_s`` is the simulated time seen when it was
    published.
    """

    def __init__(self, pose, t1, frame='world'):
        from geometry_msgs.msg import PoseStamped
        self.msg = PoseStamped(pose=array_to_pose_msg(pose))
        self.msg.header.frame_id = frame
        self.t1 = float(t1)
        self.sent_at_s = None
        self.now = None
        self._sub = None

    def _on_clock(self, msg):
        self.now = msg.clock.sec + 1e-9 * msg.clock.nanosec

    def __call__(self, recorder, setpoint_pub):
        """Publish the set-point if the simulated time has passed ``t1`` and it is not sent."""
        if self._sub is None:
            self._sub = recorder.node.create_subscription(Clock, '/clock', self._on_clock,
                                                          LATEST)
        if self.sent_at_s is not None or self.now is None:
            return
        if self.now >= self.t1 - 1e-9:
            setpoint_pub.publish(self.msg)
            self.sent_at_s = self.now


def run_ros_move(kind, out_dir, target, gains='redesign', schedule=None, timeout=120.0,
                 progress=None, controller_params=None, name=None, sensing='ideal',
                 start=None):
    """Run the move experiment for one controller over ROS 2; return a summary.

    Parameters
    ----------
    kind : {'lqr', 'pid'}
    target : array_like
        The far wall pose [px, py, pz, alpha, beta, gamma] (m, rad), in TAU's workspace.
    gains : {'redesign', 'schedule'}
        The LQR's gains at the new pose (module text); 'schedule' needs ``schedule``, a
        GainSchedule file (the wall controller's ``gain_schedule``).
    controller_params : path, optional
        The wall controller's parameter file (default the system description's for
        ``sensing``, :func:`.system.controller_file`: the installed config/<kind>.yaml,
        config/<kind>_realistic.yaml).
    name : str, optional
        Name of the bag (``<out_dir>/<name>_bag``) and logs (default ``move_<kind>[_<gains>]``).
    sensing : {'ideal', 'realistic'}
        tau_sim's device preset (the controller file should be designed for it).
    start : array_like, optional
        The pose the wall is held at first, tau_sim's device at rest there (m, rad; default
        the TCP's home).

    Returns
    -------
    dict
        :func:`run_ros_experiment`'s summary plus ``timeline``, ``gains``, ``sent_at_s``
        (the simulated time seen when the driver published the set-point).
    """
    from ..control.config import load_params
    from ..mechanism import Mechanism
    from ..resources import urdf_path
    if gains not in GAINS:
        raise ValueError(f'gains: {gains!r}, expected one of {GAINS}')
    if gains == 'schedule' and (kind != 'lqr' or not schedule):
        raise ValueError("gains 'schedule': the LQR with a gain schedule file (schedule=...)")
    controller_params = controller_params or config_path(system.controller_file(kind, sensing))
    params = load_params(controller_params)
    mech = Mechanism.from_urdf(params['urdf'] or urdf_path())
    timeline = move_timeline(mech, target, float(params['setpoint_speed']), start=start,
                             period=float(params['period']))
    driver = SetpointDriver(timeline['target'], timeline['t1_s'], params['world_frame'])
    extra = {}
    if gains == 'schedule':
        extra['wall_controller'] = [f'gain_schedule:={schedule}']
    name = name or (f'move_{kind}' + (f'_{gains}' if kind == 'lqr' else ''))
    run = run_ros_experiment(kind, out_dir, controller_params, timeout=timeout,
                             progress=progress,
                             sim_args=sim_push_args(move_push(timeline), sensing),
                             pose=None if start is None else timeline['start'],
                             node_args=extra, name=name,
                             linearizer=kind == 'lqr' and gains == 'redesign', during=driver,
                             sensing=sensing)
    if driver.sent_at_s is None:
        raise RuntimeError(f'{name}: the far set-point was never published (no /clock past '
                           f"{timeline['t1_s']} s); logs in {run['logs']}")
    return {**run, 'timeline': timeline, 'gains': gains, 'sent_at_s': driver.sent_at_s,
            'kind': kind}


def move_record_from_bag(path, mech, timeline):
    """Rebuild a move record from a bag alone (see :func:`~tau_haptics_ros.bag.record_from_bag`).

    Adds ``setpoint`` (the target's actuated joints, by inverse kinematics of the far
    ``/wall_setpoint`` in the bag), ``setpoints`` (every set-point in the bag with the
    simulated time of the last state recorded before it), ``modes`` (the wall controller's
    modes in the order its statuses came, repeats dropped, each with that simulated time)
    and ``statuses`` (every status, parsed).
    """
    record = record_from_bag(path, mech)
    from ..bag import pose_to_array
    now, setpoints, modes, statuses = 0.0, [], [], []
    for topic, _, msg in read_messages(path, ['/joint_states', '/wall_setpoint',
                                              '/wall_controller/status']):
        if topic == '/joint_states':
            now = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        elif topic == '/wall_setpoint':
            setpoints.append((now, pose_to_array(msg.pose)))
        else:
            status = json.loads(msg.data)
            statuses.append(status)
            if not modes or modes[-1][1] != status['mode']:
                modes.append((now, status['mode']))
    target = np.asarray(timeline['target'])
    far = [(t, p) for t, p in setpoints if np.abs(p - target).max() < 1e-9]
    if not far:
        raise ValueError(f'{path}: no /wall_setpoint at the target {target.tolist()}')
    q = kinematics.inverse_kinematics(mech, far[0][1])
    record.update({'setpoint': q[mech.actuated_idx], 'setpoints': setpoints, 'modes': modes,
                   'statuses': statuses, 'setpoint_recorded_s': far[0][0]})
    return record
