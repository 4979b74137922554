"""Batches under bad sweeps, thresholds, kill -9, a second batch on the same file, torn lines, kept rollouts."""

from __future__ import annotations

import csv
import fcntl
import json
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from typer.testing import CliRunner

from jumpcli.batch import expand_cases, load_sweep, read_results, run_batch, shortfalls, summarise
from jumpcli.cli import app
from jumpcli.errors import InputError

runner = CliRunner()

# Three cases that no liftoff reaches: each fails in the reference within milliseconds, a real case all the same.
INFEASIBLE = """name: far
base: forward_jump
controllers: [vboc]
vary:
  landing.target: [[3.0, 0.0], [3.5, 0.0], [4.0, 0.0]]
"""


def _sweep(tmp_path: Path, text: str, name: str = "s.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _one_line(result, code: int, needle: str) -> None:
    assert result.exit_code == code, result.output
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], result.stderr


@pytest.mark.parametrize("vary,needle", [
    ("physics.muu: [1.0]", "physics.muu: unknown key (did you mean 'mu'?)"),
    ("physics.mu: [abc]", "physics.mu: expected a number, got the string 'abc'"),
    ("physics.mu: [1.0, -1.0]", "physics.mu: must be > 0, got -1"),
    ("takeoff.knots: [13, 60]", "takeoff.knots: must be between 3 and 51, got 60"),
    ("landing.target.x: [1]", "vary.landing.target.x: target is not a mapping"),
    ("track.seed: [abc]", "track.seed"),
])
def test_bad_varied_values_are_refused_before_any_case_runs(tmp_path: Path, vary: str, needle: str) -> None:
    """Every expanded case's motion and track options are checked up front: exit 2, one line, no results file."""
    sweep = _sweep(tmp_path, f"name: s\nbase: forward_jump\ncontrollers: [vboc]\nvary:\n  {vary}\n")
    out = tmp_path / "out.jsonl"
    _one_line(runner.invoke(app, ["batch", str(sweep), "-o", str(out)]), 2, needle)
    assert not out.exists()


@pytest.mark.parametrize("name", ["'..'", "../escape", "a/b"])
def test_sweep_names_that_are_not_file_names_are_refused(tmp_path: Path, name: str) -> None:
    """A sweep's name names its results file runs/batch/<name>.jsonl: dots and slashes are refused."""
    sweep = _sweep(tmp_path, f"name: {name}\nbase: forward_jump\n")
    with pytest.raises(InputError, match="name: "):
        load_sweep(sweep)


@pytest.mark.parametrize("args,needle", [
    (["--max-error-pct", "nan"], "--max-error-pct: expected a finite percentage >= 0, got nan"),
    (["--max-error-pct", "-1"], "--max-error-pct: expected a finite percentage >= 0, got -1.0"),
    (["--max-error-pct", "inf"], "--max-error-pct: expected a finite percentage >= 0, got inf"),
    (["--min-success", "nan"], "--min-success: expected a fraction from 0 to 1, got nan"),
    (["--resume", "--overwrite"], "give one"),
])
def test_bad_thresholds_are_refused_before_any_case_runs(tmp_path: Path, args: list[str], needle: str) -> None:
    """NaN, infinite and negative thresholds, and --resume with --overwrite: exit 2, nothing written."""
    out = tmp_path / "out.jsonl"
    _one_line(runner.invoke(app, ["batch", str(_sweep(tmp_path, INFEASIBLE)), "-o", str(out), *args]), 2, needle)
    assert not out.exists()


def test_failed_cases_count_against_max_error_pct(tmp_path: Path) -> None:
    """Cases that never landed count as infinite error: 3 infeasible cases never pass --max-error-pct 100."""
    rows = run_batch(expand_cases(load_sweep(_sweep(tmp_path, INFEASIBLE))), tmp_path / "r.jsonl",
                     executor=ThreadPoolExecutor(1))
    assert [r["status"] for r in rows] == ["InfeasibleError"] * 3
    (summary,) = summarise(rows)
    assert summary.not_landed == 3 and summary.mean_error_pct is None
    (line,) = shortfalls([summary], 100.0, None)
    assert "3 of 3 cases did not land" in line
    # Landed cases are judged on their mean; one case that did not land fails the threshold whatever the mean.
    landed = [{"controller": "vboc", "status": "ok", "success": True, "touchdown_com": [0.3, 0, 0.29],
               "landing_error_pct": e} for e in (2.0, 4.0)]
    assert shortfalls(summarise(landed), 3.5, None) == [] and shortfalls(summarise(landed), 2.5, None)
    assert shortfalls(summarise(landed + rows[:1]), 1000.0, None)


def test_a_second_batch_on_a_locked_results_file_is_refused(tmp_path: Path) -> None:
    """While one batch holds the results file, `batch --resume` on it exits 2 and leaves it alone."""
    sweep = _sweep(tmp_path, INFEASIBLE)
    out = tmp_path / "r.jsonl"
    out.write_text("")
    with out.open("a") as holder:
        fcntl.flock(holder.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)      # what a running batch holds
        _one_line(runner.invoke(app, ["batch", str(sweep), "-o", str(out), "--resume"]), 2, "locked")
    assert out.read_text() == ""


def test_resume_drops_a_torn_line_and_overwrite_starts_afresh(tmp_path: Path) -> None:
    """A torn last line is cut off before resuming (every line parses after); --overwrite keeps no old row."""
    cases = expand_cases(load_sweep(_sweep(tmp_path, INFEASIBLE)))
    out = tmp_path / "r.jsonl"
    run_batch(cases, out, executor=ThreadPoolExecutor(1))
    lines = out.read_text().splitlines()
    out.write_text("\n".join(lines[:2]) + "\n" + lines[2][:25])
    run_batch(cases, out, executor=ThreadPoolExecutor(1), resume=True)
    text = out.read_text()
    assert text.endswith("\n") and len(text.splitlines()) == 3
    assert [json.loads(ln)["case_id"] for ln in text.splitlines()] == [json.loads(ln)["case_id"] for ln in lines]
    with pytest.raises(InputError, match="results file exists"):
        run_batch(cases, out, executor=ThreadPoolExecutor(1))
    run_batch(cases, out, executor=ThreadPoolExecutor(1), overwrite=True)
    assert len(read_results(out)) == 3


def test_a_torn_csv_line_is_dropped_on_resume(tmp_path: Path) -> None:
    """The same for CSV results: the torn row goes, the header stays, the case is run again."""
    cases = expand_cases(load_sweep(_sweep(tmp_path, INFEASIBLE)))
    out = tmp_path / "r.csv"
    run_batch(cases, out, executor=ThreadPoolExecutor(1))
    full = out.read_text()
    out.write_text(full[: full.rindex("\n", 0, len(full) - 1) + 10])
    run_batch(cases, out, executor=ThreadPoolExecutor(1), resume=True)
    rows = read_results(out)
    assert len(rows) == 3 and len(out.read_text().splitlines()) == 4
    # A file written with fewer columns (an older jumpcli) is continued in its own columns.
    with out.open(newline="") as fh:
        reader = csv.DictReader(fh)
        old_columns = [c for c in reader.fieldnames if c != "rollout_path"]
        first = next(reader)
    with out.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=old_columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerow(first)
    run_batch(cases, out, executor=ThreadPoolExecutor(1), resume=True)
    assert len(read_results(out)) == 3 and out.read_text().splitlines()[0] == ",".join(old_columns)


def _children(pid: int) -> list[int]:
    """Process ids whose parent is ``pid`` (from /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] != "Z":
                out.append(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _descendants(pid: int) -> list[int]:
    """The process ids below ``pid``: its children, theirs, and so on."""
    out, todo = [], [pid]
    while todo:
        kids = _children(todo.pop())
        out += kids
        todo += kids
    return out


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace")
    except OSError:
        return ""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_kill_9_of_a_batch_ends_its_workers(tmp_path: Path) -> None:
    """SIGKILL of `jumpcli batch` leaves no process behind: the workers end with it, and so do the fork server they
    were forked from and multiprocessing's resource tracker."""
    sweep = _sweep(tmp_path, "name: k\nbase: forward_jump\ncontrollers: [vboc, open-loop]\nvary:\n"
                             "  landing.target: [[0.2, 0.0], [0.3, 0.0], [0.4, 0.0]]\n")
    cli = Path(sys.executable).with_name("jumpcli")
    proc = subprocess.Popen([str(cli), "batch", str(sweep), "-o", str(tmp_path / "k.jsonl"), "--workers", "2"],
                            cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        workers: list[int] = []
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            # Spawned workers are the batch's children; forked ones, the fork server's (their command line its).
            servers = [p for p in _children(proc.pid) if "multiprocessing.forkserver" in _cmdline(p)]
            workers = [p for p in _children(proc.pid) if "spawn_main" in _cmdline(p)] + [
                w for s in servers for w in _children(s)]
            if len(workers) == 2:
                break
            time.sleep(0.2)
        assert len(workers) == 2, "the batch did not start its two workers"
        time.sleep(1.0)                    # let them start work (their initializer has run)
        below = _descendants(proc.pid)     # the workers, the fork server and multiprocessing's resource tracker
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and any(_alive(p) for p in below):
            time.sleep(0.2)
        assert not [p for p in below if _alive(p)], "processes outlived their batch"
    finally:
        if proc.poll() is None:
            proc.kill()
        for pid in [p for p in workers if _alive(p)]:     # a failed run must not leave them to others
            os.kill(pid, signal.SIGKILL)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forks on Linux only")
def test_workers_fork_warm_from_a_single_threaded_server(plugin_path: Path, tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    """On Linux the pool's workers are forked from its fork server, which has one thread and has loaded what a case
    needs (the libraries, a compiled kernel) before it forks; a worker sees the batch's environment as it is at the
    batch, not as it was when the server started."""
    import pool_workers

    from jumpcli import batch

    batch.start_workers()
    monkeypatch.setenv("JUMPCLI_TEST_FORK_ENV", "now")      # after the server started
    cases = expand_cases(load_sweep(Path("smoke")))
    rows = run_batch(cases, tmp_path / "r.jsonl", workers=2, case_runner=pool_workers.where_it_ran)
    assert batch._fork_server["failed"] is None
    assert len(rows) == len(cases)
    for row in rows:
        assert row["parent_pid"] != os.getpid() and row["parent_threads"] == 1
        assert row["loaded"] == ["casadi", "mujoco", "numba", "osqp", "scipy"] and row["kernel_compiled"]
        assert row["env"] == "now"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forks on Linux only")
def test_a_forked_worker_of_another_jumpcli_makes_the_pool_spawn(plugin_path: Path, tmp_path: Path,
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """A forked worker that does not run the batch's own jumpcli (the fork server imported another, from its path)
    is stopped before it takes a case; the pool spawns its workers from then on, and the batch is whole."""
    import pool_workers

    from jumpcli import batch

    monkeypatch.setitem(batch._fork_server, "failed", None)
    monkeypatch.setattr(batch, "_jumpcli_file", lambda: "/elsewhere/jumpcli/__init__.py")
    cases = expand_cases(load_sweep(Path("smoke")))
    rows = run_batch(cases, tmp_path / "r.jsonl", workers=1, case_runner=pool_workers.where_it_ran)
    assert "another" in batch._fork_server["failed"]
    assert [r["case_id"] for r in rows] == [c.case_id for c in cases]
    assert all(r["parent_pid"] == os.getpid() for r in rows)          # spawned: this process's children


def test_a_fork_server_that_dies_makes_the_pool_spawn(plugin_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A fork server that cannot fork (it died: its warm-up's time limit, a thread after it) is not a lost case: the
    pool spawns the worker instead, and its later workers too."""
    import multiprocessing

    import pool_workers

    from jumpcli import batch

    class DeadServer:
        """multiprocessing's forkserver context, but its server gone: a start ends at EOF, as the real one's does."""

        Pipe = staticmethod(multiprocessing.Pipe)

        class Process(multiprocessing.Process):
            def start(self) -> None:
                raise EOFError("unexpected EOF")

    monkeypatch.setitem(batch._fork_server, "failed", None)
    pool = batch._LocalPool(1, None, 60.0, case_runner=pool_workers.where_it_ran)
    pool.fork_ctx = DeadServer()
    (group,) = batch.case_groups(expand_cases(load_sweep(Path("smoke"))))
    rows: list[dict] = []
    assert pool.run([group], rows.append) == []
    assert [r["case_id"] for r in rows] == [c.case_id for c in group]
    assert all(r["parent_pid"] == os.getpid() for r in rows)          # spawned: this process's children
    assert batch._fork_server["failed"].startswith("the fork server did not fork a worker (EOFError")
    assert pool.fork_ctx is None


# A pool whose workers have only the watchdog (no PR_SET_PDEATHSIG, as on macOS), then its parent killed.
_WATCHDOG_ONLY = """
import os, signal, sys, time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from jumpcli.batch import _worker_init
pool = ProcessPoolExecutor(2, mp_context=get_context("spawn"), initializer=_worker_init, initargs=(os.getpid(), False))
futures = [pool.submit(time.sleep, 60) for _ in range(2)]
time.sleep(3)
print(" ".join(str(p) for p in pool._processes), flush=True)
os.kill(os.getpid(), signal.SIGKILL)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_the_watchdog_alone_ends_orphaned_workers() -> None:
    """Without the kernel's death signal, the workers' watchdog thread still ends them within seconds."""
    proc = subprocess.run([sys.executable, "-c", _WATCHDOG_ONLY], capture_output=True, text=True, timeout=60)
    workers = [int(p) for p in proc.stdout.split()]
    assert len(workers) == 2, proc.stderr
    try:
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(_alive(p) for p in workers):
            time.sleep(0.2)
        assert not [p for p in workers if _alive(p)], "orphaned workers kept running"
    finally:
        for pid in [p for p in workers if _alive(p)]:
            os.kill(pid, signal.SIGKILL)


def test_keep_rollouts_makes_a_run_folder_report_opens(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """`batch --keep-rollouts` keeps each case's plan and rollout in a run folder; `jumpcli report` opens it."""
    monkeypatch.chdir(tmp_path)
    sweep = _sweep(tmp_path, "name: keep\nbase: forward_jump\ncontrollers: [vboc]\nvary:\n"
                             "  landing.target: [[0.3, 0.0], [3.0, 0.0]]\n")
    out = tmp_path / "res" / "keep.jsonl"
    result = runner.invoke(app, ["batch", str(sweep), "-o", str(out), "--workers", "1", "--keep-rollouts", "--json"])
    assert result.exit_code == 0, result.output
    rows = {r["status"]: r for r in read_results(out)}
    kept = Path(rows["ok"]["rollout_path"])
    assert kept.parent.parent == tmp_path / "res" / "keep-rollouts" and kept.name == "track-vboc.npz"
    assert rows["InfeasibleError"].get("rollout_path") is None          # nothing to keep: it never ran
    report = runner.invoke(app, ["report", str(kept.parent), "--no-recording", "--json"])
    assert report.exit_code == 0, report.output
    (row,) = json.loads(report.stdout)
    assert row["landing_error_pct"] == pytest.approx(rows["ok"]["landing_error_pct"])
