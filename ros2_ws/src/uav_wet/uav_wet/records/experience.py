"""The experience file of the central controller: one fixed-size record per slot, append-only.

No ROS in here, so trainers read it with numpy alone (:func:`read_experience`).

Layout (all little-endian)::

    bytes 0..7     magic b'UWEXP001'
    bytes 8..15    uint64 H, length of the JSON header in bytes (padded with spaces to 8k)
    bytes 16..     the JSON header: format, version, n_uavs, n_devices, obs_dim, fields,
                   record_values, params_digest, params (every model parameter)
    then           records of ``record_values`` float64 each, the fields in header order

Fields of a record (the experience tuple (o, a, r, o', Z, Z') of slot ``slot``, eqs. 12-13):

=============== ========= ===================================================================
field           shape     meaning
=============== ========= ===================================================================
run             ()        id of the world process that produced it
episode         ()        episode number within that run (world seed + episode = its draw)
slot            ()        t
obs             (U, M)    o[t], the UAVs' local states s_u = [x, y, H_1..H_I, B_1..B_I, B_u]
action          (U, 3)    a[t] as applied by the world: [speed m/s, heading rad, wet_raw]
reward          (U,)      r_u[t], eq. (9)
next_obs        (U, M)    o[t+1]
z               (U, U)    Z[t] similarity matrix of o[t], eq. (12)
next_z          (U, U)    Z[t+1]
terminated      ()        always 0 (the episode only ends by its time limit)
truncated       ()        1 for the last slot t = T-1 (bootstrap through it)
substituted     (U,)      1 where the world applied the safe action (no valid command in time)
device_xy       (I, 2)    the episode's device positions, m (the learned actor's input)
=============== ========= ===================================================================

Version 2 added ``device_xy`` (so that a trainer needs nothing but this file); version-1 files
are refused by the writer (another header) and read by :func:`read_experience` as they are.

Whole records or none: the writer appends each record on a file opened in append mode, writing
on until every byte of it is written; a write that fails part-way (a full disk) is cut off
again, so the file holds only whole records, the record is not counted and the writer raises
:class:`WriteError` (the central controller logs it in one line, counts it and goes on or
stops, by its parameter ``on_write_error``). Records go to the page cache with each write and
to the disk (``fsync``) at every rotation and at close: a process that dies loses nothing it
wrote, a machine that loses power may lose the records of its last seconds. A crash can leave
at most one partial record at the end: readers ignore it and say so in one line (a warning of
the ``uav_wet.records`` logger), and the writer cuts it off before appending again. Records
whose (run, episode, slot) are not whole numbers (a misaligned file) are a one-line error. A
reopened file must have the same header (scenario and fields); a slot (run, episode, slot)
among the latest :data:`KEYS_KEPT` written is not written twice. A malformed header (length,
JSON, fields, record size) is a one-line error naming the file.

Rotation (``segment_bytes``, ``keep_segments`` of :class:`ExperienceWriter`): once the file
``PATH`` holds ``segment_bytes`` it is renamed ``PATH.000001`` (then ``.000002``, ...) and a new
``PATH`` begins; only the newest ``keep_segments`` renamed ones are kept (0: all). Each file's
header says the global index of its first record (``first_record``; 0 when absent), so readers
(:func:`read_experience`) read the segments and ``PATH`` as one sequence and know where it
starts once old segments are gone.
"""
from __future__ import annotations

import errno
import json
import logging
import os
from pathlib import Path
import struct
from typing import Any

import numpy as np

from uav_wet.errors import UserError
from uav_wet.params import Params

MAGIC = b'UWEXP001'
FORMAT = 'uav-wet experience'
VERSION = 2


def record_fields(n_uavs: int, obs_dim: int) -> list[tuple[str, tuple[int, ...]]]:
    """``(name, shape)`` of every field of a record, in file order."""
    u, m = n_uavs, obs_dim
    i = (m - 3) // 2
    return [('run', ()), ('episode', ()), ('slot', ()), ('obs', (u, m)), ('action', (u, 3)),
            ('reward', (u,)), ('next_obs', (u, m)), ('z', (u, u)), ('next_z', (u, u)),
            ('terminated', ()), ('truncated', ()), ('substituted', (u,)),
            ('device_xy', (i, 2))]


def make_header(params: Params) -> dict[str, Any]:
    s = params.scenario
    flds = record_fields(s.n_uavs, params.obs_dim)
    return {'format': FORMAT, 'version': VERSION, 'n_uavs': s.n_uavs, 'n_devices': s.n_devices,
            'obs_dim': params.obs_dim, 'fields': [[n, list(sh)] for n, sh in flds],
            'record_values': int(sum(int(np.prod(sh)) for _, sh in flds)),
            'params_digest': params.digest(), 'params': params.to_dict()}


def _encode_header(header: dict[str, Any]) -> bytes:
    text = json.dumps(header, sort_keys=True).encode()
    text += b' ' * (-len(text) % 8)
    return MAGIC + struct.pack('<Q', len(text)) + text


MAX_HEADER = 1 << 26  # 64 MiB: a header (JSON of the parameters) is a few kB


def _read_header(f, path: Path) -> tuple[dict[str, Any], int]:
    """The header of an open experience file and where its records start; anything malformed
    (magic, length, JSON, fields) is a one-line :class:`UserError` naming the file."""
    head = f.read(16)
    if len(head) < 16 or head[:8] != MAGIC:
        raise UserError(f'{str(path)!r} is not a uav-wet experience file (bad magic)')
    (n,) = struct.unpack('<Q', head[8:])
    size = os.fstat(f.fileno()).st_size
    if n > min(MAX_HEADER, size - 16):
        raise UserError(f'{str(path)!r}: header length {n} exceeds the file ({size} bytes) '
                        f'or {MAX_HEADER} bytes')
    raw = f.read(n)
    if len(raw) != n:
        raise UserError(f'{str(path)!r}: truncated header')
    try:
        header = json.loads(raw)
    except ValueError:
        raise UserError(f'{str(path)!r}: unreadable header') from None
    problem = _header_problem(header)
    if problem:
        raise UserError(f'{str(path)!r}: bad header ({problem})')
    return header, 16 + n


def _header_problem(header: Any) -> str | None:
    """What is wrong with a decoded header, or None."""
    if not isinstance(header, dict) or header.get('format') != FORMAT:
        return f'format {FORMAT!r} expected'
    fields, values = header.get('fields'), header.get('record_values')
    try:
        sizes = [int(np.prod([int(d) for d in shape])) for name, shape in fields
                 if isinstance(name, str)]
        if len(sizes) != len(fields) or any(d < 0 for _, shape in fields for d in shape):
            raise ValueError
    except (TypeError, ValueError):
        return 'fields must be [name, shape] pairs'
    if not isinstance(values, int) or values <= 0 or values != sum(sizes):
        return f'record_values {values!r} is not the positive sum of the field sizes'
    names = [name for name, _ in fields]
    if names[:3] != ['run', 'episode', 'slot']:
        return 'the first fields must be run, episode, slot'
    return None


def segments(path: str | Path) -> list[Path]:
    """The rotated segments of experience file ``path`` (``PATH.000001``, ...), oldest first."""
    path = Path(path)
    found = [(int(p.name[len(path.name) + 1:]), p) for p in path.parent.glob(path.name + '.*')
             if p.name[len(path.name) + 1:].isdigit()]
    return [p for _, p in sorted(found)]


LOG = logging.getLogger('uav_wet.records')


class WriteError(UserError):
    """A record could not be written (the file holds whole records only; nothing counted)."""

    def __init__(self, message: str, errno_: int | None = None):
        super().__init__(message)
        self.errno = errno_


def _read_one(path: Path) -> tuple[dict[str, Any], np.ndarray]:
    with open(path, 'rb') as f:
        header, start = _read_header(f, path)
        body = f.read()
    values = header['record_values']
    n = len(body) // (8 * values)
    if len(body) != n * 8 * values:
        LOG.warning('experience file %s: a torn last record (%d bytes) ignored', path,
                    len(body) - n * 8 * values)
    data = np.frombuffer(body[:n * 8 * values], dtype='<f8').reshape(n, values)
    tags = data[:, :3]  # run, episode, slot: whole numbers in every aligned record
    bad = np.flatnonzero(~(np.isfinite(tags) & (tags == np.round(tags)) & (tags >= 0)).all(1))
    if bad.size:
        raise UserError(f'experience file {str(path)!r} is misaligned from record {bad[0]} on '
                        f'(its run, episode, slot are {tags[bad[0]].tolist()}): not a file '
                        'of whole records')
    return header, data


def read_experience(path: str | Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The header and every complete record as arrays ``name -> (N, *shape)`` float64, of the
    rotated segments of ``path`` and ``path`` itself in order; ``header['first_record']`` is the
    global index of the first record returned (segments deleted by retention before it)."""
    path = Path(path)
    files = [*segments(path), *([path] if path.exists() else [])]  # PATH: absent mid-rotation
    if not files:
        raise UserError(f'experience file {str(path)!r} does not exist')
    parts, header, first = [], None, None
    for p in files:
        h, data = _read_one(p)
        if header is not None and (h['fields'], h['record_values']) != (
                header['fields'], header['record_values']):
            raise UserError(f'{str(p)!r}: other fields than the segments before it')
        header = h
        start = int(h.get('first_record', 0))
        if first is None:
            first = start
        elif start != first + sum(len(d) for d in parts):
            raise UserError(f'{str(p)!r}: its first record is {start}, but the segments before '
                            f'it end at {first + sum(len(d) for d in parts)} (a segment missing '
                            'in between)')
        parts.append(data)
    header = dict(header, first_record=first)
    data = np.concatenate(parts) if len(parts) > 1 else parts[0]
    n = len(data)
    out, col = {}, 0
    for name, shape in header['fields']:
        size = int(np.prod(shape))
        out[name] = data[:, col:col + size].reshape((n, *shape)).copy()
        col += size
    return header, out


KEYS_KEPT = 1 << 16  # the latest slots a writer remembers to refuse a duplicate


class RecentKeys:
    """The latest ``capacity`` keys (run, episode, slot) seen, in memory allocated (and touched)
    once: a ring of the keys and a linear-probing table of ring positions at load <= 1/4, with
    backward-shift deletion of the key that falls out of the ring. A set and a deque of tuples
    grew the controller by ~190 B per key until full (+12 MiB, the soak's first 8 minutes)."""

    def __init__(self, capacity: int):
        if capacity < 1:
            raise ValueError(f'RecentKeys capacity {capacity} must be >= 1')
        self.capacity = capacity
        self.ring = np.full((capacity, 3), -1, np.int64)
        self.home = np.full(capacity, -1, np.int32)  # each ring entry's home slot in the table
        self.table = np.full(1 << (4 * capacity - 1).bit_length(), -1, np.int32)
        self.mask = len(self.table) - 1
        self.n = 0  # keys added so far; the next goes to ring[n % capacity]

    def __len__(self) -> int:
        return min(self.n, self.capacity)

    def _find(self, key: tuple[int, int, int], h: int) -> int:
        """The table slot holding ``key``, or the empty slot where it would go (as ~slot)."""
        table, ring, mask = self.table, self.ring, self.mask
        i = h & mask
        while True:
            at = int(table[i])
            if at < 0:
                return ~i
            r = ring[at]
            if int(r[0]) == key[0] and int(r[1]) == key[1] and int(r[2]) == key[2]:
                return i
            i = (i + 1) & mask

    def __contains__(self, key: tuple[int, int, int]) -> bool:
        return self._find(key, hash(key)) >= 0

    def add(self, key: tuple[int, int, int]) -> bool:
        """Remember ``key`` (the oldest falls out once full); ``False`` if already there."""
        h = hash(key)
        i = self._find(key, h)
        if i >= 0:
            return False
        pos = self.n % self.capacity
        if self.n >= self.capacity:
            self._delete(pos)
            i = self._find(key, h)  # the deletion may have moved the empty slot
        self.ring[pos] = key
        self.home[pos] = h & self.mask
        self.table[~i] = pos
        self.n += 1
        return True

    def _delete(self, pos: int) -> None:
        table, home, mask = self.table, self.home, self.mask
        i = int(home[pos])
        while int(table[i]) != pos:
            i = (i + 1) & mask
        j = i
        while True:  # shift back the entries whose probe passed the freed slot
            j = (j + 1) & mask
            at = int(table[j])
            if at < 0:
                break
            k = int(home[at])
            if (i < j and i < k <= j) or (i > j and (k > i or k <= j)):
                continue  # its home lies after the hole: it stays
            table[i] = at
            i = j
        table[i] = -1

    def keys(self) -> set[tuple[int, int, int]]:
        """The keys held (for tests and inspection)."""
        rows = self.ring[:len(self)]
        return {(int(r), int(e), int(s)) for r, e, s in rows}


class ExperienceWriter:
    """Appends records to an experience file (created with its header when new). A slot
    (run, episode, slot) already among the latest :data:`KEYS_KEPT` is not written again:
    duplicates come from re-deliveries of recent slots (the worlds' latched backlog, a restarted
    controller); remembering every slot ever written grew the controller by ~160 B per record,
    so the writer keeps a fixed-size :class:`RecentKeys`."""

    def __init__(self, path: str | Path, params: Params, segment_bytes: int = 0,
                 keep_segments: int = 0):
        if segment_bytes < 0 or keep_segments < 0:
            raise UserError(f'experience rotation: segment_bytes {segment_bytes} and '
                            f'keep_segments {keep_segments} must be >= 0 (0: no rotation, keep '
                            'all)')
        self.path = Path(path)
        self.segment_bytes, self.keep_segments = segment_bytes, keep_segments
        self.fd = -1
        self.count = 0
        self.rotations = 0
        self.header = make_header(params)
        self.first = 0  # global index of the first record of the file PATH
        self.fields = [(n, tuple(sh)) for n, sh in self.header['fields']]
        self.width = 8 * self.header['record_values']
        self.recent = RecentKeys(KEYS_KEPT)
        self.existing = 0  # records in the file when it was opened
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            if self.path.exists() and self.path.stat().st_size > 0:
                self._reopen()
            else:
                self._start(self._next_first())
            self.fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
        except OSError as exc:
            raise UserError(f'cannot write experience file {str(self.path)!r}: '
                            f'{exc.strerror}') from None
        self.size = self.path.stat().st_size

    def _records(self, path: Path) -> tuple[dict[str, Any], int, int]:
        """``(header, where the records start, whole records)`` of one file."""
        with open(path, 'rb') as f:
            header, start = _read_header(f, path)
            return header, start, (os.fstat(f.fileno()).st_size - start) // self.width

    def _next_first(self) -> int:
        """The global index after the newest rotated segment (0 without one)."""
        old = segments(self.path)
        if not old:
            return 0
        header, _, n = self._records(old[-1])
        return int(header.get('first_record', 0)) + n

    def _start(self, first: int) -> None:
        self.first = first
        with open(self.path, 'wb') as f:
            f.write(_encode_header(dict(self.header, first_record=first)))

    def _rotate(self) -> None:
        """PATH becomes the next segment, a new PATH begins; old segments beyond the
        retention are deleted."""
        os.fsync(self.fd)
        os.close(self.fd)
        self.fd = -1
        old = segments(self.path)
        number = int(old[-1].name.rsplit('.', 1)[1]) + 1 if old else 1
        n = self._records(self.path)[2]
        os.replace(self.path, self.path.with_name(f'{self.path.name}.{number:06d}'))
        self._start(self.first + n)
        self.fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
        self.size = self.path.stat().st_size
        self.rotations += 1
        if self.keep_segments:
            for gone in segments(self.path)[:-self.keep_segments]:
                gone.unlink()

    def _reopen(self) -> None:
        with open(self.path, 'rb') as f:
            old, start = _read_header(f, self.path)
        mine = {k: v for k, v in self.header.items() if k != 'params'}
        theirs = {k: old.get(k) for k in mine}
        self.first = int(old.get('first_record', 0))
        if theirs != mine:
            raise UserError(f'experience file {str(self.path)!r} was written for another '
                            f'scenario or format (params digest {old.get("params_digest")}, '
                            f'this one {self.header["params_digest"]}); choose another '
                            'experience_path')
        size = self.path.stat().st_size
        whole = start + (size - start) // self.width * self.width
        if whole != size:  # a record torn by a crash: cut it off so the next ones stay aligned
            os.truncate(self.path, whole)
        self.existing = (whole - start) // self.width
        tails, want = [], KEYS_KEPT  # the keys of the latest records only, newest file first
        for p in [self.path, *reversed(segments(self.path))]:
            _, first, n = self._records(p)
            kept = min(n, want)
            with open(p, 'rb') as f:
                f.seek(first + (n - kept) * self.width)
                values = self.width // 8
                tails.append(np.fromfile(f, '<f8', kept * values).reshape(kept, values)[:, :3])
            want -= kept
            if not want:
                break
        for r, e, s in np.concatenate(tails[::-1]):
            self.recent.add((int(r), int(e), int(s)))

    def append(self, rec: dict[str, Any]) -> bool:
        """Write one record (a dict of the fields); ``False`` if that slot is among the
        latest written."""
        key = (int(rec['run']), int(rec['episode']), int(rec['slot']))
        if key in self.recent:
            return False
        parts = []
        for name, shape in self.fields:
            a = np.asarray(rec[name], dtype='<f8')
            if a.shape != shape:
                raise ValueError(f'experience field {name} has shape {a.shape}, expected {shape}')
            parts.append(a.ravel())
        if self.segment_bytes and self.size >= self.segment_bytes:
            try:
                self._rotate()
            except OSError as exc:
                raise WriteError(f'experience file {str(self.path)!r}: rotation failed '
                                  f'({exc.strerror or exc})', exc.errno) from None
        self._write_whole(np.concatenate(parts).tobytes())
        self.size += self.width
        self.recent.add(key)
        self.count += 1
        return True

    def _write_whole(self, data: bytes) -> None:
        """Append ``data`` whole (write until every byte is written); if a write fails
        part-way, cut the file back to its size before and raise :class:`WriteError`."""
        view, done = memoryview(data), 0
        try:
            while done < len(data):
                n = os.write(self.fd, view[done:])
                if n <= 0:
                    raise OSError(errno.EIO, 'write wrote nothing')
                done += n
        except OSError as exc:
            if done:
                try:
                    os.ftruncate(self.fd, self.size)  # the record's first bytes go again
                except OSError:
                    pass
            raise WriteError(f'experience file {str(self.path)!r}: a record not written '
                              f'({exc.strerror or exc}); the file holds whole records only',
                              exc.errno) from None

    def close(self) -> None:
        if self.fd >= 0:
            os.fsync(self.fd)
            os.close(self.fd)
            self.fd = -1
