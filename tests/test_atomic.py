"""One atomic writer for every file: all or nothing under kill -9, hidden temporary files swept, writability checked."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from jumpcli.run import runs
from jumpcli.atomic import atomic_path, check_writable, sweep_stale_temps, write_text_atomic
from jumpcli.errors import InputError

# A writer killed (SIGKILL) halfway through replacing the target: what a crash or kill -9 does.
_KILLED_WRITER = """
import os, signal, sys
from pathlib import Path
from jumpcli.atomic import atomic_path
with atomic_path(Path(sys.argv[1])) as tmp:
    tmp.write_bytes(b"half of the new cont")
    os.kill(os.getpid(), signal.SIGKILL)
"""


def _killed_write(target: Path) -> None:
    proc = subprocess.run([sys.executable, "-c", _KILLED_WRITER, str(target)], check=False)
    assert proc.returncode == -signal.SIGKILL


def test_a_killed_write_leaves_the_old_file_and_only_a_hidden_temporary(tmp_path: Path) -> None:
    """kill -9 mid-write: the target keeps its old content; the leftover is a hidden file readers never glob."""
    target = tmp_path / "track-vboc.npz"
    target.write_bytes(b"old")
    _killed_write(target)
    assert target.read_bytes() == b"old"
    leftovers = [p for p in tmp_path.iterdir() if p != target]
    assert len(leftovers) == 1 and leftovers[0].name.startswith(".track-vboc.npz.")
    assert runs.track_files(tmp_path) == [target]


def test_the_next_write_sweeps_a_dead_writers_temporary(tmp_path: Path) -> None:
    """The next atomic write of the same target deletes what a killed writer left; nothing else is left."""
    target = tmp_path / "plan.npz"
    _killed_write(target)
    assert not target.exists() and len(list(tmp_path.iterdir())) == 1
    write_text_atomic(target, "new")
    assert target.read_text() == "new" and list(tmp_path.iterdir()) == [target]


def test_a_live_writers_temporary_is_left_alone(tmp_path: Path) -> None:
    """A temporary file of a process that is still running (a concurrent writer) is not swept."""
    target = tmp_path / "report.rrd"
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        live = tmp_path / f".report.rrd.{sleeper.pid}.abcd1234.tmp.rrd"
        live.write_bytes(b"")
        assert sweep_stale_temps(target) == [] and live.exists()
    finally:
        sleeper.kill()
        sleeper.wait()
    assert sweep_stale_temps(target) == [live] and not live.exists()


def test_a_failed_write_leaves_nothing_and_the_target_untouched(tmp_path: Path) -> None:
    """An exception inside the block deletes the temporary file; the old target stays."""
    target = tmp_path / "figure.png"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_bytes(b"partial")
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == [target] and target.read_bytes() == b"old"


def test_written_files_get_the_usual_mode(tmp_path: Path) -> None:
    """The new file has the mode a plain open() gives (0666 less the umask), not a temporary file's 0600."""
    umask = os.umask(0o022)
    try:
        path = write_text_atomic(tmp_path / "a.txt", "x")
    finally:
        os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o644


def test_check_writable_refuses_what_cannot_be_written(tmp_path: Path) -> None:
    """A folder, a path under a file, a wrong suffix and a virtual file system are refused; a new folder is fine."""
    (tmp_path / "dir.npz").mkdir()
    (tmp_path / "file").write_text("")
    with pytest.raises(InputError, match="is a folder"):
        check_writable(tmp_path / "dir.npz")
    with pytest.raises(InputError, match="is a file, not a folder"):
        check_writable(tmp_path / "file" / "x" / "plan.npz")
    with pytest.raises(InputError, match=r"a plan file must end in \.npz"):
        check_writable(tmp_path / "plan.txt", "a plan file", (".npz",))
    if Path("/proc/self").is_dir():
        with pytest.raises(InputError, match="cannot write"):
            check_writable(Path("/proc/no-such-folder/plan.npz"))
    assert check_writable(tmp_path / "new" / "deeper" / "plan.npz") == tmp_path / "new" / "deeper" / "plan.npz"
    assert not (tmp_path / "new").exists()
