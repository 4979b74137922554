"""`jumpcli track` end to end: the rollout file, its JSON, the plan it picks, and bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from jumpcli.cli import app
from jumpcli.rollout import load_rollout

runner = CliRunner()

TRACK_KEYS = ("controller", "success", "liftoff_time", "touchdown_time", "touchdown_com", "target_landing",
              "landing_error_m", "landing_error_pct", "liftoff_velocity_error", "max_orientation_error_deg",
              "torque_saturation_ticks", "qp_failures", "tick_time_us")


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("track")


@pytest.fixture(scope="module")
def tracked(workdir: Path) -> dict:
    """`jumpcli track spin180 --json` run once in a fresh working directory."""
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(workdir)
        result = runner.invoke(app, ["track", "spin180", "--json", "--push-force", "5", "--seed", "3"])
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def test_track_json_has_the_documented_keys(tracked: dict, workdir: Path) -> None:
    """One JSON object with issue 3's keys; the rollout file exists where it says."""
    for key in TRACK_KEYS:
        assert key in tracked, key
    assert set(tracked["tick_time_us"]) == {"median", "p99"}
    assert tracked["controller"] == "vboc" and tracked["success"] is True
    assert tracked["landing_error_pct"] is None      # a spin in place: no % of a distance under 5 cm
    assert Path(tracked["rollout_path"]) == Path("runs/spin180/track-vboc.npz")
    assert (workdir / tracked["rollout_path"]).is_file() and (workdir / "runs/spin180/plan.npz").is_file()


def test_track_json_equals_the_rollout_file(tracked: dict, workdir: Path) -> None:
    """The printed metrics are the file's, recomputed from its ticks on load; the options are recorded."""
    rollout = load_rollout(workdir / tracked["rollout_path"])
    m = rollout.metrics
    assert tracked["touchdown_time"] == pytest.approx(m.touchdown_time_s)
    np.testing.assert_allclose(tracked["touchdown_com"], m.touchdown_com_m)
    np.testing.assert_allclose(tracked["landing_error_m"], m.landing_error_m)
    assert tracked["torque_saturation_ticks"] == m.torque_saturation_ticks
    assert rollout.options["push_force_n"] == 5.0 and rollout.options["seed"] == 3
    # Every control tick is in the file, with the MJCF it ran.
    assert rollout.n_ticks * rollout.ctrl_dt_s == pytest.approx(m.sim_time_s)
    assert rollout.qpos.shape == (rollout.n_ticks, 19) and "<mujoco" in rollout.scene_mjcf


def test_track_without_argument_uses_the_latest_plan(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """`jumpcli track` with no argument tracks the most recent plan, open loop here."""
    monkeypatch.chdir(tmp_path)
    assert runner.invoke(app, ["plan", "spin180", "--json"]).exit_code == 0
    result = runner.invoke(app, ["track", "--controller", "open-loop", "--json"])
    assert result.exit_code == 0, result.output
    out = json.loads(result.stdout)
    assert out["controller"] == "open-loop" and out["plan_path"] == "runs/spin180/plan.npz"
    assert (tmp_path / "runs/spin180/track-open-loop.npz").is_file()
    # A run folder works too, and -o chooses the file.
    result = runner.invoke(app, ["track", "runs/spin180", "-c", "open-loop", "-o", "mine.npz", "--json"])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "mine.npz").is_file()
    # A rollout file is not a plan.
    result = runner.invoke(app, ["track", "runs/spin180/track-open-loop.npz"])
    assert result.exit_code == 2 and "a rollout file, not a plan" in result.stderr


BAD = [
    ("unknown controller", ["spin180", "--controller", "lqr"], 2, r"--controller: unknown controller 'lqr'|--controller: unknown controller"),
    ("negative mass scale", ["spin180", "--mass-scale", "-1"], 2, r"--mass-scale: must be >= 0.1"),
    ("NaN friction", ["spin180", "--friction", "nan"], 2, r"--friction: expected a finite number"),
    ("zero push direction", ["spin180", "--push-force", "10", "--push-direction", "0,0,0"], 2, r"--push-direction"),
    ("two-number direction", ["spin180", "--push-direction", "0,1"], 2, r"--push-direction: expected three"),
    ("push of no duration", ["spin180", "--push-force", "10", "--push-duration", "0"], 2, r"--push-duration: must be > 0"),
    ("too long a delay", ["spin180", "--delay-ticks", "500"], 2, r"--delay-ticks"),
    ("missing plan file", ["nope.npz"], 2, r"nope\.npz: no such plan file"),
    ("unknown motion", ["spin18O"], 2, r"no bundled motion of that name"),
    ("no plan yet", [], 2, r"no runs yet"),
]


@pytest.mark.parametrize("args,code,pattern", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_track_input_is_one_line_and_writes_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                       args: list[str], code: int, pattern: str) -> None:
    """Each bad input: one line on stderr naming the option, its exit code, no runs/ folder."""
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["track", *args])
    assert result.exit_code == code, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
    assert __import__("re").search(pattern, lines[0]), lines[0]
    assert not (tmp_path / "runs").exists()


def test_foreign_and_other_schema_files_are_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                    bundled_plans: dict) -> None:
    """A foreign .npz, a plan of another schema version and a rollout file: exit 5 / 2, nothing written."""
    from jumpcli.planfile import plan_to_arrays

    monkeypatch.chdir(tmp_path)
    np.savez(tmp_path / "foreign.npz", a=np.zeros(3))
    arrays = plan_to_arrays(bundled_plans["spin180"])
    header = json.loads(str(arrays["header"]))
    header["schema_version"] = 99
    arrays["header"] = np.array(json.dumps(header))
    np.savez(tmp_path / "old.npz", **arrays)
    for name, code, pattern in (("foreign.npz", 5, "not a jumpcli file"), ("old.npz", 5, "schema_version")):
        result = runner.invoke(app, ["track", name])
        assert result.exit_code == code, result.output
        assert pattern in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["foreign.npz", "old.npz"]
