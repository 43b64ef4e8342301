"""``uav-wet up``: start the ROS 2 system (world_sim, one uav_agent per UAV, central_controller).

The processes of :mod:`uav_wet_ros.system.graph`, the description that ``ros2 launch
uav_wet_bringup system.launch.py`` (and ``train.launch.py`` with ``--train``) uses too, started by
:mod:`uav_wet_ros.system.supervisor` from the colcon-installed executables, for machines without
the ROS 2 launch tools (they are not on PyPI). No rclpy here. Each node runs in its own process
group; Ctrl-C, or the world exiting (after ``--exit-after-episode``), stops all of them with SIGINT
and waits for them.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import os
from pathlib import Path
import signal
import sys
import tempfile

from uav_wet.cli.common import POLICY_HELP
from uav_wet.errors import UserError
from uav_wet.paths import REPO
from uav_wet_ros.system import graph
from uav_wet_ros.system.graph import NodeSpec, parse_assignment
from uav_wet_ros.system.supervisor import command, pick_domain, ros_env, System
from uav_wet_ros.wire.dds import DISCOVERY, discovery_environment
from uav_wet_ros.world.slot_gate import MODES

HELP = 'Start the ROS 2 system: world_sim, one uav_agent per UAV, central_controller.'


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
    experience: str = ''  # central_controller experience_path; '' = no controller (the default)
    stats_dir: str = ''  # per-node JSON statistics (world and agents)
    extra_world: list[str] = field(default_factory=list)  # more -p name:=value for world_sim
    install: Path | None = None  # the colcon install folder (default: see supervisor)
    train: bool = False  # distributed training: N simulators, agents exploring, a learner
    sims: int = 1  # simulators (namespaces /sim0 .. /sim<N-1>), with --train
    out: str = 'runs/distributed'  # the controller's run folder, with --train
    train_params: list[str] = field(default_factory=list)  # NAME:=VALUE of uav-wet train's Args
    recipe: str = ''  # a recipe of uav-wet train (recipes/<name>.yaml), under train_params
    controller_params: list[str] = field(default_factory=list)  # more -p for the controller
    manager_params: list[str] = field(default_factory=list)  # more -p for the system_manager
    bag: str = ''  # a rosbag2 directory of every topic (the recorder node)
    view: bool = False  # the live view (viz node): Foxglove WebSocket and a browser page
    view_port: int = graph.VIEW_PORT
    page_port: int = graph.PAGE_PORT
    parts: tuple[str, ...] = graph.PARTS  # what runs on this host (--nodes)
    sims_here: tuple[int, ...] | None = None  # with train: these simulators only (--sims-here)

    def manager_parameters(self) -> dict:
        """The ``--manager-param`` items."""
        return dict(parse_assignment(x, '--manager-param') for x in self.manager_params)

    def observers(self) -> dict:
        """The observer arguments of the graph functions."""
        return {'bag': _resolved(self.bag), 'view': self.view, 'view_port': self.view_port,
                'page_port': self.page_port}


def parse_train_params(items: list[str], recipe: str = ''):
    """The training settings (:func:`uav_wet.marl.settings.settings_from`, as ``uav-wet train``
    reads them) of a recipe and ``NAME:=VALUE`` items on top (``width:=64``; flag names with
    dashes work too); the settings the controller sets itself are refused."""
    from uav_wet.marl.settings import parse_items, SET_BY_CONTROLLER, settings_from

    values = parse_items(items, '--train-param', ':=')
    owned = sorted(set(values) & set(SET_BY_CONTROLLER))
    if owned:
        raise UserError(f'--train-param {owned[0]}: set by the controller itself (its run '
                        'folder is --out); not a training setting here')
    return settings_from(recipe or None, values, '--train-param')


def training_nodes(cfg: Config, params_file: str) -> list[NodeSpec]:
    """``--train``: the run's settings (recipe, ``--train-param``; the seed is ``--seed``
    unless given) become the controller's ``train.*`` parameters, those that differ from the
    defaults. The worlds run the scenario file as it is: a run that trains on a re-weighted
    reward derives it from each recorded slot itself (:mod:`uav_wet.marl.stream`)."""
    from uav_wet.marl.settings import changed, SET_BY_CONTROLLER

    items = list(cfg.train_params)
    if not any(t.partition(':=')[0].strip().lstrip('-') == 'seed' for t in items):
        items.insert(0, f'seed:={cfg.seed}')
    args = parse_train_params(items, cfg.recipe)
    ctrl = {f'train.{k}': v for k, v in changed(args, (*SET_BY_CONTROLLER, 'params')).items()}
    ctrl.update(parse_assignment(x, '--controller-param') for x in cfg.controller_params)
    world = dict(parse_assignment(x, '--world-param') for x in cfg.extra_world)
    return graph.training_nodes(params_file, sims=cfg.sims, seed=args.seed,
                                out=str(Path(cfg.out).resolve()),
                                stats_dir=_resolved(cfg.stats_dir), world_parameters=world,
                                controller_parameters=ctrl,
                                manager_parameters=cfg.manager_parameters(),
                                **cfg.observers())


def nodes(cfg: Config) -> list[NodeSpec]:
    """The graph that ``cfg`` starts (paths made absolute: the nodes may run elsewhere)."""
    from uav_wet.params import load_params
    from uav_wet.sim.dynamics import static_only

    params_file = str(Path(cfg.params_file).resolve())
    params = load_params(params_file)  # a bad file fails here, before anything starts
    static_only(params, 'the ROS 2 system')
    if cfg.train:
        return graph.split_nodes(training_nodes(cfg, params_file), cfg.parts, cfg.sims_here)
    u = params.scenario.n_uavs
    policy = cfg.policy or ('hover' if 'agents' not in cfg.parts else '')  # no agent here
    if Path(policy).exists():
        policy = str(Path(policy).resolve())
    specs = graph.system_nodes(
        params_file, policy, n_agents=cfg.n_uavs, seed=cfg.seed, mode=cfg.mode,
        record_path=_resolved(cfg.record), exit_after_episode=cfg.exit_after_episode,
        episodes=cfg.episodes, experience_path=_resolved(cfg.experience),
        stats_dir=_resolved(cfg.stats_dir),
        world_parameters=dict(parse_assignment(x, '--world-param') for x in cfg.extra_world),
        manager_parameters=cfg.manager_parameters(), **cfg.observers())
    n = sum(s.executable == graph.AGENT for s in specs)
    if n < u:
        print(f'uav-wet up: {u - n} of the {u} UAVs get no agent; the world does not wait for '
              'them: they hover with WET off (the safe action) unless steered by hand '
              '(docs/ros2.md, "Steering a UAV by hand")', file=sys.stderr)
    for s in specs:
        if s.executable == graph.CONTROLLER:
            s.parameters.update(parse_assignment(x, '--controller-param')
                                for x in cfg.controller_params)
    specs = graph.split_nodes(specs, cfg.parts)
    for s in specs:  # --world-param has the last word (over split_nodes' wait_for_controller)
        if s.executable == graph.WORLD:
            s.parameters.update(parse_assignment(x, '--world-param') for x in cfg.extra_world)
    return specs


def commands(cfg: Config) -> dict[str, list[str]]:
    """Command line of every process, by name (``world``, ``uav0``.., ``controller``; with
    ``train``: ``world0``.., ``sim0_uav0``.., ``controller``)."""
    return {s.key: command(s, cfg.install) for s in nodes(cfg)}


def _resolved(path: str) -> str:
    return str(Path(path).resolve()) if path else ''


STOP_SIGNALS = ('SIGINT', 'SIGTERM', 'SIGHUP')


class _Interrupt:
    """The supervisor's handler of the stop signals: the first raises ``KeyboardInterrupt``
    (out of the wait, into the stop of every node); later ones, during the stop, do nothing
    (two SIGTERMs 0.3 s apart must not end the supervisor between two nodes' stops)."""

    def __init__(self):
        self.signals: list[str] = []
        self.stopping = False  # set before the stop: from then on no signal raises

    def __call__(self, signum, frame) -> None:
        self.signals.append(signal.Signals(signum).name)
        if not self.stopping:
            self.stopping = True
            raise KeyboardInterrupt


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
    print(f'  HoE area (t = 1..T)    {float(hoe[1:].sum()):.2f}')
    print(f'  slots to all satisfied {int(done[0]) if done.size else "never"}')
    print(f'  UAV energy left        {", ".join(f"{b:.1f}" for b in battery)} W*s')


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--params', '--params-file', dest='params_file', metavar='P.yaml',
                   default=str(REPO / 'params' / 'paper_test.yaml'),
                   help='scenario parameter file (default params/paper_test.yaml)')
    p.add_argument('--policy', default='',
                   help=f'{POLICY_HELP} (required without --train)')
    p.add_argument('--n-uavs', type=int, help='UAV processes (default: scenario.n_uavs)')
    p.add_argument('--seed', type=int, default=0, help='episode seed (as uav-wet evaluate)')
    p.add_argument('--mode', choices=MODES, default='lockstep',
                   help='lockstep (a slot once every UAV answered) or realtime (a slot every '
                   '1/rate s); default lockstep')
    p.add_argument('--record', default='', metavar='OUT.npz',
                   help='world_sim record_path: write each finished episode here')
    p.add_argument('--exit-after-episode', action='store_true',
                   help='stop the system after --episodes episodes')
    p.add_argument('--episodes', type=int, default=1, help='with --exit-after-episode')
    p.add_argument('--experience', default='', metavar='PATH',
                   help="record every slot's experience to PATH (a central_controller; "
                   'rotated at 256 MiB, the newest 4 segments kept); default: none, no '
                   'controller (with --train: OUT/experience.uwx)')
    p.add_argument('--stats-dir', default='', help='write per-node statistics (JSON) here')
    p.add_argument('--log-dir', default='', help='write per-node logs here instead of stdout')
    p.add_argument('--domain-id', default=None, metavar='N',
                   help='ROS_DOMAIN_ID of the system (default: $ROS_DOMAIN_ID if set, else a '
                   'free one of 1..101 at random, printed)')
    p.add_argument('--enclave-root', default='', metavar='ROOT',
                   help='SROS2: start each node in enclave ROOT/<node key>, e.g. /uav_wet '
                   '(needs a ROS 2 with the DDS security plugins; docs/ros2.md)')
    p.add_argument('--sros2-policy', default='', metavar='FILE',
                   help="write this graph's SROS2 policy (one enclave per node under "
                   '--enclave-root, default /uav_wet) to FILE and exit')
    p.add_argument('--world-param', action='append', default=[], metavar='NAME:=VALUE',
                   help='another world_sim parameter, e.g. slot_timeout:=0.5 (repeatable)')
    p.add_argument('--manager-param', action='append', default=[], metavar='NAME:=VALUE',
                   help='a system_manager parameter, e.g. heartbeat_timeout:=5.0 or '
                   'on_failure.agent:=stop (repeatable; docs/ros2.md, "Health")')
    h = p.add_argument_group('several hosts (docs/ros2.md, "Several machines")')
    h.add_argument('--nodes', default=','.join(graph.PARTS), metavar='PARTS',
                   help='the parts of the graph this host runs, comma-separated of '
                   f'{", ".join(graph.PARTS)} (default: all); the other hosts run the rest of '
                   'the same graph, with the same --params and --domain-id')
    h.add_argument('--discovery', choices=DISCOVERY, default=None,
                   help='localhost: the nodes see this host only (the default, unless '
                   'ROS_AUTOMATIC_DISCOVERY_RANGE says otherwise); subnet: every other host '
                   'of the local network too (multicast discovery)')
    h.add_argument('--sims-here', default='', metavar='J,K',
                   help='with --train: the simulators whose worlds and agents run here (default '
                   'all), so that several simulator hosts share them')
    h.add_argument('--interface', default='', metavar='NAME',
                   help='with --discovery subnet: DDS over this network interface only '
                   '(e.g. eth1)')
    o = p.add_argument_group('recording and live view')
    o.add_argument('--bag', default='', metavar='DIR',
                   help='record every topic to this rosbag2 directory (metadata.yaml + MCAP; '
                   'it must not exist): uav-wet bag info|to-npz, Foxglove, ros2 bag read it')
    o.add_argument('--view', action='store_true',
                   help='the live view: a Foxglove WebSocket on 127.0.0.1:--view-port and a '
                   'page for any browser on 127.0.0.1:--page-port')
    o.add_argument('--view-port', type=int, default=graph.VIEW_PORT,
                   help=f'the Foxglove WebSocket port (default {graph.VIEW_PORT})')
    o.add_argument('--page-port', type=int, default=graph.PAGE_PORT,
                   help=f'the browser page port (default {graph.PAGE_PORT})')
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
                   help='another central_controller parameter, e.g. publish_every:=20 or '
                   'experience_keep:=4 (also without --train)')


def _sims_here(args: argparse.Namespace) -> tuple[int, ...] | None:
    if not args.sims_here:
        return None
    if not args.train:
        raise UserError('--sims-here: only with --train (the simulators of a training run)')
    return graph.parse_sims(args.sims_here, args.sims)


def run(args: argparse.Namespace) -> int:
    parts = graph.parse_parts(args.nodes)
    if not args.train and not args.policy and 'agents' in parts:
        raise UserError(f'--policy is required ({POLICY_HELP}), unless --train or --nodes '
                        'without agents')
    cfg = Config(params_file=args.params_file, policy=args.policy, n_uavs=args.n_uavs,
                 seed=args.seed, mode=args.mode, record=args.record,
                 exit_after_episode=args.exit_after_episode, episodes=args.episodes,
                 experience=args.experience, stats_dir=args.stats_dir,
                 extra_world=args.world_param, train=args.train, sims=args.sims, out=args.out,
                 train_params=args.train_param, recipe=args.recipe,
                 controller_params=args.controller_param,
                 manager_params=args.manager_param, bag=args.bag, view=args.view,
                 view_port=args.view_port, page_port=args.page_port, parts=parts,
                 sims_here=_sims_here(args))
    if cfg.bag and Path(cfg.bag).exists():
        raise UserError(f'--bag {cfg.bag}: exists; a bag is written into a new directory')
    for flag, port in (('--view-port', cfg.view_port), ('--page-port', cfg.page_port)):
        if not 1 <= port <= 65535:
            raise UserError(f'{flag} {port}: a TCP port is 1..65535')
    specs = nodes(cfg)
    if args.sros2_policy:
        from uav_wet.fileio import atomic_write
        from uav_wet_ros.system.sros2 import DEFAULT_ROOT, policy_xml
        text = policy_xml(specs, graph.scenario_uavs(cfg.params_file),
                          args.enclave_root or DEFAULT_ROOT)
        atomic_write(args.sros2_policy, lambda tmp: Path(tmp).write_text(text), mode=0o644)
        print(f'SROS2 policy of {len(specs)} enclaves written to {args.sros2_policy}')
        return 0
    given = args.domain_id if args.domain_id is not None else os.environ.get('ROS_DOMAIN_ID')
    beyond = parts != graph.PARTS or args.discovery == 'subnet' or bool(args.interface)
    if beyond and given in (None, ''):
        given = '0'  # every host must agree, and a random one would differ: ROS 2's default
        print("uav-wet up: ROS_DOMAIN_ID=0 (ROS 2's default: a graph over several hosts needs "
              'the same domain on each; --domain-id N chooses another)', file=sys.stderr)
    domain, chosen = pick_domain(given)
    if chosen:
        print(f'uav-wet up: ROS_DOMAIN_ID={domain} (a free one, at random; to reach this '
              f'system with the ros2 CLI: export ROS_DOMAIN_ID={domain})', file=sys.stderr)
    if cfg.view:
        print(f'uav-wet up: live view: open http://127.0.0.1:{cfg.page_port}/ in a browser, or '
              f'connect Foxglove to ws://127.0.0.1:{cfg.view_port}', file=sys.stderr)
    cmds = {s.key: command(s, cfg.install, args.enclave_root) for s in specs}
    # the world (training: the controller) ends the system; a host without it runs until
    # stopped, or until its manager stops it (a lost node whose policy is stop)
    main = next((s.key for s in specs if s.ends_system), specs[0].key)
    env = ros_env(domain)
    tmp = tempfile.TemporaryDirectory(prefix='uav-wet-up-') if args.interface else None
    env.update(discovery_environment(env, args.discovery, args.interface,
                                     Path(tmp.name) if tmp else None))
    # Ctrl-C, SIGTERM (docker, systemd) and SIGHUP (the terminal closed) stop the system
    # cleanly, also when started in the background of a script, where SIGINT arrives ignored;
    # SIGKILL leaves the nodes their parent-death signal (supervisor.die_with_parent).
    interrupt = _Interrupt()
    for name in STOP_SIGNALS:
        signal.signal(getattr(signal, name), interrupt)
    system = None
    try:
        system = System(cmds, env, args.log_dir or None,
                        restart={s.key for s in specs if s.restart})
        code = system.wait(main=main)
    except KeyboardInterrupt:
        code = 0
    finally:
        interrupt.stopping = True
        codes = system.stop() if system is not None else {}
        if tmp is not None:  # the interface's Fast DDS profile
            tmp.cleanup()
    bad = {n: c for n, c in codes.items() if c not in (0, None) and n != main}
    if bad:
        print(f'uav-wet up: exit status {bad}', file=sys.stderr)
    if code == 0 and cfg.record and Path(cfg.record).exists():
        print_record(cfg.record, cfg.params_file)
    if cfg.bag and (Path(cfg.bag) / 'metadata.yaml').exists():
        print(f'bag recorded to {cfg.bag} (uav-wet bag info {cfg.bag})')
    return code


