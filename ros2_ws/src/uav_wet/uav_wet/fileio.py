"""Atomic file writes: every file uav-wet writes for others to read (episodes, JSON results,
policies, checkpoints, weight versions, node statistics) goes through :func:`atomic_write`."""
from __future__ import annotations

from collections.abc import Callable
import json
import os
from pathlib import Path
import tempfile
from typing import Any

from uav_wet.errors import UserError


def atomic_write(path: str | Path, write: Callable[[str], None], mode: int | None = None,
                 before_replace: Callable[[str], None] | None = None) -> Path:
    """Write ``path`` by calling ``write(tmp)`` on a temporary file in the same folder and then
    renaming it over ``path``, so that a reader never sees a partial file and a crash leaves the
    old one. ``mode`` sets the permissions (the temporary file's are 0600); ``before_replace``
    (tmp) runs between the write and the rename. Creates the folder."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f'.{path.name}.', suffix='.tmp')
    os.close(fd)
    try:
        write(tmp)
        if mode is not None:
            os.chmod(tmp, mode)
        if before_replace is not None:
            before_replace(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_json(path: str | Path, data: object, indent: int | None = 1) -> Path:
    """``data`` as JSON (and a newline) at ``path``, atomically (:func:`atomic_write`, 0644)."""
    def write(tmp: str) -> None:
        with open(tmp, 'w') as f:
            json.dump(data, f, indent=indent)
            f.write('\n')
    return atomic_write(path, write, 0o644)


def save_json(path: str | Path, data: Any) -> None:
    """:func:`write_json`, a failure to write as a one-line :class:`UserError` (for commands
    that write what a user asked for)."""
    try:
        write_json(path, data)
    except OSError as exc:
        raise UserError(f'cannot write {str(path)!r}: {exc.strerror}') from None
