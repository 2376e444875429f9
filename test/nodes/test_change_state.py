"""
Every ``ChangeState`` request another participant can send, on each node and on the stack.

``ros2 lifecycle set`` refuses a transition the node does not offer before it sends anything;
a raw ``ros2 service call .../change_state`` or any other DDS participant does not. rclpy
7.1.6 raises "Transition is not registered" out of the service callback for such a request,
and that ended the process. Here every id 0-255 and a set of labels, valid and not, go to
each primary state: each is either performed (the state the transition leads to) or answered
``success: false`` (the state unchanged), and the process lives on.
"""

import pytest

from ros_harness import Lifecycle, Probe, start, stop

pytestmark = pytest.mark.ros

# the transitions out of each primary state (lifecycle_msgs/msg/Transition), shutdown apart
GOAL = {'unconfigured': {1: 'inactive'},
        'inactive': {2: 'unconfigured', 3: 'active'},
        'active': {4: 'inactive'}}
SHUTDOWN = {'unconfigured': 5, 'inactive': 6, 'active': 7}
LABEL = {1: 'configure', 2: 'cleanup', 3: 'activate', 4: 'deactivate'}
# labels no primary state has: internal ones, a state's name, case, a long one
FOREIGN = ('transition_success', 'transition_failure', 'transition_error', 'create',
           'destroy', 'active', 'Activate', 'CONFIGURE', ' configure', 'fly', 'x' * 300)
# from each primary state, the label that leads towards each other one
TOWARDS = {('active', 'inactive'): 'deactivate', ('active', 'unconfigured'): 'deactivate',
           ('inactive', 'active'): 'activate', ('inactive', 'unconfigured'): 'cleanup',
           ('unconfigured', 'inactive'): 'configure', ('unconfigured', 'active'): 'configure'}


def _reach(lc: Lifecycle, target: str) -> None:
    state = lc.state()
    while state != target:
        assert lc.go(TOWARDS[state, target]), (state, target)
        state = lc.state()


def _sweep(lc: Lifecycle, procs, where: str) -> int:
    """Send every request from every primary state; return how many were sent."""
    sent = 0
    for state in ('active', 'inactive', 'unconfigured'):
        _reach(lc, state)
        requests = [('', tid) for tid in range(256) if tid not in SHUTDOWN.values()]
        requests += [(label, 0) for label in (*LABEL.values(), *FOREIGN)]
        requests += [('', SHUTDOWN[s]) for s in SHUTDOWN if s != state]
        for label, tid in requests:
            performed = lc.go(label=label, tid=tid)
            sent += 1
            key = next((t for t, n in LABEL.items() if n == label), None) if label else tid
            goal = GOAL[state].get(key)
            assert performed == (goal is not None), (where, state, label, tid)
            assert lc.state() == (goal or state), (where, state, label, tid)
            assert all(p.poll() is None for p in procs), (where, state, label, tid)
            if performed:
                _reach(lc, state)
    return sent


def test_every_request_to_each_node_is_answered_or_performed(tmp_path):
    probe = Probe('change_state_probe', topics=())
    names = ('plant', 'estimator', 'controller')
    args = {'plant': ('-p', 'duration_s:=0.0'), 'estimator': (), 'controller': ()}
    procs = {n: start(f'{n}_node', *args[n], log=tmp_path / f'{n}.log') for n in names}
    try:
        nodes = {n: Lifecycle(probe, n) for n in names}
        for n, lc in nodes.items():
            assert _sweep(lc, [procs[n]], n) == 3 * (256 - 3 + 4 + len(FOREIGN) + 2)
        assert 'change_state refused: active has no transition id 1' in \
            (tmp_path / 'estimator.log').read_text()
        # shutdown is performed from each primary state: the process ends cleanly
        for n, state in zip(names, ('active', 'inactive', 'unconfigured')):
            _reach(nodes[n], state)
            assert nodes[n].go(tid=SHUTDOWN[state]), n
            assert procs[n].wait(timeout=30) == 0, (tmp_path / f'{n}.log').read_text()
    finally:
        stop(*procs.values())
        probe.close()


def test_every_request_to_the_stack_is_answered_or_performed(tmp_path):
    probe = Probe('change_state_stack_probe', topics=())
    proc = start('imdrive-stack', '-p', 'plant:duration_s:=0.0', log=tmp_path / 'stack.log')
    try:
        for n in ('plant', 'estimator', 'controller'):
            _sweep(Lifecycle(probe, n), [proc], f'stack {n}')
        assert stop(proc) == [0], (tmp_path / 'stack.log').read_text()
    finally:
        stop(proc)
        probe.close()
