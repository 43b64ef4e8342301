"""``uav-wet <subcommand>``: one entry point for the project's tools.

Each subcommand lives in its own module exposing ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int``. Heavy imports (torch, matplotlib, rclpy-free ROS helpers) belong inside
``run`` so that building the parser stays fast.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from uav_wet.errors import UserError

# Module of each subcommand, in the order `uav-wet --help` lists them.
SUBCOMMANDS = {
    'replay': 'uav_wet.replay',
    'evaluate': 'uav_wet.evaluate',
    'bench': 'uav_wet.bench',
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='uav-wet', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', required=True, metavar='SUBCOMMAND')
    for name, module_name in SUBCOMMANDS.items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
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
