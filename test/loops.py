"""Helpers shared by the tests of the wall loop (not a test module)."""

from tau_haptics_ros.control.config import load_params
from tau_haptics_ros.control.loop import WallLoop
from tau_haptics_ros.resources import config_path


def wall_loop(tau, model, kind, **overrides):
    """Return the WallLoop of ``config/<kind>.yaml`` with ``overrides``; the LQR designed."""
    loop = WallLoop(tau, {**load_params(config_path(f'{kind}.yaml')), **overrides})
    if kind == 'lqr':
        assert loop.set_model(model) is True              # the LQR designs on it
    return loop
