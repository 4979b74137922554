"""`jumpcli batch`: a failing case is recorded and the batch goes on; thresholds set the exit code;
--resume repeats nothing; 1 and 2 workers agree; CSV results."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from jumpcli.batch import read_results
from jumpcli.cli import app

runner = CliRunner()

# Two reachable forward jumps and one 3 m jump that no liftoff reaches (infeasible).
SWEEP = """name: three
base: forward_jump
controllers: [vboc]
vary:
  landing.target: [[0.25, 0.0], [0.35, 0.1], [3.0, 0.0]]
"""
# What differs between identical runs: wall-clock timings.
TIMING_KEYS = {"wall_time_s", "solve_time_ms", "tick_time_us_median", "real_time_factor"}


@pytest.fixture(scope="module")
def batch_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, object]:
    """The three-case sweep run once with 2 workers."""
    work = tmp_path_factory.mktemp("batch")
    sweep = work / "three.yaml"
    sweep.write_text(SWEEP)
    out = work / "two.jsonl"
    result = runner.invoke(app, ["batch", str(sweep), "-o", str(out), "--workers", "2", "--json"])
    return sweep, out, result


def test_failed_case_is_recorded_and_the_batch_goes_on(batch_run) -> None:
    """All three cases are in the file; the infeasible one with its reason; the others landed."""
    _, out, result = batch_run
    assert result.exit_code == 0, result.output
    rows = read_results(out)
    assert len(rows) == 3
    failed = [r for r in rows if r["status"] != "ok"]
    assert len(failed) == 1 and failed[0]["status"] == "InfeasibleError" and "landing" in failed[0]["error"]
    landed = [r for r in rows if r["status"] == "ok"]
    assert all(r["success"] and r["landing_error_pct"] is not None for r in landed)
    summary = json.loads(result.stdout)["summary"]
    assert summary[0]["count"] == 3 and summary[0]["succeeded"] == 2 and summary[0]["failures"] == 1


@pytest.mark.parametrize("args,code", [
    (["--min-success", "0.6"], 0), (["--min-success", "0.9"], 7),
    (["--max-error-pct", "1000"], 7), (["--max-error-pct", "0.01"], 7),
])
def test_thresholds_set_the_exit_code(batch_run, args: list[str], code: int) -> None:
    """With every case done, --resume only re-judges: 2/3 succeeded; the infeasible case never landed, so
    no --max-error-pct is met (its error counts as infinite)."""
    sweep, out, _ = batch_run
    before = out.read_text()
    result = runner.invoke(app, ["batch", str(sweep), "-o", str(out), "--resume", *args])
    assert result.exit_code == code, result.output
    assert out.read_text() == before
    if code:
        assert "--min-success" in result.stderr or "--max-error-pct" in result.stderr


def test_resume_runs_only_what_is_missing_and_one_worker_agrees(batch_run, tmp_path: Path) -> None:
    """Drop a finished line: --resume runs that case alone; its result (and all of a 1-worker run) match."""
    sweep, out, _ = batch_run
    rows = out.read_text().splitlines()
    partial = tmp_path / "partial.jsonl"
    partial.write_text("\n".join(rows[:2]) + "\n" + rows[2][:20])     # and a torn last line
    result = runner.invoke(app, ["batch", str(sweep), "-o", str(partial), "--resume", "--workers", "1"])
    assert result.exit_code == 0, result.output
    resumed = read_results(partial)
    assert len(resumed) == 3 and [r["case_id"] for r in resumed[:2]] == [json.loads(r)["case_id"] for r in rows[:2]]

    def strip(r: dict) -> dict:
        return {k: v for k, v in r.items() if k not in TIMING_KEYS}

    by_id = {r["case_id"]: strip(r) for r in read_results(out)}
    assert {r["case_id"]: strip(r) for r in resumed} == by_id


def test_csv_results_and_no_overwrite(batch_run, tmp_path: Path) -> None:
    """Results stream to CSV too and read back (the summary uncut at 80 columns); an existing file is never
    overwritten without --resume."""
    sweep, out, _ = batch_run
    csv_out = tmp_path / "r.csv"
    result = runner.invoke(app, ["batch", str(sweep), "-o", str(csv_out), "--workers", "1", "--controllers", "open-loop"],
                           env={"COLUMNS": "80"})
    assert result.exit_code == 0, result.output
    assert "open-loop" in result.stdout and "2/3" in result.stdout and "…" not in result.stdout   # 80 columns, uncut
    rows = read_results(csv_out)
    assert len(rows) == 3 and {r["controller"] for r in rows} == {"open-loop"}
    assert sum(r["status"] == "ok" for r in rows) == 2
    before = csv_out.read_text()
    result = runner.invoke(app, ["batch", str(sweep), "-o", str(csv_out)])
    assert result.exit_code == 2 and "results file exists" in result.stderr
    assert csv_out.read_text() == before


@pytest.mark.parametrize("text,pattern", [
    ("name: s\nbase: spin180\nvary:\n  rotation.angle_deg: []\n", "vary.rotation.angle_deg: expected a non-empty list"),
    ("name: s\nbase: spin180\ntrack: {friction: -1}\n", "track.friction"),
    ("name: s\nbase: spin180\ncontrolers: [vboc]\n", "did you mean 'controllers'"),
])
def test_bad_sweep_is_one_line_and_writes_nothing(tmp_path: Path, text: str, pattern: str) -> None:
    sweep = tmp_path / "s.yaml"
    sweep.write_text(text)
    out = tmp_path / "r.jsonl"
    result = runner.invoke(app, ["batch", str(sweep), "-o", str(out)])
    assert result.exit_code == 2, result.output
    assert pattern in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_runner_takes_any_executor(tmp_path: Path) -> None:
    """run_batch with a user's concurrent.futures executor (what a Dask or Ray adapter provides)."""
    from concurrent.futures import ThreadPoolExecutor

    from jumpcli.batch import expand_cases, load_sweep, run_batch

    sweep = tmp_path / "one.yaml"
    sweep.write_text("name: one\nbase: spin180\ncontrollers: [open-loop]\n")
    cases = expand_cases(load_sweep(sweep))
    with ThreadPoolExecutor(1) as pool:
        rows = run_batch(cases, tmp_path / "one.jsonl", executor=pool)
    assert len(rows) == 1 and rows[0]["status"] == "ok" and rows[0]["controller"] == "open-loop"
    assert read_results(tmp_path / "one.jsonl") == json.loads(json.dumps(rows))


def test_figure_is_a_png(batch_run, tmp_path: Path) -> None:
    """--figure draws the landed cases (error against desired landing position) into a PNG."""
    sweep, out, _ = batch_run
    fig = tmp_path / "fig.png"
    result = runner.invoke(app, ["batch", str(sweep), "-o", str(out), "--resume", "--figure", str(fig)])
    assert result.exit_code == 0, result.output
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and fig.stat().st_size > 10_000
    result = runner.invoke(app, ["batch", str(sweep), "-o", str(out), "--resume", "--figure", str(tmp_path / "f.svg")])
    assert result.exit_code == 2 and "--figure must end in .png" in result.stderr


def test_a_results_line_nested_past_the_recursion_limit_is_no_row(tmp_path: Path) -> None:
    """A line of 100 000 nested objects is skipped like a torn one (it was exit 1, RecursionError, in compare)."""
    path = tmp_path / "r.jsonl"
    path.write_text('{"case_id": "a", "success": true}\n' + '{"a":' * 100_000 + "1" + "}" * 100_000 + "\n")
    assert read_results(path) == [{"case_id": "a", "success": True}]
