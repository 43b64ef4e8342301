"""The checks of a policy's weights at load: finite floats, and the SHA-256 of its tensors
that ``policy.json`` records (``tensors_sha256``, written by every policy writer)."""
from __future__ import annotations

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


def check_tensors(config: dict[str, Any], arrays: dict[str, np.ndarray], where: str) -> None:
    """Refuse (``UserError`` naming ``where``) weights that are not finite floats, or that do
    not match the config's ``tensors_sha256`` (policies written before it have none)."""
    bad = sorted(k for k, v in arrays.items()
                 if not np.issubdtype(v.dtype, np.floating) or not np.isfinite(v).all())
    if bad:
        raise UserError(f'policy weights {where!r}: non-finite or non-float values in '
                        f'{", ".join(bad[:3])}{" ..." if len(bad) > 3 else ""}')
    want = config.get(CHECKSUM)
    if want is not None and tensors_digest(arrays) != want:
        raise UserError(f'policy weights {where!r} do not match their {CHECKSUM} (corrupted, '
                        'or not the weights of this policy.json)')
