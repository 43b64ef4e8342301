"""The system's health: every node beats on /diagnostics, the system_manager reports a node that
falls silent (STALE) within the heartbeat timeout and applies its on_failure policy: an agent
or a recording controller is restarted (and beats OK again, nothing of the experience lost),
the world's loss stops the system with a non-zero exit that names it."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

pytest.importorskip('rclpy')

from support import children, spin_until, TEST, wait_for  # noqa: E402

pytestmark = pytest.mark.ros

NODES = ('/world_sim', '/uav0/uav_agent', '/uav1/uav_agent', '/central_controller')


class Beats:
    """The statuses a probe node hears on /diagnostics: (monotonic time, name, level, values)."""

    def __init__(self, node):
        from diagnostic_msgs.msg import DiagnosticArray

        self.got: list[tuple[float, str, int, dict]] = []
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on, 100)

    def _on(self, msg) -> None:
        for st in msg.status:
            self.got.append((time.monotonic(), st.name, st.level[0],
                             {kv.key: kv.value for kv in st.values}))

    def since(self, t: float, name: str, levels: tuple[int, ...]) -> list:
        return [g for g in self.got if g[0] >= t and g[1] == name and g[2] in levels]

    def active(self, t: float, name: str) -> list:
        """The OK beats since ``t`` of ``name`` in its active state."""
        return [g for g in self.since(t, name, (0,)) if g[3].get('state') == 'active']


def _up(tmp_path, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, '-m', 'uav_wet.cli', 'up', '--params-file', TEST,
                             '--log-dir', str(tmp_path / 'logs'), '--policy', 'greedy',
                             '--mode', 'realtime', '--experience', str(tmp_path / 'x.uwx'),
                             *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)


def _running(probe, tmp_path) -> tuple[Beats, subprocess.Popen, float]:
    """``uav-wet up`` with every node active and beating OK (twice) on /diagnostics."""
    node, ex = probe
    beats = Beats(node)
    up = _up(tmp_path)
    t0 = time.monotonic()
    try:
        spin_until(ex, lambda: all(len(beats.active(t0, n)) >= 2 for n in NODES), 60,
                   'every node active and OK on /diagnostics')
    except BaseException:
        _stop(up)
        raise
    return beats, up, t0


def _pid_of(up: subprocess.Popen, ns: str, exe: str) -> int:
    from pathlib import Path
    for p in children(up.pid):
        cmd = Path(f'/proc/{p}/cmdline').read_bytes().decode(errors='replace')
        if f'uav_wet_ros/{exe}' in cmd and (not ns or f'__ns:={ns}' in cmd):
            return p
    raise AssertionError(f'no {exe} {ns} among the children of up')


def _cont(pid: int) -> None:
    """SIGCONT to ``pid``, unless the manager has killed it already."""
    try:
        os.kill(pid, signal.SIGCONT)
    except ProcessLookupError:
        pass


def _stop(up: subprocess.Popen) -> str:
    if up.poll() is None:
        os.killpg(up.pid, signal.SIGINT)
    out, _ = up.communicate(timeout=60)
    return out


@pytest.mark.slow
def test_every_node_beats_and_a_stopped_agent_is_reported_and_restarted(probe, tmp_path):
    """`uav-wet up` (realtime, a recording controller): each node's status on /diagnostics is
    OK with its figures; UAV 1's agent stopped (SIGSTOP) 10 s: a STALE status for it within
    the heartbeat timeout (3 s) plus a beat, the manager restarts it (the stopped process
    killed, a new one started and brought up), and after SIGCONT it beats OK (its new
    process)."""
    node, ex = probe
    beats, up, t0 = _running(probe, tmp_path)
    try:
        world = beats.active(t0, '/world_sim')[-1][3]
        assert float(world['slots_per_s']) > 5.0 and 'last_slot' in world, world
        ctrl = beats.active(t0, '/central_controller')[-1][3]
        assert int(ctrl['records_written']) > 0 and 'lag_slots' in ctrl, ctrl
        agent = beats.active(t0, '/uav0/uav_agent')[-1][3]
        assert int(agent['decisions']) > 0 and 'decision_time_ms' in agent, agent
        old = _pid_of(up, '/uav1', 'uav_agent')
        os.kill(old, signal.SIGSTOP)
        stopped = time.monotonic()
        spin_until(ex, lambda: beats.since(stopped, '/uav1/uav_agent', (3,)), 15,
                   'a STALE status of the stopped agent')
        stale = beats.since(stopped, '/uav1/uav_agent', (3,))[0][0] - stopped
        assert stale <= 3.0 + 2.5, stale
        time.sleep(max(0.0, 10.0 - (time.monotonic() - stopped)))
        _cont(old)
        spin_until(ex, lambda: any(int(b[3]['pid']) != old for b in beats.active(
            stopped, '/uav1/uav_agent')), 30, 'the restarted agent active and OK')
        assert up.poll() is None
    finally:
        out = _stop(up)
    log = (tmp_path / 'logs' / 'manager.log').read_text()
    assert '/uav1/uav_agent: no heartbeat for' in log and 'restarting it' in log, log
    assert 'uav1 exited with status -9; starting it again in 1 s' in out, out


@pytest.mark.slow
def test_a_stopped_recording_controller_is_restarted_and_loses_nothing(probe, tmp_path):
    """The recording controller stopped (SIGSTOP) 10 s: the manager restarts it, the new one
    takes the slots it missed from the world's history: the experience file holds every slot
    of the run, in order, none twice."""
    import numpy as np

    from uav_wet.records import read_experience

    node, ex = probe
    beats, up, _ = _running(probe, tmp_path)
    try:
        old = _pid_of(up, '', 'central_controller')
        os.kill(old, signal.SIGSTOP)
        stopped = time.monotonic()
        spin_until(ex, lambda: beats.since(stopped, '/central_controller', (3,)), 15,
                   'a STALE status of the stopped controller')
        spin_until(ex, lambda: any(int(b[3]['pid']) != old for b in beats.active(
            stopped, '/central_controller')), 30, 'the restarted controller active and OK')
        time.sleep(max(0.0, 10.0 - (time.monotonic() - stopped)))
        _cont(old)
        written = int(beats.active(stopped, '/central_controller')[-1][3]['records_written'])
        spin_until(ex, lambda: int(beats.active(stopped, '/central_controller')[-1][3][
            'records_written']) > written + 20, 30, 'recording going on')
    finally:
        out = _stop(up)
    _, rec = read_experience(tmp_path / 'x.uwx')
    order = list(zip(*(rec[k].astype(np.int64).tolist() for k in ('run', 'episode', 'slot'))))
    assert len(set(order)) == len(order), 'a slot written twice'
    assert len({k[0] for k in order}) == 1, 'one run'
    slots = [e * 100 + t for _, e, t in order]  # 100 slots an episode (params/paper_test.yaml)
    assert slots == list(range(slots[0], slots[0] + len(slots))), 'a slot missing or out of order'
    assert 'controller exited with status' in out, out


@pytest.mark.slow
def test_a_stopped_world_stops_the_system_naming_it(tmp_path):
    """The world stopped (SIGSTOP): its policy is stop: `uav-wet up` exits non-zero within the
    heartbeat timeout and a few seconds, and says that /world_sim had no heartbeat."""
    up = _up(tmp_path)
    try:
        wait_for(lambda: (tmp_path / 'logs' / 'manager.log').exists() and 'watching' in (
            tmp_path / 'logs' / 'manager.log').read_text(), 60, 'the manager')
        wait_for(lambda: 'first command' in (tmp_path / 'logs' / 'uav1.log').read_text(), 60,
                 "UAV 1's first command")
        # up and running: a node stopped inside a transition (its answer pending) has the
        # manager's transition_timeout, not the heartbeat timeout
        wait_for(lambda: 'system up' in (tmp_path / 'logs' / 'manager.log').read_text(), 60,
                 'the system up')
        world = _pid_of(up, '', 'world_sim')
        os.kill(world, signal.SIGSTOP)
        stopped = time.monotonic()
        try:
            code = up.wait(30)
        finally:
            _cont(world)
        took = time.monotonic() - stopped
    finally:
        out = _stop(up)
    assert code != 0, out
    assert '/world_sim: no heartbeat for' in out and 'stopping the system' in out, out
    assert took < 3.0 + 15.0, took  # detection, then every node's stop


class _Log:
    def info(self, *_):
        pass

    error = warning = info


class _Bringing:
    """What ``SystemManager._bring_up`` reads of its node, without DDS: the transitions it asks
    for are recorded and answered (success) before its next step."""

    def __init__(self, names):
        from rclpy.task import Future

        from uav_wet_ros import system_manager as sm

        self.watched = {n: sm.Watched(n, 0.0) for n in names}
        for w in self.watched.values():
            w.state, w.pid = 'unconfigured', 100
        self.fixed, self.phase, self.started = list(names), 'configure', 0.0
        self.finished, self.asked, self.pending = Future(), [], []
        self._sm = sm

    def get_logger(self):
        return _Log()

    def _failed(self, w, now):
        raise AssertionError(f'{w.name} refused')

    def _transition(self, w, label):
        self.asked.append((w.name, label))
        self.pending.append((w, label))

    def answer(self):
        for w, label in self.pending:
            w.state = {'configure': 'inactive', 'activate': 'active'}[label]
        self.pending = []

    def step(self):
        self.answer()
        self._sm.SystemManager._bring_up(self)


def test_bring_up_configures_again_a_process_that_restarted_while_the_others_activate():
    """An agent killed between its activate and the others' (its new process beats
    'unconfigured') is configured and activated, and the system comes up."""
    m = _Bringing(['/world_sim', '/uav0/uav_agent', '/uav1/uav_agent'])
    m.step()  # configure asked of all
    m.step()  # all answered: activate asked of all
    assert m.phase == 'activate' and len(m.asked) == 6
    w = m.watched['/uav1/uav_agent']
    m.answer()  # every one answered ...
    w.state, w.pid = 'unconfigured', 101  # ... and uav1 died: its new process beats
    m.watched['/world_sim'].state = 'inactive'  # the world's answer not seen yet
    m.pending = [(m.watched['/world_sim'], 'activate')]
    for _ in range(4):
        m.step()
    assert m.phase == 'running', [(n, x.state) for n, x in m.watched.items()]
    assert ('/uav1/uav_agent', 'configure') in m.asked[3:]
    assert all(x.state == 'active' for x in m.watched.values())
    assert w.up_pid == 101


class _Answering(_Bringing):
    """``_Bringing`` that hears beats (``SystemManager._on_beats``) and whose requests are
    answered only when the test says."""

    def __init__(self, names):
        super().__init__(names)
        self.refused, self.warned = 0, []
        self.end_with = ''  # no training controller on another host
        mgr = self

        class Log(_Log):
            def warning(self, text):
                mgr.warned.append(text)

        self._log = Log()

    def get_logger(self):
        return self._log

    def get_fully_qualified_name(self):
        return '/system_manager'

    def _refuse(self, what):
        self.refused += 1

    def _transition(self, w, label):
        import time

        self.asked.append((w.name, label))
        w.request, w.asked_at, w.asked = label, time.monotonic(), w.asked + 1

    def _forget(self, w):
        w.request, w.future = None, None

    def beat(self, name, state, pid=100):
        from diagnostic_msgs.msg import DiagnosticArray

        from uav_wet_ros import health

        msg = DiagnosticArray()
        msg.status.append(health.status(health.OK, name, state, 'host',
                                        {'pid': pid, 'state': state}))
        self._sm.SystemManager._on_beats(self, msg)


def test_a_transition_whose_answer_is_lost_is_taken_as_done_from_the_nodes_beat():
    """A DDS service answer can be lost (the answer's writer not yet matched with a reader just
    made); the node's beat says the state it reached, and the manager goes on."""
    m = _Answering(['/world_sim'])
    w = m.watched['/world_sim']
    m._transition(w, 'configure')
    m.beat('/world_sim', 'configuring')  # in a transition: the request stays
    assert w.request == 'configure'
    m.beat('/world_sim', 'inactive')
    assert w.request is None and w.state == 'inactive'
    assert any('without an answer to its configure' in t for t in m.warned)


def test_a_simulator_hosts_manager_ends_with_the_remote_controllers_training_run():
    """``end_with``: the manager of a simulator host ends (status 0, and with it that host's
    uav-wet up) on the controller's farewell after its run, not on any other farewell."""
    from uav_wet_ros import health

    m = _Answering(['/sim0/world_sim'])
    m.end_with = '/central_controller'

    def farewell(name, why):
        from diagnostic_msgs.msg import DiagnosticArray
        msg = DiagnosticArray()
        msg.status.append(health.status(health.OK, name, f'stopping ({why})', 'other',
                                        {'pid': 7, 'state': health.FINALIZED}))
        m._sm.SystemManager._on_beats(m, msg)

    farewell('/central_controller', 'SIGINT')  # stopped, not done: may come back
    farewell('/sim1/world_sim', health.TRAINING_DONE)  # not the one it ends with
    assert not m.finished.done()
    farewell('/central_controller', health.TRAINING_DONE)
    assert m.finished.done() and m.finished.result() == 0


def test_a_transition_request_that_never_arrived_is_asked_again_and_its_refusal_ignored():
    m = _Answering(['/world_sim'])
    w = m.watched['/world_sim']
    m._transition(w, 'configure')
    m.beat('/world_sim', 'unconfigured')  # just asked: it may not have reached the node yet
    assert m.asked == [('/world_sim', 'configure')]
    w.asked_at -= 3.5  # 3.5 s later, still beating unconfigured
    m.beat('/world_sim', 'unconfigured')
    assert m.asked == [('/world_sim', 'configure')] * 2 and w.resent == 1
    assert any('asked again' in t for t in m.warned)
    # the first request did arrive after all: the second is refused, the node is inactive
    w.request, w.failed_at, w.failed = None, 0.0, 'configure'
    m.beat('/world_sim', 'inactive')
    m._sm.SystemManager._failed(m, w, 10.0)
    assert not m.finished.done() and w.failed_at is None
