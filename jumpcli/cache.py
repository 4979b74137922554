"""The user cache: facts slow to compute that follow from files alone, kept across processes.

A fresh ``jumpcli plan`` needs the robot as MuJoCo measures it (:func:`jumpcli.sim.measure.robot_params`);
measuring means importing MuJoCo and compiling the model, most of a plan's start-up. The measured
facts are stored here, one JSON file per robot, named by a key that hashes everything they follow
from (:func:`digest`: the robot file, its MJCF, the files that includes and the assets it names,
the source of the code that measures, jumpcli's and MuJoCo's versions), so a changed input is a
different key and is measured again; an entry that cannot be read is ignored and rewritten.

Where: ``$JUMPCLI_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/jumpcli``, else ``~/.cache/jumpcli``.
``JUMPCLI_NO_CACHE=1`` turns it off (nothing read or written). Deleting the folder clears it;
nothing else refers to it. Entries are written atomically (:func:`jumpcli.atomic.write_text_atomic`),
so concurrent processes (a batch's workers) at worst measure the same robot twice.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from functools import lru_cache
from importlib import metadata
from pathlib import Path
from typing import Any, Iterable

from jumpcli import __version__
from jumpcli.atomic import write_text_atomic

__all__ = ["CACHE_DIR_ENV", "NO_CACHE_ENV", "cache_dir", "digest", "load_entry", "package_version", "store_entry"]

CACHE_DIR_ENV: str = "JUMPCLI_CACHE_DIR"
NO_CACHE_ENV: str = "JUMPCLI_NO_CACHE"
# Bumped when an entry's layout changes: older entries then have other keys and are never read.
CACHE_SCHEMA: int = 1


def cache_dir() -> Path | None:
    """The cache folder (see the module docstring), or None when :data:`NO_CACHE_ENV` turns the cache off."""
    if os.environ.get(NO_CACHE_ENV, "").strip() not in ("", "0"):
        return None
    if os.environ.get(CACHE_DIR_ENV):
        return Path(os.environ[CACHE_DIR_ENV]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "jumpcli"


@lru_cache(maxsize=None)
def package_version(name: str) -> str:
    """The installed version of distribution ``name`` (``"missing"`` if absent), looked up once per process."""
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "missing"


def digest(kind: str, files: Iterable[Path], extra: Iterable[str] = ()) -> str:
    """A key for an entry of ``kind``: SHA-256 of the cache schema, jumpcli's version, ``extra`` and the
    bytes of every file in ``files`` (in order; a missing file hashes as missing)."""
    h = hashlib.sha256()
    for part in (kind, str(CACHE_SCHEMA), __version__, *extra):
        h.update(part.encode("utf-8") + b"\0")
    for path in files:
        h.update(str(path).encode("utf-8") + b"\0")
        try:
            h.update(hashlib.sha256(Path(path).read_bytes()).digest())
        except OSError:
            h.update(b"missing")
    return h.hexdigest()


def _entry_path(kind: str, key: str) -> Path | None:
    folder = cache_dir()
    return None if folder is None else folder / f"{kind}-{key[:32]}.json"


def load_entry(kind: str, key: str) -> Any | None:
    """The value stored under ``kind`` and ``key``, or None (no cache, no entry, or an unreadable one)."""
    path = _entry_path(kind, key)
    if path is None:
        return None
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict) or record.get("key") != key or "value" not in record:
        return None
    return record["value"]


def store_entry(kind: str, key: str, value: Any) -> Path | None:
    """Store ``value`` (JSON types) under ``kind`` and ``key``; returns the file, or None when the cache is
    off or cannot be written (a read-only home is no error: the next process measures again)."""
    path = _entry_path(kind, key)
    if path is None:
        return None
    with contextlib.suppress(OSError):
        return write_text_atomic(path, json.dumps({"key": key, "value": value}))
    return None
