"""Recorded runs: read a rosbag2 directory (``metadata.yaml`` + MCAP) written by ``uav-wet up
--bag`` (the ``recorder`` node) or by ``ros2 bag record -s mcap``, and turn one recorded episode
into the OUT.npz arrays of ``uav-wet replay``.

No rclpy here: the MCAP records are read with ``mcap`` (also a file cut short by SIGKILL, whose
complete chunks are recovered) and the CDR bytes decoded with ``rosbags``' type store.

An episode is the world's tagged ``global/observation`` (slots t = 0..T), ``global/action`` and
``global/reward`` (t = 0..T-1) of one ``(run, episode)``, its device map ``iot/positions`` and the
world's parameters ``world/params``. The states (positions, batteries, HoE) and rewards are taken
as recorded; what no topic carries (the harvested energy, the WET decision C_u, the penalty) is
recomputed by replaying the recorded actions with the model, and the replay must reproduce every
recorded state and reward bit for bit (else the bag and its parameters disagree: an error).
"""
from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
import re

import numpy as np

from uav_wet.errors import UserError
from uav_wet.params import Params, params_from_yaml

TAG = 3  # [run, episode, slot] in front of the world's tagged arrays (docs/interfaces.md)
GLOBAL = ('global/observation', 'global/action', 'global/reward')
UAV_TOPIC = re.compile(r'^(.*)/uav(\d+)/[^/]+$')  # <sim namespace>/uav<k>/<name>


def _typestore():
    from rosbags.typesys import get_typestore, Stores
    return get_typestore(Stores.ROS2_KILTED)


def mcap_file(path: str | Path) -> Path:
    """The MCAP file of bag directory ``path`` (or ``path`` itself, an .mcap file)."""
    p = Path(path)
    if p.is_file() and p.suffix == '.mcap':
        return p
    if not p.is_dir():
        raise UserError(f'bag {str(p)!r}: no such directory (a rosbag2 directory with an .mcap '
                        'file)')
    files = sorted(p.glob('*.mcap'))
    if not files:
        raise UserError(f'bag {str(p)!r}: no .mcap file in it (only MCAP bags are read; '
                        'record with uav-wet up --bag or ros2 bag record -s mcap)')
    if len(files) > 1:
        raise UserError(f'bag {str(p)!r}: {len(files)} .mcap files; split bags are not read')
    return files[0]


@dataclass
class Topic:
    name: str
    msgtype: str
    count: int = 0


@dataclass
class Scan:
    """What one pass over a bag saw; ``complete`` is false for a file without its end (a
    recorder killed by SIGKILL), whose complete records were read anyway."""

    topics: dict[str, Topic] = field(default_factory=dict)
    start_ns: int | None = None
    end_ns: int | None = None
    complete: bool = True
    problem: str = ''


def messages(path: str | Path, scan: Scan | None = None,
             topics: set[str] | None = None) -> Iterator[tuple[str, str, int, bytes]]:
    """``(topic, msgtype, log_time_ns, cdr_bytes)`` of every message (of ``topics``, if given)
    in file order; ``scan``, if given, collects the topics, counts, times and completeness."""
    from mcap.reader import NonSeekingReader

    scan = scan if scan is not None else Scan()
    file = mcap_file(path)
    with open(file, 'rb') as stream:
        reader = NonSeekingReader(stream)
        it = reader.iter_messages(log_time_order=False)  # as written: a cut file streams too
        while True:
            try:
                schema, channel, msg = next(it)
            except StopIteration:
                return
            except Exception as exc:  # a file cut short: what came before it stands
                scan.complete = False
                scan.problem = f'{type(exc).__name__}: {exc}'.strip()
                return
            name = schema.name if schema is not None else ''
            t = scan.topics.get(channel.topic)
            if t is None:
                t = scan.topics[channel.topic] = Topic(channel.topic, name)
            t.count += 1
            when = msg.log_time
            scan.start_ns = when if scan.start_ns is None else min(scan.start_ns, when)
            scan.end_ns = when if scan.end_ns is None else max(scan.end_ns, when)
            if topics is None or channel.topic in topics:
                yield channel.topic, name, when, msg.data


def _tagged(ts, data: bytes, topic: str) -> tuple[tuple[int, int, int], np.ndarray] | None:
    msg = ts.deserialize_cdr(data, 'std_msgs/msg/Float64MultiArray')
    values = np.asarray(msg.data, dtype=np.float64)
    if msg.layout.data_offset != TAG or values.size < TAG:
        return None
    head = values[:TAG]
    if not np.isfinite(head).all():
        return None
    return (int(head[0]), int(head[1]), int(head[2])), values[TAG:]


@dataclass
class Recorded:
    """The world's records of a bag, by simulator namespace ('' or '/sim0', ...)."""

    params: dict[str, str] = field(default_factory=dict)  # namespace -> parameter YAML
    digest: dict[str, str] = field(default_factory=dict)
    positions: dict[tuple[str, int, int], np.ndarray] = field(default_factory=dict)
    # (namespace, run, episode) -> topic -> slot -> payload
    episodes: dict = field(default_factory=lambda: defaultdict(lambda: defaultdict(dict)))
    scan: Scan = field(default_factory=Scan)


def read_world(path: str | Path) -> Recorded:
    """The world records of every simulator namespace in bag ``path``."""
    ts = _typestore()
    rec = Recorded()
    for topic, msgtype, _, data in messages(path, rec.scan):
        ns, _, name = topic.rpartition('/')
        ns, _, group = ns.rpartition('/')
        rel = f'{group}/{name}'
        try:
            if rel == 'world/params':
                rec.params[ns] = ts.deserialize_cdr(data, 'std_msgs/msg/String').data
            elif rel == 'world/params_digest':
                rec.digest[ns] = ts.deserialize_cdr(data, 'std_msgs/msg/String').data
            elif rel in GLOBAL or rel == 'iot/positions':
                got = _tagged(ts, data, topic)
                if got is None:
                    continue
                (run, episode, slot), values = got
                if rel == 'iot/positions':
                    rec.positions[(ns, run, episode)] = values.reshape(-1, 2)
                else:
                    # a latched sample delivered twice (reconnect) is the same sample: keep one
                    rec.episodes[(ns, run, episode)][rel].setdefault(slot, values)
        except Exception as exc:  # noqa: BLE001 - a message of a foreign type on our topic name
            raise UserError(f'bag {str(path)!r}: {topic} ({msgtype}) does not decode: '
                            f'{exc}') from None
    return rec


def episode_keys(rec: Recorded, params: dict[str, Params]) -> list[tuple[str, int, int]]:
    """The complete episodes (every slot recorded), in the order they were recorded."""
    out = []
    for key, topics in rec.episodes.items():
        p = params.get(key[0])
        if p is None:
            continue
        t = p.scenario.n_slots
        if (len(topics['global/observation']) == t + 1 and len(topics['global/action']) == t
                and len(topics['global/reward']) == t and key in rec.positions):
            out.append(key)
    return out


def _stack(slots: dict[int, np.ndarray], n: int, shape: tuple[int, ...], what: str
           ) -> np.ndarray:
    try:
        return np.stack([slots[t].reshape(shape) for t in range(n)])
    except (KeyError, ValueError):
        raise UserError(f'{what}: a slot is missing or has the wrong size (expected {n} '
                        f'arrays of shape {shape})') from None


def episode_record(path: str | Path, episode: int = 0, sim: str | None = None,
                   params: Params | None = None) -> tuple[Params, dict[str, np.ndarray]]:
    """Recorded episode number ``episode`` (0 = the first complete one) of simulator namespace
    ``sim`` ('' for ``uav-wet up``, '/sim0' .. for ``up --train``; default: any) as the OUT.npz
    arrays of ``uav-wet replay`` plus ``device_xy`` (I, 2). ``params`` replaces the recorded
    parameters (their digest must match the recorded one)."""
    from uav_wet.sim.model import InitialCondition, ObsLayout
    from uav_wet.sim.replay import replay

    rec = read_world(path)
    where = f'bag {str(path)!r}'
    known = {ns: params_from_yaml(text, f'{where}: {ns}/world/params')
             for ns, text in rec.params.items()}
    if params is not None:
        for ns, digest in rec.digest.items():
            if digest != params.digest():
                raise UserError(f'{where}: the given parameters are not those of the recorded '
                                f'world {ns or "/"} (parameter digest {params.digest()[:12]} vs '
                                f'recorded {digest[:12]})')
        known = {ns: params for ns, _, _ in rec.episodes}
    keys = [k for k in episode_keys(rec, known) if sim is None or k[0] == sim]
    if not keys:
        seen = sorted({k[0] or '/' for k in rec.episodes})
        missing = sorted({k[0] or '/' for k in rec.episodes} - {ns or '/' for ns in known})
        why = (f'no world/params for {missing} (give --params)' if missing else
               'every recorded episode has slots missing')
        raise UserError(f'{where}: no complete episode{f" of {sim}" if sim else ""} '
                        f'(simulators seen: {seen or "none"}; {why})')
    if not 0 <= episode < len(keys):
        raise UserError(f'{where}: --episode {episode} is not allowed: it has {len(keys)} '
                        f'complete episode(s), 0..{len(keys) - 1}')
    key = keys[episode]
    p = known[key[0]]
    s = p.scenario
    u, i, t = s.n_uavs, s.n_devices, s.n_slots
    lay = ObsLayout(i)
    got = rec.episodes[key]
    name = f'{where} {key[0] or "/"} run {key[1]} episode {key[2]}'
    obs = _stack(got['global/observation'], t + 1, (u, lay.dim), f'{name}: global/observation')
    act = _stack(got['global/action'], t, (u, 4), f'{name}: global/action')
    reward = _stack(got['global/reward'], t, (u,), f'{name}: global/reward')
    device_xy = rec.positions[key]
    if device_xy.shape != (i, 2):
        raise UserError(f'{name}: iot/positions has {device_xy.shape[0]} devices, the '
                        f'parameters {i}')
    init = InitialCondition(obs[0, :, lay.xy], device_xy, obs[0, 0, lay.device_battery])
    out = replay(p, init, act[:, :, :3])
    recorded = {'uav_xy': obs[:, :, lay.xy], 'uav_battery': obs[:, :, lay.uav_battery],
                'device_battery': obs[:, 0, lay.device_battery], 'hoe': obs[:, 0, lay.hoe],
                'reward': reward}
    for k, v in recorded.items():
        if not np.array_equal(out[k], v):
            slot = int(np.flatnonzero((out[k] != v).reshape(len(v), -1).any(axis=1))[0])
            raise UserError(f'{name}: replaying the recorded actions does not give the '
                            f'recorded {k} (first at slot {slot}): the bag and its parameters '
                            'disagree')
    out['device_xy'] = device_xy
    return p, out


def recorded_uavs(topics: list[str], known: dict[str, Params]) -> list[dict]:
    """The UAVs of a bag: every UAV of each simulator whose parameters it holds, and any other
    that a ``<sim>/uav<k>/...`` topic names; each as its simulator namespace ('/' for
    ``uav-wet up``), index k and namespace (``/uav0``, ``/sim0/uav0``), in that order."""
    found = {(ns, k) for ns, p in known.items() for k in range(p.scenario.n_uavs)}
    for name in topics:
        if (m := UAV_TOPIC.match(name)) is not None:
            found.add((m.group(1), int(m.group(2))))
    return [{'sim': ns or '/', 'uav': k, 'namespace': f'{ns}/uav{k}'}
            for ns, k in sorted(found)]


def info(path: str | Path) -> dict:
    """Topics (type, count), time span, UAVs (:func:`recorded_uavs`) and the recorded episodes
    of bag ``path``."""
    rec = read_world(path)
    scan = rec.scan
    known = {ns: params_from_yaml(text, f'bag {path}') for ns, text in rec.params.items()}
    complete = set(episode_keys(rec, known))
    episodes = [{'sim': ns or '/', 'run': run, 'episode': ep,
                 'slots': len(topics['global/action']), 'complete': (ns, run, ep) in complete}
                for (ns, run, ep), topics in rec.episodes.items()]
    span = (scan.end_ns - scan.start_ns) / 1e9 if scan.start_ns is not None else 0.0
    return {'path': str(path), 'file': str(mcap_file(path)),
            'complete_file': scan.complete, 'problem': scan.problem,
            'metadata': (Path(path) / 'metadata.yaml').exists(),
            'messages': sum(t.count for t in scan.topics.values()),
            'start_s': (scan.start_ns or 0) / 1e9, 'duration_s': span,
            'topics': [{'name': t.name, 'type': t.msgtype, 'count': t.count}
                       for t in sorted(scan.topics.values(), key=lambda t: t.name)],
            'uavs': recorded_uavs(list(scan.topics), known),
            'episodes': episodes}
