"""The code's layout: no import circle between the project's modules (function-level imports
included: a circle there still ties the two modules' designs together)."""
from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / 'ros2_ws' / 'src'
PACKAGES = ('uav_wet/uav_wet', 'uav_wet_ros/uav_wet_ros')


def import_graph() -> dict[str, set[str]]:
    files = {}
    for pkg in PACKAGES:
        root = SRC / pkg
        for path in root.rglob('*.py'):
            parts = path.relative_to(root.parent).with_suffix('').parts
            files['.'.join(parts[:-1] if parts[-1] == '__init__' else parts)] = path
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
    assert {'uav_wet.evaluate', 'uav_wet.marl.learner', 'uav_wet_ros.world_sim'} <= graph.keys()
    assert circles(graph) == []


MAX_LINES = 400


def test_no_module_over_400_lines():
    """Rooms with one job each: no source module (launch files included) over 400 lines."""
    sizes = {str(p.relative_to(SRC)): len(p.read_text().splitlines())
             for p in SRC.rglob('*.py') if '/build/' not in str(p)}
    assert len(sizes) > 40
    assert {p: n for p, n in sizes.items() if n > MAX_LINES} == {}


def test_the_core_never_imports_the_ros_package():
    """uav_wet knows nothing of uav_wet_ros (nor of the colcon install layout); the CLI names
    the ROS subcommands' modules as strings, imported only when they run."""
    graph = import_graph()
    core = {m: deps for m, deps in graph.items() if m.startswith('uav_wet.')}
    assert core and all(not d.startswith('uav_wet_ros') for deps in core.values() for d in deps)
    text = '\n'.join(p.read_text() for p in (SRC / 'uav_wet' / 'uav_wet').rglob('*.py'))
    assert "'install'" not in text and 'lib/uav_wet_ros' not in text
