"""`jumpcli track` end to end: the rollout file, its JSON, the plan it picks or reuses, bad input, and the
documented exit codes (asserted as the README's numbers: 2 bad input, 5 unreadable file, 6 simulation
failure, 8 failed jump, 1 internal error)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from jumpcli.cli import app
from jumpcli.run.rollout import load_rollout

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
    ("unknown controller", ["spin180", "--controller", "lqr"], 2, r"--controller: unknown controller 'lqr'; known: vboc, open-loop"),
    ("mistyped controller", ["spin180", "-c", "vbco"], 2, r"--controller: unknown controller 'vbco' \(did you mean 'vboc'\?\)"),
    ("mistyped clock", ["spin180", "--charge-clock", "wal"], 2, r"--charge-clock: unknown clock 'wal' \(did you mean 'wall'\?\)"),
    ("mistyped solver", ["spin180", "--solver", "fatorp"], 2, r"--solver: unknown solver 'fatorp' \(did you mean 'fatrop'\?\)"),
    ("negative mass scale", ["spin180", "--mass-scale", "-1"], 2, r"--mass-scale: must be >= 0.1"),
    ("NaN friction", ["spin180", "--friction", "nan"], 2, r"--friction: expected a finite number"),
    ("zero push direction", ["spin180", "--push-force", "10", "--push-direction", "0,0,0"], 2, r"--push-direction"),
    ("two-number direction", ["spin180", "--push-direction", "0,1"], 2, r"--push-direction: expected three"),
    ("push of no duration", ["spin180", "--push-force", "10", "--push-duration", "0"], 2, r"--push-duration: must be > 0"),
    ("too long a delay", ["spin180", "--delay-ticks", "500"], 2, r"--delay-ticks"),
    ("negative noise", ["spin180", "--noise-rot-rad", "-0.1"], 2, r"--noise-rot-rad: must be >= 0 and <= 0\.5, got -0\.1"),
    ("NaN noise", ["spin180", "--noise-com-pos-m", "nan"], 2, r"--noise-com-pos-m: expected a finite number"),
    ("too much noise", ["spin180", "--noise-omega-radps", "50"], 2, r"--noise-omega-radps: must be >= 0 and <= 5"),
    ("missing plan file", ["nope.npz"], 2, r"nope\.npz: no such plan file"),
    ("unknown motion", ["spin18O"], 2, r"no bundled motion of that name"),
    ("no plan yet", [], 2, r"no runs yet"),
    ("--replan without a motion", ["--replan"], 2, r"--replan: only when track plans a motion"),
    ("--solver with a plan file", ["nope.npz", "--solver", "ipopt"], 2, r"--solver: only when track plans a motion"),
]


@pytest.mark.parametrize("args,code,pattern", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_track_input_is_one_line_and_writes_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                       args: list[str], code: int, pattern: str) -> None:
    """Each bad input: one line on stderr naming the option (a did-you-mean for a mistyped choice), exit 2,
    no runs/ folder; with --json the error object says the same."""
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["track", *args])
    assert result.exit_code == code, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
    assert __import__("re").search(pattern, lines[0]), lines[0]
    assert not (tmp_path / "runs").exists()
    result = runner.invoke(app, ["track", *args, "--json"])
    assert json.loads(result.stdout) == {"status": "bad_input", "error": lines[0][len("error: "):], "exit_code": 2}


def test_foreign_and_other_schema_files_are_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                    bundled_plans: dict) -> None:
    """A foreign .npz and a plan of another schema version: exit 5 and its JSON error object, nothing written."""
    from jumpcli.plan.planfile import plan_to_arrays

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
        error = json.loads(runner.invoke(app, ["track", name, "--json"]).stdout)
        assert error["status"] == "unreadable_file" and error["exit_code"] == 5 and pattern in error["error"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["foreign.npz", "old.npz"]


# --------------------------------------------------------------------------- reusing the plan


def _plan_bytes(workdir: Path) -> bytes:
    return (workdir / "runs/spin180/plan.npz").read_bytes()


def test_track_reuses_a_plan_made_on_purpose_and_replans_when_asked(tmp_path: Path,
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """An IPOPT plan made with `plan --solver ipopt` is reused by `track MOTION` (not overwritten); `--solver
    fatrop` and `--replan` plan again, and say why on stderr."""
    from jumpcli.plan.planfile import read_header

    monkeypatch.chdir(tmp_path)
    assert runner.invoke(app, ["plan", "spin180", "--solver", "ipopt"]).exit_code == 0
    made = _plan_bytes(tmp_path)
    result = runner.invoke(app, ["track", "spin180", "-c", "open-loop", "--json"])
    assert result.exit_code == 0, result.output
    out = json.loads(result.stdout)
    assert out["plan_reused"] is True and out["plan_path"] == "runs/spin180/plan.npz"
    assert _plan_bytes(tmp_path) == made and result.stderr == ""
    assert load_rollout(tmp_path / out["rollout_path"]).plan_path == "runs/spin180/plan.npz"

    result = runner.invoke(app, ["track", "spin180", "-c", "open-loop", "--solver", "fatrop", "--json"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["plan_reused"] is False
    assert result.stderr.strip() == ("note: runs/spin180/plan.npz planned again "
                                     "(planned with --solver ipopt, asked for fatrop)")
    header, _ = read_header(tmp_path / "runs/spin180/plan.npz")
    from jumpcli.plan.trajopt import planning_code_sha256

    assert header["planning"] == {"solver": "fatrop", "max_iter": 300, "riccati": "discrete",
                                  "code": planning_code_sha256()}
    assert header["stats"]["solver"] == "fatrop"

    replanned = _plan_bytes(tmp_path)
    result = runner.invoke(app, ["track", "spin180", "-c", "open-loop", "--replan", "--json"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["plan_reused"] is False and "(--replan)" in result.stderr
    assert _plan_bytes(tmp_path) != replanned          # written again (a new creation time at least)


def test_stale_reason_compares_text_options_and_version(tmp_path: Path, bundled_plans: dict,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """A plan file is up to date only for the same motion text, the planning options asked for and this
    jumpcli version and planning code; each difference is named."""
    import jumpcli
    import jumpcli.pipeline as pipeline
    from jumpcli.plan.motion import motion_from_text
    from jumpcli.pipeline import planning_options, stale_reason
    from jumpcli.plan.planfile import save_plan

    plan = bundled_plans["spin180"]
    spec = plan.spec
    path = save_plan(plan, tmp_path / "plan.npz", planning_options("auto", 300))
    assert stale_reason(path, spec) is None
    assert stale_reason(path, spec, solver="auto", max_iter=300) is None
    assert stale_reason(path, spec, solver="ipopt") == "planned with --solver auto, asked for ipopt"
    assert stale_reason(path, spec, max_iter=50) == "planned with --max-iter 300, asked for 50"
    edited = motion_from_text(spec.text + "\n# edited\n", "spin180.yaml")
    assert stale_reason(path, edited).startswith("planned from another text of spin180")
    written_by = jumpcli.__version__
    monkeypatch.setattr(jumpcli, "__version__", "9.9.9")
    assert stale_reason(path, spec) == f"written by jumpcli {written_by}, this is 9.9.9"
    monkeypatch.undo()
    # The same version with its planning source edited (a checkout, a reinstall): the plan is stale.
    monkeypatch.setattr(pipeline, "planning_code_sha256", lambda: "0" * 64)
    assert stale_reason(path, spec) == ("planned by other planning code than this jumpcli's (its jumpcli/plan or "
                                        "jumpcli/robots source differs)")
    monkeypatch.undo()
    assert stale_reason(path, spec) is None
    bare = save_plan(plan, tmp_path / "bare.npz")
    assert stale_reason(bare, spec) == "its header records no planning options"
    (tmp_path / "junk.npz").write_bytes(b"junk")
    assert stale_reason(tmp_path / "junk.npz", spec).startswith("unreadable (")


# --------------------------------------------------------------------------- exit codes 8, 6 and 1


def test_failed_jump_exits_8_after_writing_and_printing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A jump that fails (30 kg on the trunk: it never leaves the ground) exits 8, after the rollout is written
    and the table or the JSON printed; the error line names the failure."""
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["track", "spin180", "-c", "open-loop", "--payload-kg", "30", "--json"])
    assert result.exit_code == 8, result.output
    out = json.loads(result.stdout)
    assert out["success"] is False and "never left the ground" in out["failures"]
    assert load_rollout(tmp_path / out["rollout_path"]).metrics.success is False
    # The failures in the order they happened: the line names the first.
    assert result.stderr.strip() == ("error: runs/spin180/track-open-loop.npz: the jump failed: "
                                     + out["failure_reason"])
    assert out["failure_reason"] == out["failures"][0]
    # The table (80 columns, uncut) echoes what the robot ran under.
    result = runner.invoke(app, ["track", "runs/spin180", "-c", "open-loop", "--payload-kg", "30", "--push-force",
                                 "20", "--push-direction", "1,0,0", "--seed", "4", "--delay-ticks", "2"],
                           env={"COLUMNS": "80"})
    assert result.exit_code == 8
    table = result.stdout
    assert "…" not in table and max(len(line) for line in table.splitlines()) <= 80
    text = " ".join(table.split())                 # a wrapped value continues in its column on the next line
    assert "result failed: the trunk touched the terrain at t = " in text and "never left the ground" in text
    assert ("push 20 N along (+1.00, +0.00, +0.00) (world) from 0.1 s for 0.05 s after takeoff start "
            "robot model mass x1, inertia x1, payload 30 kg friction the motion's physics.mu "
            "state seen 2 ticks late, noise none seed 4 ") in text


def test_internal_error_while_tracking_exits_1(workdir: Path, tracked: dict, tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """A bug while simulating (the tracking loop raising a RuntimeError inside the CLI process) is exit 1,
    "internal error" and its JSON error object; --debug adds the traceback."""
    from jumpcli.run import track as tracking

    def broken(*args, **kwargs):
        raise RuntimeError("index out of range in the controller")

    monkeypatch.setattr(tracking, "run_track", broken)
    out = tmp_path / "rollout.npz"
    result = runner.invoke(app, ["track", str(workdir / "runs/spin180"), "-o", str(out), "--json"])
    assert result.exit_code == 1, result.output
    msg = "internal error: RuntimeError: index out of range in the controller"
    assert result.stderr.strip() == f"error: {msg}"
    assert json.loads(result.stdout) == {"status": "internal_error", "error": msg, "exit_code": 1}
    result = runner.invoke(app, ["track", str(workdir / "runs/spin180"), "-o", str(out), "--debug"])
    assert result.exit_code == 1 and "Traceback" in result.stderr
    assert not out.exists()


def test_track_table_names_every_perturbation() -> None:
    """The table's perturbation rows read the rollout's options: friction given, observation noise, no push."""
    import dataclasses

    from jumpcli.report.summary import perturbation_rows
    from jumpcli.run.track import TrackOptions

    options = dataclasses.asdict(TrackOptions(friction_mu=0.8, noise_com_pos_m=0.01, noise_omega_radps=0.2,
                                              mass_scale=1.1, seed=7))
    assert dict(perturbation_rows(options)) == {
        "push": "none", "robot model": "mass x1.1, inertia x1, payload 0 kg", "friction": "0.8",
        "state seen": "0 ticks late, noise com_pos_m 0.01, omega_radps 0.2", "seed": "7"}
