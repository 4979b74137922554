"""`jumpcli plan` end to end: output files, JSON, and one clear line per bad input with its exit code."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from jumpcli.cli import app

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


def test_motions_lists_bundled_motions_by_kind_and_the_sweeps():
    """`jumpcli motions --json` lists every bundled motion as static or running, and every bundled sweep."""
    from jumpcli.batch import bundled_sweeps
    from jumpcli.plan.motion import bundled_motions

    result = runner.invoke(app, ["motions", "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    kinds = {row["name"]: row["kind"] for row in data["motions"]}
    assert set(kinds) == set(bundled_motions())
    assert kinds["flip"] == kinds["backflip"] == kinds["forward_jump"] == "static"
    assert kinds["trot_gap"] == kinds["pronk_jump"] == "running"
    sweeps = {row["name"]: row for row in data["sweeps"]}
    assert set(sweeps) == set(bundled_sweeps()) >= {"paper_study", "running_study"}
    assert sweeps["paper_study"]["cases"] == 80 and "Fig. 5" in sweeps["paper_study"]["description"]
    # Counted without building the cases: the same counts as the validated, expanded sweeps.
    from jumpcli.batch import expand_cases, load_sweep

    assert {name: row["cases"] for name, row in sweeps.items()} == {
        name: len(expand_cases(load_sweep(path))) for name, path in bundled_sweeps().items()}
    # The table says the same, and names the flip for what it is.
    text = runner.invoke(app, ["motions"], env={"COLUMNS": "200"}).stdout
    assert "bundled sweeps" in text and "running_study" in text
    flip_line = next(line for line in text.splitlines() if line.split()[:1] == ["flip"])
    assert flip_line.split()[1:3] == ["static", "stand"] and "backflip in place" in flip_line


BAD = [
    ("malformed YAML", "name: x\nlanding: {target: [0.3, 0.0\n", 2, r"m\.yaml: line \d+.*malformed YAML"),
    ("unknown key", "name: x\nlandng: {target: [0.3, 0.0]}\n", 2, r"m\.yaml: landng: unknown key \(did you mean 'landing'\?\)"),
    ("unknown nested key", "name: x\nphysics: {muu: 1.0}\n", 2, r"physics\.muu: unknown key \(did you mean 'mu'\?\)"),
    ("wrong type", "name: x\ntakeoff: {dt: '20 ms'}\n", 2, r"takeoff\.dt: expected a number"),
    ("negative dt", "name: x\ntakeoff: {dt: -0.02}\n", 2, r"takeoff\.dt: must be >= 0\.005 s"),
    ("NaN", "name: x\nphysics: {mu: .nan}\n", 2, r"physics\.mu: must be finite"),
    ("absurd target", "name: x\nlanding: {target: [1.0e+308, 0.0]}\n", 2, r"landing\.target\[0\]: must be <= 40 m"),
    ("bad axis", "name: x\nrotation: {axis: pich, angle_deg: 90}\n", 2, r"rotation\.axis: unknown axis 'pich' \(did you mean 'pitch'\?\)"),
    ("missing name", "landing: {target: [0.3, 0.0]}\n", 2, r"name: missing"),
    ("unreachable target", "name: x\nlanding: {target: [0.2, 0.0, 1.5]}\n", 3, r"landing\.target: touchdown COM height"),
    ("beyond reach", "name: x\nlanding: {target: [1.5, 0.0]}\nreference: {gamma: 0.3}\n", 3, r"landing\.target"),
]


@pytest.mark.parametrize("case,text,code,pattern", BAD, ids=[b[0] for b in BAD])
def test_bad_input_one_line_exit_code_no_file(tmp_path, case, text, code, pattern):
    """Each bad input gives one line naming file and field, its documented exit code (2 bad input, 3 infeasible),
    no traceback and no output file; with --json the error object says the same."""
    result, out = _plan(tmp_path, text)
    assert result.exit_code == code, result.output
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, result.stderr
    import re

    assert re.search(pattern, lines[0]), lines[0]
    assert "Traceback" not in result.output
    assert not out.exists() and not (out.parent.exists() and any(out.parent.iterdir()))
    result, _ = _plan(tmp_path, text, "--json")
    error = json.loads(result.stdout)
    assert error == {"status": {2: "bad_input", 3: "infeasible"}[code], "error": lines[0][len("error: "):],
                     "exit_code": code}


def test_solver_failure_exit_code(tmp_path):
    """An IPOPT failure (iteration cap hit) exits 4 (solver failure), says so in JSON and writes nothing."""
    result, out = _plan(tmp_path, GOOD, "--max-iter", "2", "--json")
    assert result.exit_code == 4
    error = json.loads(result.stdout)
    assert error["status"] == "solver_failed" and error["exit_code"] == 4
    assert "Maximum_Iterations_Exceeded" in error["error"] and error["error"] in result.stderr
    assert not out.exists()


@pytest.mark.parametrize("solver", ["ipopt", "fatrop"])
def test_plan_with_each_solver(tmp_path, solver):
    """--solver ipopt and --solver fatrop plan with that solver alone, land on the target, and the plan
    file records the solver asked for."""
    from jumpcli.plan.planfile import read_header

    result, out = _plan(tmp_path, GOOD, "--solver", solver, "--json")
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["solver"] == solver and data["solver_status"] == "Solve_Succeeded"
    assert abs(data["predicted_landing"][0] - 0.3) < 0.03
    header, _ = read_header(out)
    from jumpcli.plan.trajopt import planning_code_sha256

    assert header["planning"] == {"solver": solver, "max_iter": 300, "riccati": "discrete",
                                  "code": planning_code_sha256()}
    assert header["stats"]["solver"] == solver


def test_mistyped_solver_gets_a_did_you_mean(tmp_path):
    """`--solver ipot`: one line with a did-you-mean, exit 2, nothing planned or written."""
    result, out = _plan(tmp_path, GOOD, "--solver", "ipot")
    assert result.exit_code == 2
    assert result.stderr.strip() == "error: --solver: unknown solver 'ipot' (did you mean 'ipopt'?)"
    assert not out.parent.exists()


def test_missing_file_and_unknown_motion(tmp_path, monkeypatch):
    """A motion that is neither a file nor a bundled name is bad input (exit 2), with a suggestion."""
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["plan", "backflp"])
    assert result.exit_code == 2
    assert "did you mean the bundled 'backflip'" in result.stderr


def test_debug_shows_traceback(tmp_path):
    """--debug adds the traceback to the error line."""
    result, _ = _plan(tmp_path, "name: x\ntakeoff: {dt: -1}\n", "--debug")
    assert result.exit_code == 2
    assert "Traceback" in result.stderr


def test_internal_error_is_exit_1_with_its_json(tmp_path, monkeypatch):
    """An exception that is no jumpcli error (a bug) is one line, exit 1, and a JSON error object with --json;
    the planning code raising inside the CLI process stands in for the bug (the CLI's mapping is what is tested)."""
    from jumpcli import pipeline

    def broken(*args, **kwargs):
        raise RuntimeError("a bug in the planner")

    monkeypatch.setattr(pipeline, "plan_motion", broken)
    result, out = _plan(tmp_path, GOOD, "--json")
    assert result.exit_code == 1
    assert result.stderr.strip() == "error: internal error: RuntimeError: a bug in the planner"
    assert json.loads(result.stdout) == {"status": "internal_error", "exit_code": 1,
                                         "error": "internal error: RuntimeError: a bug in the planner"}
    assert not out.parent.exists()
