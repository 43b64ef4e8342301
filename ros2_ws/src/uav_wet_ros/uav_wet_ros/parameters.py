"""Node parameters of the uav-wet nodes: the model's parameter-file groups, declared and checked
by the core, and the nodes' own typed parameters with descriptors, ranges and live updates.
"""
from __future__ import annotations

import array
from collections.abc import Callable
from dataclasses import fields
from functools import partial
import math
import sys
from typing import Any

import numpy as np
from rclpy.exceptions import ParameterException

from uav_wet.errors import UserError
from uav_wet.params import Params, params_from_dict


# -- model parameters (the params_file groups) ---------------------------------------------------
def _ros_default(value: Any) -> Any:
    return [float(v) for v in value] if isinstance(value, tuple) else value


def _plain(value: Any) -> Any:
    if isinstance(value, (array.array, np.ndarray)):
        return value.tolist()
    return value


# How every uav-wet node is built: rclpy declares each override (--params-file, -p) at once, so
# that the node's parameter list holds the misspelt ones too (rclpy has no public accessor for
# the overrides it did not declare); the declarations below re-declare each parameter of the
# node with its default and descriptor, keeping the given value. The parameter services are
# uav_wet_ros.node.serve_parameters's, not rclpy's own.
NODE_OPTIONS = {'automatically_declare_parameters_from_overrides': True,
                'start_parameter_services': False}


def _declare(node, name: str, default: Any, desc) -> Any:
    """Declare ``name`` with ``desc``, its override (if any) as the value."""
    if node.has_parameter(name):  # declared from its override when the node was built
        node.undeclare_parameter(name)
    return node.declare_parameter(name, default, desc)


def declare_model_params(node, node_groups: tuple[str, ...] = ()) -> Params:
    """Declare every key of :class:`~uav_wet.params.Params` as ``<group>.<key>`` and validate them.

    ``--ros-args --params-file F.yaml`` hands the nested groups over as dotted parameters
    (``scenario.n_uavs``). Each is declared with its default and dynamic typing, so that the core
    (``params_from_dict``) and not rcl checks the values and names what is wrong; dotted
    overrides that match no key (a misspelt key or group) are rejected the same way instead of
    being silently ignored (except in ``node_groups``, the node's own dotted parameters, such
    as the controller's ``train.*``). The node must be built with :data:`NODE_OPTIONS`.
    Raises :class:`~uav_wet.params.ParamError`.
    """
    from rcl_interfaces.msg import ParameterDescriptor
    values: dict[str, dict[str, Any]] = {}
    defaults = Params()
    for g in fields(Params):
        group = getattr(defaults, g.name)
        values[g.name] = {}
        for f in fields(group):
            name = f'{g.name}.{f.name}'
            desc = ParameterDescriptor(description=f'model parameter {name} (docs/model.md)',
                                       dynamic_typing=True, read_only=True)
            p = _declare(node, name, _ros_default(getattr(group, f.name)), desc)
            values[g.name][f.name] = _plain(p.value)
    model = {f'{g}.{k}' for g, keys in values.items() for k in keys}
    skip = ('qos_overrides.', *(f'{g}.' for g in node_groups))
    for name in node.list_parameters([], 0).names:  # what the overrides declared, all of it
        if '.' not in name or name.startswith(skip) or name in model:
            continue
        group, key = name.split('.', 1)
        values.setdefault(group, {})[key] = _plain(node.get_parameter(name).value)
    return params_from_dict(values)


INT_MAX = 2**63 - 1  # ROS 2 integer parameters are int64


def declare(node, name: str, default: Any, description: str, *, constraints: str = '',
            bounds: tuple[float, float] | None = None,
            check: Callable[[Any], str | None] | None = None,
            apply: Callable[[Any], None] | None = None) -> Any:
    """Declare one typed node parameter and return its value.

    Without ``apply`` the parameter is read-only (``ros2 param set`` is refused: its value is
    read once, at start). With ``apply`` it is live: a ``ros2 param set`` is validated by
    ``check`` (``None`` = valid, else the reason it is refused, which the CLI shows) and then
    ``apply(value)`` makes it take effect. ``check`` also validates the value given at start.
    Every number has ``bounds``, its inclusive range, finite: in the descriptor (``ros2 param
    describe`` shows it, rclpy refuses a value outside) and checked here too, so that NaN, an
    infinity, a subnormal float or a value outside is refused with the range, at start (``-p``,
    a parameter file) and live (``param set``, ``param load``) alike. ``constraints`` is the
    descriptor's ``additional_constraints`` (the range is added to it). Raises
    :class:`UserError` for a start value that is refused."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
    number = isinstance(default, (int, float)) and not isinstance(default, bool)
    if number:
        if bounds is None or not all(math.isfinite(b) for b in bounds) or bounds[0] > bounds[1]:
            raise TypeError(f'parameter {name}: a number needs finite bounds (low, high)')
        text = f'in [{bounds[0]:g}, {bounds[1]:g}]'
        constraints = f'{constraints}; {text}' if constraints else text
        check = _in_range(bounds, isinstance(default, float), check)
    desc = ParameterDescriptor(description=description, read_only=apply is None,
                               additional_constraints=constraints)
    if number and isinstance(default, int):
        desc.integer_range = [IntegerRange(from_value=int(bounds[0]), to_value=int(bounds[1]),
                                           step=1)]
    elif number:
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(bounds[0]), to_value=float(bounds[1]), step=0.0)]
    given = _override(node, name)  # before _declare undeclares it
    try:
        value = _declare(node, name, default, desc).value
    except (ParameterException, TypeError, ValueError) as exc:  # rclpy's range or type check
        reason = (check(given) if check is not None and given is not None else None) or \
            str(exc).splitlines()[0]
        raise UserError(f'parameter {name}: value {given!r} is not allowed; {reason}') from None
    if check is not None:
        reason = check(value)
        if reason is not None:
            raise UserError(f'parameter {name}: value {value!r} is not allowed; {reason}')
    if apply is not None:
        live = getattr(node, '_uav_wet_live', None)
        if live is None:
            live = node._uav_wet_live = {}
            node.add_on_set_parameters_callback(partial(_on_set_live, live))
        live[name] = (check, apply)
    return value


def _override(node, name: str) -> Any:
    """The value given for ``name`` at start (-p, a parameter file), or None."""
    try:
        return node.get_parameter(name).value if node.has_parameter(name) else None
    except Exception:  # noqa: BLE001
        return None


def _in_range(bounds: tuple[float, float], real: bool,
              then: Callable[[Any], str | None] | None) -> Callable[[Any], str | None]:
    """A check for a number in ``bounds`` (for ``real``: finite, not subnormal), then ``then``."""
    lo, hi = bounds

    def check(value: Any) -> str | None:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f'must be a number in [{lo:g}, {hi:g}]'
        if real and not math.isfinite(value):
            return f'must be a finite number in [{lo:g}, {hi:g}]'
        if real and value != 0.0 and abs(value) < sys.float_info.min:
            return f'{value!r} is subnormal; must be in [{lo:g}, {hi:g}]'
        if not lo <= value <= hi:
            return f'must be in [{lo:g}, {hi:g}]'
        return then(value) if then is not None else None
    return check


def _on_set_live(live: dict, parameters: list) -> Any:
    """The set-parameters callback of the live parameters: all valid, then all applied."""
    from rcl_interfaces.msg import SetParametersResult
    for p in parameters:
        check = live.get(p.name, (None, None))[0]
        reason = check(p.value) if check is not None else None
        if reason is not None:
            return SetParametersResult(successful=False,
                                       reason=f'{p.name}: {p.value!r} refused: {reason}')
    for p in parameters:
        if p.name in live:
            live[p.name][1](p.value)
    return SetParametersResult(successful=True)
