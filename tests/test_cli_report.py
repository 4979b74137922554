"""`jumpcli report`: the table's numbers are the run files' metrics; the recording reads back; bad runs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from rerun.chunk import RrdReader
from typer.testing import CliRunner

from jumpcli.cli import app
from jumpcli.rollout import load_rollout

runner = CliRunner()


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A working directory with forward_jump planned and tracked by both controllers."""
    work = tmp_path_factory.mktemp("report")
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(work)
        for controller in ("vboc", "open-loop"):
            result = runner.invoke(app, ["track", "forward_jump", "-c", controller, "--json"])
            assert result.exit_code == 0, result.output
    return work


def test_report_rows_equal_the_run_files(run_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """`report --json` (latest run) gives one row per rollout whose numbers are the files' metrics."""
    monkeypatch.chdir(run_dir)
    result = runner.invoke(app, ["report", "--json"])
    assert result.exit_code == 0, result.output
    rows = json.loads(result.stdout)
    assert [r["controller"] for r in rows] == ["open-loop", "vboc"]
    for row in rows:
        m = load_rollout(run_dir / row["rollout_path"]).metrics
        assert row["motion"] == "forward_jump"
        assert row["touchdown_com"] == pytest.approx(list(m.touchdown_com_m))
        assert row["landing_error_m"] == pytest.approx(list(m.landing_error_m))
        assert row["landing_error_pct"] == pytest.approx(m.landing_error_pct)
        assert row["target_landing"] == pytest.approx(list(m.target_landing_m))
        assert row["success"] == m.success
        assert row["solve_time_ms"] > 0
    assert (run_dir / "runs/forward_jump/report.rrd").is_file()


def test_report_recording_holds_both_controllers(run_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The .rrd of the run folder reads back with rerun's reader and holds the reference and both rollouts."""
    monkeypatch.chdir(run_dir)
    out = run_dir / "both.rrd"
    result = runner.invoke(app, ["report", "runs/forward_jump", "-o", str(out)])
    assert result.exit_code == 0, result.output
    entities = {chunk.entity_path.lstrip("/") for chunk in RrdReader(out).stream()}
    for source in ("vboc", "open_loop"):
        assert f"world/{source}/com_path" in entities
        assert f"phase/{source}" in entities
        assert f"plots/com_x/{source}" in entities
        assert any(e.startswith(f"world/{source}/robot/") for e in entities)
    assert "world/reference/com_path" in entities and "world/target" in entities


def test_report_markdown_table(run_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """--markdown prints a pasteable table: a header, a rule and one line per rollout."""
    monkeypatch.chdir(run_dir)
    result = runner.invoke(app, ["report", "--markdown", "--no-recording"])
    assert result.exit_code == 0, result.output
    lines = result.stdout.strip().splitlines()
    assert lines[0].startswith("| motion | controller |") and lines[1].startswith("|---")
    assert len(lines) == 4 and all("forward_jump" in line for line in lines[2:])


def test_bad_report_input_writes_nothing(run_dir: Path, monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """An empty folder, a missing path or a foreign file: one line, non-zero exit, no recording touched."""
    monkeypatch.chdir(run_dir)
    rrd = run_dir / "runs/forward_jump/report.rrd"
    runner.invoke(app, ["report"])
    before = rrd.stat().st_mtime_ns
    (tmp_path / "foreign.npz").write_bytes(b"not a zip")
    for args, code, pattern in (([str(tmp_path)], 2, "not a run folder"),
                                (["runs/forward_jump", "nothere"], 2, "no such run folder or file"),
                                ([str(tmp_path / "foreign.npz")], 5, "not a jumpcli file")):
        result = runner.invoke(app, ["report", *args])
        assert result.exit_code == code, result.output
        assert pattern in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert rrd.stat().st_mtime_ns == before
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["report"])
    assert result.exit_code == 2 and "no runs yet" in result.stderr
