"""`jumpcli plan` end to end: output files, JSON, and one clear line per bad input with its exit code."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from jumpcli.cli import app
from jumpcli.errors import InfeasibleError, InputError, SolverError

runner = CliRunner()

GOOD = "name: hop\nlanding: {target: [0.3, 0.0]}\n"


def _plan(tmp_path: Path, text: str, *extra: str):
    motion = tmp_path / "m.yaml"
    motion.write_text(text)
    out = tmp_path / "out" / "plan.npz"
    result = runner.invoke(app, ["plan", str(motion), "-o", str(out), *extra])
    return result, out


def test_plan_json_reports_the_solve(tmp_path):
    """--json prints one object with the documented keys, and the plan file exists."""
    result, out = _plan(tmp_path, GOOD, "--json")
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    for key in ("status", "solve_time_ms", "build_time_ms", "iterations", "plan_path", "predicted_landing", "target_landing"):
        assert key in data
    assert data["status"] == "ok" and Path(data["plan_path"]) == out and out.is_file()
    assert abs(data["predicted_landing"][0] - 0.3) < 0.03


def test_plan_finds_bundled_motion_by_name(tmp_path, monkeypatch):
    """`jumpcli plan spin180` plans the bundled motion into runs/spin180/plan.npz of the working directory."""
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["plan", "spin180.yaml"])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "runs" / "spin180" / "plan.npz").is_file()
    assert "predicted landing" in result.stdout


def test_motions_lists_bundled():
    """`jumpcli motions --json` lists every bundled motion."""
    result = runner.invoke(app, ["motions", "--json"])
    names = {row["name"] for row in json.loads(result.stdout)}
    assert {"backflip", "spin180", "forward_jump", "trot_gap"} <= names


BAD = [
    ("malformed YAML", "name: x\nlanding: {target: [0.3, 0.0\n", InputError, r"m\.yaml: line \d+.*malformed YAML"),
    ("unknown key", "name: x\nlandng: {target: [0.3, 0.0]}\n", InputError, r"m\.yaml: landng: unknown key \(did you mean 'landing'\?\)"),
    ("unknown nested key", "name: x\nphysics: {muu: 1.0}\n", InputError, r"physics\.muu: unknown key \(did you mean 'mu'\?\)"),
    ("wrong type", "name: x\ntakeoff: {dt: '20 ms'}\n", InputError, r"takeoff\.dt: expected a number"),
    ("negative dt", "name: x\ntakeoff: {dt: -0.02}\n", InputError, r"takeoff\.dt: must be >= 0\.005 s"),
    ("NaN", "name: x\nphysics: {mu: .nan}\n", InputError, r"physics\.mu: must be finite"),
    ("bad axis", "name: x\nrotation: {axis: pich, angle_deg: 90}\n", InputError, r"rotation\.axis: unknown axis 'pich' \(did you mean 'pitch'\?\)"),
    ("missing name", "landing: {target: [0.3, 0.0]}\n", InputError, r"name: missing"),
    ("unreachable target", "name: x\nlanding: {target: [0.2, 0.0, 1.5]}\n", InfeasibleError, r"landing\.target: touchdown COM height"),
    ("beyond reach", "name: x\nlanding: {target: [1.5, 0.0]}\nreference: {gamma: 0.3}\n", InfeasibleError, r"landing\.target"),
]


@pytest.mark.parametrize("case,text,err,pattern", BAD, ids=[b[0] for b in BAD])
def test_bad_input_one_line_exit_code_no_file(tmp_path, case, text, err, pattern):
    """Each bad input gives one line naming file and field, its exit code, no traceback and no output file."""
    result, out = _plan(tmp_path, text)
    assert result.exit_code == err.exit_code, result.output
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, result.stderr
    import re

    assert re.search(pattern, lines[0]), lines[0]
    assert "Traceback" not in result.output
    assert not out.exists() and not (out.parent.exists() and any(out.parent.iterdir()))


def test_solver_failure_exit_code(tmp_path):
    """An IPOPT failure (iteration cap hit) exits with the solver code and writes nothing."""
    result, out = _plan(tmp_path, GOOD, "--max-iter", "2", "--json")
    assert result.exit_code == SolverError.exit_code
    assert json.loads(result.stdout)["status"] == "solver_failed"
    assert "Maximum_Iterations_Exceeded" in result.stderr
    assert not out.exists()


def test_missing_file_and_unknown_motion(tmp_path, monkeypatch):
    """A motion that is neither a file nor a bundled name is bad input, with a suggestion."""
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["plan", "backflp"])
    assert result.exit_code == InputError.exit_code
    assert "did you mean the bundled 'backflip'" in result.stderr


def test_debug_shows_traceback(tmp_path):
    """--debug adds the traceback to the error line."""
    result, _ = _plan(tmp_path, "name: x\ntakeoff: {dt: -1}\n", "--debug")
    assert result.exit_code == InputError.exit_code
    assert "Traceback" in result.stderr
