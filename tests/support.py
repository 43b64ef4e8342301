"""Helpers the ROS 2 tests share (not tests, not fixtures: those are in tests/conftest.py):
node processes, spinning until a condition, untrained actors as policy files, a UAV played by a
test (Puppet), actor broadcasts (true and forged), and waiting on JSON statistics."""
from __future__ import annotations

import json
import os
from pathlib import Path
import re
import signal
import subprocess
import time

from uav_wet.params import load_params
from uav_wet_ros.system.supervisor import executable, ros_env, stop_process
from uav_wet_ros.wire import arrays

REPO = Path(__file__).resolve().parents[1]
TEST = str(REPO / 'params' / 'paper_test.yaml')
TRAIN = str(REPO / 'params' / 'paper_train.yaml')


def broadcast(params, version: int, run: int = 1, explore: str = 'actor', seed: int = 0):
    """A true actor broadcast (an untrained mlp actor of 2 x 8) of ``version`` in run ``run``."""
    import torch

    from uav_wet.act.weights import encode_weights
    from uav_wet.marl.export import actor_arrays, policy_config
    from uav_wet.marl.networks import Actor, ObsConfig

    torch.manual_seed(seed)
    obs = ObsConfig.from_params(params)
    actor = Actor(params.scenario.n_uavs, obs.dim, (8, 8), params.scenario.max_speed)
    config = policy_config(actor, obs, {'params_digest': params.digest()})
    return encode_weights(config, actor_arrays(actor), version, run, explore)


def forged(params, version: int = 1, run: int = 1, config=None, arrays=None):
    """A broadcast with the given config and/or arrays in place of the real ones."""
    from safetensors.numpy import load

    from uav_wet.act.weights import decode_weights, encode_weights

    real = decode_weights(broadcast(params, version, run))
    return encode_weights(real.config if config is None else config,
                          dict(load(broadcast(params, version, run))) if arrays is None
                          else arrays, version, run)


class Procs:
    """Node processes of one test; whatever is still running at the end gets SIGINT."""

    def __init__(self, domain: int, log_dir: Path):
        self.env = ros_env(domain)
        self.log_dir = log_dir
        self.procs: list[subprocess.Popen] = []

    def start(self, exe: str, *ros_args: str, log: str | None = None) -> subprocess.Popen:
        out = open(self.log_dir / f'{log or exe}-{len(self.procs)}.log', 'w')
        proc = subprocess.Popen([str(executable(exe)), '--ros-args', *ros_args], env=self.env,
                                stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
        proc.log_path = out.name
        out.close()
        self.procs.append(proc)
        return proc

    def log(self, proc: subprocess.Popen) -> str:
        return Path(proc.log_path).read_text()

    def stop(self, proc: subprocess.Popen, timeout: float = 15.0) -> int | None:
        """SIGINT and wait (``uav_wet_ros.system.supervisor.System.stop`` says why one at a
        time)."""
        code = stop_process(proc, Path(proc.args[0]).name, timeout)
        time.sleep(0.3)
        return code

    def close(self) -> None:
        for proc in self.procs:
            if proc.poll() is None:
                self.stop(proc)


def spin_until(ex, cond, timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < end, f'timed out after {timeout} s waiting for {what}'
        ex.spin_once(timeout_sec=0.02)


def make_choice_actor(params, folder: Path, seed: int = 0, decode: str = 'independent',
                      generalises: dict | None = None) -> str:
    """An untrained device-choice actor (random weights choose varied devices); ``generalises``
    its policy file's entry (the team sizes it serves)."""
    import torch

    from uav_wet.act.choice_actor import ChoiceConfig
    from uav_wet.act.policy_files import write_policy_files
    from uav_wet.marl.choice_nets import ChoiceNet
    torch.manual_seed(seed)
    net = ChoiceNet(32, 2)
    with torch.no_grad():
        for name, p in net.weights().items():
            if name.startswith(('head2', 'loit2')):
                p.normal_(0.0, 1.0)  # not near-uniform: the choices must differ
    s = params.scenario
    config = {'format': 'uav-wet-policy', 'version': 1, 'weights': 'actor.safetensors',
              'scenario': {'n_uavs': s.n_uavs, 'n_devices': s.n_devices,
                           'area': list(s.area), 'n_slots': s.n_slots,
                           'params_digest': params.digest()},
              'actor': {'kind': 'choice', 'hidden': 32, 'n_agents': s.n_uavs},
              'choice': {**ChoiceConfig.from_params(params).to_dict(), 'decode': decode},
              'method': 'test', **({'generalises': generalises} if generalises else {})}
    write_policy_files(folder, config, net.arrays())
    return str(folder)


def make_actor(params, folder: Path, seed: int = 0) -> str:
    """An untrained actor of the shipped size (equivalence does not need a good one)."""
    import torch

    from uav_wet.marl.export import save_policy
    from uav_wet.marl.networks import Actor, hidden_sizes, ObsConfig
    torch.manual_seed(seed)
    obs = ObsConfig.from_params(params)
    actor = Actor(params.scenario.n_uavs, obs.dim, hidden_sizes(256, 4), params.scenario.max_speed)
    save_policy(folder, actor, obs, {'params_digest': params.digest(), 'method': 'test'})
    return str(folder)


# -- faults --------------------------------------------------------------------------------------
class Puppet:
    """UAV ``k`` played by this test: ``respond(tag, obs)`` returns the messages to send."""

    def __init__(self, node, k: int, respond):
        from std_msgs.msg import Float64MultiArray

        from uav_wet_ros.wire import topics as itf
        self.respond = respond
        self.slots: list[int] = []
        self.tags: list[tuple[int, int, int]] = []
        # Depth 10: a burst of several commands must not overwrite unacknowledged ones.
        self.pub = node.create_publisher(Float64MultiArray, f'/uav{k}/command',
                                         itf.qos_latched(10))
        node.create_subscription(Float64MultiArray, f'/uav{k}/observation', self._on,
                                 itf.qos_latched())
        self.dim = load_params(TEST).obs_dim

    def _on(self, msg) -> None:
        tag, obs = arrays.untag(msg, self.dim)
        if self.tags and tag[0] == self.tags[-1][0] and tag[1:] <= self.tags[-1][1:]:
            return  # answered (a new run, another world, starts again at slot 0)
        self.tags.append(tag)
        self.slots.append(tag[2])
        for out in self.respond(tag, obs):
            self.pub.publish(out)


def read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def wait_for(cond, timeout: float, what: str, poll: float = 0.2):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = cond()
        if value:
            return value
        time.sleep(poll)
    raise AssertionError(f'timed out after {timeout} s waiting for {what}')


def _terminal_signals() -> None:
    """A command typed in a terminal starts with SIGHUP and SIGINT at their default actions,
    whatever this test process inherited (``nohup`` ignores SIGHUP, a shell's background job
    SIGINT), so that a hung-up terminal and Ctrl-C do to it what they do to a user's."""
    signal.signal(signal.SIGHUP, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_DFL)


class Shell:
    """Commands of one test as a user types them, in the repository root: ``run``/``start``
    take an argument list, ``type``/``type_bg`` a command line as a shell reads it (``sh -c``).
    Background ones run in their own session and stop as a terminal's Ctrl-C does (SIGINT to
    the group); ``close`` stops what is left and the ros2 CLI's daemon of the domain."""

    def __init__(self, env: dict[str, str], tmp: Path):
        self.env, self.tmp = env, tmp
        self.bg: list[subprocess.Popen] = []

    def run(self, *cmd: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
        return subprocess.run(cmd, env=self.env, cwd=REPO, capture_output=True, text=True,
                              timeout=timeout)

    def type(self, text: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
        return self.run('sh', '-c', text, timeout=timeout)

    def start(self, *cmd: str, name: str) -> subprocess.Popen:
        out = open(self.tmp / f'{name}.log', 'w')
        proc = subprocess.Popen(cmd, env=self.env, cwd=REPO, stdout=out,
                                stderr=subprocess.STDOUT, start_new_session=True,
                                preexec_fn=_terminal_signals)
        proc.log_path = out.name
        out.close()
        self.bg.append(proc)
        return proc

    def type_bg(self, text: str, name: str) -> subprocess.Popen:
        # exec: the command is the group's leader, as in a terminal's foreground
        return self.start('sh', '-c', f'exec {text}', name=name)

    @staticmethod
    def log(proc: subprocess.Popen) -> str:
        return Path(proc.log_path).read_text()

    @staticmethod
    def ctrl_c(proc: subprocess.Popen, timeout: float = 15.0) -> int:
        """What a terminal does on Ctrl-C: SIGINT to the whole foreground process group."""
        os.killpg(proc.pid, signal.SIGINT)
        return proc.wait(timeout)

    def wait_log(self, proc: subprocess.Popen, pattern: str, timeout: float) -> re.Match:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = re.search(pattern, self.log(proc))
            if m:
                return m
            assert proc.poll() is None, f'exited {proc.returncode}:\n{self.log(proc)}'
            time.sleep(0.1)
        raise AssertionError(f'no {pattern!r} within {timeout} s:\n{self.log(proc)}')

    def close(self) -> None:
        # The CLI's graph daemon of this domain goes too: a later test (or another ROS 2
        # distribution's CLI) on the same domain must not get its stale graph.
        self.run('ros2', 'daemon', 'stop', timeout=30)
        for proc in self.bg:
            if proc.poll() is None:
                try:
                    os.killpg(proc.pid, signal.SIGINT)
                    proc.wait(10)
                except (ProcessLookupError, subprocess.TimeoutExpired):
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait()


def children(pid: int) -> list[int]:
    """The process ids of ``pid``'s children (Linux /proc)."""
    try:
        text = Path(f'/proc/{pid}/task/{pid}/children').read_text()
    except OSError:
        return []
    return [int(x) for x in text.split()]


def alive(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie, which nobody reaped yet, does not)."""
    try:
        return Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0] != 'Z'
    except (OSError, IndexError):
        return False


def numbers(text: str) -> list[float]:
    """The numbers in a CLI's output, in order."""
    return [float(v) for v in re.findall(r'-?\d+(?:\.\d*)?(?:e[-+]?\d+)?', text)]


def assert_the_flood_spares_its_target(missing, slots: int, log: str) -> None:
    """A flood on UAV 0's topic, its sender ignored: UAV 0 misses at most 5 % of ``slots`` more
    than UAV 1 (not flooded) misses, and no UAV misses 20 % or more. What UAV 1 misses is the
    machine's, not the flood's: the ignored sender's datagrams still reach the host and are
    dropped by Fast DDS one by one (about a quarter of a core at 20k msg/s), and with the
    flooder's own core that leaves a 2-core machine running anything else none to spare, so
    every realtime UAV misses a few per cent (docs/performance.md, "Floods"; the 5 % target of
    ``uav-wet bench flood`` is for a machine with a core to spare). A flood that denied UAV 0
    its slots (73-95 % missed before the ignore was built) fails both bounds."""
    excess = missing[0] - missing[1]
    assert excess <= 0.05 * slots, (missing, slots, log)
    assert max(missing) < 0.2 * slots, (missing, slots, log)
