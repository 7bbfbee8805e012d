"""Run folders kept whole: one writer at a time (:mod:`.lock`), files that are never half-written
and checkpoints read whole before a resume relies on them (:mod:`.files`), and resumes that continue
the same experiment (:mod:`.resume`). Its errors (:mod:`.errors`) are one line each on the command line."""

from .errors import FolderLocked, NoReadableCheckpoint, ResumeMismatch, RunFolderError, WriteFailed
from .lock import LOCK_NAME, writer_lock

__all__ = [
    "LOCK_NAME",
    "FolderLocked",
    "NoReadableCheckpoint",
    "ResumeMismatch",
    "RunFolderError",
    "WriteFailed",
    "writer_lock",
]
