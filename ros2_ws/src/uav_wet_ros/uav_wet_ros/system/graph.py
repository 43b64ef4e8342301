"""The uav-wet ROS 2 graph as data: which nodes run, in which namespaces, with which parameters.

One description for every way of starting the system: ``system.launch.py`` and
``train.launch.py`` turn each :class:`NodeSpec` into a ``launch_ros`` ``Node``, ``uav-wet up``
(:mod:`uav_wet_ros.system.up`) into a command line of the installed executable. The seed formulas,
the namespaces and the fixed parameters live here only. Plain Python (no rclpy, no launch), so that
both callers and the tests can read it.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
import json
from pathlib import Path
from typing import Any

from uav_wet.errors import UserError
from uav_wet_ros.wire.topics import AGENT, CONTROLLER, MANAGER, RECORDER, VIEW, WORLD

PACKAGE = 'uav_wet_ros'
VIEW_PORT, PAGE_PORT = 8765, 8766  # the live view's Foxglove WebSocket and its browser page
DEFAULT_ENCLAVE_ROOT = '/uav_wet'  # SROS2 (uav_wet_ros.system.sros2)


@dataclass(frozen=True)
class NodeSpec:
    """One process of the graph."""

    key: str  # unique short name: world, uav0.., controller; world0.., sim0_uav0.. in training
    executable: str  # of package uav_wet_ros; also the node's name
    namespace: str  # relative, as launch_ros takes it: '' (root), 'uav0', 'sim0/uav0'
    params_files: tuple[str, ...]  # --params-file, in order
    parameters: dict[str, Any] = field(default_factory=dict)  # typed overrides after the files
    ends_system: bool = False  # the system stops when this node exits
    restart: bool = False  # its supervisor starts it again when it exits (not on status 2)

    @property
    def name(self) -> str:
        return self.executable

    @property
    def fqn(self) -> str:
        """The node's fully qualified name (``/uav0/uav_agent``)."""
        return f'/{self.namespace}/{self.name}' if self.namespace else f'/{self.name}'


def manager_node(specs: list[NodeSpec], parameters: dict[str, Any] | None = None) -> NodeSpec:
    """The ``system_manager`` (:mod:`uav_wet_ros.system_manager`) watching every node of
    ``specs`` that beats on /diagnostics and bringing the managed ones up (they start with
    ``autostart`` false: every one configured before any is activated)."""
    from uav_wet_ros.wire.topics import BEATING, MANAGED
    watched = [s.fqn for s in specs if s.executable in BEATING]
    for s in specs:
        if s.executable in MANAGED:
            s.parameters['autostart'] = False  # the manager brings them up: all configured first
    return NodeSpec('manager', MANAGER, '', (), {'nodes': watched, 'manage': True,
                                                 **(parameters or {})})


PARTS = ('world', 'agents', 'controller')  # what ``uav-wet up --nodes`` starts of a graph


def parse_parts(text: str, flag: str = '--nodes') -> tuple[str, ...]:
    """``world,agents`` -> the parts of the graph named, in :data:`PARTS` order."""
    items = [p.strip() for p in str(text).split(',') if p.strip()]
    bad = [p for p in items if p not in PARTS]
    if bad or not items:
        raise UserError(f'{flag} {text!r}: {repr(bad[0]) + " is no part" if bad else "empty"}; '
                        f'allowed: a comma-separated list of {", ".join(PARTS)}')
    return tuple(p for p in PARTS if p in items)


def part_of(spec: NodeSpec) -> str | None:
    """The part a node belongs to: the observers (recorder, live view) go with the world;
    the system_manager with every part (``None``)."""
    if spec.executable == MANAGER:
        return None
    if spec.executable == AGENT:
        return 'agents'
    if spec.executable == CONTROLLER:
        return 'controller'
    return 'world'


def parse_sims(text: str, sims: int, flag: str = '--sims-here') -> tuple[int, ...]:
    """``0,2`` -> the simulators named (each 0 .. sims-1)."""
    try:
        out = sorted({int(x) for x in str(text).split(',') if x.strip()})
    except ValueError:
        out = []
    if not out or not all(0 <= j < sims for j in out):
        raise UserError(f'{flag} {text!r}: allowed: comma-separated simulator numbers 0 .. '
                        f'{sims - 1} (of --sims {sims})')
    return tuple(out)


def split_nodes(specs: list[NodeSpec], parts: tuple[str, ...],
                sims: tuple[int, ...] | None = None) -> list[NodeSpec]:
    """The nodes of ``specs`` that run on this host, for the graph split across hosts (each
    host starts some ``parts`` of the same description; DDS joins them). The host's own
    system_manager (namespace ``/<part>_<part>``, so that two hosts' managers differ by name)
    watches and brings up only the nodes here, with the graph manager's parameters. A world
    whose controller runs elsewhere waits for it before slot 0 (its ``wait_for_controller``,
    up to its ``startup_timeout``), as when both run on one host. The node that ends the
    system (the world; in training the controller) ends its host's part; a host without it
    runs until stopped, but for a simulator host in training: its manager ends it when the
    controller on the learning host says its run is done (``end_with``). In training ``sims``
    keeps the worlds and agents of those simulators only (their namespaces ``/sim<j>``), so
    that several hosts share the simulators."""
    if set(parts) == set(PARTS) and sims is None:
        return specs
    mine = [s for s in specs if part_of(s) in parts]
    if sims is not None:
        mine = [s for s in mine if part_of(s) == 'controller' or not s.namespace.startswith('sim')
                or int(s.namespace.split('/')[0][3:]) in sims]
    if 'world' in parts and 'controller' not in parts:
        for s in mine:
            if s.executable == WORLD:
                s.parameters['wait_for_controller'] = True
    old = next((s for s in specs if s.executable == MANAGER), None)
    if old is None:
        return mine
    params = {k: v for k, v in old.parameters.items() if k not in ('nodes', 'manage')}
    learner = next((s for s in specs if s.executable == CONTROLLER
                    and s.parameters.get('mode') == 'train'), None)
    if learner is not None and 'controller' not in parts:  # a simulator host: it ends with
        params['end_with'] = '/central_controller'  # the training run of the learning host
    manager = manager_node(mine, params)
    tag = '_'.join(parts) + ('_sim' + '_'.join(map(str, sims)) if sims is not None else '')
    if manager.parameters.get('stats_path'):  # hosts may share the statistics folder
        path = Path(manager.parameters['stats_path'])
        manager.parameters['stats_path'] = str(path.with_name(f'{path.stem}_{tag}{path.suffix}'))
    return [replace(manager, namespace=tag, ends_system='end_with' in params), *mine]


def _manager_stats(stats_dir: str, parameters: dict[str, Any] | None) -> dict[str, Any]:
    out = dict(parameters or {})
    if stats_dir:
        out.setdefault('stats_path', str(Path(stats_dir) / 'manager.json'))
    return out


def world_seed(sim: int, seed: int) -> int:
    """Training world ``sim``'s first episode seed: far from the evaluation seeds 0.. and
    1000000.., one block of ten million episodes per simulator."""
    return 10_000_000 * (sim + 1) + seed


def agent_seed(sim: int, seed: int) -> int:
    """The exploration seed of the agents of training world ``sim``."""
    return 1000 * seed + sim


def check_policy(policy: str, params_file: str, episodes: int = 1) -> None:
    """Refuse, before any process starts, what every agent would refuse at start-up: a policy
    that is neither a baseline, ``controller`` nor a policy file or folder of this scenario
    (the one-line errors of ``uav-wet evaluate``), and ``episodes`` < 1."""
    from uav_wet.act.evaluate import resolve_policy
    from uav_wet.params import load_params

    if not isinstance(episodes, int) or episodes < 1:
        raise UserError(f'episodes {episodes!r}: allowed are the integers >= 1')
    if policy == 'controller':
        return
    resolve_policy(policy, load_params(params_file))


def scenario_uavs(params_file: str) -> int:
    """``scenario.n_uavs`` of a parameter file (a bad file fails here, before anything starts)."""
    from uav_wet.params import load_params
    return load_params(params_file).scenario.n_uavs


def system_nodes(params_file: str, policy: str, *, n_agents: int | None = None, seed: int = 0,
                 mode: str = 'lockstep', record_path: str = '', exit_after_episode: bool = False,
                 episodes: int = 1, experience_path: str = '',
                 stats_dir: str = '', world_parameters: dict[str, Any] | None = None,
                 bag: str = '', view: bool = False, view_port: int = VIEW_PORT,
                 page_port: int = PAGE_PORT, manager: bool = True,
                 manager_parameters: dict[str, Any] | None = None) -> list[NodeSpec]:
    """Evaluation: ``world_sim`` in the root namespace, one ``uav_agent`` per UAV in /uav<k>
    (``n_agents``, default scenario.n_uavs; fewer leave the others hovering with WET off, and
    the world's first slot waits for UAVs 0 .. n_agents-1 only: ``startup_uavs``), and
    the ``central_controller`` recording experience unless ``experience_path`` is ''; the
    observers of :func:`observer_nodes` (``bag``, ``view``) in front."""
    u = scenario_uavs(params_file)
    check_policy(policy, params_file, episodes)
    n = u if n_agents is None else n_agents
    if not 1 <= n <= u:
        raise UserError(f'--n-uavs {n} is not allowed: the scenario has {u} UAVs (1..{u}; fewer '
                        'leave the others hovering with WET off)')
    files = (params_file,)
    world = {'seed': seed, 'mode': mode, 'record_path': record_path,
             'exit_after_episode': exit_after_episode, 'episodes': episodes,
             'wait_for_controller': bool(experience_path)}
    if stats_dir:
        world['stats_path'] = str(Path(stats_dir) / 'world.json')
    if n < u:
        world['startup_uavs'] = n
    if bag:
        world['wait_for_recorder'] = True
    world.update(world_parameters or {})
    out = observer_nodes(params_file, bag=bag, view=view, view_port=view_port,
                         page_port=page_port)
    out.append(NodeSpec('world', WORLD, '', files, world, ends_system=True))
    for k in range(n):
        agent = {'policy': policy, 'seed': seed}
        if stats_dir:
            agent['stats_path'] = str(Path(stats_dir) / f'uav{k}.json')
        out.append(NodeSpec(f'uav{k}', AGENT, f'uav{k}', files, agent, restart=True))
    if experience_path:
        ctrl = {'experience_path': experience_path}
        if stats_dir:
            ctrl['stats_path'] = str(Path(stats_dir) / 'controller.json')
        out.append(NodeSpec('controller', CONTROLLER, '', files, ctrl, restart=True))
    if manager:  # first: stopped first, before it could take the others' stop for a loss
        out.insert(0, manager_node(out, _manager_stats(stats_dir, manager_parameters)))
    return out


def training_nodes(params_file: str, *, sims: int = 1, n_uavs: int | None = None, seed: int = 0,
                   out: str = 'runs/distributed', stats_dir: str = '',
                   world_files: tuple[str, ...] = (),
                   world_parameters: dict[str, Any] | None = None,
                   train_files: tuple[str, ...] = (),
                   controller_parameters: dict[str, Any] | None = None, bag: str = '',
                   view: bool = False, view_port: int = VIEW_PORT,
                   page_port: int = PAGE_PORT, manager: bool = True,
                   manager_parameters: dict[str, Any] | None = None) -> list[NodeSpec]:
    """Distributed training: ``sims`` lockstep worlds in /sim<j>, their exploring agents in
    /sim<j>/uav<k> (``n_uavs``, default scenario.n_uavs: every UAV needs its agent here), and
    one training controller that ends the system. ``world_files``/``world_parameters`` carry
    more world parameters (the worlds run the scenario file's reward whatever the run trains
    on), ``train_files`` and
    ``controller_parameters`` the controller's ``train.*`` settings (see
    :mod:`uav_wet_ros.central_controller`); the observers (``bag``: every simulator's topics,
    ``view``: simulator /sim0) in front."""
    if sims < 1:
        raise UserError(f'--sims {sims} is not allowed: at least 1 simulator')
    u = scenario_uavs(params_file)
    if n_uavs is not None and n_uavs != u:
        raise UserError(f'n_uavs {n_uavs} is not allowed: training needs an agent for each of '
                        f"the scenario's {u} UAVs")
    nodes = observer_nodes(params_file, bag=bag, view=view, view_namespace='sim0',
                           view_port=view_port, page_port=page_port)
    for j in range(sims):
        world = {'seed': world_seed(j, seed), 'mode': 'lockstep', 'wait_for_controller': True,
                 'markers': False}
        if stats_dir:
            world['stats_path'] = str(Path(stats_dir) / f'world{j}.json')
        if bag:
            world['wait_for_recorder'] = True
        world.update(world_parameters or {})
        nodes.append(NodeSpec(f'world{j}', WORLD, f'sim{j}', (params_file, *world_files), world))
        for k in range(u):
            agent = {'mode': 'train', 'policy': 'controller', 'seed': agent_seed(j, seed)}
            if stats_dir:
                agent['stats_path'] = str(Path(stats_dir) / f'sim{j}_uav{k}.json')
            nodes.append(NodeSpec(f'sim{j}_uav{k}', AGENT, f'sim{j}/uav{k}', (params_file,),
                                  agent, restart=True))
    ctrl = {'mode': 'train', 'sims': [f'/sim{j}' for j in range(sims)], 'out': out,
            'train.params': params_file}
    if stats_dir:
        ctrl['stats_path'] = str(Path(stats_dir) / 'controller.json')
    ctrl.update(controller_parameters or {})
    nodes.append(NodeSpec('controller', CONTROLLER, '', (params_file, *train_files), ctrl,
                          ends_system=True))
    # The training controller ends the system when it exits; silent, it is reported only: its
    # learner can starve its executor for seconds on a loaded machine (4 simulators on 2
    # cores: 3.1 s without a beat), which is no reason to end a training run.
    if manager:
        nodes.insert(0, manager_node(nodes, {'on_failure.controller': 'continue',
                                             **_manager_stats(stats_dir, manager_parameters)}))
    return nodes


def observer_nodes(params_file: str, *, bag: str = '', view: bool = False,
                   view_namespace: str = '', view_port: int = VIEW_PORT,
                   page_port: int = PAGE_PORT) -> list[NodeSpec]:
    """The nodes that only watch: the ``recorder`` (a rosbag2 directory ``bag`` of every topic,
    root namespace) and the live view ``viz`` (Foxglove WebSocket on 127.0.0.1:``view_port``,
    the browser page on ``page_port``) of the simulator in ``view_namespace``. They start
    before the world, so that they match its topics from its first message."""
    out = []
    if bag:
        out.append(NodeSpec(RECORDER, RECORDER, '', (), {'bag_path': bag}))
    if view:
        out.append(NodeSpec(VIEW, VIEW, view_namespace, (params_file,),
                            {'port': view_port, 'page_port': page_port}))
    return out


# -- parameter values on a command line --------------------------------------------------------
def ros_literal(value: object) -> str:
    """``value`` as a ``-p name:=value`` literal that ROS 2 reads back with the same type (YAML
    1.1 reads ``1e-06`` as a string, so floats always carry a decimal point; strings are quoted,
    so that ``policy:=1`` stays a string)."""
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
    if isinstance(value, int):
        return str(value)
    raise UserError(f'{value!r} is not a ROS 2 parameter value (bool, int, float, str or a '
                    'list of one of them)')


def parse_assignment(item: str, flag: str) -> tuple[str, Any]:
    """``NAME:=VALUE`` (``--world-param``, ``--controller-param``) as rcl reads ``-p``: the value
    is YAML; a clear error for anything that is no ROS 2 parameter value."""
    import yaml

    name, sep, text = item.partition(':=')
    name = name.strip()
    if not sep or not name:
        raise UserError(f'{flag} {item!r}: expected NAME:=VALUE, e.g. slot_timeout:=0.5')
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise UserError(f'{flag} {item!r}: {text!r} is not a value ({e})') from None
    if isinstance(value, (list, tuple)):
        ok = all(isinstance(v, (bool, int, float, str)) for v in value)
    else:
        ok = isinstance(value, (bool, int, float, str))
    if not ok:
        raise UserError(f'{flag} {item!r}: {text!r} is not a ROS 2 parameter value (bool, int, '
                        'float, string or a list of one of them)')
    return name, value


# -- launch files -------------------------------------------------------------------------------
def launch_text(text: str) -> str:
    """A launch argument's text as meant: '' for a value that is empty or only quotes.

    ``ros2 launch`` refuses an empty ``name:=`` (what ``name:=''`` becomes in a shell: "malformed
    launch argument") and passes quotes literally: ``"name:=''"`` and ``name:="''"`` give the two
    characters ``''``, ``'name:=""'`` gives ``""``. Each of these means "none" here, never a file
    named ``''``."""
    return '' if text.strip().strip('\'"') == '' else text


def launch_reader(context):
    """``arg(name)``: launch argument ``name``'s text in ``context`` through
    :func:`launch_text`, the one reader of every argument of both launch files. Imports the ROS 2
    launch tools, only here."""
    from launch.substitutions import LaunchConfiguration

    def arg(name: str) -> str:
        return launch_text(LaunchConfiguration(name).perform(context))
    return arg


def launch_int(text: str, name: str, default: int | None = None) -> int | None:
    """A launch argument as an integer ('' or quotes only = ``default``); a clear error
    otherwise."""
    if launch_text(text) == '':
        return default
    try:
        return int(text)
    except ValueError:
        raise UserError(f'launch argument {name}:={text!r} is not an integer') from None


def launch_bool(text: str, name: str) -> bool:
    """A launch argument as a boolean (true/false, as ROS 2 writes them)."""
    value = launch_text(text).strip().lower()
    if value not in ('true', 'false'):
        raise UserError(f'launch argument {name}:={text!r}: expected true or false')
    return value == 'true'


def none_value(name: str) -> str:
    """How a description writes argument ``name``'s empty value (``ros2 launch`` refuses
    ``name:=``, see :func:`launch_text`)."""
    return f"'' (in a shell: {name}:=\"''\")"


def enclave(spec: NodeSpec, root: str = DEFAULT_ENCLAVE_ROOT) -> str:
    """The SROS2 enclave of ``spec``'s process: ``<root>/<key>``."""
    return f'{root.rstrip("/")}/{spec.key}'


RESPAWN_DELAY_S = 1.0  # launch: a node with ``restart`` starts again this long after it exits


def launch_nodes(specs: list[NodeSpec], enclave_root: str = '') -> list:
    """``launch_ros`` ``Node`` actions for ``specs`` (screen output; each in its SROS2 enclave
    under ``enclave_root`` if given). A node with ``restart`` respawns :data:`RESPAWN_DELAY_S`
    after it exits; the system shuts down when a node with ``ends_system`` exits, and fails
    when a node exits with a non-zero status that no respawn can mend (:func:`node_exited`:
    ``ros2 launch`` then stops the others and exits 1). Imports the ROS 2 launch tools, only
    here."""
    from functools import partial

    from launch.actions import OpaqueFunction
    from launch_ros.actions import Node

    return [Node(package=PACKAGE, executable=s.executable, name=s.name,
                 namespace=s.namespace or None, output='screen',
                 parameters=[*s.params_files, *([s.parameters] if s.parameters else [])],
                 ros_arguments=['--enclave', enclave(s, enclave_root)] if enclave_root else None,
                 respawn=s.restart, respawn_delay=RESPAWN_DELAY_S if s.restart else None,
                 on_exit=OpaqueFunction(function=partial(node_exited, s.key, s.ends_system,
                                                          s.restart)))
            for s in specs]


class NodeFailedError(RuntimeError):
    """A node of a launched system exited with a non-zero status."""


CONFIG_STATUS = 2  # a node's exit status when its parameters or files are refused
# What launch reports for a child whose status asyncio's child watcher lost ("Unknown child
# process pid N, will report returncode 255"), seen once in a Ctrl-C of a launched system; no
# node of this package exits with it.
LOST_STATUS = 255


def node_exited(key: str, ends_system: bool, restart: bool, context) -> list:
    """The launch files' reaction to a node's exit: a non-zero status raises
    :class:`NodeFailedError` naming the node (launch logs it, shuts the system down and
    returns 1, so ``ros2 launch`` exits non-zero), unless the node respawns and its status is
    not :data:`CONFIG_STATUS` (refused parameters or files: a respawn cannot mend them), or the
    system is stopping and the status is launch's :data:`LOST_STATUS`; a clean exit of an
    ``ends_system`` node shuts the system down; any other exit is nothing."""
    from launch.actions import LogInfo, Shutdown

    code = getattr(getattr(context.locals, 'event', None), 'returncode', None)
    if code == LOST_STATUS and getattr(context, 'is_shutdown', False):
        return [LogInfo(msg=f'{key}: launch lost its exit status (it reports 255) while the '
                            'system stops; not counted as a failure')]
    if code and (not restart or code == CONFIG_STATUS):
        raise NodeFailedError(f'{key} exited with status {code}: the system stops')
    if getattr(context, 'is_shutdown', False):
        return []
    if restart and not ends_system:
        return [LogInfo(msg=f'{key} exited with status {code}; it starts again in '
                            f'{RESPAWN_DELAY_S:g} s (unless the system is stopping)')]
    return [Shutdown(reason=f'{key} exited')] if ends_system else []


def observer_launch_arguments() -> list:
    """The launch arguments of the observers (both launch files), and ``nodes``."""
    from launch.actions import DeclareLaunchArgument
    return [
        DeclareLaunchArgument(
            'nodes', default_value=','.join(PARTS),
            description='the parts of the graph to start here, comma-separated of '
            f'{", ".join(PARTS)} (default: all): the other hosts start the rest of the same '
            'graph (with ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET and the same ROS_DOMAIN_ID)'),
        DeclareLaunchArgument(
            'record', default_value='',
            description='record every topic to this rosbag2 directory (MCAP; it must not exist '
            'yet; read it with uav-wet bag info DIR); the world waits for the recorder before '
            f"slot 0. Default {none_value('record')}: no recorder"),
        DeclareLaunchArgument(
            'view', default_value='false',
            description='true: start the live view (node viz): a browser page on 127.0.0.1:'
            'page_port and a Foxglove WebSocket on 127.0.0.1:view_port'),
        DeclareLaunchArgument(
            'view_port', default_value=str(VIEW_PORT),
            description='the Foxglove WebSocket port of the live view on 127.0.0.1 (with '
            'view:=true; 0: any free port)'),
        DeclareLaunchArgument(
            'page_port', default_value=str(PAGE_PORT),
            description='the browser page port of the live view on 127.0.0.1 (with view:=true; '
            '0: any free port)'),
        DeclareLaunchArgument(
            'enclave_root', default_value='',
            description='SROS2: start each node in enclave <enclave_root>/<node key>, e.g. '
            f'{DEFAULT_ENCLAVE_ROOT} (docs/ros2.md, "Security"). Default '
            f"{none_value('enclave_root')}: no enclaves"),
    ]


def observer_launch_values(arg) -> dict[str, Any]:
    """The observer keywords of :func:`system_nodes`/:func:`training_nodes` from the launch
    arguments (``arg(name)`` gives a launch argument's text)."""
    return {'bag': arg('record'), 'view': launch_bool(arg('view'), 'view'),
            'view_port': launch_int(arg('view_port'), 'view_port', VIEW_PORT),
            'page_port': launch_int(arg('page_port'), 'page_port', PAGE_PORT)}
