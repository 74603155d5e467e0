"""Writing a file whole, and the error of a file that does not parse as its format.

Both are shared by every file format of the project: the policy of :mod:`cce_deploy.policy`
and the run files of :mod:`cce_experiments.formats`, which re-exports them.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

__all__ = ["UnreadableFileError", "atomic_write"]


class UnreadableFileError(ValueError):
    """A result file that exists but does not parse as its format; ``path`` names it."""

    def __init__(self, path: str | os.PathLike[str], reason: str) -> None:
        self.path = Path(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")


def atomic_write(path: str | os.PathLike[str], data: bytes | str) -> Path:
    """Write ``data`` to ``path`` so that a reader, or a crash, finds the old file or the new
    one and never a part of one: a temporary file in the same folder, flushed to disk, then
    renamed over ``path`` (a rename within one file system is atomic in POSIX).

    Example:
        >>> folder = Path(tempfile.mkdtemp())
        >>> atomic_write(folder / "a.txt", "complete").read_text()
        'complete'
        >>> sorted(p.name for p in folder.iterdir())  # no temporary file is left behind
        ['a.txt']
    """
    path = Path(path)
    payload = data.encode() if isinstance(data, str) else data
    descriptor, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp",
                                             dir=path.parent)
    try:
        with os.fdopen(descriptor, "wb") as handle:
            handle.write(payload)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(temporary, 0o644)  # mkstemp's 0600 would hide results from other users
        os.replace(temporary, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(temporary)
        raise
    return path
