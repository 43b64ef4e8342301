"""The graph as data (uav_wet_ros.system): the processes and parameters `uav-wet up` starts, with
and without --train, the launch files built from the same description, the ROS domain picked,
and the shipped SROS2 policies."""
from __future__ import annotations

from pathlib import Path

import pytest

from uav_wet.errors import UserError
from uav_wet_ros.system.up import commands, Config

REPO = Path(__file__).resolve().parents[1]
TEST_PARAMS = str(REPO / 'params' / 'paper_test.yaml')


def test_up_commands_start_the_graph(tmp_path):
    cfg = Config(params_file=str(REPO / 'params' / 'paper_test.yaml'), policy='hover', seed=3,
                 record=str(tmp_path / 'ep.npz'), experience=str(tmp_path / 'x.uwx'))
    cmds = commands(cfg)
    assert list(cmds) == ['manager', 'world', 'uav0', 'uav1', 'controller']
    assert cmds['uav1'][1:6] == ['--ros-args', '-r', '__node:=uav_agent', '-r', '__ns:=/uav1']
    assert 'policy:="hover"' in cmds['uav0'] and 'seed:=3' in cmds['world']
    assert all(Path(c[0]).name in ('world_sim', 'uav_agent', 'central_controller',
                                   'system_manager') for c in cmds.values())
    assert 'autostart:=false' in cmds['world'] and 'manage:=true' in cmds['manager']
    with pytest.raises(UserError, match='--n-uavs 3'):
        commands(Config(params_file=cfg.params_file, policy='hover', n_uavs=3))
    assert list(commands(Config(params_file=cfg.params_file, policy='hover',
                                experience=''))) == ['manager', 'world', 'uav0', 'uav1']


def test_up_train_commands(tmp_path):
    from uav_wet_ros.system.graph import ros_literal
    from uav_wet_ros.system.up import parse_train_params

    cmds = commands(Config(params_file=str(REPO / 'params' / 'paper_test.yaml'), policy='',
                           train=True, sims=2, out=str(tmp_path / 'r'),
                           train_params=['width:=64', 'train-xi2:=1e-6', 'method:=magrl-hoe']))
    assert sorted(cmds) == ['controller', 'manager', 'sim0_uav0', 'sim0_uav1', 'sim1_uav0',
                            'sim1_uav1', 'world0', 'world1']
    assert 'on_failure.controller:="continue"' in cmds['manager']  # the training controller
    assert '__ns:=/sim1/uav0' in cmds['sim1_uav0'] and 'mode:="train"' in cmds['sim1_uav0']
    w1 = cmds['world1']
    # The worlds run the scenario file's reward; the controller learns from its training one.
    assert not any(a.startswith('reward.') for a in w1)
    assert '__ns:=/sim1' in w1
    ctrl = ' '.join(cmds['controller'])
    assert "sims:=['/sim0', '/sim1']" in ctrl.replace('"', "'")
    assert 'train.width:=64' in ctrl and 'train.method:="magrl-hoe"' in ctrl
    assert ros_literal(1e-6) == '1.0e-06' and ros_literal(2.0) == '2.0' and ros_literal(3) == '3'
    seeded = commands(Config(params_file=str(REPO / 'params' / 'paper_test.yaml'), policy='',
                             train=True, sims=1, seed=3))
    assert 'seed:=10000003' in seeded['world0'] and 'seed:=3000' in seeded['sim0_uav1']
    assert 'train.seed:=3' in seeded['controller']  # one seed for the whole run
    recipe = commands(Config(params_file=str(REPO / 'params' / 'paper_test.yaml'), policy='',
                             train=True, sims=1, recipe='smoke', train_params=['width:=24']))
    ctrl = ' '.join(recipe['controller'])
    assert 'train.actor:="choice"' in ctrl and 'train.choice_hidden:=16' in ctrl
    assert 'train.width:=24' in ctrl and 'train.recipe:="smoke"' in ctrl
    with pytest.raises(UserError, match="unknown setting 'widht' .did you mean width"):
        parse_train_params(['widht:=3'])
    with pytest.raises(UserError, match='NAME:=VALUE'):
        parse_train_params(['width=3'])
    with pytest.raises(UserError, match='width must be int'):
        parse_train_params(['width:=wide'])
    with pytest.raises(UserError, match='set by the controller'):
        parse_train_params(['out:=elsewhere'])
    with pytest.raises(UserError, match='at least 1'):
        commands(Config(params_file=str(REPO / 'params' / 'paper_test.yaml'), policy='',
                        train=True, sims=0))


def test_launch_files_compile_and_build_their_nodes_from_the_graph():
    """Without the launch tools (not on PyPI; test_ros_cli compares the evaluated launch files
    with uav-wet up): each launch file compiles and takes its nodes from
    uav_wet_ros.system.graph."""
    launch = REPO / 'ros2_ws' / 'src' / 'uav_wet_bringup' / 'launch'
    for name, fn in (('system.launch.py', 'system_nodes'), ('train.launch.py', 'training_nodes')):
        text = (launch / name).read_text()
        compile(text, name, 'exec')
        assert f'graph.launch_nodes(graph.split_nodes(graph.{fn}(' in text, name
        assert "graph.parse_parts(arg('nodes')" in text, name


def test_graph_describes_the_system_and_training_nodes(tmp_path):
    from uav_wet_ros.system import graph
    specs = graph.system_nodes(TEST_PARAMS, 'hover', seed=4, experience_path='x.uwx')
    assert [(s.key, s.executable, s.namespace) for s in specs] == [
        ('manager', 'system_manager', ''), ('world', 'world_sim', ''),
        ('uav0', 'uav_agent', 'uav0'), ('uav1', 'uav_agent', 'uav1'),
        ('controller', 'central_controller', '')]
    assert [s.key for s in specs if s.ends_system] == ['world']
    assert [s.key for s in specs if s.restart] == ['uav0', 'uav1', 'controller']
    assert specs[0].parameters == {'nodes': ['/world_sim', '/uav0/uav_agent', '/uav1/uav_agent',
                                             '/central_controller'], 'manage': True}
    assert specs[1].parameters['wait_for_controller'] is True
    assert specs[3].parameters == {'policy': 'hover', 'seed': 4, 'autostart': False}
    alone = graph.system_nodes(TEST_PARAMS, 'hover', manager=False)
    assert [s.key for s in alone] == ['world', 'uav0', 'uav1']
    assert all('autostart' not in s.parameters for s in alone)  # ros2 run's default: true
    with pytest.raises(UserError, match='--n-uavs 0'):
        graph.system_nodes(TEST_PARAMS, 'hover', n_agents=0)
    train = graph.training_nodes(TEST_PARAMS, sims=2, seed=5, world_parameters={'x': 1})
    assert [s.key for s in train if s.ends_system] == ['controller']
    assert [s.parameters['seed'] for s in train if s.executable == 'world_sim'] == [
        graph.world_seed(0, 5), graph.world_seed(1, 5)] == [10_000_005, 20_000_005]
    assert train[-1].parameters['sims'] == ['/sim0', '/sim1'] and train[2].namespace == 'sim0/uav0'
    assert all(s.parameters['x'] == 1 for s in train if s.executable == 'world_sim')
    with pytest.raises(UserError, match='every|each'):
        graph.training_nodes(TEST_PARAMS, n_uavs=1)
    assert graph.parse_assignment('slot_timeout:=0.5', '--world-param') == ('slot_timeout', 0.5)
    assert graph.parse_assignment("sims:=['/a']", '-p') == ('sims', ['/a'])
    for bad in ('slot_timeout', 'x:={a: 1}', 'x:=[1, [2]]', ':=3'):
        with pytest.raises(UserError, match='--world-param'):
            graph.parse_assignment(bad, '--world-param')
    assert graph.launch_bool('True', 'x') is True and graph.launch_int('', 'n') is None
    with pytest.raises(UserError, match='n_uavs'):
        graph.launch_int('two', 'n_uavs')


def test_up_picks_a_free_domain_unless_given():
    """``uav-wet up`` without ROS_DOMAIN_ID or --domain-id takes a random domain of 1..101 that
    no participant of this host holds; a given one is checked."""
    import socket

    from uav_wet.errors import UserError
    from uav_wet_ros.system.supervisor import domain_in_use, pick_domain

    assert pick_domain('7') == (7, False) and pick_domain('0') == (0, False)
    for bad in ('x', '233', '-1', '1.5'):
        with pytest.raises(UserError, match='0..232'):
            pick_domain(bad)
    held = []
    for d in range(1, 102):  # every domain but one held, as a participant 0 would hold it
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.bind(('127.0.0.1', 7410 + 250 * d))
        except OSError:
            s.close()
            continue
        held.append((d, s))
    try:
        assert held and all(domain_in_use(d) for d, _ in held)
        with pytest.raises(UserError, match='every domain id 1..101 is in use'):
            pick_domain(None)
        d, sock = held.pop()  # the only free one now: picked
        sock.close()
        assert not domain_in_use(d) and pick_domain(None) == (d, True)
        assert pick_domain('') == (d, True)
    finally:
        for _, s in held:
            s.close()


@pytest.mark.parametrize('name, args', [
    ('policy_test.xml', ['--policy', 'hover', '--experience', 'experience.uwx']),
    ('policy_train_2sims.xml', ['--train', '--sims', '2'])])
def test_shipped_sros2_policies_are_the_generated_ones(tmp_path, name, args):
    """docs/sros2/*.xml are what ``uav-wet up ... --sros2-policy`` writes for their graphs (the
    test scenario's evaluation graph recording experience; training with two simulators), so
    they stay current."""
    from uav_wet.cli import main

    out = tmp_path / name
    assert main(['up', *args, '--sros2-policy', str(out)]) == 0
    assert out.read_text() == (REPO / 'docs' / 'sros2' / name).read_text()


def test_the_joiner_counts_and_names_a_gap_in_a_runs_slots():
    """Slots handed on in order: a jump within an episode or across episodes is counted and
    logged once with its range; a slot seen again or a run's first slot is no gap."""
    from types import SimpleNamespace

    from uav_wet_ros.controller.slot_joiner import SlotJoiner

    logged = []
    node = SimpleNamespace(get_logger=lambda: SimpleNamespace(error=logged.append))
    j = SimpleNamespace(handed_on={7: (0, 4)}, n_slots=10, lost=0, sim='/sim0', node=node)
    for tag in [(7, 0, 5), (7, 0, 6), (7, 0, 6), (9, 3, 2), (7, 0, 9), (7, 2, 1), (7, 2, 4)]:
        SlotJoiner._check_gap(j, tag)
    # (7, 0, 6) -> (7, 0, 9): slots 7, 8; (7, 0, 9) -> (7, 2, 1): episode 1 and slot 0 of 2;
    # (7, 2, 1) -> (7, 2, 4): slots 2, 3
    assert j.lost == 2 + 11 + 2 and len(logged) == 3
    assert 'episode 0 slot 7 to episode 0 slot 8' in logged[0]
    assert '11 slots of run 7 never arrived (episode 1 slot 0 to episode 2 slot 0)' in logged[1]
    assert j.handed_on == {7: (2, 4), 9: (3, 2)}


def test_up_nodes_splits_one_graph_over_hosts(tmp_path):
    """--nodes: each host starts its parts of the same graph, with a manager of its own (named
    apart) that watches and brings up only those; a world whose controller runs elsewhere waits
    for it; a host without the world ends with Ctrl-C only."""
    from uav_wet_ros.system import graph

    x = str(tmp_path / 'x.uwx')
    ctrl = commands(Config(params_file=TEST_PARAMS, policy='', experience=x,
                           parts=graph.parse_parts('controller')))
    assert list(ctrl) == ['manager', 'controller']
    assert '__ns:=/controller' in ctrl['manager']
    assert 'nodes:=["/central_controller"]' in ctrl['manager']
    sim = commands(Config(params_file=TEST_PARAMS, policy='greedy', experience='',
                          exit_after_episode=True, episodes=3,
                          parts=graph.parse_parts('agents, world')))
    assert list(sim) == ['manager', 'world', 'uav0', 'uav1']
    assert '__ns:=/world_agents' in sim['manager']
    assert 'nodes:=["/world_sim", "/uav0/uav_agent", "/uav1/uav_agent"]' in sim['manager']
    assert 'wait_for_controller:=true' in sim['world']
    specs = graph.split_nodes(graph.system_nodes(TEST_PARAMS, 'greedy', experience_path=x),
                              ('agents',))
    assert [s.key for s in specs] == ['manager', 'uav0', 'uav1']
    assert not any(s.ends_system for s in specs)
    whole = graph.system_nodes(TEST_PARAMS, 'greedy', experience_path=x)
    assert graph.split_nodes(whole, graph.PARTS) is whole
    train = commands(Config(params_file=TEST_PARAMS, policy='', train=True, sims=2,
                            out=str(tmp_path / 'r'), parts=('world', 'agents')))
    assert sorted(train) == ['manager', 'sim0_uav0', 'sim0_uav1', 'sim1_uav0', 'sim1_uav1',
                             'world0', 'world1']
    assert 'on_failure.controller:="continue"' in train['manager']
    for bad in ('', 'worlds', 'world,brain'):
        with pytest.raises(UserError, match='allowed: a comma-separated list of world, agents, '
                                            'controller'):
            graph.parse_parts(bad)


def test_up_discovery_sets_the_range_and_an_interface_profile(tmp_path):
    from uav_wet_ros.wire import dds

    env = {}
    assert dds.discovery_environment(env, None) == {}
    assert dds.discovery_environment(env, 'localhost') == {dds.RANGE_ENV: 'LOCALHOST'}
    assert dds.discovery_environment(env, 'subnet') == {dds.RANGE_ENV: 'SUBNET'}
    out = dds.discovery_environment(env, None, 'lo', tmp_path)
    assert out[dds.RANGE_ENV] == 'SUBNET' and out[dds.QOS_FROM_XML_ENV] == '1'
    text = Path(out[dds.profile_var(env)]).read_text()
    assert '<address>127.0.0.1</address>' in text
    assert '<useBuiltinTransports>false</useBuiltinTransports>' in text
    assert '<leaseAnnouncement>' in text and 'DYNAMIC' in text
    with pytest.raises(UserError, match="--interface 'nope0': no such network interface here; "
                                        'there are: .*lo'):
        dds.discovery_environment(env, 'subnet', 'nope0', tmp_path)
    with pytest.raises(UserError, match='--interface: only with --discovery subnet'):
        dds.discovery_environment(env, 'localhost', 'lo', tmp_path)
    with pytest.raises(UserError, match="--discovery 'wan': allowed: localhost, subnet"):
        dds.discovery_environment(env, 'wan')


def test_discovery_server_command_and_its_errors():
    """uav-wet discovery-server starts the wheels' fast-discovery-server (with their libraries
    on the library path); a bad address, port or id is a one-line error."""
    from uav_wet_ros.system import discovery

    try:
        argv, env = discovery.server_command('10.0.0.1', 11811, 0)
    except UserError as exc:  # no server binary in this environment
        assert 'fast-discovery-server' in str(exc)
    else:
        assert Path(argv[0]).name == 'fast-discovery-server'
        assert argv[-6:] == ['-i', '0', '-l', '10.0.0.1', '-p', '11811']
        assert any(Path(d).name.startswith('ros_fast') for d in
                   env['LD_LIBRARY_PATH'].split(':'))
    for args, what in ((('ten', 11811, 0), 'an IPv4 address'), (('0.0.0.0', 0, 0), '1..65535'),
                       (('0.0.0.0', 11811, 256), 'allowed 0..255')):
        with pytest.raises(UserError, match=what):
            discovery.server_command(*args)


def test_up_sims_here_shares_the_simulators_of_a_training_run_between_hosts(tmp_path):
    from uav_wet_ros.system import graph

    def keys(parts, sims):
        return sorted(commands(Config(params_file=TEST_PARAMS, policy='', train=True, sims=3,
                                      out=str(tmp_path / 'r'), parts=parts, sims_here=sims)))

    assert keys(('world', 'agents'), (1,)) == ['manager', 'sim1_uav0', 'sim1_uav1', 'world1']
    assert keys(graph.PARTS, (0, 2)) == ['controller', 'manager', 'sim0_uav0', 'sim0_uav1',
                                         'sim2_uav0', 'sim2_uav1', 'world0', 'world2']
    cmd = commands(Config(params_file=TEST_PARAMS, policy='', train=True, sims=3,
                          out=str(tmp_path / 'r'), parts=('world', 'agents'),
                          sims_here=(1,)))['manager']
    assert '__ns:=/world_agents_sim1' in cmd
    # a simulator host ends with the learning host's run; the learning host and a split
    # evaluation system do not watch for it
    assert '-p end_with:="/central_controller"' in ' '.join(cmd)

    def manager(parts, train):
        whole = (graph.training_nodes(TEST_PARAMS, sims=2, out=str(tmp_path / 'r')) if train
                 else graph.system_nodes(TEST_PARAMS, 'greedy'))
        specs = graph.split_nodes(whole, parts)
        return next(s for s in specs if s.executable == graph.MANAGER)

    assert manager(('world', 'agents'), True).ends_system
    for parts, train in ((('controller',), True), (('world', 'agents'), False)):
        assert 'end_with' not in manager(parts, train).parameters, parts
    assert graph.parse_sims('2, 0', 3) == (0, 2)
    for bad in ('3', 'a', ''):
        with pytest.raises(UserError, match='allowed: comma-separated simulator numbers 0 .. 2'):
            graph.parse_sims(bad, 3)


def test_launch_takes_a_lost_exit_status_during_the_stop_for_no_failure():
    """launch reports 255 for a child whose status asyncio lost; while the system stops that is
    no failure, otherwise it is; a refused configuration always is. Run by the interpreter of
    the ros2 CLI (the launch tools are not on PyPI: ``make ros2cli``)."""
    import shutil
    import subprocess

    ros2 = shutil.which('ros2')
    if ros2 is None:
        pytest.skip('no ros2 command line on PATH (make ros2cli && . .ros2cli/env.sh)')
    code = """
from types import SimpleNamespace as N
from uav_wet_ros.system.graph import node_exited, NodeFailedError
def ctx(code, stopping):
    return N(locals=N(event=N(returncode=code)), is_shutdown=stopping)
said = node_exited('manager', False, False, ctx(255, True))
assert len(said) == 1 and type(said[0]).__name__ == 'LogInfo', said
for args in (('manager', False, False, ctx(255, False)), ('uav0', False, True, ctx(2, True))):
    try:
        node_exited(*args)
    except NodeFailedError as exc:
        print('refused:', exc)
    else:
        raise AssertionError(args)
"""
    python = Path(ros2).parent / 'python3'
    r = subprocess.run([str(python if python.exists() else ros2), '-c', code],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines() == ['refused: manager exited with status 255: the system stops',
                                     'refused: uav0 exited with status 2: the system stops']
