"""The code's layout: a layer per folder, nothing imports upward, no import circle (function-level
imports included: a circle there still ties the two modules' designs together), few modules at
the top of each package, and what acts never imports what learns."""
from __future__ import annotations

import ast
import json
from pathlib import Path
import subprocess
import sys

import pytest

SRC = Path(__file__).resolve().parents[1] / 'ros2_ws' / 'src'
PACKAGES = ('uav_wet/uav_wet', 'uav_wet_ros/uav_wet_ros')

# Layers, lowest first: a module may import its own layer's modules and those below, never above.
CORE_LAYERS = [
    ('uav_wet', 'uav_wet.errors', 'uav_wet.paths', 'uav_wet.fileio', 'uav_wet.params'),
    ('uav_wet.sim',), ('uav_wet.act',), ('uav_wet.records',), ('uav_wet.marl',),
    ('uav_wet.experiments',), ('uav_wet.viz',), ('uav_wet.bench',), ('uav_wet.cli',),
]
ROS_LAYERS = [
    ('uav_wet_ros', 'uav_wet_ros.wire'),
    ('uav_wet_ros.node', 'uav_wet_ros.parameters', 'uav_wet_ros.health'),
    ('uav_wet_ros.world', 'uav_wet_ros.controller', 'uav_wet_ros.view'),
    ('uav_wet_ros.world_sim', 'uav_wet_ros.uav_agent', 'uav_wet_ros.central_controller',
     'uav_wet_ros.recorder', 'uav_wet_ros.viz', 'uav_wet_ros.system_manager'),
    ('uav_wet_ros.system',), ('uav_wet_ros.bench',),
]


def modules() -> dict[str, Path]:
    files = {}
    for pkg in PACKAGES:
        root = SRC / pkg
        for path in root.rglob('*.py'):
            parts = path.relative_to(root.parent).with_suffix('').parts
            files['.'.join(parts[:-1] if parts[-1] == '__init__' else parts)] = path
    return files


def import_graph(files: dict[str, Path] | None = None) -> dict[str, set[str]]:
    files = modules() if files is None else files
    graph: dict[str, set[str]] = {m: set() for m in files}
    for module, path in files.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and not node.level:
                for alias in node.names:
                    full = f'{node.module}.{alias.name}'
                    target = full if full in files else node.module
                    if target in files:
                        graph[module].add(target)
            elif isinstance(node, ast.Import):
                graph[module].update(a.name for a in node.names if a.name in files)
        graph[module].discard(module)
    return graph


def imported_names(path: Path) -> set[str]:
    """Every module name ``path`` imports (top level and inside functions)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and not node.level:
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return out


def layer(module: str) -> tuple[str, int]:
    """(package, layer index) of a module: the longest layer prefix that names it."""
    table = CORE_LAYERS if module.split('.')[0] == 'uav_wet' else ROS_LAYERS
    best, index = '', -1
    for i, names in enumerate(table):
        for name in names:
            if (module == name or module.startswith(name + '.')) and len(name) > len(best):
                best, index = name, i
    return module.split('.')[0], index


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_circle_finder_finds_a_circle():
    assert circles({'a': {'b'}, 'b': {'c'}, 'c': {'a'}, 'd': {'a'}}) == [['a', 'b', 'c']]
    assert circles({'a': {'b'}, 'b': set()}) == []


def test_no_import_circle():
    graph = import_graph()
    assert {'uav_wet.act.evaluate', 'uav_wet.marl.learner', 'uav_wet_ros.world_sim'} <= \
        graph.keys()
    assert circles(graph) == []


def upward(graph: dict[str, set[str]]) -> list[str]:
    """Every import of a module from a higher layer of its own package."""
    out = []
    for module, deps in graph.items():
        pkg, mine = layer(module)
        for dep in deps:
            dep_pkg, theirs = layer(dep)
            if dep_pkg == pkg and theirs > mine:
                out.append(f'{module} -> {dep}')
    return sorted(out)


def test_every_module_has_a_layer_and_none_imports_upward():
    graph = import_graph()
    assert [m for m in graph if layer(m)[1] < 0] == []
    assert upward(graph) == []


def test_the_layer_check_sees_an_upward_import():
    assert layer('uav_wet.act.planner') == ('uav_wet', 2)
    assert layer('uav_wet_ros.wire.topics') == ('uav_wet_ros', 0)
    assert upward({'uav_wet.act.planner': {'uav_wet.marl.learner', 'uav_wet.sim.model'},
                   'uav_wet_ros.world_sim': {'uav_wet_ros.system.graph', 'uav_wet.cli'},
                   'uav_wet.marl.learner': {'uav_wet.act.evaluate'}}) == \
        ['uav_wet.act.planner -> uav_wet.marl.learner',
         'uav_wet_ros.world_sim -> uav_wet_ros.system.graph']


def test_few_modules_at_the_top_of_each_package():
    """The rest lives in folders by role (at most 8 modules in the core's top, 10 in the ROS
    package's: the nodes, one per entry point, and what every node shares)."""
    core = sorted(p.name for p in (SRC / 'uav_wet' / 'uav_wet').glob('*.py'))
    ros = sorted(p.name for p in (SRC / 'uav_wet_ros' / 'uav_wet_ros').glob('*.py'))
    assert len(core) <= 8, core
    assert len(ros) <= 10, ros


def test_the_core_never_imports_the_ros_package():
    """uav_wet knows nothing of uav_wet_ros (nor of the colcon install layout); the CLI names
    the ``up`` subcommand's module as a string, imported only when it runs."""
    graph = import_graph()
    core = {m: deps for m, deps in graph.items() if m.startswith('uav_wet.')}
    assert core and all(not d.startswith('uav_wet_ros') for deps in core.values() for d in deps)
    text = '\n'.join(p.read_text() for p in (SRC / 'uav_wet' / 'uav_wet').rglob('*.py'))
    assert "'install'" not in text and 'lib/uav_wet_ros' not in text
    assert 'import rclpy' not in text


def test_what_acts_never_imports_what_learns():
    """No module of uav_wet.act (nor the agent node) names torch or uav_wet.marl, at any
    depth of the file."""
    files = list((SRC / 'uav_wet' / 'uav_wet' / 'act').glob('*.py'))
    files.append(SRC / 'uav_wet_ros' / 'uav_wet_ros' / 'uav_agent.py')
    bad = {str(p.relative_to(SRC)): sorted(n for n in imported_names(p)
                                           if n.split('.')[0] == 'torch'
                                           or n.startswith('uav_wet.marl'))
           for p in files}
    assert {k: v for k, v in bad.items() if v} == {}


def test_argparse_only_in_the_cli():
    """Every subcommand's parser lives in uav_wet.cli (``up``'s and ``discovery-server``'s in
    the ROS package's ``system.up`` and ``system.discovery``, which the core may not import);
    libraries take values, not parsers."""
    users = sorted(str(p.relative_to(SRC)) for p in SRC.rglob('*.py')
                   if '/build/' not in str(p) and 'add_argument(' in p.read_text())
    allowed = [u for u in users if '/cli/' in u or u.endswith(('system/up.py',
                                                                'system/discovery.py'))]
    assert users == allowed


@pytest.mark.ros
def test_an_agent_process_with_learned_actors_never_imports_torch(tmp_path):
    """The agent node's module, an mlp and a choice actor loaded and acting, and the planner:
    torch is not among the process's modules."""
    import torch

    from uav_wet.marl.export import save_policy
    from uav_wet.marl.networks import Actor, hidden_sizes, ObsConfig
    from uav_wet.params import load_params

    repo = SRC.parents[1]
    test = load_params(repo / 'params' / 'paper_test.yaml')
    torch.manual_seed(0)
    obs = ObsConfig.from_params(test)
    mlp = save_policy(tmp_path / 'mlp', Actor(test.scenario.n_uavs, obs.dim, hidden_sizes(32, 2),
                                              test.scenario.max_speed),
                      obs, {'params_digest': test.digest(), 'method': 'test'})
    code = f"""
import json, sys
import numpy as np
import uav_wet_ros.uav_agent
from uav_wet.act.evaluate import evaluate
from uav_wet.act.policy_files import load_policy
from uav_wet.params import load_params
test = load_params({str(repo / 'params' / 'paper_test.yaml')!r})
kinds = []
for folder, params in (({str(mlp)!r}, test),
                       ({str(repo / 'policies' / 'paper_test')!r}, test)):
    policy = load_policy(folder, params)
    kinds.append(policy.kind)
    evaluate(params, policy, 1, 0)
evaluate(test, 'planner', 1, 0)
print(json.dumps({{'kinds': kinds, 'torch': sorted(m for m in sys.modules
                                                 if m.split('.')[0] == 'torch')}}))
"""
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert sorted(got['kinds']) == ['choice', 'mlp']
    assert got['torch'] == []
