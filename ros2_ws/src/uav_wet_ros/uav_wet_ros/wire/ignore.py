"""Dropping a flooding process inside DDS: :class:`Ignorer` tells the node's Fast DDS participant
to ignore another participant (``DomainParticipant::ignore_participant``), after which Fast DDS
discards that participant's traffic where it receives it, before any reader, history or executor
of this node sees a sample; the participant also leaves this node's view of the graph.

Why: a reader that takes a forged sample and refuses it by origin (:mod:`uav_wet_ros.wire.trust`)
pays about what the flooder paid to send it (docs/performance.md, "Floods"), so one local
process that publishes as fast as it can denies a UAV its observations or its commands, and its
samples push the trusted publisher's out of the reader's keep-last history. Ignored, it reaches
no reader of this node again; its datagrams still reach the host, where Fast DDS drops them
(about a quarter of a core at 20k msg/s: docs/performance.md, "Floods").

rclpy and rmw do not expose that call; it is reached through ``rcl_node_get_rmw_handle``,
``rmw_fastrtps_cpp::get_domain_participant`` and the Fast DDS symbol (Fast DDS 3 on Kilted,
Fast DDS 2 on Jazzy), all loaded by rclpy already. Where any of it is missing (another RMW, or
other Fast DDS symbols) :class:`Ignorer` raises ``OSError`` and the caller goes on without it.
"""
from __future__ import annotations

import ctypes
from pathlib import Path
from typing import Any

# DomainParticipant::ignore_participant(InstanceHandle_t const&), Fast DDS 3 then Fast DDS 2
IGNORE_SYMBOLS = (
    '_ZN8eprosima7fastdds3dds17DomainParticipant18ignore_participantERKNS0_4rtps16InstanceHandle_tE',
    '_ZN8eprosima7fastdds3dds17DomainParticipant18ignore_participantERKNS_8fastrtps4rtps16Instance'
    'Handle_tE')
GET_PARTICIPANT = '_ZN16rmw_fastrtps_cpp22get_domain_participantEP10rmw_node_s'
PARTICIPANT_ENTITY = bytes((0x00, 0x00, 0x01, 0xC1))  # ENTITYID_RTPSParticipant


class _Handle(ctypes.Structure):  # InstanceHandle_t: the GUID's 16 bytes and "has been set"
    _fields_ = [('value', ctypes.c_uint8 * 16), ('has_been_set', ctypes.c_bool),
                ('pad', ctypes.c_uint8 * 7)]


def _loaded(prefixes: tuple[str, ...]) -> list[str]:
    """Paths of the shared libraries of this process whose file name starts with a prefix."""
    try:
        maps = Path('/proc/self/maps').read_text()
    except OSError:
        return []
    paths = {line.split()[-1] for line in maps.splitlines() if '/' in line}
    return sorted(p for p in paths if Path(p).name.startswith(prefixes))


class Ignorer:
    """``ignore(gid)``: make ``node``'s participant ignore the participant of the endpoint whose
    16-byte GUID is ``gid``; true where Fast DDS said it did."""

    def __init__(self, node: Any):
        rcl = ctypes.CDLL('librcl.so')
        rcl.rcl_node_get_rmw_handle.argtypes = [ctypes.c_void_p]
        rcl.rcl_node_get_rmw_handle.restype = ctypes.c_void_p
        found = None
        for path in _loaded(('librmw_fastrtps_cpp',)):
            lib = ctypes.CDLL(path)
            if hasattr(lib, GET_PARTICIPANT):
                found = getattr(lib, GET_PARTICIPANT)
                break
        if found is None:
            raise OSError('rmw_fastrtps_cpp is not the RMW of this process')
        found.argtypes, found.restype = [ctypes.c_void_p], ctypes.c_void_p
        self._ignore = None
        for path in _loaded(('libfastdds.so', 'libfastrtps.so')):
            lib = ctypes.CDLL(path)
            for name in IGNORE_SYMBOLS:
                if hasattr(lib, name):
                    self._ignore = getattr(lib, name)
                    break
            if self._ignore is not None:
                break
        if self._ignore is None:
            raise OSError('no DomainParticipant::ignore_participant in the loaded Fast DDS')
        self._ignore.argtypes = [ctypes.c_void_p, ctypes.POINTER(_Handle)]
        self._ignore.restype = ctypes.c_int32  # ReturnCode_t: 0 is RETCODE_OK
        with node.handle:
            rmw_node = rcl.rcl_node_get_rmw_handle(node.handle.pointer)
        self.participant = found(rmw_node) if rmw_node else None
        if not self.participant:
            raise OSError('the node has no Fast DDS participant')
        self.ignored: set[bytes] = set()

    def __call__(self, gid: bytes) -> bool:
        prefix = bytes(gid[:12])
        if len(prefix) != 12:
            return False
        if prefix in self.ignored:
            return True
        handle = _Handle()
        handle.value[:] = list(prefix + PARTICIPANT_ENTITY)
        handle.has_been_set = True
        if self._ignore(self.participant, ctypes.byref(handle)) != 0:
            return False
        self.ignored.add(prefix)
        return True
