"""One writer per run folder: an exclusive advisory lock (``fcntl.flock``) on ``FOLDER/.warpworm.lock``.

Every command that writes a run, study or co-design folder holds the lock for as long as it
writes (:func:`writer_lock`). The operating system drops an ``flock`` lock when the process that
holds it ends, however it ends, so a killed run (SIGKILL, a node that went away) leaves no stale
lock: the next ``--resume`` takes it at once. While held, the lock file names its holder (PID,
host, start time, command) as one JSON line, so a second writer can say who is in the way; it is
emptied when the holder lets go, and a killed holder's line stays behind until the next writer
replaces it (its content is a hint only: the lock itself is the ``flock``).

File systems without ``flock``: on Linux, NFS emulates ``flock`` with byte-range locks that hold
across clients; a file system that refuses it (``ENOLCK``, ``EOPNOTSUPP``, ``ENOSYS``; e.g. Lustre
mounted without ``-o flock``) cannot be locked, and the command goes on with a one-line warning
that a second writer on the folder would not be stopped there. Readers (``warpworm progress``,
``eval``, ``figures``) never take the lock.
"""

from __future__ import annotations

import datetime
import errno
import json
import os
import socket
import sys
from contextlib import contextmanager
from pathlib import Path

from .errors import FolderLocked

LOCK_NAME = ".warpworm.lock"
_UNSUPPORTED = {errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL}

try:
    import fcntl
except ImportError:  # not a POSIX system
    fcntl = None


def _holder_line(command: str) -> str:
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")
    return json.dumps(dict(pid=os.getpid(), host=socket.gethostname(), started=now, command=command)) + "\n"


def describe_holder(folder: str | Path) -> str:
    """Who holds ``folder``'s lock, as the lock file says ("PID 123 on host h, since ...")."""
    try:
        info = json.loads((Path(folder) / LOCK_NAME).read_text().strip() or "{}")
    except (OSError, json.JSONDecodeError):
        info = {}
    if not info:
        return "a process that has not yet written its name into the lock file"
    what = f" ({info['command']})" if info.get("command") else ""
    return f"PID {info.get('pid', '?')} on host {info.get('host', '?')}, started {info.get('started', '?')}{what}"


@contextmanager
def writer_lock(folder: str | Path, command: str = "warpworm"):
    """Hold ``folder``'s writer lock for the ``with`` block (the folder is created if missing).

    Raises :class:`~warpworm.rundir.errors.FolderLocked` at once (no waiting) if another process
    holds it. ``command`` is what the lock file names as the holder (e.g. "warpworm train")."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / LOCK_NAME
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    locked = False
    try:
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                locked = True
            except BlockingIOError:
                raise FolderLocked(
                    f"{folder} is being written by another warpworm process: "
                    f"{describe_holder(folder)}; wait for it to end (or stop it), "
                    "then run this again"
                ) from None
            except OSError as err:
                if err.errno not in _UNSUPPORTED:
                    raise
        if not locked:
            print(
                f"warpworm: warning: {folder}: this file system does not support flock locks; a second "
                "writer on this folder would not be stopped",
                file=sys.stderr,
                flush=True,
            )
        else:
            os.ftruncate(fd, 0)
            os.pwrite(fd, _holder_line(command).encode(), 0)
        yield folder
    finally:
        if locked:
            try:
                os.ftruncate(fd, 0)
            except OSError:
                pass
            fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


__all__ = ["LOCK_NAME", "describe_holder", "writer_lock"]
