"""Faults over the real ROS graph, mid-contact: the wall is held again, torques stay limited.

Each scenario (see :mod:`tau_haptics_ros.ros.faults`, also ``python -m tau_haptics_ros
faults``) runs tau_sim, the linearizer and the wall controller as processes on loopback while
this process pushes the TCP with 5 N, breaks something, and measures the recovery.
"""

import pytest

from tau_haptics_ros.ros.faults import STALL_MISSES, run_fault


def _common(result):
    assert result['max_abs_torque'] <= result['torque_limit']      # also during the fault
    # held again by the controller running now, ready (see faults.HOLD_*)
    status = result['controller_status']
    assert status['mode'] == 'holding' and status['fault'] is None and status['ready']
    assert result['recovery_wall_s'] < 30.0
    print(f"{result['scenario']}: held again after {result['recovery_wall_s']:.2f} s wall, "
          f"{result['recovery_sim_s']:.3f} s device time; largest deviation "
          f"{result['max_deviation_rad']:.2e} rad; largest torque "
          f"{result['max_abs_torque']:.3f} N m")


def test_device_restarted_mid_contact(tmp_path):
    result = run_fault('sim_restart', tmp_path)
    _common(result)
    # the new device's clock starts at 0: its states were refused as going backwards until
    # the watchdog's safe state, which takes any clock
    status = result['controller_status']
    assert status['timeouts'] >= 1
    assert result['first_answer_s'] is not None and result['first_answer_s'] < 5.0


def test_controller_restarted_mid_contact(tmp_path):
    result = run_fault('controller_restart', tmp_path)
    _common(result)
    # the device held the last command, timing out on every state, from the kill until the
    # restarted controller (seconds to start) answered
    assert result['held_steps'] >= 1 and result['held_until_s'] > 0, result
    # held by the restarted controller, not by the latched status of the killed one
    first, restarted = result['pids']['wall_controller']
    assert result['controller_status']['pid'] == restarted != first


def test_lqr_waits_for_a_late_linearizer_holding_position(tmp_path):
    """The LQR without its model: PIDs hold the set-point; the LQR takes over later."""
    result = run_fault('linearizer_late', tmp_path)
    _common(result)
    assert result['waiting_status']['mode'] == 'waiting_for_model'
    assert not result['waiting_status']['ready']
    # the PIDs held the set-point under the push meanwhile (their push deviation: 1.5e-4)
    assert result['deviation_while_waiting_rad'] < 5e-4
    assert result['ready_after_linearizer_s'] < 30.0


@pytest.mark.parametrize('scenario', ['controller_stall'])
def test_commands_lost_while_the_controller_is_frozen(tmp_path, scenario):
    result = run_fault(scenario, tmp_path)
    _common(result)
    sim = result['sim_status']
    assert sim['missed_steps'] >= STALL_MISSES        # lockstep timed out: commands lost
    assert result['held_steps'] >= STALL_MISSES       # in a row, while it was frozen
    assert result['recovery_wall_s'] < 5.0
