"""Writing files so that a crash leaves the old file or the new one, never half of either."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def write_temp(path: str | os.PathLike[str], payload: bytes | str) -> Path:
    """Write ``payload`` to a synced temp file beside ``path``; the caller moves it in place."""
    path = Path(path)
    data = payload.encode("utf-8") if isinstance(payload, str) else payload
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return Path(tmp)


def atomic_write(path: str | os.PathLike[str], payload: bytes | str) -> None:
    """Write ``payload`` to ``path`` through a temp file and ``os.replace``: all or nothing."""
    tmp = write_temp(path, payload)
    try:
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
