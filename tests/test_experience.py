"""The central controller's experience file (uav_wet.records.experience): records round-trip,
a torn tail, rotation into segments with retention, a refused scenario, bounded writer memory and
malformed headers as one-line errors."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from uav_wet.errors import UserError
from uav_wet.params import Params
from uav_wet.records.experience import ExperienceWriter, make_header, read_experience

REPO = Path(__file__).resolve().parents[1]
P = Params()


def record(params: Params, slot: int, run: int = 7, episode: int = 0) -> dict:
    u, m = params.scenario.n_uavs, params.obs_dim
    rng = np.random.default_rng(slot)
    return {'run': run, 'episode': episode, 'slot': slot, 'obs': rng.normal(size=(u, m)),
            'action': rng.normal(size=(u, 3)), 'reward': rng.normal(size=u),
            'next_obs': rng.normal(size=(u, m)), 'z': rng.random((u, u)),
            'next_z': rng.random((u, u)), 'terminated': 0.0, 'truncated': float(slot == 99),
            'substituted': np.zeros(u),
            'device_xy': rng.uniform(0, 200, (params.scenario.n_devices, 2))}


def test_experience_round_trip_and_torn_tail(tmp_path):
    path = tmp_path / 'x.uwx'
    w = ExperienceWriter(path, P)
    recs = [record(P, t) for t in range(5)]
    for r in recs:
        assert w.append(r)
    w.close()
    header, got = read_experience(path)
    assert header == dict(make_header(P), first_record=0)
    assert got['obs'].shape == (5, 2, 9) and got['z'].shape == (5, 2, 2)
    for name in ('obs', 'action', 'reward', 'next_obs', 'z', 'next_z', 'substituted',
                 'device_xy'):
        np.testing.assert_array_equal(got[name], np.stack([r[name] for r in recs]))
    np.testing.assert_array_equal(got['slot'], np.arange(5))

    with open(path, 'ab') as f:  # a crash in the middle of a record
        f.write(b'\0' * 100)
    assert read_experience(path)[1]['slot'].size == 5  # readers skip the torn tail
    w = ExperienceWriter(path, P)  # the writer cuts it off, knows what is there ...
    assert not w.append(recs[2])  # ... so a slot is never written twice
    assert w.append(record(P, 5))
    w.close()
    np.testing.assert_array_equal(read_experience(path)[1]['slot'], np.arange(6))


def test_experience_rotates_with_retention_and_reads_as_one(tmp_path):
    """Past ``segment_bytes`` the file becomes PATH.000001, ... and a new one
    begins; only the newest ``keep_segments`` stay, so the storage is bounded; readers read the
    segments and PATH as one sequence, with the global index of its first record; a reopened
    writer continues the numbering and still refuses a recent slot of a segment."""
    from uav_wet.records.experience import segments

    probe = ExperienceWriter(tmp_path / 'probe.uwx', P)
    empty, width = probe.size, probe.width
    probe.close()
    path = tmp_path / 'x.uwx'
    w = ExperienceWriter(path, P, segment_bytes=empty + 4 * width, keep_segments=2)
    for t in range(22):
        assert w.append(record(P, t))
    w.close()
    assert w.rotations == 5  # 4 records a file: 5 full ones, 2 records in PATH
    assert [p.name for p in segments(path)] == ['x.uwx.000004', 'x.uwx.000005']
    total = sum(p.stat().st_size for p in [*segments(path), path])
    assert total <= 3 * (empty + 4 * width)
    header, got = read_experience(path)
    assert header['first_record'] == 12
    np.testing.assert_array_equal(got['slot'], np.arange(12, 22))
    np.testing.assert_array_equal(got['obs'][0], record(P, 12)['obs'])

    w = ExperienceWriter(path, P, segment_bytes=empty + 4 * width, keep_segments=2)
    assert not w.append(record(P, 21)) and not w.append(record(P, 13))  # PATH's, a segment's
    for t in range(22, 25):
        assert w.append(record(P, t))
    w.close()
    assert [p.name for p in segments(path)] == ['x.uwx.000005', 'x.uwx.000006']
    header, got = read_experience(path)
    np.testing.assert_array_equal(got['slot'], np.arange(16, 25))
    assert header['first_record'] == 16
    (tmp_path / 'x.uwx.000006').unlink()  # a hole in the sequence is named
    with pytest.raises(UserError, match='a segment missing'):
        read_experience(path)
    with pytest.raises(UserError, match='must be >= 0'):
        ExperienceWriter(path, P, segment_bytes=-1)


def test_experience_refuses_another_scenario(tmp_path):
    path = tmp_path / 'x.uwx'
    ExperienceWriter(path, P).close()
    other = P.replace(scenario={'n_uavs': 3})
    with pytest.raises(UserError, match='another scenario'):
        ExperienceWriter(path, other)
    path.write_bytes(b'not an experience file')
    with pytest.raises(UserError, match='bad magic'):
        read_experience(path)


def test_experience_writer_memory_is_bounded(tmp_path, monkeypatch):
    """The writer remembers only the latest KEYS_KEPT slots (flat memory over a long run;
    a recent duplicate is still refused), also when it reopens a longer file."""
    from uav_wet.records import experience

    monkeypatch.setattr(experience, 'KEYS_KEPT', 4)
    path = tmp_path / 'x.uwx'
    w = ExperienceWriter(path, P)
    for t in range(10):
        assert w.append(record(P, t))
    assert len(w.recent) == 4 and not w.append(record(P, 8))
    w.close()
    w = ExperienceWriter(path, P)
    assert w.existing == 10 and w.recent.keys() == {(7, 0, t) for t in range(6, 10)}
    assert not w.append(record(P, 9)) and w.append(record(P, 10))
    w.close()
    assert read_experience(path)[1]['slot'].size == 11


def test_recent_keys_equal_a_set_of_the_latest_keys():
    """The writer's fixed-size key memory answers exactly as a set of the latest
    ``capacity`` keys, through collisions, wrap-around and deletions (random keys, seed 0),
    and allocates nothing after construction."""
    from collections import deque

    from uav_wet.records.experience import RecentKeys

    rng = np.random.default_rng(0)
    for capacity in (1, 3, 8, 50):
        recent, order = RecentKeys(capacity), deque()
        tables = recent.table.__array_interface__['data'][0], recent.ring.nbytes
        for _ in range(3000):
            key = tuple(int(v) for v in rng.integers(0, [3, 4, 3 * capacity]))
            assert (key in recent) == (key in order)
            assert recent.add(key) == (key not in order)
            if key not in order:
                order.append(key)
                if len(order) > capacity:
                    order.popleft()
            assert len(recent) == len(order)
        assert recent.keys() == set(order)
        assert (recent.table.__array_interface__['data'][0], recent.ring.nbytes) == tables


@pytest.mark.parametrize('case', ['huge header length', 'zero record size', 'not an object',
                                  'fields of the wrong kind'])
def test_malformed_experience_headers_are_one_line_errors(tmp_path, case):
    """Each ends in a UserError naming the file, for readers and the writer."""
    import json
    import struct

    from uav_wet.records.experience import MAGIC

    path = tmp_path / 'x.uwx'
    header = make_header(P)
    if case == 'huge header length':
        path.write_bytes(MAGIC + struct.pack('<Q', 1 << 40) + b'{}')
    else:
        header = {'zero record size': {**header, 'record_values': 0},
                  'not an object': [1, 2], 'fields of the wrong kind': {
                      **header, 'fields': [['run', 'x']]}}[case]
        text = json.dumps(header).encode()
        path.write_bytes(MAGIC + struct.pack('<Q', len(text)) + text)
    for read in (read_experience, lambda p: ExperienceWriter(p, P)):
        with pytest.raises(UserError, match=r"x\.uwx'") as exc:
            read(path)
        assert '\n' not in str(exc.value)


def _same(records: dict, written: list[dict]) -> None:
    assert len(records['slot']) == len(written)
    for name in ('slot', 'obs', 'action', 'reward', 'device_xy'):
        np.testing.assert_array_equal(records[name], np.stack([np.asarray(r[name], float)
                                                               for r in written]))


def test_short_writes_complete_a_record_and_a_failed_one_is_cut_off(tmp_path, monkeypatch):
    """write(2) may write part of a record: the writer writes on until the record is whole; a
    write that fails part-way leaves the file as it was before the record, nothing counted."""
    import errno
    import os

    from uav_wet.records import experience

    path = tmp_path / 'x.uwx'
    w = ExperienceWriter(path, P)
    real = os.write
    calls = {'n': 0, 'fail_after': None}

    def flaky(fd, data):
        calls['n'] += 1
        if calls['fail_after'] is not None and calls['n'] > calls['fail_after']:
            raise OSError(errno.ENOSPC, 'No space left on device')
        return real(fd, bytes(data)[:max(1, len(data) // 3)])  # a third at a time
    monkeypatch.setattr(experience.os, 'write', flaky)
    written = [record(P, t) for t in range(3)]
    for r in written:
        assert w.append(r)
    calls['n'], calls['fail_after'] = 0, 1  # the next record: one short write, then ENOSPC
    with pytest.raises(experience.WriteError, match='No space left'):
        w.append(record(P, 3))
    assert w.count == 3 and read_experience(path)[1]['slot'].tolist() == [0, 1, 2]
    calls['fail_after'] = None
    assert w.append(record(P, 3))  # space again: the slot is written, once
    written.append(record(P, 3))
    w.close()
    _same(read_experience(path)[1], written)


def test_a_full_disk_leaves_whole_records_and_writing_resumes(small_disk):
    """On a real tmpfs that fills up: every append that fails is one WriteError, the file only
    ever holds whole records (read back equal to what was written), and once space comes back
    the writer goes on from there."""
    import os

    from uav_wet.records.experience import WriteError

    disk = small_disk('96k')
    path = disk / 'x.uwx'
    w = ExperienceWriter(path, P)
    free = os.statvfs(disk).f_bavail * os.statvfs(disk).f_frsize
    (disk / 'filler').write_bytes(b'\0' * (free - 6 * w.width - w.width // 2))
    written, failed = [], 0
    for t in range(20):
        r = record(P, t)
        try:
            w.append(r)
            written.append(r)
        except WriteError:
            failed += 1
    assert 3 <= len(written) < 20 and failed == 20 - len(written)
    _same(read_experience(path)[1], written)
    (disk / 'filler').unlink()  # space again
    for t in range(20, 25):
        written.append(record(P, t))
        assert w.append(written[-1])
    w.close()
    _same(read_experience(path)[1], written)


def test_a_misaligned_file_is_a_one_line_error_and_a_torn_tail_is_named(tmp_path, caplog):
    path = tmp_path / 'x.uwx'
    w = ExperienceWriter(path, P)
    for t in range(3):
        w.append(record(P, t))
    w.close()
    with open(path, 'ab') as f:
        f.write(b'\x01' * 12)  # a torn record
    with caplog.at_level('WARNING', logger='uav_wet.records'):
        assert len(read_experience(path)[1]['slot']) == 3
    assert 'torn last record (12 bytes)' in caplog.text
    data = bytearray(path.read_bytes())
    w2 = ExperienceWriter(tmp_path / 'y.uwx', P)
    start = len(data) - 12 - 3 * w2.width
    w2.close()
    shifted = data[:start] + b'\x00' * 8 + data[start:-12]  # the records 8 bytes off
    (tmp_path / 'z.uwx').write_bytes(bytes(shifted))
    with pytest.raises(UserError, match='misaligned from record'):
        read_experience(tmp_path / 'z.uwx')
