"""`batch`'s per-case time limit (`--case-timeout`, `run_batch(case_timeout_s=...)`): a case past it is stopped (its
worker process killed and replaced), recorded as failed ("timed out after N s"), the batch goes on, the results file
stays whole, and the exit code is a failed case's (7 under --max-error-pct); a generous limit changes nothing."""

from __future__ import annotations

import json
import multiprocessing
import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from typer.testing import CliRunner

from jumpcli.batch import expand_cases, load_sweep, read_results, run_batch
from jumpcli.cli import app
from jumpcli.errors import InputError

runner = CliRunner()

TWO_JUMPS = """name: two
base: forward_jump
controllers: [vboc, open-loop]
vary:
  landing.target: [[0.2, 0.0], [0.3, 0.0]]
"""


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _whole_lines(path: Path) -> list[dict]:
    text = path.read_text()
    assert text.endswith("\n")
    return [json.loads(line) for line in text.splitlines()]


def test_a_tiny_limit_stops_every_case_and_the_batch_goes_on(tmp_path: Path) -> None:
    """A real case cannot plan and simulate in 10 ms: each of the four is stopped in turn on one worker, replaced
    for the next, and has its row; exit 7 under --max-error-pct, like any case that did not land."""
    sweep = tmp_path / "two.yaml"
    sweep.write_text(TWO_JUMPS)
    out = tmp_path / "r.jsonl"
    result = runner.invoke(app, ["batch", str(sweep), "-o", str(out), "-j", "1", "--case-timeout", "0.01",
                                 "--max-error-pct", "5", "--json"])
    assert result.exit_code == 7, result.output
    assert json.loads(result.stdout)["status"] == "short"
    rows = _whole_lines(out)
    assert len(rows) == 4 and {r["status"] for r in rows} == {"timed_out"}
    assert all(r["error"].startswith("timed out after 0.01 s") and r["success"] is False for r in rows)
    assert "timed out after 0.01 s" in result.stderr
    assert multiprocessing.active_children() == []           # every worker stopped and reaped


def test_a_generous_limit_changes_nothing(tmp_path: Path) -> None:
    """The same cases under a limit they stay within: the rows of a batch with no limit, but for the timings."""
    sweep = tmp_path / "two.yaml"
    sweep.write_text(TWO_JUMPS)
    cases = expand_cases(load_sweep(sweep))
    timings = {"wall_time_s", "solve_time_ms", "tick_time_us_median", "real_time_factor"}

    def strip(rows: list[dict]) -> list[dict]:
        return [{k: v for k, v in r.items() if k not in timings} for r in rows]

    limited = run_batch(cases, tmp_path / "limited.jsonl", workers=1, case_timeout_s=600.0)
    unlimited = run_batch(cases, tmp_path / "unlimited.jsonl", workers=1, case_timeout_s=0)
    assert [r["status"] for r in limited] == ["ok"] * 4
    assert strip(limited) == strip(unlimited)


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads /proc")
def test_a_stuck_worker_is_killed_and_replaced(tmp_path: Path, plugin_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """A controller that never returns and ignores SIGTERM: its worker is killed (gone after the batch), its case
    recorded as timed out, and the next case runs on a new worker (an unreachable target, refused as infeasible)."""
    hang_dir = tmp_path / "hung"
    hang_dir.mkdir()
    monkeypatch.setenv("JUMPCLI_TEST_HANG_DIR", str(hang_dir))     # before the workers start: they inherit it
    sweep = tmp_path / "hang.yaml"
    sweep.write_text("name: hang\nmotions:\n  - {name: near, landing: {target: [0.3, 0.0]}}\n"
                     "  - {name: far, landing: {target: [3.0, 0.0]}}\ncontrollers: [plugin_controllers:Hangs]\n")
    out = tmp_path / "r.jsonl"
    rows = run_batch(expand_cases(load_sweep(sweep)), out, workers=1, case_timeout_s=15.0)
    assert [(r["motion"], r["status"]) for r in rows] == [("near", "timed_out"), ("far", "InfeasibleError")]
    assert rows[0]["error"] == "timed out after 15 s (its worker process was stopped)"
    assert rows[0]["robot"] == "mini_cheetah" and rows[0]["provenance"]["controller"]
    (hung,) = [int(p.name) for p in hang_dir.iterdir()]
    assert not _alive(hung)
    assert _whole_lines(out) == rows


def test_a_worker_that_dies_loses_only_its_case(tmp_path: Path, plugin_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """DiesOnce kills its own worker on its first tick: no row for it (exit 10, --resume runs it again); the VBOC
    case of the same batch has its row."""
    monkeypatch.setenv("JUMPCLI_TEST_DIES_ONCE", str(tmp_path / "died-once"))
    out = tmp_path / "r.jsonl"
    result = runner.invoke(app, ["batch", "smoke", "--controllers", "plugin_controllers:DiesOnce,vboc", "-o",
                                 str(out), "-j", "1"])
    assert result.exit_code == 10, result.output
    assert "(plugin_controllers:DiesOnce): its worker process died" in result.stderr
    assert [r["controller"] for r in read_results(out)] == ["vboc"]


@pytest.mark.parametrize("args,needle", [
    (["--case-timeout", "-1"], "--case-timeout: expected a finite number of seconds >= 0 (0: no limit), got -1"),
    (["--case-timeout", "nan"], "--case-timeout: expected a finite number of seconds >= 0"),
    (["--case-timeout", "5", "--scheduler", "tcp://127.0.0.1:1"], "--case-timeout: stops local worker processes"),
])
def test_bad_limits_are_refused_before_any_case_runs(tmp_path: Path, args: list[str], needle: str) -> None:
    out = tmp_path / "r.jsonl"
    result = runner.invoke(app, ["batch", "smoke", "-o", str(out), *args])
    assert result.exit_code == 2 and needle in result.stderr, result.output
    assert not out.exists()


def test_an_executor_of_yours_takes_no_limit(tmp_path: Path) -> None:
    cases = expand_cases(load_sweep(Path("smoke")))
    with pytest.raises(InputError, match="--case-timeout: the time limit stops local worker processes"):
        run_batch(cases, tmp_path / "r.jsonl", executor=ThreadPoolExecutor(1), case_timeout_s=5.0)


@pytest.mark.parametrize("worker,second", [
    ("stuck_planning", "timed out after 5 s: planning its motion, which it shares with its vboc case, ran past the "
                       "limit"),
    ("stuck_after_planning", "timed out after 5 s (its worker process was stopped)"),
])
def test_the_rest_of_a_stopped_group_runs_again_unless_its_plan_was_what_ran_long(plugin_path: Path, worker: str,
                                                                                   second: str) -> None:
    """Workers stuck at a known point of a group's first case (tests/pool_workers.py), the smoke sweep's two cases of
    one motion: stopped while planning the motion they share, the other case gets a row without running (the same
    plan would run as long); stopped after the plan, the other case runs on a new worker (stuck there too, and
    stopped in its turn)."""
    import pool_workers

    from jumpcli.batch import _LocalPool, case_groups

    (group,) = case_groups(expand_cases(load_sweep(Path("smoke"))))
    rows: list[dict] = []
    assert _LocalPool(1, None, 5.0, worker_main=getattr(pool_workers, worker)).run([group], rows.append) == []
    assert [(r["case_id"], r["controller"]) for r in rows] == [(c.case_id, c.controller) for c in group]
    assert [r["error"] for r in rows] == ["timed out after 5 s (its worker process was stopped)", second]
    assert {r["status"] for r in rows} == {"timed_out"} and rows[0]["motion"] == "stuck"
    assert multiprocessing.active_children() == []
