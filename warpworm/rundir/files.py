"""Writing a run folder so that nothing is half-written, and reading its checkpoints completely.

Every file is written beside its name first (``.NAME.partial.SUFFIX``), flushed to disk, then
renamed onto its name (:func:`atomic_output`): a process killed mid-write, or a write that fails
(disk full, permission), leaves the previous file -- and so the previous checkpoint -- as it was.
The readers load a file whole and raise :class:`Unreadable` (the file and what is wrong with it)
for a truncated or corrupt one, so a resume can tell a good checkpoint from a bad one before it
changes anything.

Trust: SB3's own formats (``*.zip`` models, ``*.vecnormalize.pkl``) are pickles, and loading them
runs code; everything else warpworm writes is read without pickle (NumPy ``allow_pickle=False``,
``torch.load(weights_only=True)``, JSON, CSV, parquet).
"""

from __future__ import annotations

import csv
import io
import os
import zipfile
from pathlib import Path

import numpy as np

SB3_ZIP_MEMBERS = ("data", "policy.pth")
"""Members every SB3 model zip holds (``stable_baselines3.common.save_util.save_to_zip_file``)."""


class Unreadable(Exception):
    """A file that cannot be read whole: ``path`` and ``reason``."""

    def __init__(self, path: str | Path, reason: str):
        self.path, self.reason = Path(path), " ".join(str(reason).split())
        super().__init__(f"{self.path.name}: {self.reason}")


class atomic_output:
    """Context manager giving a temporary path beside ``path``; on success the file is flushed to
    disk and renamed onto ``path``, on failure removed: no half-written file is ever left under the
    requested name, and an existing file there stays as it was until the new one is complete."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.tmp = self.path.with_name(f".{self.path.stem}.partial{self.path.suffix}")

    def __enter__(self) -> Path:
        return self.tmp

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            try:
                fd = os.open(self.tmp, os.O_RDONLY)
                try:
                    os.fsync(fd)
                finally:
                    os.close(fd)
                os.replace(self.tmp, self.path)
            except BaseException:
                self.tmp.unlink(missing_ok=True)
                raise
        else:
            self.tmp.unlink(missing_ok=True)
        return False


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    with atomic_output(path) as tmp:
        tmp.write_bytes(data)


def write_text_atomic(path: str | Path, text: str) -> None:
    write_bytes_atomic(path, text.encode())


def savez_atomic(path: str | Path, arrays: dict) -> None:
    """``np.savez`` through :func:`atomic_output`."""
    with atomic_output(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, **arrays)


def save_npy_atomic(path: str | Path, array) -> None:
    with atomic_output(path) as tmp, open(tmp, "wb") as f:
        np.save(f, np.asarray(array), allow_pickle=False)


def save_sb3_atomic(model, path: str | Path) -> None:
    """``model.save`` (an SB3 algorithm, or anything with ``save(path)``) through :func:`atomic_output`."""
    with atomic_output(path) as tmp:
        model.save(str(tmp))


def rewrite_csv_atomic(path: Path, keep) -> int:
    """Keep the header and the rows ``r`` of the CSV at ``path`` for which ``keep(r)`` holds; the new
    file replaces the old one in one rename. Returns the rows kept."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    kept = rows[:1] + [r for r in rows[1:] if r and keep(r)]
    buf = io.StringIO()
    csv.writer(buf).writerows(kept)
    write_text_atomic(path, buf.getvalue())
    return len(kept) - 1


# --- reading whole ------------------------------------------------------------------------------


def read_npz(path: str | Path) -> dict[str, np.ndarray]:
    """Every array of an ``.npz``, loaded (no pickle)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: np.array(data[k]) for k in data.files}
    except FileNotFoundError:
        raise Unreadable(path, "missing") from None
    except Exception as err:  # zipfile.BadZipFile, ValueError, EOFError, OSError: a bad file
        raise Unreadable(path, f"not a readable .npz ({type(err).__name__}: {err})") from None


def read_sb3_zip(path: str | Path) -> bytes:
    """The bytes of an SB3 model zip, after checking every member against its CRC."""
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise Unreadable(path, "missing") from None
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as z:
            bad = z.testzip()
            names = set(z.namelist())
    except Exception as err:
        raise Unreadable(path, f"not a readable zip ({type(err).__name__}: {err})") from None
    if bad is not None:
        raise Unreadable(path, f"member {bad} fails its CRC check (corrupt)")
    missing = [m for m in SB3_ZIP_MEMBERS if m not in names]
    if missing:
        raise Unreadable(path, f"not an SB3 model (no {', '.join(missing)})")
    return data


def read_torch(path: str | Path) -> dict:
    """A ``torch.save``d state dict (``weights_only``: tensors, numbers, strings, containers)."""
    import torch

    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise Unreadable(path, "missing") from None
    except Exception as err:
        raise Unreadable(path, f"not a readable torch file ({type(err).__name__}: {err})") from None


def read_parquet(path: str | Path):
    """A whole parquet file as a pyarrow Table."""
    import pyarrow.parquet as pq

    try:
        return pq.read_table(path)
    except FileNotFoundError:
        raise Unreadable(path, "missing") from None
    except Exception as err:
        raise Unreadable(path, f"not a readable parquet file ({type(err).__name__}: {err})") from None


def read_bytes(path: str | Path) -> bytes:
    try:
        return Path(path).read_bytes()
    except FileNotFoundError:
        raise Unreadable(path, "missing") from None


def newest_readable(numbers, read):
    """The newest checkpoint that reads whole: ``(n, read(n), bad)`` for the largest ``n`` in
    ``numbers`` whose ``read(n)`` raises no :class:`Unreadable`; ``bad`` lists ``(m, Unreadable)``
    of the newer ones passed over. ``(None, None, bad)`` if none reads (``bad`` then holds all)."""
    bad = []
    for n in sorted(numbers, reverse=True):
        try:
            return n, read(n), bad
        except Unreadable as err:
            bad.append((n, err))
    return None, None, bad


def set_aside(paths, folder: Path) -> list[Path]:
    """Move ``paths`` (those that exist) into ``folder``: the files of a checkpoint passed over, kept
    for inspection and out of the way of the one the run writes again under the same name."""
    moved = []
    for p in paths:
        p = Path(p)
        if p.exists():
            folder.mkdir(parents=True, exist_ok=True)
            os.replace(p, folder / p.name)
            moved.append(folder / p.name)
    return moved


__all__ = [
    "Unreadable",
    "atomic_output",
    "newest_readable",
    "read_bytes",
    "read_npz",
    "read_parquet",
    "read_sb3_zip",
    "read_torch",
    "rewrite_csv_atomic",
    "save_npy_atomic",
    "save_sb3_atomic",
    "savez_atomic",
    "set_aside",
    "write_bytes_atomic",
    "write_text_atomic",
]
