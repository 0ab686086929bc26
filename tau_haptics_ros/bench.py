"""Benchmarks of the hot paths, each beside the limit of the part it builds on, in one run.

The machines are shared and noisy, so absolute times mean little; what is reported is each
cost beside its budget (the 1 ms control period) or beside the limit of the part underneath,
measured in the same run:

- ``sim_rtf``: simulated seconds per wall second of the paper's closed-loop experiment
  offline (PID wall loop, 1 kHz control, ``SUBSTEPS`` RK4 steps per period: what ``tau_sim``
  runs), and
  ``sim_floor_rtf``: the same number of bare Pinocchio ``constraintDynamics`` calls per
  simulated second, timed alone; ``sim_floor_over_rtf`` is the price of everything else;
- ``sim_rtf_realistic``: the same under the ``realistic`` device preset, with the
  controller designed for it; ``device_rtf_ideal`` / ``device_rtf_realistic``: the bare
  device alone under each preset;
- ``linearize_analytic_ms`` / ``linearize_fd_ms``: ``linearize`` at home;
- ``lqr_step_us`` / ``pid_step_us``: one ``step`` of each controller object;
- with ROS (:func:`~tau_haptics_ros.ros.bench_ros.run_ros_benchmarks`): round trips through
  the ``wall_controller`` node and through a bare ``echo`` node, interleaved; missed steps of
  a lockstep run; the peak resident memory of each node;
- ``rt_latency_us`` / ``rt_late_fraction`` and ``rt_loaded_*`` (:func:`rt_latency`): the
  nodes' real-time loop in free mode, from a state leaving tau_sim to its command arriving,
  without and with two busy processes; beside them ``rt_echo_*``, the same loop with a bare
  answering node in place of the controller: its floor on this machine;
- ``cpu_stall_per_s`` / ``cpu_stall_us`` / ``cpu_stall_fraction`` (:func:`cpu_stalls`): how
  often, and for how long, a busy loop on each CPU, all CPUs busy at once, is held off its
  CPU: what no process on the machine can avoid under load (on a virtual machine, its host
  taking the CPU back). A stall that falls on a state's path to its command makes it late.

Timings are the best of several repeats (the least disturbed by other load); the ``*_in_calls``
figures express a time in bare ``constraintDynamics`` calls timed in the same run, which
moves less with the load of a shared machine than a time does.
"""

import json
import os
import platform
import resource
import subprocess
import sys
import time

import numpy as np
import pinocchio as pin

from .control.config import build_controller
from .linear import linearize
from .sim.scenario import params_for

__all__ = ['run_benchmarks', 'machine', 'sim_benchmark', 'rt_latency', 'cpu_stalls']


def _best_of(fn, repeat, number):
    best = np.inf
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - start) / number)
    return best


def machine():
    """Describe the machine: logical CPUs, CPU model, Python and Pinocchio versions."""
    model = platform.processor() or 'unknown'
    try:
        with open('/proc/cpuinfo') as cpuinfo:
            for line in cpuinfo:
                if line.startswith('model name'):
                    model = line.split(':', 1)[1].strip()
                    break
    except OSError:
        pass
    return {'nproc': os.cpu_count(), 'cpu': model, 'python': platform.python_version(),
            'pinocchio': pin.__version__}


def sim_benchmark(mech, kind='pid', repeat=3, substeps=None):
    """Time the paper's closed-loop experiment offline and the bare dynamics calls in it.

    Returns ``sim_rtf`` (simulated s per wall s, best of ``repeat``), ``sim_floor_rtf`` (as
    many bare ``constraintDynamics`` calls as the run makes per simulated second: 4 RK4
    stages x ``substeps`` per 1 ms period, default the shipped ``SUBSTEPS``) and their ratio;
    and the same experiment at the finer ``REFERENCE_SUBSTEPS`` (``sim_rtf_reference``) with
    the largest differences of the shipped rate's joint positions and torques from it, beside
    the largest joint deviation.
    """
    from .sim.closed_loop import run_device
    from .sim.device import REFERENCE_SUBSTEPS, SUBSTEPS
    from .sim.scenario import PUSH, paper_setup

    def experiment(steps, runs):
        best = np.inf
        for _ in range(runs):
            loop, device = paper_setup(mech, kind, substeps=steps)
            start = time.perf_counter()
            record = run_device(device, loop.command, PUSH['duration_s'])
            best = min(best, time.perf_counter() - start)
        return best, record, loop.controller.period
    substeps = SUBSTEPS if substeps is None else int(substeps)
    best, record, period = experiment(substeps, repeat)
    # the finer reference rate: the shipped trajectory beside its
    best_ref, record_ref, _ = experiment(REFERENCE_SUBSTEPS, 1)
    alternative = {
        'reference_substeps': REFERENCE_SUBSTEPS,
        'sim_rtf_reference': PUSH['duration_s'] / best_ref,
        'reference_max_dq_rad': float(np.abs(record_ref['q'] - record['q']).max()),
        'reference_max_dtau_nm': float(np.abs(record_ref['tau'] - record['tau']).max()),
        'max_deviation_rad': float(np.abs(record['q'] - record['q'][0]).max())}
    calls_per_sim_s = 4 * substeps / period
    q, v, tau = mech.q_home.copy(), np.zeros(mech.nv), np.zeros(mech.nv)
    args = (mech.model, mech.data, q, v, tau, mech.constraint_models, mech.constraint_datas,
            mech.proximal_settings)
    call = _best_of(lambda: pin.constraintDynamics(*args), repeat, 4000)
    rtf = PUSH['duration_s'] / best
    floor = 1.0 / (calls_per_sim_s * call)
    return {'sim_rtf': rtf, 'sim_floor_rtf': floor, 'sim_floor_over_rtf': floor / rtf,
            'sim_period_us': 1e6 * best / round(PUSH['duration_s'] / period),
            'constraint_dynamics_us': 1e6 * call, 'sim_substeps': substeps, **alternative,
            'sim_breakdown_us': sim_breakdown(mech, kind, substeps, 4 * substeps * call),
            **realistic_benchmark(mech, kind, repeat)}


def realistic_benchmark(mech, kind='pid', repeat=3):
    """Time the same experiment under the ``realistic`` device preset (sim/sensing.py).

    Returns ``sim_rtf_realistic`` (simulated s per wall s, best of ``repeat``: encoders,
    the driver's velocity, the delay, friction, the DAC, stops, the hand; the controller of
    ``config/<kind>_realistic.yaml``; the physics on ``sim_engine``, native where built),
    ``sim_rtf_realistic_python`` (the same on the Python physics, runs interleaved) and
    ``native_speedup_realistic`` (their ratio), and ``device_rtf_realistic`` /
    ``device_rtf_ideal``: the bare device, a constant command, under each preset.
    """
    from .sim.closed_loop import run_device
    from .sim.device import VirtualDevice
    from .sim.scenario import PUSH_REALISTIC, paper_profile, paper_setup
    from .sim.sensing import device_config
    best = {'auto': np.inf, 'python': np.inf}
    engine = None
    # interleaved, and at least 5 rounds unless quick: the two engines differ by less than
    # the load of a shared machine moves one run
    for _ in range(max(int(repeat), 5) if repeat > 1 else 1):
        for which in best:
            loop, device = paper_setup(mech, kind, sensing='realistic', engine=which)
            start = time.perf_counter()
            run_device(device, loop.command, PUSH_REALISTIC['duration_s'])
            best[which] = min(best[which], time.perf_counter() - start)
            if which == 'auto':
                engine = device.sim.engine
    out = {'sim_rtf_realistic': PUSH_REALISTIC['duration_s'] / best['auto'],
           'sim_engine': engine,
           'sim_rtf_realistic_python': PUSH_REALISTIC['duration_s'] / best['python'],
           'native_speedup_realistic': best['python'] / best['auto']}
    steps = 300
    for preset in ('ideal', 'realistic'):
        hold = np.zeros(len(mech.actuated_idx))

        def bare():
            device = VirtualDevice(mech, 1e-3, profile=paper_profile(),
                                   config=device_config(preset))
            for _ in range(steps):
                device.measured_state()
                device.advance(hold)
        out[f'device_rtf_{preset}'] = steps * 1e-3 / _best_of(bare, repeat, 1)
    return out


def sim_breakdown(mech, kind, substeps, dynamics_s):
    """Return where one period of the offline closed loop goes (us), piece by piece.

    The loop of ``run_device`` timed part by part (reading the state, the wall loop's
    command, recording the TCP pose and wrench, the device's step), with the bare dynamics
    calls of the same run (``dynamics_s`` per period) split out of the device's step. The
    split is by the Python calls' cost: on the native physics the device's stages are C++
    calls, which cost about as much each (see the README's Benchmarks).
    """
    from .sim.scenario import PUSH, paper_setup
    loop, device = paper_setup(mech, kind, substeps=substeps)
    clock = time.perf_counter
    parts = dict.fromkeys(('read_state', 'controller', 'record', 'device_step'), 0.0)
    steps = round(PUSH['duration_s'] / loop.controller.period)
    for _ in range(steps):
        t0 = clock()
        q, qd = device.actuated_state()
        t1 = clock()
        tau = loop.command(q, qd, device.t)
        t2 = clock()
        device.tcp_pose()
        device.profile(device.t)
        t3 = clock()
        device.advance(tau)
        t4 = clock()
        parts['read_state'] += t1 - t0
        parts['controller'] += t2 - t1
        parts['record'] += t3 - t2
        parts['device_step'] += t4 - t3
    out = {name: 1e6 * total / steps for name, total in parts.items()}
    out['dynamics_calls'] = 1e6 * dynamics_s
    out['integrator_rest'] = out['device_step'] - out['dynamics_calls']
    return out


def run_benchmarks(mech, repeat=5, ros=True, quick=False, progress=None):
    """Run every benchmark once; return a flat dict of figures (see the module docstring).

    Parameters
    ----------
    mech : Mechanism
    repeat : int
        Repeats of each offline timing (the best is kept).
    ros : bool
        Also run the ROS benchmarks (node processes over DDS on loopback).
    quick : bool
        Fewer repeats, 200 round trips and a 1 s lockstep run (for tests; noisier figures).
    progress : callable, optional
        Called with one line of text at each stage.
    """
    say = progress or (lambda line: None)
    if quick:
        repeat = 2
    out = {'machine': machine(), 'quick': bool(quick)}
    say('offline: closed-loop experiment and bare constraintDynamics')
    out.update(sim_benchmark(mech, repeat=max(1, repeat - 2)))
    call = 1e-6 * out['constraint_dynamics_us']
    say('offline: linearisation')
    t_analytic = _best_of(lambda: linearize(mech), repeat, 10)
    t_fd = _best_of(lambda: linearize(mech, method='fd'), repeat, 3)
    out.update({'linearize_analytic_ms': 1e3 * t_analytic, 'linearize_fd_ms': 1e3 * t_fd,
                'fd_over_analytic': t_fd / t_analytic,
                # in bare dynamics calls of the same run: steadier than ms on a shared machine
                'linearize_analytic_in_calls': t_analytic / call})
    model = linearize(mech)
    q0 = mech.q_home[mech.actuated_idx]
    qd = np.zeros(len(q0))
    q = q0 + 1e-4  # off the set-point: the control law does its full work
    say('offline: control steps')
    for kind in ('lqr', 'pid'):
        controller = build_controller(params_for(mech, kind), model)
        controller.reset(q0)
        t_step = _best_of(lambda: controller.step(q, qd, 0.0), repeat, 2000)
        out[f'{kind}_step_us'] = 1e6 * t_step
        out[f'{kind}_step_over_period'] = t_step / controller.period
        out[f'{kind}_step_in_calls'] = t_step / call
    rss = {'bench': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}
    if ros:
        from .ros.bench_ros import run_ros_benchmarks
        figures = run_ros_benchmarks(mech, round_trips=200 if quick else 2000,
                                     warmup=50 if quick else 200,
                                     lockstep_s=1.0 if quick else 10.0, progress=say)
        for key in [k for k in figures if k.startswith('peak_rss_mb_')]:
            rss[key[len('peak_rss_mb_'):]] = figures.pop(key)
        out.update(figures)
        say('the CPUs: a busy loop on each, all at once')
        out.update(cpu_stalls(1.0 if quick else 5.0))
        out.update(rt_latency(quick, say))
    out['peak_rss_mb'] = rss
    return out


def rt_latency(quick=False, progress=None):
    """Time the nodes' real-time loop: free mode at 1 kHz, without and with two busy processes.

    The system as launched (the LQR for the realistic device, linearizer, tau_sim in free
    mode at SCHED_FIFO 50, the hand's pushes) runs for 10 s (2 s with ``quick``) through
    :func:`~tau_haptics_ros.ros.soak.run_soak`. Returns ``rt_latency_us`` (``p50``, ``p99``,
    ``p999``, ``max``: from a JointState leaving tau_sim to its command arriving there, us)
    and ``rt_late_fraction`` (states whose command came later than one period, or never,
    over all states), and the same under two busy processes as ``rt_loaded_latency_us`` and
    ``rt_loaded_late_fraction``; and ``rt_seconds``. Beside them, the floor: the same loop
    with the control law taken out (:func:`~tau_haptics_ros.ros.soak.run_floor`: tau_sim
    against the bare ``echo`` node, which answers each state at once with a constant torque)
    as ``rt_echo_latency_us`` / ``rt_echo_late_fraction`` and, under the two busy
    processes, ``rt_echo_loaded_latency_us`` / ``rt_echo_loaded_late_fraction``.
    """
    import tempfile

    from .ros.soak import run_floor, run_soak
    say = progress or (lambda line: None)
    seconds = 2.0 if quick else 10.0
    out = {'rt_seconds': seconds}
    with tempfile.TemporaryDirectory(prefix='tau_rt_') as tmp:
        for load, key in ((0, 'rt_echo'), (2, 'rt_echo_loaded')):
            say(f'real time, the floor: tau_sim against the bare echo for {seconds:g} s, '
                f'{load} busy processes')
            floor = run_floor(seconds, load=load, out_dir=tmp, progress=say)
            out[f'{key}_latency_us'] = floor['latency_us']
            out[f'{key}_late_fraction'] = floor['late_fraction']
        for load, key in ((0, 'rt'), (2, 'rt_loaded')):
            say(f'real time: free mode for {seconds:g} s, {load} busy processes')
            run = run_soak('lqr', seconds=seconds, load=load, out_dir=tmp, progress=say)
            out[f'{key}_latency_us'] = run['latency_us']
            out[f'{key}_late_fraction'] = run['late_fraction']
    return out


#: us: a gap longer than this between two clock reads of a busy loop is a stall.
STALL_US = 200.0
_STALL_LOOP = """
import json, os, sys, time
os.sched_setaffinity(0, {int(sys.argv[1])})
end = time.monotonic() + float(sys.argv[2])
gaps, last = [], time.monotonic()
while last < end:
    now = time.monotonic()
    if now - last > float(sys.argv[3]):
        gaps.append(now - last)
    last = now
print(json.dumps(gaps))
"""


def cpu_stalls(seconds=5.0):
    """Time how a busy loop on every CPU at once is held off its CPU, for ``seconds``.

    One process per CPU this process may run on, each pinned to its CPU, reads the
    monotonic clock in a loop; a gap longer than ``STALL_US`` between two reads is a stall:
    the CPU was taken from it (the kernel's own work, another process, or on a virtual
    machine the host running something else on the physical CPU). Returns
    ``cpu_stall_per_s`` (stalls per second per CPU), ``cpu_stall_us`` (``p50``, ``max``;
    None without stalls) and ``cpu_stall_fraction`` (the time stalled over the time run).
    """
    cpus = sorted(os.sched_getaffinity(0))
    procs = [subprocess.Popen([sys.executable, '-c', _STALL_LOOP, str(cpu), repr(seconds),
                               repr(1e-6 * STALL_US)], stdout=subprocess.PIPE, text=True)
             for cpu in cpus]
    gaps = []
    for proc in procs:
        out, _ = proc.communicate(timeout=seconds + 60.0)
        gaps += json.loads(out)
    us = 1e6 * np.asarray(gaps)
    return {'cpu_stall_per_s': len(gaps) / (seconds * len(cpus)),
            'cpu_stall_us': ({'p50': float(np.percentile(us, 50)), 'max': float(us.max())}
                             if len(us) else None),
            'cpu_stall_fraction': float(us.sum()) * 1e-6 / (seconds * len(cpus))}
