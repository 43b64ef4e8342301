"""Scenario parameters: the ROS 2 parameter-file YAML validated once into frozen dataclasses.

Group and key names, units and defaults follow ``docs/model.md`` (preset A). A file may
leave keys out (the defaults apply); an unknown group or key, a wrong type or an invalid value
raises :class:`ParamError` naming the key, the value and what is allowed.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields
import hashlib
import json
import math
from pathlib import Path
from typing import Any, get_type_hints

import yaml

from uav_wet.errors import UserError


class ParamError(UserError):
    """A parameter file or value that cannot be used; the message names key, value, allowed."""


def _tuple(*values: float) -> Any:
    return field(default=tuple(values))


@dataclass(frozen=True)
class Scenario:
    """Sizes, geometry and timing."""

    n_uavs: int = 2  # U (paper: 2 test, 4 training)
    n_devices: int = 3  # I (paper: 3 test, 6 training)
    n_slots: int = 100  # T (paper test stage)
    area: tuple[float, float] = _tuple(200.0, 200.0)  # [W_max, L_max] m
    altitude: float = 5.0  # h_fix m (paper table)
    slot_length: float = 7.0  # theta s (inferred from the reported end energies, docs/model.md)
    max_speed: float = 20.0  # V_max m/s (assumed)


@dataclass(frozen=True)
class Channel:
    """Air-to-ground channel, eq. (1)."""

    tx_power: float = 1.0  # P_u W
    ref_gain_db: float = -10.0  # G_0 dB at 1 m (assumed, docs/model.md)
    pathloss_exp_los: float = 3.0  # alpha_L
    pathloss_exp_nlos: float = 5.0  # alpha_N
    los_a: float = 12.08  # a (Al-Hourani dense urban)
    los_b: float = 0.11  # b


_CURVE_DBM = tuple(float(v) for v in range(-10, 8))
_CURVE_EFF = (.0340, .1156, .2128, .3095, .3946, .4617, .5083, .5346, .5435, .5395, .5280,
              .5147, .5049, .5027, .5103, .5275, .5506, .5722)


@dataclass(frozen=True)
class Harvester:
    """Non-linear energy harvester, eq. (4): DC out = efficiency(p) * p between the datapoints."""

    sensitivity_dbm: float = -10.0  # P_sen
    saturation_dbm: float = 7.0  # P_sat
    curve_dbm: tuple[float, ...] = _CURVE_DBM  # datapoints of f, dBm (PowerCast P2110B-like)
    curve_efficiency: tuple[float, ...] = _CURVE_EFF  # RF-to-DC efficiency at each datapoint


@dataclass(frozen=True)
class Propulsion:
    """Rotary-wing propulsion power, eq. (2) (Zeng, Xu, Zhang 2019, Table I)."""

    blade_profile_power: float = 79.86  # P_a W
    induced_power: float = 88.63  # P_b W
    tip_speed: float = 120.0  # V_tip m/s
    induced_velocity: float = 4.03  # e_0 m/s
    fuselage_drag_ratio: float = 0.6  # f_0
    rotor_solidity: float = 0.05  # e_1
    air_density: float = 1.225  # rho kg/m^3
    rotor_disc_area: float = 0.503  # A m^2


@dataclass(frozen=True)
class Energy:
    """Batteries (UAV in W*s, device in mW*s) and the HoE constants, eqs. (3), (6), (7)."""

    uav_battery_max: float = 140000.0  # B_u^max W*s
    uav_battery_min: float = 20000.0  # B_u^min W*s
    device_threshold: float = 10.0  # B^thr mW*s
    device_battery_max: float = 20.0  # B_i^max mW*s (assumed)
    device_initial_range: tuple[float, float] = _tuple(2.0, 5.0)  # B_i[0] ~ U[lo, hi] mW*s
    expected_energy: float = 0.0  # E^exp mW*s; 0 means B^thr / T
    initial_hoe: float = 1.0  # H_i[0] (assumed)


@dataclass(frozen=True)
class Reward:
    """Reward (9)-(11) weights and the similarity matrix (12)."""

    min_separation: float = 5.0  # d_min m
    similarity_rho2: float = 100.0  # varrho^2 m^2
    xi0: float = 0.25
    xi1: float = 1.0
    xi2: float = 1e-5
    use_hoe: bool = True  # false: the MAGRL-HoE reward


@dataclass(frozen=True)
class Rules:
    """Switches where the paper is ambiguous (docs/model.md); the first value is the default."""

    unsatisfied_set: str = 'end_of_slot'  # or start_of_slot
    penalty: str = 'team'  # or self
    boundary: str = 'clip'  # or stay
    collision_check: str = 'after_move'  # or before_move
    wet_position: str = 'before_move'  # or after_move


@dataclass(frozen=True)
class Dynamics:
    """Demand that changes, a documented extension (docs/model.md, "Demand that changes"): off,
    the paper's model, in which a device only gains energy. On, every device consumes energy in
    every slot at its own rate, drawn per episode and never observed, plus occasional bursts,
    so that a satisfied device falls below B^thr again."""

    enabled: bool = False  # false: the paper's static devices (every other key ignored)
    consumption_range: tuple[float, float] = _tuple(0.0, 0.0)  # rate ~ U[lo, hi] mW*s per slot
    burst_probability: float = 0.0  # chance per device and slot of a burst
    burst_energy: tuple[float, float] = _tuple(0.0, 0.0)  # a burst's energy ~ U[lo, hi] mW*s


_CHOICES = {
    ('rules', 'unsatisfied_set'): ('end_of_slot', 'start_of_slot'),
    ('rules', 'penalty'): ('team', 'self'),
    ('rules', 'boundary'): ('clip', 'stay'),
    ('rules', 'collision_check'): ('after_move', 'before_move'),
    ('rules', 'wet_position'): ('before_move', 'after_move'),
}


@dataclass(frozen=True)
class Params:
    """Every constant of the system model, grouped as in the YAML file."""

    scenario: Scenario = field(default_factory=Scenario)
    channel: Channel = field(default_factory=Channel)
    harvester: Harvester = field(default_factory=Harvester)
    propulsion: Propulsion = field(default_factory=Propulsion)
    energy: Energy = field(default_factory=Energy)
    reward: Reward = field(default_factory=Reward)
    rules: Rules = field(default_factory=Rules)
    dynamics: Dynamics = field(default_factory=Dynamics)

    @property
    def obs_dim(self) -> int:
        """M = 2I + 3, the length of a UAV's local state."""
        return 2 * self.scenario.n_devices + 3

    @property
    def expected_energy(self) -> float:
        """E^exp in mW*s: ``energy.expected_energy`` or B^thr / T when that is 0 (eq. 7)."""
        e = self.energy.expected_energy
        return e if e > 0 else self.energy.device_threshold / self.scenario.n_slots

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Plain nested dict (lists for tuples), the inverse of :func:`params_from_dict`."""
        out: dict[str, dict[str, Any]] = {}
        for g in fields(self):
            grp = getattr(self, g.name)
            out[g.name] = {f.name: (list(v) if isinstance(v := getattr(grp, f.name), tuple)
                                    else v) for f in fields(grp)}
        return out

    def digest(self) -> str:
        """Stable SHA-256 (hex, 16 chars) of every value: identifies the scenario of a policy.
        The ``dynamics`` group counts only where it differs from its default (off), so that a
        static scenario keeps the digest it had before the group existed."""
        d = self.to_dict()
        if self.dynamics == Dynamics():
            del d['dynamics']
        blob = json.dumps(d, sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:16]

    def replace(self, **groups: dict[str, Any]) -> Params:
        """A copy with some keys changed, validated: ``p.replace(scenario={'n_slots': 50})``."""
        d = self.to_dict()
        for g, kv in groups.items():
            if g not in d:
                raise ParamError(f'unknown parameter group {g!r}; allowed: {", ".join(d)}')
            d[g].update(kv)
        return params_from_dict(d)


def _convert(key: str, value: Any, typ: Any) -> Any:
    """Check one value against its annotated type; ints are accepted where floats are."""
    def bad(allowed: str) -> ParamError:
        return ParamError(f'parameter {key}: value {value!r} is not allowed; expected {allowed}')

    if typ is bool:
        if not isinstance(value, bool):
            raise bad('true or false')
        return value
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad('an integer')
        return value
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad('a number')
        if not math.isfinite(value):
            raise bad('a finite number')
        return float(value)
    if typ is str:
        if not isinstance(value, str):
            raise bad('a string')
        return value
    origin = getattr(typ, '__origin__', None)
    if origin is tuple:
        args = typ.__args__
        if not isinstance(value, (list, tuple)):
            raise bad('a list of numbers')
        if len(args) == 2 and args[1] is Ellipsis:
            n = None
        else:
            n = len(args)
        if n is not None and len(value) != n:
            raise bad(f'a list of {n} numbers')
        return tuple(_convert(key, v, float) for v in value)
    raise TypeError(f'unsupported annotation {typ!r} for {key}')  # a bug, not user input


def params_from_dict(data: dict[str, Any]) -> Params:
    """Validate a nested dict ``{group: {key: value}}`` into :class:`Params`."""
    if not isinstance(data, dict):
        raise ParamError(f'parameters must be a mapping of groups, got {type(data).__name__}')
    hints = get_type_hints(Params)
    groups = {}
    for gname, gvalue in data.items():
        if gname not in hints:
            raise ParamError(f'unknown parameter group {gname!r}; allowed: '
                             f'{", ".join(f.name for f in fields(Params))}')
        gcls = hints[gname]
        if not isinstance(gvalue, dict):
            raise ParamError(f'parameter group {gname}: expected a mapping, got {gvalue!r}')
        ghints = get_type_hints(gcls)
        kwargs = {}
        for k, v in gvalue.items():
            if k not in ghints:
                raise ParamError(f'unknown parameter {gname}.{k}; allowed in {gname}: '
                                 f'{", ".join(f.name for f in fields(gcls))}')
            kwargs[k] = _convert(f'{gname}.{k}', v, ghints[k])
        groups[gname] = gcls(**kwargs)
    params = Params(**groups)
    _check(params)
    return params


def _check(p: Params) -> None:
    """Value checks beyond types; each error names the key, the value and what is allowed."""
    def need(ok: bool, key: str, value: Any, allowed: str) -> None:
        if not ok:
            raise ParamError(f'parameter {key}: value {value!r} is not allowed; {allowed}')

    for (g, k), allowed in _CHOICES.items():
        v = getattr(getattr(p, g), k)
        need(v in allowed, f'{g}.{k}', v, f'allowed: {", ".join(allowed)}')
    s = p.scenario
    need(s.n_uavs >= 1, 'scenario.n_uavs', s.n_uavs, 'must be >= 1')
    need(s.n_devices >= 1, 'scenario.n_devices', s.n_devices, 'must be >= 1')
    need(s.n_slots >= 1, 'scenario.n_slots', s.n_slots, 'must be >= 1')
    need(all(a > 0 for a in s.area), 'scenario.area', list(s.area), 'both sides must be > 0 m')
    need(s.altitude > 0, 'scenario.altitude', s.altitude, 'must be > 0 m')
    need(s.slot_length > 0, 'scenario.slot_length', s.slot_length, 'must be > 0 s')
    need(s.max_speed >= 0, 'scenario.max_speed', s.max_speed, 'must be >= 0 m/s')
    c = p.channel
    need(c.tx_power >= 0, 'channel.tx_power', c.tx_power, 'must be >= 0 W')
    need(c.pathloss_exp_los > 0, 'channel.pathloss_exp_los', c.pathloss_exp_los, 'must be > 0')
    need(c.pathloss_exp_nlos > 0, 'channel.pathloss_exp_nlos', c.pathloss_exp_nlos, 'must be > 0')
    need(c.los_a > 0, 'channel.los_a', c.los_a, 'must be > 0')
    need(c.los_b > 0, 'channel.los_b', c.los_b, 'must be > 0')
    h = p.harvester
    need(h.saturation_dbm > h.sensitivity_dbm, 'harvester.saturation_dbm', h.saturation_dbm,
         f'must be above harvester.sensitivity_dbm ({h.sensitivity_dbm})')
    need(len(h.curve_dbm) >= 2, 'harvester.curve_dbm', list(h.curve_dbm),
         'needs at least 2 datapoints')
    need(len(h.curve_efficiency) == len(h.curve_dbm), 'harvester.curve_efficiency',
         list(h.curve_efficiency), f'needs one value per curve_dbm point ({len(h.curve_dbm)})')
    need(all(b > a for a, b in zip(h.curve_dbm, h.curve_dbm[1:])), 'harvester.curve_dbm',
         list(h.curve_dbm), 'must be strictly increasing')
    need(h.curve_dbm[0] <= h.sensitivity_dbm and h.curve_dbm[-1] >= h.saturation_dbm,
         'harvester.curve_dbm', list(h.curve_dbm),
         f'must cover [sensitivity_dbm, saturation_dbm] = [{h.sensitivity_dbm}, '
         f'{h.saturation_dbm}]')
    need(all(0 < e <= 1 for e in h.curve_efficiency), 'harvester.curve_efficiency',
         list(h.curve_efficiency), 'each efficiency must be in (0, 1]')
    for f_ in fields(p.propulsion):
        v = getattr(p.propulsion, f_.name)
        need(v > 0, f'propulsion.{f_.name}', v, 'must be > 0')
    e = p.energy
    need(e.uav_battery_max > 0, 'energy.uav_battery_max', e.uav_battery_max, 'must be > 0 W*s')
    need(0 <= e.uav_battery_min <= e.uav_battery_max, 'energy.uav_battery_min',
         e.uav_battery_min, f'must be in [0, energy.uav_battery_max = {e.uav_battery_max}]')
    need(e.device_threshold > 0, 'energy.device_threshold', e.device_threshold,
         'must be > 0 mW*s')
    need(e.device_battery_max >= e.device_threshold, 'energy.device_battery_max',
         e.device_battery_max, f'must be >= energy.device_threshold ({e.device_threshold})')
    lo, hi = e.device_initial_range
    need(0 <= lo <= hi <= e.device_battery_max, 'energy.device_initial_range', [lo, hi],
         f'needs 0 <= low <= high <= energy.device_battery_max ({e.device_battery_max})')
    need(e.expected_energy >= 0, 'energy.expected_energy', e.expected_energy,
         'must be >= 0 (0 means B^thr / T)')
    need(e.initial_hoe >= 0, 'energy.initial_hoe', e.initial_hoe, 'must be >= 0')
    r = p.reward
    need(r.min_separation >= 0, 'reward.min_separation', r.min_separation, 'must be >= 0 m')
    need(r.similarity_rho2 > 0, 'reward.similarity_rho2', r.similarity_rho2, 'must be > 0 m^2')
    for k in ('xi0', 'xi1', 'xi2'):
        need(getattr(r, k) >= 0, f'reward.{k}', getattr(r, k), 'must be >= 0')
    d = p.dynamics
    for key in ('consumption_range', 'burst_energy'):
        lo, hi = getattr(d, key)
        need(0 <= lo <= hi <= e.device_battery_max, f'dynamics.{key}', [lo, hi],
             f'needs 0 <= low <= high <= energy.device_battery_max ({e.device_battery_max}) '
             'mW*s')
    need(0 <= d.burst_probability <= 1, 'dynamics.burst_probability', d.burst_probability,
         'must be in [0, 1]')


def load_params(path: str | Path) -> Params:
    """Read a ROS 2 parameter file (``/**: ros__parameters: {group: {...}}``) and validate it.

    A plain ``{group: {...}}`` mapping is accepted too. Raises :class:`ParamError` with a one-line
    message for a missing file, malformed YAML or any invalid key or value.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ParamError(f'cannot read parameter file {str(path)!r}: {exc.strerror}') from None
    return params_from_yaml(text, f'parameter file {str(path)!r}', str(path))


def params_from_yaml(text: str, what: str, where: str | None = None) -> Params:
    """:class:`Params` from parameter-file YAML ``text`` (as :func:`load_params` reads a file;
    also the world's ``world/params`` in a recorded bag); errors name ``what`` (malformed YAML)
    or ``where`` (an invalid key or value; default ``what``)."""
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        line = f' at line {mark.line + 1}' if mark is not None else ''
        raise ParamError(f'{what} is not valid YAML{line}') from None
    if doc is None:
        doc = {}
    if not isinstance(doc, dict):
        raise ParamError(f'{what}: expected a mapping at the top level')
    if len(doc) == 1 and isinstance(next(iter(doc.values())), dict) and \
            'ros__parameters' in next(iter(doc.values())):
        doc = next(iter(doc.values()))['ros__parameters'] or {}
    try:
        return params_from_dict(doc)
    except ParamError as exc:
        raise ParamError(f'{where or what}: {exc}') from None


def override(params: Params, items: list[str]) -> Params:
    """``params`` with ``GROUP.KEY=VALUE`` items applied (VALUE in YAML: ``6``, ``[300, 300]``,
    ``false``), validated like a parameter file (``uav-wet evaluate --param``)."""
    changes: dict[str, dict[str, Any]] = {}
    for item in items:
        key, sep, text = item.partition('=')
        group, dot, name = key.strip().partition('.')
        if not sep or not dot or not name:
            raise ParamError(f'--param {item!r}: expected GROUP.KEY=VALUE, e.g. '
                             'scenario.n_devices=6')
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError:
            raise ParamError(f'--param {item!r}: {text!r} is not a YAML value') from None
        changes.setdefault(group, {})[name] = value
    return params.replace(**changes) if changes else params


def dump_params(params: Params) -> str:
    """The parameters as a ROS 2 parameter-file YAML string."""
    return yaml.safe_dump({'/**': {'ros__parameters': params.to_dict()}}, sort_keys=False)


__all__ = ['Channel', 'Dynamics', 'Energy', 'Harvester', 'ParamError', 'Params', 'Propulsion',
           'Reward', 'Rules', 'Scenario', 'dump_params', 'load_params', 'params_from_dict',
           'params_from_yaml']
