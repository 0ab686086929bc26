"""The QoS profiles of the package's topics, in one place.

Discovery matches the two ends of a topic separately: the publisher may already send to a
subscriber whose own side has not yet matched the publisher, and a *volatile* subscriber
drops what arrives before it has (on a loaded 2-core machine, 190-410 of the first 1000
messages of a 1 kHz publisher in 2 of 10 trials, measured with four busy processes beside
it; none on an idle one). A *transient-local* subscriber of a transient-local publisher
asks for what it missed from the publisher's history instead, so nothing is lost as long
as the history holds it.

``LATCHED``
    reliable, transient local, the last message: the linearizer's model, the statuses,
    wall set-points. A subscriber that comes later gets the current value.
``STATE``
    reliable, transient local, the last ``STATE_HISTORY`` messages (1 s at 1 kHz): the
    simulated device's per-period topics (``joint_states``, ``tcp_pose``, ``/clock``). A
    recorder subscribing with :data:`RECORD_LATCHED` gets every state, even if its side of
    discovery completes after the first ones were sent; a volatile subscriber (a
    controller, ``ros2 topic echo``) is compatible and gets only new states.
``SETPOINT``
    reliable, volatile, the last ``SETPOINT_DEPTH`` messages: the one subscription of the
    nodes on ``wall_setpoint``. A volatile reader matches every publisher (a plain ``ros2
    topic pub``, volatile, and a latched one alike: DDS refuses only a transient-local
    reader of a volatile writer), so no publisher is told its QoS is incompatible; it hears
    what is published once it has matched, not a latched publisher's history: a publisher
    sends again until the set-point has taken effect, or waits for the node's ``matched``
    to count it. ``BEST_AVAILABLE`` durability was measured and refused:
    resolved when the subscription is created, it turns transient-local when no publisher
    is known yet, and then a volatile publisher that comes later is incompatible.
``RECORD_LATCHED``, ``RECORD_VOLATILE``
    what a recorder subscribes with: the publisher's durability, and a queue of
    ``RECORD_DEPTH`` messages (10 s at 1 kHz) so that a recorder that falls behind for a
    while (Python, a loaded machine) loses nothing.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ['LATCHED', 'STATE', 'STATE_HISTORY', 'SETPOINT', 'SETPOINT_DEPTH', 'RECORD_LATCHED',
           'RECORD_VOLATILE', 'RECORD_DEPTH']

STATE_HISTORY = 1000
RECORD_DEPTH = 10000
SETPOINT_DEPTH = 10


def _profile(depth, durability):
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, durability=durability,
                      reliability=ReliabilityPolicy.RELIABLE)


LATCHED = _profile(1, DurabilityPolicy.TRANSIENT_LOCAL)
STATE = _profile(STATE_HISTORY, DurabilityPolicy.TRANSIENT_LOCAL)
SETPOINT = _profile(SETPOINT_DEPTH, DurabilityPolicy.VOLATILE)
RECORD_LATCHED = _profile(RECORD_DEPTH, DurabilityPolicy.TRANSIENT_LOCAL)
RECORD_VOLATILE = _profile(RECORD_DEPTH, DurabilityPolicy.VOLATILE)
