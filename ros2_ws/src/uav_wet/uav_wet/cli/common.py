"""What several subcommands' parsers share: the words of ``--policy``, one-line integer checks
and the seeded episodes of evaluate and bound."""
from __future__ import annotations

from typing import Any

from uav_wet.act.baselines import BASELINES
from uav_wet.errors import UserError

POLICY_HELP = f'a trained policy (folder or file) or a baseline: {", ".join(BASELINES)}'


def int_arg(text: str, name: str, low: int) -> int:
    """``text`` as an integer >= ``low``, else a one-line error naming the flag."""
    try:
        value = int(text)
    except ValueError:
        raise UserError(f'{name} must be an integer >= {low}, got {text!r}') from None
    if value < low:
        raise UserError(f'{name} must be an integer >= {low}, got {value}')
    return value


def seeded_episodes(args: Any) -> tuple[Any, int, int]:
    """``(params, episodes, seed)`` of a command that runs seeded episodes (evaluate, bound):
    ``--params`` with its ``--param`` changes, ``--episodes`` >= 1, ``--seed`` >= 0; a
    ``--json`` that names a folder is refused."""
    from pathlib import Path

    from uav_wet.errors import UserError
    from uav_wet.params import load_params, override

    episodes = int_arg(args.episodes, '--episodes', 1)
    seed = int_arg(args.seed, '--seed', 0)
    params = override(load_params(args.params), args.param)
    if args.json is not None and Path(args.json).is_dir():
        raise UserError(f'--json {args.json!r} is a folder; give a file name')
    return params, episodes, seed
