"""``uav-wet train``: one training run (:func:`uav_wet.marl.train.train`) from a recipe, one flag
per setting of :class:`uav_wet.marl.settings.Args` (in its four groups) and ``--set`` items,
read by :func:`uav_wet.marl.settings.settings_from` like every other front door."""
from __future__ import annotations

import argparse
from dataclasses import fields
import json
import shlex
import sys
from typing import Any

from uav_wet.marl.settings import Args, field_help, field_types, GROUPS, parse_items, settings_from

HELP = 'Train MAGRL or an ablation (magrl-hoe, magrl-g, magrl-hoe-g) on a scenario.'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``--recipe``, ``--set`` and one flag per setting (``--batch-size`` for ``batch_size``),
    grouped as the settings are. Flags default to "not given" so that a recipe's values survive
    them; each help names the default."""
    helps, types = field_help(), field_types()
    parser.add_argument('--recipe', dest='recipe', default=None, metavar='NAME',
                        help='named settings: recipes/NAME.yaml or a YAML file (see '
                             '`ls recipes`); flags given besides it override it')
    parser.add_argument('--set', dest='set_items', action='append', default=[],
                        metavar='KEY=VALUE', help='override one setting (repeatable), e.g. '
                                                  '--set episodes=400')
    for title, group in GROUPS.items():
        g = parser.add_argument_group(f'settings: {title}')
        for f in fields(group):
            if f.name == 'recipe':
                continue
            flag = '--' + f.name.replace('_', '-')
            text = f'{helps.get(f.name, "")} (default: {f.default})'.replace('%', '%%')
            if types[f.name] is bool:
                g.add_argument(flag, dest=f.name, action=argparse.BooleanOptionalAction,
                               default=None, help=text)
            else:
                g.add_argument(flag, dest=f.name, type=types[f.name], default=None,
                               metavar=f.name.upper(), help=text)


def settings_of(ns: argparse.Namespace) -> Args:
    """The settings of parsed ``uav-wet train`` flags: defaults, the recipe, the flags given,
    then the ``--set`` items."""
    given: dict[str, Any] = {f.name: getattr(ns, f.name) for f in fields(Args)
                             if f.name != 'recipe' and getattr(ns, f.name, None) is not None}
    given.update(parse_items(getattr(ns, 'set_items', []) or [], '--set'))
    return settings_from(getattr(ns, 'recipe', None), given, 'uav-wet train')


def run(ns: argparse.Namespace) -> int:
    from uav_wet.marl.train import train

    summary = train(settings_of(ns), command=shlex.join(['uav-wet', *sys.argv[1:]]))
    print(json.dumps(summary, indent=2))
    return 0
