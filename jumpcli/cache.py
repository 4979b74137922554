"""The user cache: facts slow to compute that follow from files alone, kept across processes.

A fresh ``jumpcli plan`` needs the robot as MuJoCo measures it (:func:`jumpcli.sim.measure.robot_params`);
measuring means importing MuJoCo and compiling the model, most of a plan's start-up. The measured
facts are stored here, one JSON file per robot, named by a key that hashes everything they follow
from (:func:`digest`: the robot file, its MJCF, the files that includes and the assets it names,
the source of the code that measures, jumpcli's and MuJoCo's versions), so a changed input is a
different key and is measured again; an entry that cannot be read is ignored and rewritten.

The takeoff NLP's expression graph is kept too (:mod:`jumpcli.plan.trajopt`), as a binary entry
(:func:`store_blob`): a JSON header line (the whole key, the payload's size and SHA-256, the caller's
metadata), then the payload. An entry whose header or payload does not check is not handed on (a
truncated or bit-flipped file is rebuilt, never parsed); the newest :data:`BLOB_ENTRIES_KEPT` of a kind
are kept (a hit counts as new), older ones deleted when an entry is stored.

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
import re
import sys
from functools import lru_cache
from importlib import metadata
from pathlib import Path
from typing import Any, Iterable, Iterator

from jumpcli import __version__
from jumpcli.atomic import write_bytes_atomic, write_text_atomic

__all__ = ["BLOB_ENTRIES_KEPT", "CACHE_DIR_ENV", "NO_CACHE_ENV", "bypassed", "cache_dir", "digest", "load_blob",
           "load_entry", "package_version", "store_blob", "store_entry"]

CACHE_DIR_ENV: str = "JUMPCLI_CACHE_DIR"
NO_CACHE_ENV: str = "JUMPCLI_NO_CACHE"
# Bumped when an entry's layout changes: older entries then have other keys and are never read.
CACHE_SCHEMA: int = 1
# Binary entries kept per kind: a takeoff NLP's is ~0.1 MB (13 knots), so a few tens of MB at most, and
# more structures than a sweep, a benchmark and the replans of a few motions use.
BLOB_ENTRIES_KEPT: int = 200
_BYPASSED: list[bool] = []


@contextlib.contextmanager
def bypassed() -> Iterator[None]:
    """Within the block this process neither reads nor writes the cache (a benchmark timing what it saves)."""
    _BYPASSED.append(True)
    try:
        yield
    finally:
        _BYPASSED.pop()


def cache_dir() -> Path | None:
    """The cache folder (see the module docstring), or None when :data:`NO_CACHE_ENV` turns the cache off
    (or within :func:`bypassed`)."""
    if _BYPASSED or os.environ.get(NO_CACHE_ENV, "").strip() not in ("", "0"):
        return None
    if os.environ.get(CACHE_DIR_ENV):
        return Path(os.environ[CACHE_DIR_ENV]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "jumpcli"


@lru_cache(maxsize=None)
def package_version(name: str) -> str:
    """The installed version of distribution ``name`` (``"missing"`` if absent), looked up once per process.

    Read from the name of its ``<name>-<version>.dist-info`` folder on ``sys.path`` (the wheel and
    editable-install layout, names normalised as the packaging specs do), the first one found as
    :mod:`importlib.metadata` would: that is a directory listing, where ``metadata.version`` parses
    every candidate's METADATA file (about 2 ms a package; a plan file's header names 8). Anything
    else (an egg, a name the folder does not spell) falls back to ``metadata.version``."""
    version = _dist_info_versions().get(_normalised(name))
    if version is not None:
        return version
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "missing"


def _normalised(name: str) -> str:
    """A distribution name as its dist-info folder spells it (PEP 503 normalisation, ``_`` for the runs)."""
    return re.sub(r"[-_.]+", "_", name).lower()


@lru_cache(maxsize=1)
def _dist_info_versions() -> dict[str, str]:
    """Normalised distribution name -> version, from the ``*.dist-info`` folders on ``sys.path`` (the
    first entry of a name wins, as in import order)."""
    versions: dict[str, str] = {}
    for folder in sys.path:
        try:
            entries = os.listdir(folder or ".")
        except OSError:
            continue
        for entry in entries:
            if entry.endswith(".dist-info"):
                dist, _, version = entry[: -len(".dist-info")].rpartition("-")
                if dist and version:
                    versions.setdefault(_normalised(dist), version)
    return versions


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


def _entry_path(kind: str, key: str, suffix: str = ".json") -> Path | None:
    folder = cache_dir()
    return None if folder is None else folder / f"{kind}-{key[:32]}{suffix}"


def load_entry(kind: str, key: str) -> Any | None:
    """The value stored under ``kind`` and ``key``, or None (no cache, no entry, or an unreadable one)."""
    path = _entry_path(kind, key)
    if path is None:
        return None
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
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


def load_blob(kind: str, key: str) -> tuple[Any, bytes] | None:
    """The metadata and payload stored under ``kind`` and ``key`` by :func:`store_blob`, or None (no cache, no
    entry, or one whose header is unreadable or names another key, or whose payload is not the one its
    header's size and SHA-256 describe). A hit marks the entry as recently used."""
    path = _entry_path(kind, key, ".bin")
    if path is None:
        return None
    try:
        data = path.read_bytes()
        end = data.index(b"\n")
        header = json.loads(data[:end].decode("utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    payload = data[end + 1:]
    if (not isinstance(header, dict) or header.get("key") != key or header.get("size") != len(payload)
            or header.get("sha256") != hashlib.sha256(payload).hexdigest() or "meta" not in header):
        return None
    with contextlib.suppress(OSError):
        os.utime(path)
    return header["meta"], payload


def store_blob(kind: str, key: str, meta: Any, payload: bytes) -> Path | None:
    """Store ``payload`` with ``meta`` (JSON types) under ``kind`` and ``key``, atomically; then delete the entries
    of ``kind`` past the newest :data:`BLOB_ENTRIES_KEPT`. Returns the file, or None when the cache is off or
    cannot be written (no error: the next process builds again)."""
    path = _entry_path(kind, key, ".bin")
    if path is None:
        return None
    header = {"key": key, "size": len(payload), "sha256": hashlib.sha256(payload).hexdigest(), "meta": meta}
    try:
        write_bytes_atomic(path, json.dumps(header).encode("utf-8") + b"\n" + payload)
    except OSError:
        return None
    _prune(path.parent, kind, BLOB_ENTRIES_KEPT)
    return path


def _prune(folder: Path, kind: str, keep: int) -> None:
    """Delete the entries of ``kind`` in ``folder`` beyond the ``keep`` most recently used (by mtime)."""
    aged = []
    for entry in folder.glob(f"{kind}-*.bin"):
        with contextlib.suppress(OSError):
            aged.append((entry.stat().st_mtime_ns, entry))
    for _, entry in sorted(aged, reverse=True)[keep:]:
        with contextlib.suppress(OSError):
            entry.unlink()
