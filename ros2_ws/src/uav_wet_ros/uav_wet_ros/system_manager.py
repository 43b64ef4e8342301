"""The system manager node: watches every node's heartbeat on ``/diagnostics`` and acts when
one stops.

Every uav-wet node beats once a second on ``/diagnostics`` (:mod:`uav_wet_ros.health`). The
manager reads those beats; a watched node (parameter ``nodes``, its fully qualified names; empty:
every node heard) that has not beaten for ``heartbeat_timeout`` s is lost: the manager logs one
line, publishes a STALE status under the node's name on ``/diagnostics`` every second until it
beats again (then one line and its own OK again), and applies the node's ``on_failure`` policy:

* ``stop``: the manager exits with status :data:`FAILED_STATUS`, naming the node; ``uav-wet
  up`` and the launch files then bring the whole system down with a non-zero exit.
* ``restart``: a node of this host whose process is the node's executable (checked in
  ``/proc``: a beat is untrusted input, the pid in it could be anyone's) is ended (SIGTERM,
  SIGKILL after ``kill_after`` s: a stopped or hung process cannot take SIGTERM); its
  supervisor (``uav-wet up``, or ``ros2 launch``'s respawn) starts it again. Each further
  restart of the same node waits twice as long (``restart_backoff`` s, doubling, at most 60 s)
  before the manager acts again. A node of another host, or an unverifiable pid: ERROR,
  reported, nothing ended.
* ``continue``: reported only.

The policy of a node comes from its role: ``on_failure.world`` (default stop),
``on_failure.agent`` and ``on_failure.controller`` (default restart), ``on_failure.other``
(recorder, live view; default continue). A watched node never heard within ``startup_timeout``
s of the manager's start is lost too. The manager's own status (name: its fully qualified name)
sums up the system: OK, WARN while a node reports WARN or ERROR, ERROR while a node is lost.
"""
from __future__ import annotations

from functools import partial
import os
from pathlib import Path
import signal
import socket
import time
from typing import Any

from rclpy.node import Node
from rclpy.task import Future

from uav_wet_ros import health, node
from uav_wet_ros import parameters as prm
from uav_wet_ros.wire import topics as itf

POLICIES = ('restart', 'stop', 'continue')
ROLES = {'world': (itf.WORLD, 'stop'), 'agent': (itf.AGENT, 'restart'),
         'controller': (itf.CONTROLLER, 'restart'), 'other': ('', 'continue')}
TRANSITIONS = ('configuring', 'activating', 'deactivating', 'cleaningup', 'shuttingdown',
               'errorprocessing')  # lifecycle transition states
TARGET = {'configure': 'inactive', 'activate': 'active'}  # a transition's end state
SOURCE = {'configure': 'unconfigured', 'activate': 'inactive'}  # and its start
RESEND_S = 3.0  # a node beating in the start state this long after a request never got it
FAILED_STATUS = 4  # the manager's exit status when a node with on_failure stop is lost
MAX_NAME = 256  # a status name longer than this is refused
MAX_BACKOFF_S = 60.0


def role_of(name: str) -> str:
    """``world``, ``agent``, ``controller`` or ``other``, from a node's fully qualified name."""
    base = name.rstrip('/').rsplit('/', 1)[-1]
    for role, (exe, _) in ROLES.items():
        if exe and base == exe:
            return role
    return 'other'


def node_process(pid: int, name: str) -> bool:
    """Whether process ``pid`` of this host runs the uav-wet executable of node ``name`` (its
    command line names ``lib/uav_wet_ros/<executable>``, and its namespace if it has one)."""
    try:
        args = Path(f'/proc/{pid}/cmdline').read_bytes().split(b'\0')
    except OSError:
        return False
    exe = ROLES[role_of(name)][0] or name.rstrip('/').rsplit('/', 1)[-1]
    text = [a.decode(errors='replace') for a in args]
    if not any(a.endswith(f'/uav_wet_ros/{exe}') for a in text):
        return False
    ns = name.rstrip('/').rsplit('/', 1)[0]
    return not ns or any(a == f'__ns:={ns}' for a in text)


def process_stopped(pid: int) -> bool:
    """Whether process ``pid`` is stopped (SIGSTOP, traced): state T or t in /proc."""
    try:
        return Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0] in ('T', 't')
    except (OSError, IndexError):
        return False


class Watched:
    """What the manager knows of one node."""

    def __init__(self, name: str, since: float):
        self.name = name
        self.heard: float | None = None  # monotonic time of the last beat
        self.since = since  # watched since
        self.level = health.STALE
        self.message = 'not heard yet'
        self.pid: int | None = None
        self.host = ''
        self.lost = False
        self.restarts = 0
        self.acted_at: float | None = None  # the last restart the manager did
        self.kill_at: float | None = None  # SIGKILL then, if the process is still there
        self.state = ''  # its lifecycle state, as its beats say
        self.request: str | None = None  # a lifecycle transition the manager asked for
        self.asked_at = 0.0  # when (monotonic)
        self.asked = 0  # requests made, to tell a late answer from the current one
        self.future: Future | None = None
        self.resent = 0  # requests asked again (no answer, the node beating as before)
        self.up_pid: int | None = None  # the process the manager brought up last
        self.failed_at: float | None = None  # a transition refused then
        self.failed = ''  # which transition
        self.gone = False  # said farewell (stopping on its own): not watched until it beats
        self.last_pid: int | None = None


class SystemManager(Node):
    """The manager node; see the module docstring. rclpy's Python executor (a beat a second
    per node is little work): the events executor took SIGSEGV once at start (1 of ~40 starts),
    with this node's clients made while it spun; they are made before now."""
    EVENTS_EXECUTOR = False

    def __init__(self):
        super().__init__(itf.MANAGER, **prm.NODE_OPTIONS)
        d = partial(prm.declare, self)
        names = d('nodes', [''], 'fully qualified names of the nodes to watch ([] or [""]: '
                  'every node heard on /diagnostics)')
        self.timeout = d('heartbeat_timeout', 3.0, 's without a beat before a node is lost '
                         '(live)', bounds=(0.5, 3600.0),
                         apply=lambda v: setattr(self, 'timeout', float(v)))
        self.startup_timeout = d('startup_timeout', 60.0, 's a watched node may take to beat '
                                 'first', bounds=(1.0, 86400.0))
        self.transition_timeout = d('transition_timeout', 120.0, 's a node may stay silent in '
                                    'a lifecycle transition (configure loads a policy, a '
                                    'training run)', bounds=(1.0, 86400.0))
        self.policy = {
            role: d(f'on_failure.{role}', default, f'what the loss of a {role} node does: '
                    'restart, stop or continue (live)', constraints='restart, stop or continue',
                    check=_policy_check, apply=partial(self._set_policy, role))
            for role, (_, default) in ROLES.items()}
        self.backoff = d('restart_backoff', 1.0, 's before acting again on a node just '
                         'restarted (doubling with each restart, at most 60 s)',
                         bounds=(0.0, MAX_BACKOFF_S))
        self.kill_after = d('kill_after', 2.0, "s from SIGTERM to SIGKILL of a lost node's "
                            'process', bounds=(0.0, 600.0))
        self.stats_path = d('stats_path', '', 'write what the manager sees (JSON) every second')
        self.end_with = d('end_with', '', 'fully qualified name of a training controller on '
                          "another host: this manager ends (and with it its host's uav-wet up) "
                          'when that controller says its training run is done')
        self.manage = d('manage', False, 'bring the watched nodes up (started with autostart '
                        'false): configure every one, then activate every one; and bring a '
                        "node's new process (a restart) up again")
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.clock import Clock, ClockType

        self.started = time.monotonic()
        self.host = socket.gethostname()
        self.watched: dict[str, Watched] = {}
        self.fixed = [n for n in names if n]
        for name in self.fixed:
            self.watched[name] = Watched(name, self.started)
        self.refused = 0
        self.refusal_log = node.Throttle(5.0)
        self.finished = Future()
        self.sub = self.create_subscription(DiagnosticArray, health.TOPIC, self._on_beats, 100)
        self.health = health.Health(self, self.health_report)  # the checks run on the beat
        self.phase = 'configure' if self.manage and self.fixed else 'running'
        self.clients_of: dict[str, Any] = {}
        if self.manage:
            from lifecycle_msgs.srv import ChangeState
            for name in self.fixed:
                self.clients_of[name] = self.create_client(ChangeState, f'{name}/change_state')
            self.create_timer(0.1, self._bring_up, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f'watching {", ".join(self.fixed) if self.fixed else "every node heard"}; '
            f'heartbeat timeout {self.timeout:g} s; on failure: '
            + ', '.join(f'{r} {p}' for r, p in self.policy.items()))

    def _set_policy(self, role: str, value: str) -> None:
        self.policy[role] = value
        self.get_logger().info(f'on_failure.{role} is now {value}')

    # -- beats in -------------------------------------------------------------------------------
    def _on_beats(self, msg: Any) -> None:
        """Untrusted: a status that is not a well-formed one is counted and skipped."""
        now = time.monotonic()
        try:
            statuses = list(msg.status)
        except Exception:  # noqa: BLE001
            statuses = []
        for st in statuses:
            try:
                name, level = str(st.name), health.level_of(st)
                values = {str(kv.key): str(kv.value) for kv in st.values[:64]}
            except Exception:  # noqa: BLE001 (a malformed status must not stop the manager)
                name, level, values = '', None, {}
            if values.get('reported_by') == self.get_fully_qualified_name():
                continue  # its own beats, and the STALE it publishes for others
            if not name.startswith('/') or len(name) > MAX_NAME or level is None:
                self._refuse(f'a status with name {name[:40]!r} and level {st.level!r}')
                continue
            if name == self.end_with and values.get('state') == health.FINALIZED and \
                    health.TRAINING_DONE in str(st.message):
                if not self.finished.done():
                    self.get_logger().info(f'{name}: its training run is done: stopping the '
                                           'nodes of this host')
                    self.finished.set_result(0)
                continue
            w = self.watched.get(name)
            if w is None:
                if self.fixed:
                    continue  # not one of ours
                w = self.watched[name] = Watched(name, now)
            try:
                pid = int(values.get('pid', ''))
            except ValueError:
                pid = None
            if values.get('state') == health.FINALIZED:
                if not w.gone:
                    self.get_logger().info(f'{name}: stopping ({st.message[:80]})')
                w.gone, w.lost, w.kill_at, w.heard = True, False, None, now
                w.pid = None
                continue
            if w.gone and pid is not None and pid == w.last_pid:
                continue  # a late beat of the process that said farewell
            w.gone = False
            if w.lost:
                away = now - (w.heard if w.heard is not None else w.since)
                self.get_logger().info(f'{name}: beating again after {away:.1f} s')
                w.lost, w.kill_at = False, None
            w.heard, w.level, w.message = now, level, str(st.message)[:200]
            w.pid, w.last_pid, w.host = pid, pid, str(st.hardware_id)[:256]
            state = values.get('state', w.state)[:32]
            if w.request is None:  # a transition in flight knows better
                w.state = state
            elif state == TARGET[w.request]:  # done, its answer lost on the way (or late)
                self.get_logger().warning(f'{name}: {state} without an answer to its '
                                          f'{w.request} (lost): taken as done')
                self._forget(w)
                w.state = state
            elif state == SOURCE[w.request] and now - w.asked_at > RESEND_S:
                # beating as before, RESEND_S after the request: it never reached the node
                self.get_logger().warning(f'{name}: no answer to its {w.request} in '
                                          f'{now - w.asked_at:.1f} s, still {state}: asked '
                                          'again')
                label = w.request
                self._forget(w)
                w.state, w.resent = state, w.resent + 1
                self._transition(w, label)

    # -- bring-up (manage) ----------------------------------------------------------------------
    def _bring_up(self) -> None:
        """Configure every watched node, then activate every one; later, bring up a node whose
        process is new (restarted) again. A node that refuses its configure or activate (its
        parameters, policy or files) stops the system: that is no failure a restart mends."""
        now = time.monotonic()
        nodes = [self.watched[n] for n in self.fixed]
        for w in nodes:
            if w.failed_at is not None:
                self._failed(w, now)
        if self.finished.done():
            return
        if self.phase == 'configure':
            for w in nodes:
                if w.state == 'unconfigured':
                    self._transition(w, 'configure')
            if all(w.state in ('inactive', 'active') for w in nodes):
                self.phase = 'activate'
                self.get_logger().info(f'{len(nodes)} nodes configured in '
                                       f'{now - self.started:.1f} s; activating')
        if self.phase == 'activate':
            for w in nodes:
                if w.state == 'unconfigured':  # a process that started again meanwhile
                    self._transition(w, 'configure')
                elif w.state == 'inactive':
                    self._transition(w, 'activate')
            if all(w.state == 'active' for w in nodes):
                self.phase = 'running'
                for w in nodes:
                    w.up_pid = w.pid
                self.get_logger().info(f'system up: {len(nodes)} nodes active '
                                       f'{now - self.started:.1f} s after the manager started')
            return
        if self.phase == 'running':
            for w in nodes:  # a new process of a node (restarted): up again, its own way
                if w.pid is not None and w.pid != w.up_pid and not w.lost:
                    if w.state == 'unconfigured':
                        self._transition(w, 'configure')
                    elif w.state == 'inactive':
                        self._transition(w, 'activate')
                    elif w.state == 'active':
                        w.up_pid = w.pid
                        self.get_logger().info(f'{w.name}: up again (pid {w.pid})')

    def _transition(self, w: Watched, label: str) -> None:
        from lifecycle_msgs.srv import ChangeState

        if w.request is not None:
            return
        client = self.clients_of[w.name]  # made at start, for every node of ``nodes``
        if not client.service_is_ready():
            return
        req = ChangeState.Request()
        req.transition.label = label
        w.request, w.asked_at, w.asked = label, time.monotonic(), w.asked + 1
        w.future = client.call_async(req)
        w.future.add_done_callback(partial(self._transitioned, w, label, w.asked))

    def _forget(self, w: Watched) -> None:
        """No more waiting for the answer to the transition in flight (its answer, if it comes,
        is ignored)."""
        if w.future is not None:
            self.clients_of[w.name].remove_pending_request(w.future)
        w.request, w.future = None, None

    def _transitioned(self, w: Watched, label: str, asked: int, future: Future) -> None:
        if asked != w.asked or w.request is None:
            return  # the answer to a request given up (asked again, or taken as done)
        w.request, w.future = None, None
        w.heard = time.monotonic()  # its executor answered: a sign of life as good as a beat
        try:
            ok = bool(future.result().success)
        except Exception:  # noqa: BLE001 (an answer that is no answer: a refusal)
            ok = False
        if ok:
            w.state = TARGET[label]
        elif w.failed_at is None:
            w.failed_at = time.monotonic()
            w.failed = label

    def _failed(self, w: Watched, now: float) -> None:
        """A refused transition: the system stops, with the node's own reason (its next beat's
        message) when it comes within 2 s."""
        if w.state == TARGET.get(w.failed) and w.resent:
            w.failed_at, w.failed = None, ''  # a request asked again, refused as done already
            return
        if self.finished.done() or (now - w.failed_at < 2.0
                                    and not w.message.startswith(f'{w.failed} failed')):
            return
        self.get_logger().error(f'{w.name}: {w.failed} refused ({w.message}): stopping the '
                                'system')
        self.finished.set_result(FAILED_STATUS)

    def _refuse(self, what: str) -> None:
        self.refused += 1
        held = self.refusal_log.allow('status', time.monotonic())
        if held is not None:
            more = f' ({held} more since the last)' if held else ''
            self.get_logger().warning(f'/diagnostics: {what} refused{more}')

    # -- the check, once a second ---------------------------------------------------------------
    def health_report(self) -> tuple[int, str, dict]:
        now = time.monotonic()
        for w in self.watched.values():
            self._check(w, now)
        self._publish_lost(now)
        lost = [w.name for w in self.watched.values() if w.lost]
        ailing = [w.name for w in self.watched.values()
                  if not w.lost and w.level in (health.WARN, health.ERROR)]
        values = {'reported_by': self.get_fully_qualified_name(), 'watched': len(self.watched),
                  'lost': len(lost), 'refused': self.refused,
                  'restarts': sum(w.restarts for w in self.watched.values())}
        if self.stats_path:
            from uav_wet.fileio import write_json
            write_json(self.stats_path, self.stats(now), indent=None)
        if lost:
            return health.ERROR, f'lost: {", ".join(lost)}', values
        if ailing:
            return health.WARN, f'reporting trouble: {", ".join(ailing)}', values
        return health.OK, f'{len(self.watched)} nodes beating', values

    def _check(self, w: Watched, now: float) -> None:
        if w.gone:
            return
        if w.kill_at is not None and now >= w.kill_at:
            w.kill_at = None
            if w.pid is not None and node_process(w.pid, w.name):
                self._signal(w, signal.SIGKILL)
        last = w.heard if w.heard is not None else w.since
        limit = self.timeout if w.heard is not None else self.startup_timeout
        if w.request is not None or w.state in TRANSITIONS:
            limit = max(limit, self.transition_timeout)  # busy in a configure, an activate
        if now - last <= limit:
            return
        if w.acted_at is not None and now - w.acted_at < self._grace(w):
            return  # restarted: its new process gets its time to start
        if w.lost and w.acted_at is None:
            return  # reported, and nothing more to do
        first = not w.lost
        w.lost = True
        role = role_of(w.name)
        policy = self.policy[role]
        what = (f'no heartbeat for {now - last:.1f} s' if w.heard is not None else
                f'not heard within {self.startup_timeout:g} s of the start')
        log = self.get_logger()
        w.acted_at = None
        if policy == 'stop':
            log.error(f'{w.name}: {what}: stopping the system (on_failure.{role} stop)')
            if not self.finished.done():
                self.finished.set_result(FAILED_STATUS)
        elif policy == 'restart':
            if w.pid is not None and w.host == self.host and not os.path.exists(
                    f'/proc/{w.pid}'):
                w.level = health.ERROR
                log.error(f'{w.name}: {what}; its process (pid {w.pid}) has exited (uav-wet up '
                          'and the launch files start it again)')
                return
            if w.pid is None or w.host != self.host or not node_process(w.pid, w.name):
                w.level = health.ERROR
                log.error(f'{w.name}: {what}; cannot restart it (pid {w.pid} on host '
                          f'{w.host or "?"} is no uav-wet node process of this host)')
                return
            w.restarts += 1
            w.acted_at = now
            if process_stopped(w.pid):  # SIGSTOP, a debugger: only SIGKILL reaches it
                how = f'SIGKILL to pid {w.pid}: stopped'
                self._signal(w, signal.SIGKILL)
            else:
                how = f'SIGTERM to pid {w.pid}, SIGKILL {self.kill_after:g} s later'
                self._signal(w, signal.SIGTERM)
                w.kill_at = now + self.kill_after
            log.error(f'{w.name}: {what}: restarting it (restart {w.restarts}: {how}; its '
                      'supervisor starts it again)')
        elif first:
            log.error(f'{w.name}: {what} (on_failure.{role} continue)')

    def _grace(self, w: Watched) -> float:
        """How long a node just restarted may take to beat again before the manager acts."""
        return self.startup_timeout + min(self.backoff * 2 ** max(w.restarts - 1, 0),
                                          MAX_BACKOFF_S)

    def _signal(self, w: Watched, sig: int) -> None:
        try:
            os.kill(w.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass

    def _publish_lost(self, now: float) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        lost = [w for w in self.watched.values() if w.lost]
        if not lost:
            return
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        for w in lost:
            last = w.heard if w.heard is not None else w.since
            msg.status.append(health.status(
                health.STALE, w.name, f'no heartbeat for {now - last:.1f} s', w.host,
                {'reported_by': self.get_fully_qualified_name(), 'pid': w.pid,
                 'policy': self.policy[role_of(w.name)],
                 'restarts': w.restarts, 'last_message': w.message}))
        self.health.pub.publish(msg)

    def stats(self, now: float | None = None) -> dict:
        now = time.monotonic() if now is None else now
        return {'nodes': {w.name: {
            'level': health.LEVEL_NAMES[health.STALE if w.lost else w.level],
            'since_beat_s': None if w.heard is None else round(now - w.heard, 2),
            'lost': w.lost, 'restarts': w.restarts, 'asked_again': w.resent, 'pid': w.pid,
            'message': w.message}
            for w in self.watched.values()}, 'refused': self.refused}


def _policy_check(value: Any) -> str | None:
    return None if value in POLICIES else f'allowed: {", ".join(POLICIES)}'


def main(args: list[str] | None = None) -> int:
    return node.run_node(itf.MANAGER, SystemManager, args)


if __name__ == '__main__':
    raise SystemExit(main())
