"""`jumpcli report`: the table's numbers are the run files' metrics; the recording reads back; bad runs; --figure."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
try:
    from rerun.chunk import RrdReader
except ImportError:           # rerun-sdk 0.32, the oldest supported, keeps it in rerun.experimental
    from rerun.experimental import RrdReader
from typer.testing import CliRunner

from jumpcli.cli import app
from jumpcli.plan.planfile import save_plan
from jumpcli.run.rollout import load_rollout, save_rollout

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
        assert f"plots/com_pos_m/x/{source}" in entities
        assert any(e.startswith(f"world/{source}/robot/") for e in entities)
    assert "world/reference/com_path" in entities and "world/target" in entities


def test_report_reads_a_rollout_written_elsewhere(run_dir: Path, monkeypatch: pytest.MonkeyPatch,
                                                  tmp_path: Path) -> None:
    """A rollout `track -o` put outside its run folder, under another name, is reported with the plan its header
    names (it was read as a plan file and refused)."""
    monkeypatch.chdir(run_dir)
    src = run_dir / "runs/forward_jump/track-vboc.npz"
    elsewhere = save_rollout(load_rollout(src), tmp_path / "mine.npz")
    result = runner.invoke(app, ["report", str(elsewhere), "--json", "--no-recording"])
    assert result.exit_code == 0, result.output
    rows = json.loads(result.stdout)
    assert len(rows) == 1 and rows[0]["controller"] == "vboc"
    assert rows[0]["landing_error_pct"] == pytest.approx(load_rollout(src).metrics.landing_error_pct)


def test_report_markdown_table(run_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """--markdown prints a pasteable table: a header, a rule and one line per rollout."""
    monkeypatch.chdir(run_dir)
    result = runner.invoke(app, ["report", "--markdown", "--no-recording"])
    assert result.exit_code == 0, result.output
    lines = result.stdout.strip().splitlines()
    assert lines[0].startswith("| motion | controller |") and lines[1].startswith("|---")
    assert len(lines) == 4 and all("forward_jump" in line for line in lines[2:])


def _result_cells(table: str) -> list[str]:
    """The landing table's result column, one string per row (its wrapped lines joined with spaces)."""
    lines = table.splitlines()
    head = next(i for i, line in enumerate(lines) if line.rstrip().endswith("result"))
    col = lines[head].rindex("result")
    rows: list[list[str]] = []
    for line in lines[head + 2:]:
        if not line.strip():
            continue
        if line[:col].split() and line[:col].split()[0] in ("forward_jump", "trot_gap"):
            rows.append([])
        rows[-1].append(line[col:].strip())
    return [" ".join(" ".join(r).split()) for r in rows]


def _table_at_80_columns(args: list[str]) -> str:
    result = runner.invoke(app, ["report", *args, "--no-recording"], env={"COLUMNS": "80"})
    assert result.exit_code == 0, result.output
    out = result.stdout
    assert "…" not in out and max(len(line) for line in out.splitlines()) <= 80
    return out


def test_landing_table_fits_80_columns_uncut(run_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """At 80 columns (not a terminal) no landing-table cell is cut: every number is whole, as in --json."""
    monkeypatch.chdir(run_dir)
    rows = json.loads(runner.invoke(app, ["report", "--json", "--no-recording"]).stdout)
    out = _table_at_80_columns([])
    for row in rows:
        for text in (f"{row['target_landing'][0]:.3f}, {row['target_landing'][1]:.3f}",
                     f"{row['touchdown_com'][0]:.3f}, {row['touchdown_com'][1]:.3f}",
                     f"{row['landing_error_horizontal_m']:.3f}", f"{row['landing_error_pct']:.2f} %",
                     f"{row['solve_time_ms']:.1f}", row["controller"], row["motion"]):
            assert text in out, text
    assert _result_cells(out) == ["success" if r["success"] else f"failed: {r['failures'][0]}" for r in rows]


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


@pytest.fixture(scope="module")
def running_dir(tmp_path_factory: pytest.TempPathFactory, trot_gap_runs, bundled_plans) -> Path:
    """A working directory with runs/trot_gap: its nominal plan file and the session's VBOC and open-loop runs."""
    work = tmp_path_factory.mktemp("report_running")
    run = work / "runs" / "trot_gap"
    save_plan(bundled_plans["trot_gap"], run / "plan.npz")
    for controller, result in trot_gap_runs.items():
        save_rollout(result.rollout, run / f"track-{controller}.npz")
    return work


def test_report_figure_writes_fig6(running_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """--figure draws Fig. 6 of the running jump as a PNG beside the recording, which holds the Fig. 6 view."""
    monkeypatch.chdir(running_dir)
    result = runner.invoke(app, ["report", "runs/trot_gap", "--figure", "figs/fig6.png", "--json"])
    assert result.exit_code == 0, result.output
    assert (running_dir / "figs/fig6.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "figure: figs/fig6.png" in result.stderr
    assert [r["controller"] for r in json.loads(result.stdout)] == ["open-loop", "vboc"]
    entities = {chunk.entity_path.lstrip("/") for chunk in RrdReader(running_dir / "runs/trot_gap/report.rrd").stream()}
    assert {"fig6/com_z_m/reference", "fig6/com_z_m/optimization", "fig6/com_z_m/vboc",
            "fig6/pitch_deg/open_loop", "marks/vboc/trigger", "marks/open_loop/takeoff_start"} <= entities


def test_landing_table_names_the_failure(running_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A failed run's row says what went wrong first (the metrics' first failure), whole, at 80 columns."""
    monkeypatch.chdir(running_dir)
    rows = json.loads(runner.invoke(app, ["report", "runs/trot_gap", "--json", "--no-recording"]).stdout)
    failed = [r for r in rows if not r["success"]]
    assert failed, "the open-loop trot_gap jump is expected to fail"
    out = _table_at_80_columns(["runs/trot_gap"])
    assert _result_cells(out) == ["success" if r["success"] else f"failed: {r['failures'][0]}" for r in rows]


def test_report_rollout_files_of_one_run_are_one_recording(running_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Two rollout files of one run folder are one run: -o takes them, one recording holds both."""
    monkeypatch.chdir(running_dir)
    out = running_dir / "both.rrd"
    result = runner.invoke(app, ["report", "runs/trot_gap/track-vboc.npz", "runs/trot_gap/track-open-loop.npz",
                                 "-o", str(out), "--json"])
    assert result.exit_code == 0, result.output
    assert [r["controller"] for r in json.loads(result.stdout)] == ["vboc", "open-loop"]
    entities = {chunk.entity_path.lstrip("/") for chunk in RrdReader(out).stream()}
    assert {"world/vboc/com", "world/open_loop/com", "fig6/vel_x_mps/open_loop"} <= entities


def test_bad_figure_input_writes_nothing(run_dir: Path, running_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """No running jump among the runs, or a figure path not .png: one line, exit 2, no figure, no recording."""
    monkeypatch.chdir(run_dir)
    rrd = run_dir / "runs/forward_jump/report.rrd"
    runner.invoke(app, ["report", "runs/forward_jump"])
    before = rrd.stat().st_mtime_ns
    running_rrd = running_dir / "runs/trot_gap/report.rrd"
    running_before = running_rrd.stat().st_mtime_ns if running_rrd.exists() else None
    for args, pattern in ((["runs/forward_jump", "--figure", "fig.png"], "no running jump among the given runs"),
                          ([str(running_dir / "runs/trot_gap"), "--figure", "fig.svg"], "--figure must end in .png"),
                          (["runs/forward_jump", "--figure", "fig.png", "--no-recording"], "no running jump")):
        result = runner.invoke(app, ["report", *args])
        assert result.exit_code == 2, result.output
        assert pattern in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert not (run_dir / "fig.png").exists() and not (run_dir / "fig.svg").exists()
    assert rrd.stat().st_mtime_ns == before
    assert (running_rrd.stat().st_mtime_ns if running_rrd.exists() else None) == running_before
