"""``uav-wet <subcommand>``: one entry point for the project's tools.

Each subcommand lives in its own module exposing ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int``; only the module of the subcommand being run is imported (``--help`` imports
them all). Heavy imports (torch, matplotlib) belong inside ``run``.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from uav_wet.errors import UserError

# Module of each subcommand, in the order `uav-wet --help` lists them. `up` starts ROS 2
# processes and lives with them in the ROS package, which the core never imports: it is named
# here as a string and imported only when it runs (or for --help).
SUBCOMMANDS = {
    'demo': 'uav_wet.cli.demo',
    'evaluate': 'uav_wet.cli.evaluate',
    'bound': 'uav_wet.cli.bound',
    'train': 'uav_wet.cli.train',
    'report': 'uav_wet.cli.report',
    'plot': 'uav_wet.cli.plot',
    'replay': 'uav_wet.cli.replay',
    'sweep': 'uav_wet.cli.sweep',
    'up': 'uav_wet_ros.system.up',
    'discovery-server': 'uav_wet_ros.system.discovery',
    'bag': 'uav_wet.cli.bag',
    'bench': 'uav_wet.cli.bench',
}


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser; with ``only``, just that subcommand's module is imported."""
    parser = argparse.ArgumentParser(prog='uav-wet', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', required=True, metavar='SUBCOMMAND')
    for name, module_name in SUBCOMMANDS.items():
        if only is not None and name != only:
            continue
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser(argv[0] if argv and argv[0] in SUBCOMMANDS else None)
    args = parser.parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except UserError as exc:
        print(f'uav-wet {args.command}: error: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
