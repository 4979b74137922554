"""Every file jumpcli writes is written atomically, by one function, and checked writable before any work.

:func:`atomic_path` hands the writer a temporary file in the target's own folder; when the
writer is done the file is fsynced, renamed over the target and the folder fsynced, so a
reader sees the old file or the new one, never half of one, even after a crash or kill -9.
A writer that fails leaves nothing. A writer that is killed leaves its temporary file
behind: the names are hidden (``.<target>.<pid>.<random>.tmp<suffix>``), so no reader
picks them up, and the next write to the same target deletes those of dead processes.

:func:`check_writable` is called on every output path before planning or simulating, so a
path that cannot be written fails in a second with exit 2 instead of after the work.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import tempfile
from pathlib import Path
from typing import Iterator

from jumpcli.errors import InputError

__all__ = ["atomic_path", "check_writable", "write_bytes_atomic", "write_text_atomic"]


def _temp_name(path: Path) -> Path:
    # Keeps the target's suffix: numpy appends .npz to a name without it, matplotlib reads the format from it.
    return path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp{path.suffix}")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:      # alive, someone else's
        return True
    return True


def sweep_stale_temps(path: Path) -> list[Path]:
    """Delete the temporary files a killed writer of ``path`` left next to it; returns them.

    A temporary file of a live process (a concurrent writer) is left alone.
    """
    removed = []
    for tmp in path.parent.glob(f".{path.name}.*.tmp{path.suffix}"):
        parts = tmp.name[len(path.name) + 2:].split(".")
        if len(parts) < 3 or not parts[0].isdigit() or _pid_alive(int(parts[0])):
            continue
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
            removed.append(tmp)
    return removed


def _fsync_path(path: Path, directory: bool = False) -> None:
    fd = os.open(path, os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """A temporary path in ``path``'s folder to write ``path``'s new content to; renamed over it on success.

    The folder is created if missing. The temporary file exists (empty, with the mode a plain
    ``open()`` gives) when the block starts, so the writer may open it or overwrite it by name.
    On leaving the block without an exception: fsync the file, rename it to ``path``, fsync the
    folder. With an exception: delete it and re-raise; ``path`` is untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sweep_stale_temps(path)
    tmp = _temp_name(path)
    os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))   # 0o666 & ~umask, as open() gives
    try:
        yield tmp
        _fsync_path(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    # The rename is durable once the folder's entry is; some file systems cannot fsync a folder.
    with contextlib.suppress(OSError):
        _fsync_path(path.parent, directory=True)


def write_bytes_atomic(path: Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_path`); returns ``path``."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text_atomic(path: Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`atomic_path`); returns ``path``."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def check_writable(path: Path, what: str = "output", suffixes: tuple[str, ...] = ()) -> Path:
    """Refuse, before any work, an output ``path`` that could not be written; returns it.

    Refused: a name not ending in one of ``suffixes`` (when given), an existing folder, a
    path under a file, and a path whose nearest existing folder cannot be written (permission,
    a read-only or virtual file system: probed by creating an anonymous temporary file there).
    ``what`` names the output in the message ("a plan file", "--figure").

    Raises:
        InputError: one line naming the path and the problem.
    """
    path = Path(path)
    if suffixes and path.suffix.lower() not in suffixes:
        raise InputError(f"{path}: {what} must end in {' or '.join(suffixes)}")
    if path.is_dir():
        raise InputError(f"{path}: is a folder; {what} needs a file name")
    parent = path.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(f"{path}: cannot write {what} there: {parent} is a file, not a folder")
    try:
        with tempfile.TemporaryFile(dir=parent):
            pass
    except OSError as exc:
        raise InputError(f"{path}: cannot write {what} in {parent}: {exc.strerror or exc}") from None
    return path
