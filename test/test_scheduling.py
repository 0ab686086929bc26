"""The nodes' scheduling (ros/runner.py): every thread of the process, granted or refused.

Each case runs in a process of its own: a niceness raised or a policy set cannot be undone
without privileges, and would slow the rest of the test run.
"""

import json
import os
import subprocess
import sys
import textwrap

import pytest

# a process with a few threads of its own (as DDS starts them), that sets its scheduling and
# reports the outcome beside what each of its threads then runs at
PROBE = textwrap.dedent('''
    import json, os, sys, threading
    from tau_haptics_ros.ros.runner import set_scheduling
    if len(sys.argv) > 3 and os.geteuid() == 0:
        os.setuid(65534)                # an unprivileged user, as most CI runners are
    stop = threading.Event()
    for _ in range(3):
        threading.Thread(target=stop.wait, daemon=True).start()
    outcome = set_scheduling(int(sys.argv[1]), int(sys.argv[2]))
    threads = {}
    for tid in map(int, os.listdir('/proc/self/task')):
        threads[tid] = [os.getpriority(os.PRIO_PROCESS, tid), os.sched_getscheduler(tid),
                        os.sched_getparam(tid).sched_priority]
    print(json.dumps({'outcome': outcome, 'threads': threads, 'fifo': os.SCHED_FIFO}))
''')


def _probe(realtime_priority, niceness, unprivileged=False):
    args = [sys.executable, '-c', PROBE, str(realtime_priority), str(niceness)]
    if unprivileged:
        args.append('unprivileged')
    done = subprocess.run(args, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


@pytest.mark.skipif(not sys.platform.startswith('linux'), reason='per-thread priorities: Linux')
def test_niceness_reaches_every_thread():
    # a higher niceness (a lower priority) needs no privilege anywhere
    report = _probe(0, 5)
    outcome = report['outcome']
    assert outcome['granted'] and outcome['reason'] is None
    assert outcome['threads'] == len(report['threads']) >= 4      # main + the 3 started
    assert all(nice == 5 for nice, _, _ in report['threads'].values())


def test_nothing_asked_changes_nothing():
    report = _probe(0, 0)
    assert not report['outcome']['granted']
    assert 'not asked for' in report['outcome']['reason']
    assert len({nice for nice, _, _ in report['threads'].values()}) == 1


@pytest.mark.skipif(not sys.platform.startswith('linux'), reason='per-thread priorities: Linux')
def test_fifo_is_granted_to_every_thread_or_refused_with_the_reason():
    # unprivileged (as root, the probe drops to nobody first): granted only where an rtprio
    # limit allows it, and then on every thread; else refused, saying what it needs
    report = _probe(10, 0, unprivileged=True)
    outcome, fifo = report['outcome'], report['fifo']
    policies = {(policy, priority) for _, policy, priority in report['threads'].values()}
    if outcome['granted']:
        assert policies == {(fifo, 10)}
    else:
        assert 'SCHED_FIFO at priority 10 refused' in outcome['reason']
        assert 'CAP_SYS_NICE' in outcome['reason']
        assert fifo not in {policy for policy, _ in policies}     # nothing half done...
    if os.geteuid() == 0:
        # ... and with the privilege, every thread runs FIFO at the priority asked
        report = _probe(10, -3)
        assert report['outcome']['granted']
        assert {tuple(v) for v in report['threads'].values()} == {(-3, report['fifo'], 10)}
