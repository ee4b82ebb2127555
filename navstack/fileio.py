"""Writing files so that a crash leaves the old file or the new one, never half of either.

Files and folders made here get the permissions the process's umask allows (0644 under the
usual 022), as ``open`` would give them, not the 0600 of a bare temp file.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def _umask() -> int:
    """The process's umask (read from /proc where it can be, else set and restored)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def make_dir(path: str | os.PathLike[str]) -> Path:
    """Give a folder made by ``tempfile.mkdtemp`` the umask's permissions; returns it."""
    path = Path(path)
    os.chmod(path, 0o777 & ~_umask())
    return path


def write_temp(path: str | os.PathLike[str], payload: bytes | str) -> Path:
    """Write ``payload`` to a synced temp file beside ``path``; the caller moves it in place."""
    path = Path(path)
    data = payload.encode("utf-8") if isinstance(payload, str) else payload
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            os.fchmod(f.fileno(), 0o666 & ~_umask())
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


def append_line(path: str | os.PathLike[str], line: str) -> int:
    """Append one text line (a newline is added) to ``path`` and fsync it before returning;
    the file's size after it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "ab") as f:
        f.write(line.encode("utf-8") + b"\n")
        f.flush()
        os.fsync(f.fileno())
        return f.tell()
