"""The checks of what training writes, at load: a policy's weights (finite floats, and the
SHA-256 of its tensors that ``policy.json`` records as ``tensors_sha256``) and a checkpoint's
bytes (the SHA-256 in ``checkpoint.pt.sha256`` beside it)."""
from __future__ import annotations

from collections.abc import Callable
import json
from pathlib import Path
from typing import Any

import numpy as np

from uav_wet.errors import UserError

CHECKSUM = 'tensors_sha256'  # policy.json key: the digest of the weights it goes with


def tensors_digest(arrays: dict[str, np.ndarray]) -> str:
    """SHA-256 over every tensor (name, dtype, shape, bytes; in name order): what a policy's
    ``tensors_sha256`` records, so that corrupted weight bytes are found at load."""
    import hashlib
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f'{name}\0{a.dtype.str}\0{a.shape}\0'.encode())
        h.update(a.tobytes())
    return h.hexdigest()


def non_finite(arrays: dict[str, np.ndarray]) -> list[str]:
    """The names of the arrays that are not floats or hold a non-finite value, sorted."""
    return sorted(k for k, v in arrays.items()
                  if not np.issubdtype(v.dtype, np.floating) or not np.isfinite(v).all())


def check_tensors(config: dict[str, Any], arrays: dict[str, np.ndarray], where: str) -> None:
    """Refuse (``UserError`` naming ``where``) weights that are not finite floats, or that do
    not match the config's ``tensors_sha256`` (policies written before it have none)."""
    bad = non_finite(arrays)
    if bad:
        raise UserError(f'policy weights {where!r}: non-finite or non-float values in '
                        f'{", ".join(bad[:3])}{" ..." if len(bad) > 3 else ""}')
    want = config.get(CHECKSUM)
    if want is not None and tensors_digest(arrays) != want:
        raise UserError(f'policy weights {where!r} do not match their {CHECKSUM} (corrupted, '
                        'or not the weights of this policy.json)')


# -- whole files (checkpoint.pt) ------------------------------------------------------------------
def file_digest(path: str | Path) -> str:
    """SHA-256 of a file's bytes."""
    import hashlib
    with open(path, 'rb') as f:
        return hashlib.file_digest(f, 'sha256').hexdigest()


def digest_path(path: str | Path) -> Path:
    """The file beside ``path`` that holds its digests (``checkpoint.pt.sha256``)."""
    return Path(f'{path}.sha256')


def write_with_digest(path: str | Path, write: Callable[[str], None]) -> None:
    """Write ``path`` atomically (``write(tmp)``, then a rename) and record its digest beside
    it. The record is written first and holds the new digest and the one before, so that a
    crash between the two renames leaves a pair that still checks."""
    from uav_wet.fileio import atomic_write
    path = Path(path)

    def record(tmp: str) -> None:
        new = file_digest(tmp)
        old = file_digest(path) if path.exists() else None
        atomic_write(digest_path(path), lambda p: Path(p).write_text(
            json.dumps({'sha256': [d for d in (new, old) if d]}) + '\n'))
    atomic_write(path, write, before_replace=record)


def check_file_digest(path: str | Path) -> None:
    """Refuse (one-line ``UserError`` naming the file) a file whose bytes match none of the
    digests recorded beside it; a file with no record (written before them) passes."""
    record = digest_path(path)
    if not record.exists():
        return
    try:
        known = json.loads(record.read_text())['sha256']
    except (OSError, ValueError, KeyError, TypeError):
        raise UserError(f'{str(record)!r} is unreadable; delete it to load {str(path)!r} '
                        'unchecked') from None
    if file_digest(path) not in known:
        raise UserError(f'{str(path)!r} does not match its recorded SHA-256 ({record.name}): '
                        'the file is corrupted')
