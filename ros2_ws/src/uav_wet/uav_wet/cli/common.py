"""What several subcommands' parsers share: the words of ``--policy`` and one-line integer
checks."""
from __future__ import annotations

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
