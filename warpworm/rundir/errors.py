"""What can go wrong with a run folder, each reported by the command line in one line (exit code 2)."""

from __future__ import annotations


class RunFolderError(Exception):
    """A run, study or co-design folder cannot be written or continued as asked."""


class FolderLocked(RunFolderError):
    """Another process holds the folder's writer lock."""


class ResumeMismatch(RunFolderError, ValueError):
    """A ``--resume`` was given an experiment-defining setting that differs from the stored one."""


class NoReadableCheckpoint(RunFolderError):
    """A folder holds checkpoints, and none of them can be read."""


class WriteFailed(RunFolderError):
    """A checkpoint or record could not be written (disk full, permission); the previous checkpoint
    is intact."""

    @classmethod
    def of(cls, err: OSError, folder, newest: int | None, command: str) -> "WriteFailed":
        """The one line for ``err`` while writing ``folder``: what failed, the newest checkpoint
        (episodes; None or 0: none yet) and how to go on (``command``: "train" or "study")."""
        intact = f"its newest checkpoint, at {newest} episodes, is intact" if newest else "it has no checkpoint yet"
        return cls(
            f"could not write to {folder} ({err.strerror or err}); {intact}: free space or fix the "
            f"permission, then continue with warpworm {command} --resume --out {folder}"
        )


__all__ = ["FolderLocked", "NoReadableCheckpoint", "ResumeMismatch", "RunFolderError", "WriteFailed"]
