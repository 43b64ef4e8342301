"""Run under the Python of the ROS 2 launch tools (``ros2``'s interpreter) by
``test_ros_cli.py::test_launch_files_and_up_start_the_same_graph``.

Reads JSON ``{"launch": FILE, "arguments": {...}, "up": {Config fields}}`` on stdin, evaluates
the launch file as ``ros2 launch`` would (arguments, opaque functions, each ``launch_ros`` Node's
substitutions, the parameter files it writes), and prints one JSON object with the processes the
launch file starts and those ``uav-wet up`` starts from the same arguments, each as executable,
node name, namespace and the effective parameters (every parameter file read, ``-p`` on top).
"""
from __future__ import annotations

import json
from pathlib import Path
import runpy
import sys

from launch import LaunchContext
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch_ros.actions import Node
import yaml


class _Loader(yaml.SafeLoader):
    """launch_ros writes list parameters as ``!!python/tuple`` (rcl reads them as arrays)."""


_Loader.add_constructor('tag:yaml.org,2002:python/tuple',
                        lambda loader, node: loader.construct_sequence(node))


def flatten(tree: dict, prefix: str = '') -> dict:
    out = {}
    for k, v in tree.items():
        if isinstance(v, dict):
            out.update(flatten(v, f'{prefix}{k}.'))
        else:
            out[f'{prefix}{k}'] = v
    return out


def file_parameters(path: str, node: str) -> dict:
    """What a ROS 2 parameter file gives node ``node`` (full name): its ``/**`` and own keys."""
    doc = yaml.load(Path(path).read_text(), Loader=_Loader) or {}
    out = {}
    for key, body in doc.items():
        if key in ('/**', node, node.lstrip('/')):
            out.update(flatten(body.get('ros__parameters', {})))
    return out


def from_launch(path: str, arguments: dict[str, str]) -> list[dict]:
    ctx = LaunchContext()
    ctx.launch_configurations.update(arguments)
    found = []

    def visit(entities) -> None:
        for e in entities:
            if isinstance(e, DeclareLaunchArgument):
                e.execute(ctx)  # the default where the argument is not given
            elif isinstance(e, OpaqueFunction):
                visit(e.execute(ctx) or [])
            elif isinstance(e, Node):
                e._perform_substitutions(ctx)  # what Node.execute does before the process starts
                ns = e.expanded_node_namespace
                ns = '' if ns in ('/', Node.UNSPECIFIED_NODE_NAMESPACE) else ns
                full = f'{ns}/{e.node_name.rsplit("/", 1)[-1]}'
                params = {}
                for arg, is_file in e._Node__expanded_parameter_arguments:
                    if is_file:
                        params.update(file_parameters(arg, full))
                    else:
                        name, _, text = arg.partition(':=')
                        params[name] = yaml.safe_load(text)
                found.append({'executable': e.node_executable, 'name': full.rsplit('/', 1)[-1],
                              'namespace': ns,
                              'parameters': params})
            else:
                visit(getattr(e, 'entities', []) or [])

    visit(runpy.run_path(path)['generate_launch_description']().entities)
    return found


def from_up(cfg: dict) -> list[dict]:
    from uav_wet_ros.system.up import commands, Config

    found = []
    for cmd in commands(Config(**cfg)).values():
        exe, rest = Path(cmd[0]).name, cmd[2:]
        name, ns, params = exe, '', {}
        for flag, value in zip(rest[::2], rest[1::2]):
            if flag == '-r' and value.startswith('__node:='):
                name = value.split(':=', 1)[1]
            elif flag == '-r' and value.startswith('__ns:='):
                ns = value.split(':=', 1)[1]
            elif flag == '--params-file':
                params.update(file_parameters(value, f'{ns}/{name}'))
            elif flag == '-p':
                key, _, text = value.partition(':=')
                params[key] = yaml.safe_load(text)
            else:
                raise SystemExit(f'unexpected argument {flag} {value}')
        found.append({'executable': exe, 'name': name, 'namespace': ns, 'parameters': params})
    return found


if __name__ == '__main__':
    job = json.load(sys.stdin)
    json.dump({'launch': from_launch(job['launch'], job['arguments']),
               'up': from_up(job['up'])}, sys.stdout)
