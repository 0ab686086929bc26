"""``/diagnostics`` for every node: its state as ROS tools read it (rqt_robot_monitor, aggregator).

Each node keeps its machine-readable JSON status (``<node>/status``) and beside it publishes
one ``diagnostic_msgs/DiagnosticStatus`` in a ``DiagnosticArray`` on ``/diagnostics``
(reliable, volatile, depth 10, as diagnostic_updater publishes): ``name`` ``"<node>: <what>"``,
``hardware_id`` the URDF's robot name, ``level`` OK / WARN / ERROR, a one-line ``message`` and
the mode, the fault and the counters as key-values (strings; lists and dicts as JSON). It is
published once a second on the steady clock (the ``diagnostic_updater`` rate, whatever the
node's clock: with ``use_sim_time`` a stalled device stops ROS time) and at once when the
level or the message changes, at most every ``MIN_INTERVAL`` s otherwise.
"""

import json
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType

__all__ = ['OK', 'WARN', 'ERROR', 'DiagnosticsPublisher', 'key_values', 'hardware_id', 'PERIOD',
           'MIN_INTERVAL']

#: The levels (DiagnosticStatus' byte constants: b'\\x00', b'\\x01', b'\\x02').
OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
PERIOD = 1.0          # s: the steady publication
MIN_INTERVAL = 0.1    # s: changes of the values alone come no faster


def hardware_id(mech):
    """Return a mechanism's diagnostic hardware id: the URDF's robot name, else its source."""
    return mech.model.name or mech.source


def key_values(values):
    """Return ``values`` (a dict) as diagnostic KeyValues: strings, lists and dicts as JSON."""
    out = []
    for key, value in values.items():
        text = value if isinstance(value, str) else json.dumps(value)
        out.append(KeyValue(key=str(key), value=text))
    return out


class DiagnosticsPublisher:
    """Publish one node's diagnostic status on ``/diagnostics`` (see the module text).

    ``report()`` returns ``(level, message, values)``: the level (OK, WARN, ERROR), one line
    saying why, and a dict of key-values. ``now()``, if given, returns the stamp's time (s:
    the simulator's own simulated time); default the node's clock (ROS time, simulated with
    ``use_sim_time``).
    """

    def __init__(self, node, what, hardware_id, report, now=None):
        self.node = node
        self.now = now
        self.name = f'{node.get_name()}: {what}'
        self.hardware_id = hardware_id
        self.report = report
        self.pub = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._last = None          # (level, message) last published
        self._at = -float('inf')   # monotonic s of the last publication
        self.timer = node.create_timer(PERIOD, self.publish,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))

    def update(self):
        """Publish now if the level or message changed, or MIN_INTERVAL s have passed."""
        level, message, values = self.report()
        if (level, message) != self._last or time.monotonic() - self._at >= MIN_INTERVAL:
            self._send(level, message, values)

    def publish(self):
        """Publish the current status (the steady timer's callback)."""
        if self.node.context.ok():
            self._send(*self.report())

    def _send(self, level, message, values):
        status = DiagnosticStatus(level=level, name=self.name, message=message,
                                  hardware_id=self.hardware_id, values=key_values(values))
        msg = DiagnosticArray(status=[status])
        if self.now is None:
            msg.header.stamp = self.node.get_clock().now().to_msg()
        else:
            sec, nanosec = divmod(round(self.now() * 1e9), 1_000_000_000)
            msg.header.stamp.sec, msg.header.stamp.nanosec = int(sec), int(nanosec)
        self.pub.publish(msg)
        self._last = (level, message)
        self._at = time.monotonic()
