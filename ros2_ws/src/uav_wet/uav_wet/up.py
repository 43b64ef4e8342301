"""``uav-wet up``: start the ROS 2 system (world_sim, one uav_agent per UAV, central_controller).

The same processes, with the same arguments, as ``ros2 launch uav_wet_bringup system.launch.py``,
started from the colcon-installed executables (``ros2_ws/install/uav_wet_ros/lib/uav_wet_ros/``),
because the ROS 2 launch tools are not installable from PyPI. No rclpy here: it only spawns and
stops processes. Each node runs in its own process group; Ctrl-C, or the world exiting (after
``--exit-after-episode``), stops all of them with SIGINT and waits for them.

:func:`bench_ros` (``uav-wet bench ros``) times the lockstep system with 4 UAV processes.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time
from typing import IO

from uav_wet.errors import UserError
from uav_wet.paths import REPO

HELP = 'Start the ROS 2 system: world_sim, one uav_agent per UAV, central_controller.'


INSTALL = REPO / 'ros2_ws' / 'install'
EXECUTABLES = ('world_sim', 'uav_agent', 'central_controller')


def executable(name: str, install: Path = INSTALL) -> Path:
    """Path of an installed node executable; a clear error when the workspace is not built."""
    path = Path(install) / 'uav_wet_ros' / 'lib' / 'uav_wet_ros' / name
    if not os.access(path, os.X_OK):
        raise UserError(f'{path} is missing: build the ROS 2 workspace first (make venv, or '
                        'cd ros2_ws && ../.venv/bin/colcon build --symlink-install)')
    return path


@dataclass
class Config:
    """What to start; mirrors the arguments of ``system.launch.py``."""

    params_file: str
    policy: str
    n_uavs: int | None = None  # None: scenario.n_uavs of the params file
    seed: int = 0
    mode: str = 'lockstep'
    record: str = ''  # world_sim record_path
    exit_after_episode: bool = False
    episodes: int = 1
    experience: str = 'experience.uwx'  # central_controller experience_path; '' = no controller
    stats_dir: str = ''  # per-node JSON statistics (world and agents)
    extra_world: list[str] = field(default_factory=list)  # more -p name:=value for world_sim
    install: Path = INSTALL
    train: bool = False  # distributed training: N simulators, agents exploring, a learner
    sims: int = 1  # simulators (namespaces /sim0 .. /sim<N-1>), with --train
    out: str = 'runs/distributed'  # the controller's run folder, with --train
    train_params: list[str] = field(default_factory=list)  # NAME:=VALUE of uav-wet train's Args
    recipe: str = ''  # a recipe of uav-wet train (recipes/<name>.yaml), under train_params
    controller_params: list[str] = field(default_factory=list)  # more -p for the controller


def ros_literal(value: object) -> str:
    """``value`` as a ``-p name:=value`` literal that ROS 2 reads back with the same type (YAML
    1.1 reads ``1e-06`` as a string, so floats always carry a decimal point)."""
    if isinstance(value, bool):
        return json.dumps(value)
    if isinstance(value, float):
        text = repr(value)
        mant, _, exp = text.partition('e')
        if '.' not in mant and mant not in ('inf', '-inf', 'nan'):
            mant += '.0'
        return mant + ('e' + exp if exp else '')
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(ros_literal(v) for v in value) + ']'
    if isinstance(value, str):
        return json.dumps(value)
    return str(value)


def parse_train_params(items: list[str], recipe: str = ''):
    """:class:`uav_wet.marl.config.Args` from a recipe (``--recipe``, as ``uav-wet train
    --recipe``) and ``NAME:=VALUE`` items on top (``width:=64``; flag names with dashes work
    too), each value of its field's type; a clear error otherwise."""
    from dataclasses import fields as dc_fields

    from uav_wet.marl.config import Args, args_with, convert
    from uav_wet.marl.distributed import SET_BY_CONTROLLER

    types = {f.name: str(f.type) for f in dc_fields(Args)}
    values: dict[str, object] = {}
    for item in items:
        name, sep, text = item.partition(':=')
        name = name.strip().lstrip('-').replace('-', '_')
        if not sep or name not in types or name in SET_BY_CONTROLLER:
            allowed = ', '.join(n for n in types if n not in SET_BY_CONTROLLER)
            raise UserError(f'--train-param {item!r}: expected NAME:=VALUE with NAME one of '
                            f'{allowed}')
        try:
            values[name] = convert(name, text, f'--train-param {item!r}')
        except UserError:
            raise UserError(f'--train-param {item!r}: {text!r} is not a valid '
                            f'{types[name]}') from None
    return args_with(recipe or None, **values)


def training_commands(cfg: Config, params_file: str, params) -> dict[str, list[str]]:
    """``--train``: N worlds in /sim<j> with the training reward, U exploring agents in each,
    one training controller (see :mod:`uav_wet_ros.central_controller`)."""
    from uav_wet.marl.distributed import SET_BY_CONTROLLER
    from uav_wet.marl.learner import check_args, training_params
    from uav_wet.marl.magrl import METHODS

    if cfg.sims < 1:
        raise UserError(f'--sims {cfg.sims} is not allowed: at least 1 simulator')
    args = parse_train_params(cfg.train_params, cfg.recipe)
    # One seed for the run: --train-param seed:=S if given, else --seed.
    if not any(t.partition(':=')[0].strip().lstrip('-') == 'seed' for t in cfg.train_params):
        args.seed = cfg.seed
    seed = args.seed
    check_args(args)
    env_params = training_params(params, args, METHODS[args.method])
    reward_over = [f'reward.{k}:={ros_literal(v)}'
                   for k, v in env_params.to_dict()['reward'].items()
                   if params.to_dict()['reward'][k] != v]
    u = params.scenario.n_uavs
    out: dict[str, list[str]] = {}
    for j in range(cfg.sims):
        ns = f'/sim{j}'
        # Training episodes draw from seeds far from the evaluation ones (0.., 1000000..).
        world = [str(executable('world_sim', cfg.install)), '--ros-args', '-r', f'__ns:={ns}',
                 '--params-file', params_file, '-p', f'seed:={10_000_000 * (j + 1) + seed}',
                 '-p', 'mode:=lockstep', '-p', 'wait_for_controller:=true',
                 '-p', 'markers:=false']
        stats = Path(cfg.stats_dir).resolve() if cfg.stats_dir else None
        if stats is not None:
            world += ['-p', f'stats_path:={stats / f"world{j}.json"}']
        for extra in (*reward_over, *cfg.extra_world):
            world += ['-p', extra]
        out[f'world{j}'] = world
        for k in range(u):
            agent = [str(executable('uav_agent', cfg.install)), '--ros-args', '-r',
                     f'__ns:={ns}/uav{k}', '--params-file', params_file, '-p', 'mode:=train',
                     '-p', 'policy:=controller', '-p', f'seed:={1000 * seed + j}']
            if stats is not None:
                agent += ['-p', f'stats_path:={stats / f"sim{j}_uav{k}.json"}']
            out[f'sim{j}_uav{k}'] = agent
    ctrl = [str(executable('central_controller', cfg.install)), '--ros-args',
            '--params-file', params_file, '-p', 'mode:=train',
            '-p', f'sims:={ros_literal([f"/sim{j}" for j in range(cfg.sims)])}',
            '-p', f'out:={Path(cfg.out).resolve()}',
            '-p', f'train.params:={ros_literal(params_file)}']
    defaults = parse_train_params([])
    for name, value in vars(args).items():
        if name in SET_BY_CONTROLLER or name == 'params':  # params: set above
            continue
        if value != getattr(defaults, name):
            ctrl += ['-p', f'train.{name}:={ros_literal(value)}']
    if cfg.stats_dir:
        ctrl += ['-p', f'stats_path:={Path(cfg.stats_dir).resolve() / "controller.json"}']
    for extra in cfg.controller_params:
        ctrl += ['-p', extra]
    out['controller'] = ctrl
    return out


def commands(cfg: Config) -> dict[str, list[str]]:
    """Command line of every process, by name (``world``, ``uav0``.., ``controller``; with
    ``train``: ``world0``.., ``sim0_uav0``.., ``controller``)."""
    from uav_wet.params import load_params

    params_file = str(Path(cfg.params_file).resolve())
    params = load_params(params_file)  # a bad file fails here, before anything starts
    if cfg.train:
        return training_commands(cfg, params_file, params)
    u = params.scenario.n_uavs
    n = u if cfg.n_uavs is None else cfg.n_uavs
    if not 1 <= n <= u:
        raise UserError(f'--n-uavs {n} is not allowed: the scenario has {u} UAVs (1..{u}; fewer '
                        'leave the others hovering with WET off)')
    if n < u:
        print(f'uav-wet up: {u - n} of the {u} UAVs get no agent; the world waits for them '
              'startup_timeout s at the start, then flies them with the safe action (hover, WET '
              'off)', file=sys.stderr)
    policy = cfg.policy
    if Path(policy).exists():
        policy = str(Path(policy).resolve())

    def p(name: str, value: object) -> list[str]:
        text = json.dumps(value) if isinstance(value, bool) else str(value)
        return ['-p', f'{name}:={text}']

    stats = Path(cfg.stats_dir).resolve() if cfg.stats_dir else None
    world = [str(executable('world_sim', cfg.install)), '--ros-args', '--params-file',
             params_file, *p('seed', cfg.seed), *p('mode', cfg.mode),
             *p('exit_after_episode', cfg.exit_after_episode), *p('episodes', cfg.episodes),
             *p('wait_for_controller', bool(cfg.experience))]
    if cfg.record:
        world += p('record_path', Path(cfg.record).resolve())
    if stats is not None:
        world += p('stats_path', stats / 'world.json')
    for extra in cfg.extra_world:
        world += ['-p', extra]
    out = {'world': world}
    for k in range(n):
        agent = [str(executable('uav_agent', cfg.install)), '--ros-args', '-r',
                 f'__ns:=/uav{k}', '--params-file', params_file, *p('policy', policy),
                 *p('seed', cfg.seed)]
        if stats is not None:
            agent += p('stats_path', stats / f'uav{k}.json')
        out[f'uav{k}'] = agent
    if cfg.experience:
        out['controller'] = [str(executable('central_controller', cfg.install)), '--ros-args',
                             '--params-file', params_file,
                             *p('experience_path', Path(cfg.experience).resolve())]
    return out


def ros_env(domain_id: int | None = None) -> dict[str, str]:
    """The environment for the nodes: loopback discovery unless the user chose otherwise
    (ROS2_FROM_PIP.md), and ``domain_id`` when given."""
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    return env


class System:
    """The running processes; :meth:`wait` until the world ends, :meth:`stop` them all."""

    def __init__(self, cmds: dict[str, list[str]], env: dict[str, str] | None = None,
                 log_dir: str | Path | None = None):
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, IO] = {}
        self.started = time.time()
        try:
            for name, cmd in cmds.items():
                out = None
                if log_dir is not None:
                    Path(log_dir).mkdir(parents=True, exist_ok=True)
                    out = self.logs[name] = open(Path(log_dir) / f'{name}.log', 'w')
                # Own session: a terminal's Ctrl-C reaches only uav-wet up, which then stops
                # each node with SIGINT in order (ROS2_FROM_PIP.md).
                self.procs[name] = subprocess.Popen(cmd, env=env, stdout=out,
                                                    stderr=subprocess.STDOUT if out else None,
                                                    start_new_session=True)
        except BaseException:
            self.stop()
            raise

    def wait(self, poll_s: float = 0.1, main: str = 'world') -> int:
        """Until process ``main`` exits (its status) or another node fails (that node's
        status)."""
        while True:
            world = self.procs[main].poll()
            if world is not None:
                return world
            for name, proc in self.procs.items():
                code = proc.poll()
                if code is not None and code != 0:
                    print(f'uav-wet up: {name} exited with status {code}; stopping the system',
                          file=sys.stderr)
                    return code
            time.sleep(poll_s)

    def stop(self, timeout_s: float = 10.0, settle_s: float = 0.3) -> dict[str, int | None]:
        """Stop the nodes one after the other (world first): SIGINT, wait; SIGTERM if one does
        not stop in time, SIGKILL as the very last resort (reported).

        One at a time, with ``settle_s`` between, because Fast DDS 3.2 can deadlock a participant
        that is being destroyed while it processes another participant's departure (main thread
        in ``DomainParticipant::set_listener``, a receive thread in ``on_reader_discovery``).
        """
        codes: dict[str, int | None] = {}
        if any(p.poll() is not None for p in self.procs.values()):
            time.sleep(settle_s)  # a node just left: let the others digest it
        for name, proc in self.procs.items():
            if proc.poll() is not None:
                codes[name] = proc.returncode
                continue
            codes[name] = stop_process(proc, name, timeout_s)
            time.sleep(settle_s)
        for f in self.logs.values():
            f.close()
        return codes


def stop_process(proc: subprocess.Popen, name: str, timeout_s: float = 10.0) -> int | None:
    """SIGINT to the process group and wait; then SIGTERM; then SIGKILL (reported on stderr).
    Returns the exit status (``None`` after SIGKILL)."""
    for sig, wait_s in ((signal.SIGINT, timeout_s), (signal.SIGTERM, 5.0)):
        _signal(proc, sig)
        try:
            return proc.wait(wait_s)
        except subprocess.TimeoutExpired:
            print(f'uav-wet up: {name} (pid {proc.pid}) did not stop {wait_s:g} s after '
                  f'{signal.Signals(sig).name}', file=sys.stderr)
    _signal(proc, signal.SIGKILL)
    proc.wait()
    print(f'uav-wet up: {name} (pid {proc.pid}) killed', file=sys.stderr)
    return None


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def _signal(proc: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(proc.pid, sig)
    except ProcessLookupError:
        pass


def print_record(path: str | Path, params_file: str) -> None:
    """One line per quantity of a recorded episode (OUT.npz of world_sim)."""
    import numpy as np

    from uav_wet.params import load_params

    params = load_params(params_file)
    with np.load(path) as f:
        satisfied, h_total = f['satisfied'], float(f['h_total'])
        battery, hoe = f['uav_battery'][-1], f['hoe']
        dev = f['device_battery']
    thr = params.energy.device_threshold
    done = np.flatnonzero((dev >= thr).all(axis=1))
    print(f'episode recorded to {path}')
    print(f'  devices satisfied      {int(satisfied.sum())} of {satisfied.size}')
    print(f'  H_total (eq. 8)        {h_total:.2f}')
    print(f'  HoE area               {float(hoe[1:].sum()):.2f}')
    print(f'  slots to all satisfied {int(done[0]) if done.size else "never"}')
    print(f'  UAV energy left        {", ".join(f"{b:.1f}" for b in battery)} W*s')


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--params-file', default=str(REPO / 'params' / 'paper_test.yaml'),
                   help='scenario parameter file (default params/paper_test.yaml)')
    p.add_argument('--policy', default='',
                   help='trained policy folder or file, or a baseline: hover, random, '
                   'greedy, planner (required without --train)')
    p.add_argument('--n-uavs', type=int, help='UAV processes (default: scenario.n_uavs)')
    p.add_argument('--seed', type=int, default=0, help='episode seed (as uav-wet evaluate)')
    p.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep')
    p.add_argument('--record', default='', metavar='OUT.npz',
                   help='world_sim record_path: write each finished episode here')
    p.add_argument('--exit-after-episode', action='store_true',
                   help='stop the system after --episodes episodes')
    p.add_argument('--episodes', type=int, default=1, help='with --exit-after-episode')
    p.add_argument('--experience', default='experience.uwx',
                   help="central_controller's experience file ('' starts no controller)")
    p.add_argument('--stats-dir', default='', help='write per-node statistics (JSON) here')
    p.add_argument('--log-dir', default='', help='write per-node logs here instead of stdout')
    p.add_argument('--world-param', action='append', default=[], metavar='NAME:=VALUE',
                   help='another world_sim parameter, e.g. slot_timeout:=0.5 (repeatable)')
    t = p.add_argument_group('distributed training')
    t.add_argument('--train', action='store_true',
                   help='train: --sims worlds with exploring agents and a learning controller; '
                   'ends when the run has its episodes (train-param episodes, max_minutes)')
    t.add_argument('--sims', type=int, default=1, help='simulators /sim0 .. /sim<N-1>')
    t.add_argument('--out', default='runs/distributed',
                   help="the controller's run folder (a restart continues it)")
    t.add_argument('--recipe', default='', metavar='NAME',
                   help='a recipe of uav-wet train (recipes/NAME.yaml or a YAML file); '
                   '--train-param items override it')
    t.add_argument('--train-param', action='append', default=[], metavar='NAME:=VALUE',
                   help='a setting of uav-wet train, e.g. width:=64 or method:=magrl-g '
                   '(repeatable)')
    t.add_argument('--controller-param', action='append', default=[], metavar='NAME:=VALUE',
                   help='another central_controller parameter, e.g. publish_every:=20')


def run(args: argparse.Namespace) -> int:
    if not args.train and not args.policy:
        raise UserError('--policy is required (a trained policy folder or file, or hover, '
                        'random, greedy, planner), unless --train')
    cfg = Config(params_file=args.params_file, policy=args.policy, n_uavs=args.n_uavs,
                 seed=args.seed, mode=args.mode, record=args.record,
                 exit_after_episode=args.exit_after_episode, episodes=args.episodes,
                 experience=args.experience, stats_dir=args.stats_dir,
                 extra_world=args.world_param, train=args.train, sims=args.sims, out=args.out,
                 train_params=args.train_param, recipe=args.recipe,
                 controller_params=args.controller_param)
    cmds = commands(cfg)
    # Ctrl-C and SIGTERM (docker, systemd) both stop the system cleanly, also when started in
    # the background of a script, where SIGINT arrives ignored (ROS2_FROM_PIP.md).
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _interrupt)
    system = System(cmds, ros_env(), args.log_dir or None)
    try:
        code = system.wait(main='controller' if cfg.train else 'world')
    except KeyboardInterrupt:
        code = 0
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C must not orphan nodes
        codes = system.stop()
    bad = {n: c for n, c in codes.items() if c not in (0, None) and n != 'world'}
    if bad:
        print(f'uav-wet up: exit status {bad}', file=sys.stderr)
    if code == 0 and cfg.record and Path(cfg.record).exists():
        print_record(cfg.record, cfg.params_file)
    return code


# -- benchmark -----------------------------------------------------------------------------------
def _bench_actor(params, folder: Path) -> str:
    """A policy folder for ``params``: an untrained actor of the shipped size (inference time
    does not depend on the weights' values)."""
    import torch

    from uav_wet.marl.networks import Actor, hidden_sizes, ObsConfig
    from uav_wet.marl.policy import save_policy

    torch.manual_seed(0)
    obs = ObsConfig.from_params(params)
    actor = Actor(params.scenario.n_uavs, obs.dim, hidden_sizes(256, 4),
                  params.scenario.max_speed)
    save_policy(folder, actor, obs, {'params_digest': params.digest(), 'method': 'untrained'})
    return str(folder)


def _run_system(cmds: dict[str, list[str]], env: dict[str, str], log_dir: Path,
                late: str | None = None) -> None:
    """Run until the world exits; ``late`` names an agent started only once every other agent
    has logged that it is ready (a node joining a running system)."""
    first = {k: v for k, v in cmds.items() if k != late}
    system = System(first, env, log_dir)
    try:
        if late is not None:
            deadline = time.monotonic() + 120
            while not all('ready' in (log_dir / f'{k}.log').read_text()
                          for k in first if k.startswith('uav')):
                if time.monotonic() > deadline or system.procs['world'].poll() is not None:
                    raise UserError('the benchmark agents did not start')
                time.sleep(0.1)
            system.procs[late] = subprocess.Popen(
                cmds[late], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                start_new_session=True)
        code = system.wait()
    finally:
        system.stop()
    if code != 0:
        log = (log_dir / 'world.log').read_text()[-2000:]
        raise UserError(f'the benchmark system failed (status {code}); world log:\n{log}')


def bench_ros(args: argparse.Namespace | None = None) -> dict:
    """Lockstep over ROS 2 on the training scenario (U = 4 agent processes, a controller):
    slots/s, p50/p99 slot time, actor inference per decision, process start to first command
    (all processes started at once on this machine's cores, and one agent joining a running
    system); and the same actor stepped in-process (``uav_wet.evaluate``, one episode)."""
    import numpy as np

    from uav_wet.evaluate import evaluate, resolve_policy
    from uav_wet.params import load_params

    params_file = getattr(args, 'params', None) or str(REPO / 'params' / 'paper_train.yaml')
    seed = int(getattr(args, 'seed', 0) or 0)
    episodes = 3
    params = load_params(params_file)
    u = params.scenario.n_uavs
    requested = getattr(args, 'policy', None)
    env = ros_env(os.getpid() % 100 + 1 if 'ROS_DOMAIN_ID' not in os.environ else None)
    with tempfile.TemporaryDirectory(prefix='uav-wet-bench-ros-') as tmp:
        tmp = Path(tmp)
        policy = requested or _bench_actor(params, tmp / 'actor')
        if Path(policy).exists():
            policy = str(Path(policy).resolve())
        # loaded once, before any process starts (a clear error for an unusable policy), and
        # stepped in-process after the system runs
        actor = resolve_policy(policy, params, seed)

        def config(name: str, n_episodes: int) -> dict[str, list[str]]:
            return commands(Config(params_file=params_file, policy=policy, seed=seed,
                                   exit_after_episode=True, episodes=n_episodes,
                                   experience=str(tmp / f'{name}.uwx'),
                                   stats_dir=str(tmp / name)))

        _run_system(config('all', episodes), env, tmp / 'logs-all')
        world = json.loads((tmp / 'all' / 'world.json').read_text())
        agents = [json.loads((tmp / 'all' / f'uav{k}.json').read_text()) for k in range(u)]
        _run_system(config('join', 1), env, tmp / 'logs-join', late=f'uav{u - 1}')
        joined = json.loads((tmp / 'join' / f'uav{u - 1}.json').read_text())

        t0 = time.perf_counter()
        evaluate(params, actor, 1, seed)
        in_process = params.scenario.n_slots / (time.perf_counter() - t0)

    def startup(a: dict) -> float:
        return a['first_command_wall'] - a['process_start_wall']

    return {
        'benchmark': 'ros', 'params': params_file, 'policy': requested
        or 'untrained mlp actor (4 x 256)', 'mode': 'lockstep', 'uav_processes': u,
        'episodes': episodes, 'slots': world['slots_timed'], 'slots_per_s': world['slots_per_s'],
        'slot_time_p50_ms': world['slot_time']['p50_ms'],
        'slot_time_p99_ms': world['slot_time']['p99_ms'],
        'slot_time_max_ms': world['slot_time']['max_ms'],
        'faults': {k: sum(v) for k, v in world['faults'].items()},
        'actor_decision_p50_ms': float(np.median([a['decision_time']['p50_ms'] for a in agents])),
        'actor_decision_p99_ms': float(max(a['decision_time']['p99_ms'] for a in agents)),
        'first_command_all_started_together_s': max(startup(a) for a in agents),
        'first_command_agent_joining_s': startup(joined),
        'in_process_slots_per_s': in_process,
        'machine_cpus': os.cpu_count(),
        'targets': {'slots_per_s': 100, 'slot_time_p99_ms': 20, 'actor_decision_ms': 1,
                    'first_command_s': 3},
    }


def bench_distributed(args: argparse.Namespace | None = None) -> dict:
    """``uav-wet bench distributed``: experience throughput (slots/s reaching the learner) and
    the learner's update rate of ``uav-wet up --train`` with N = 1, 2, 4 simulators, on the
    scenario ``--params`` (the bench default: the training scenario, 4 agents per simulator).

    Each N runs the whole system (N lockstep worlds, N x U exploring agent processes, one
    training controller with the shipped recipe's network sizes, 128 x 3) from a fresh run
    folder; once the learner has passed its warm-up (``learning_starts`` transitions) the rates
    are measured over ``--seconds`` (at least 10) from the controller's 1 Hz counters. The
    learner owes updates_per_step / n_envs = 1/8 update per transition (as ``uav-wet train``);
    ``owed_growth_per_s`` > 0 means it cannot keep up and collection runs ahead of it. The same
    three systems then run with the learner idle (``updates_per_step 0``: collection only), which
    shows what the simulators and agents alone can do on this machine's cores.
    """
    from uav_wet.params import load_params

    params_file = str(Path(getattr(args, 'params', None) or REPO / 'params' / 'paper_train.yaml')
                      .resolve())
    seconds = max(float(getattr(args, 'seconds', 10.0) or 10.0), 10.0)
    params = load_params(params_file)
    env = ros_env(os.getpid() % 100 + 1 if 'ROS_DOMAIN_ID' not in os.environ else None)
    results = []
    for learner, n in [(True, 1), (True, 2), (True, 4), (False, 1), (False, 2), (False, 4)]:
        with tempfile.TemporaryDirectory(prefix='uav-wet-bench-dist-') as tmp:
            tmp = Path(tmp)
            cfg = Config(params_file=params_file, policy='', experience='', train=True, sims=n,
                         out=str(tmp / 'run'), stats_dir=str(tmp / 'stats'),
                         train_params=['width:=128', 'depth:=3', 'speed_map:=cartesian',
                                       'learning_starts:=1000', 'episodes:=1000000',
                                       'eval_every:=0', f'seed:={int(getattr(args, "seed", 0))}',
                                       f'updates_per_step:={1.0 if learner else 0.0}'],
                         controller_params=['checkpoint_every_s:=3600.0'])
            system = System(commands(cfg), env, tmp / 'logs')
            stats = tmp / 'stats' / 'controller.json'
            try:
                deadline = time.monotonic() + 180
                while True:
                    st = _read_json(stats)
                    if st.get('transitions', 0) >= 1500:
                        break
                    if time.monotonic() > deadline or system.procs['controller'].poll() \
                            is not None:
                        raise UserError(f'the distributed system with {n} simulators did not '
                                        'start (logs: ' + str(tmp / 'logs') + ')')
                    time.sleep(0.5)
                time.sleep(seconds + 1.5)
                st = _read_json(stats)
            finally:
                system.stop()
        samples = [s for s in st['samples'] if s[1] >= 1500]
        (t0, x0, u0), (t1, x1, u1) = samples[0], samples[-1]
        dt = t1 - t0
        results.append({'learner': 'on' if learner else 'off (collection only)', 'sims': n,
                        'agent_processes': n * params.scenario.n_uavs,
                        'seconds': round(dt, 2), 'slots_per_s': round((x1 - x0) / dt, 1),
                        'updates_per_s': round((u1 - u0) / dt, 2),
                        'owed_growth_per_s': round(((x1 - x0) / 8 * learner - (u1 - u0)) / dt,
                                                   2),
                        'refused': st.get('refused')})
    for r in results:
        base = next(b['slots_per_s'] for b in results
                    if b['learner'] == r['learner'] and b['sims'] == 1)
        r['speedup_vs_1'] = round(r['slots_per_s'] / base, 3) if base else None
    return {'benchmark': 'distributed', 'params': params_file, 'mode': 'lockstep',
            'network': '128 x 3', 'updates_per_transition': 1 / 8, 'results': results,
            'machine_cpus': os.cpu_count(), 'targets': {'speedup_2_sims': 1.6}}


def _read_json(path: Path) -> dict:
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return {}
