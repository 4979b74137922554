"""Each command reads and checks its inputs once: `track` its motion file and its plan file, `report` its plan
and rollout files, and a running jump's run-up geometry is checked once. Counted by wrapping the functions
that read the files (``Path.read_text``, ``numpy.load``) and the geometry check; each wrapper calls the real
one."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import jumpcli.run.running as running
from jumpcli.cli import app
from jumpcli.pipeline import planning_options
from jumpcli.plan.planfile import save_plan
from jumpcli.plan.planner import Plan

runner = CliRunner()


@pytest.fixture
def reads(monkeypatch: pytest.MonkeyPatch) -> Counter:
    """How often each file (resolved path) is read, and ``check_running`` called, from now on."""
    counts: Counter = Counter()
    path_open, load, check_running = Path.open, np.load, running.check_running

    def counted_open(self: Path, mode: str = "r", *args, **kwargs):
        # Every read of a path (Path.read_text and read_bytes open it too; jumpcli.yamlio reads at most its
        # size cap through it).
        if "r" in mode and "+" not in mode:
            counts[self.resolve()] += 1
        return path_open(self, mode, *args, **kwargs)

    def counted_load(file, *args, **kwargs):
        counts[Path(file).resolve()] += 1
        return load(file, *args, **kwargs)

    def counted_check_running(*args, **kwargs):
        counts["check_running"] += 1
        return check_running(*args, **kwargs)

    monkeypatch.setattr(Path, "open", counted_open)
    monkeypatch.setattr(np, "load", counted_load)
    monkeypatch.setattr(running, "check_running", counted_check_running)
    return counts


def _motion_with_plan(work: Path, plan: Plan) -> Path:
    """A motion file of ``plan``'s text in ``work``, its up-to-date plan file in runs/<motion>/ (reused by track)."""
    motion = work / "m.yaml"
    motion.write_text(plan.spec.text)
    save_plan(plan, work / "runs" / plan.spec.name / "plan.npz", planning_options())
    return motion


def test_track_and_report_read_each_file_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, reads: Counter,
                                              bundled_plans: dict[str, Plan]) -> None:
    """`track MOTION` reads the motion file and its reused plan file once each; `track PLAN` the plan once;
    `report RUN` the plan and each rollout once."""
    monkeypatch.chdir(tmp_path)
    motion = _motion_with_plan(tmp_path, bundled_plans["spin180"])
    plan_path = (tmp_path / "runs/spin180/plan.npz").resolve()
    result = runner.invoke(app, ["track", "m.yaml", "--json"])
    assert result.exit_code == 0, result.output
    assert '"plan_reused": true' in result.stdout
    assert reads[motion.resolve()] == 1 and reads[plan_path] == 1, reads
    reads.clear()
    result = runner.invoke(app, ["track", "runs/spin180/plan.npz", "-c", "open-loop", "--json"])
    assert result.exit_code == 0, result.output
    assert reads[plan_path] == 1 and reads[motion.resolve()] == 0, reads
    reads.clear()
    result = runner.invoke(app, ["report", "runs/spin180", "--json", "--no-recording"])
    assert result.exit_code == 0, result.output
    rollouts = sorted((tmp_path / "runs/spin180").glob("track-*.npz"))
    assert len(rollouts) == 2
    assert reads[plan_path] == 1 and all(reads[p.resolve()] == 1 for p in rollouts), reads


def test_track_of_a_running_motion_reads_and_checks_it_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                            reads: Counter, bundled_plans: dict[str, Plan]) -> None:
    """`track RUNNING_MOTION` reads the motion file and its plan file once each and checks the run-up geometry
    once (before planning; the run reuses that check)."""
    monkeypatch.chdir(tmp_path)
    motion = _motion_with_plan(tmp_path, bundled_plans["trot_gap"])
    result = runner.invoke(app, ["track", "m.yaml", "--charge-clock", "none", "--plan-latency", "0.05", "--json"])
    assert result.exit_code in (0, 8), result.output
    assert reads[motion.resolve()] == 1 and reads[(tmp_path / "runs/trot_gap/plan.npz").resolve()] == 1, reads
    assert reads["check_running"] == 1, reads


def test_a_batch_plans_each_motion_once_for_its_builtin_controllers(monkeypatch: pytest.MonkeyPatch) -> None:
    """The cases of one motion and track options under the built-in controllers run as one task on one plan
    (counted by wrapping ``plan_motion``), and give the rows each case gives alone; a plugin controller's case is
    a task of its own. A running jump's nominal plan is not made twice either (run_running gets it)."""
    import jumpcli.plan.planner as planner
    from jumpcli.batch import Case, case_groups, run_case, run_cases

    text = Path(__file__).parent.parent.joinpath("jumpcli", "motions", "pronk_jump.yaml").read_text()
    cases = [Case(case_id=c, label="pronk", controller=c, motion_text=text, motion_source="pronk_jump.yaml")
             for c in ("vboc", "open-loop")]
    plugin = Case(case_id="p", label="pronk", controller="plugin_controllers:PDComController", motion_text=text,
                  motion_source="pronk_jump.yaml")
    assert [len(g) for g in case_groups([cases[0], plugin, cases[1]])] == [2, 1]
    calls: Counter = Counter()
    plan_motion = planner.plan_motion

    def counted(*args, **kwargs):
        # The nominal plans; the trigger's plans from the measured state (``start``) are the jump's own.
        if kwargs.get("start") is None and len(args) < 3:
            calls["plan_motion"] += 1
        return plan_motion(*args, **kwargs)

    monkeypatch.setattr(planner, "plan_motion", counted)
    monkeypatch.setattr(running, "plan_motion", counted)
    monkeypatch.setattr("jumpcli.pipeline.plan_motion", counted)
    rows = run_cases(cases)
    assert calls["plan_motion"] == 1
    alone = [run_case(c) for c in cases]
    assert calls["plan_motion"] == 3

    def result(row: dict) -> tuple:
        return row["success"], row["landing_error_horizontal_m"], row["touchdown_com"]

    assert [result(r) for r in rows] == [result(r) for r in alone]
