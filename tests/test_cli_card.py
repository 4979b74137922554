"""The design card's examples, verbatim, in an empty folder: `jumpcli plan flip.yaml`, then
`jumpcli track --controller vboc` (the bundled flip, the latest plan)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from jumpcli.cli import app
from jumpcli.plan.motion import bundled_motions
from jumpcli.plan.planfile import read_header
from jumpcli.run.rollout import load_rollout
from jumpcli.yamlio import read_yaml

runner = CliRunner()
# The keys that say what a motion is; tuning keys (reference, weights, tracking, ...) are not among them.
DEFINING_KEYS = {"name", "description", "gait", "landing", "rotation"}


@pytest.fixture(scope="module")
def card(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object, object]:
    """The two commands of the design card run in a fresh, empty folder."""
    work = tmp_path_factory.mktemp("card")
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(work)
        planned = runner.invoke(app, ["plan", "flip.yaml"], env={"COLUMNS": "80"})
        tracked = runner.invoke(app, ["track", "--controller", "vboc", "--json"])
    return work, planned, tracked


def test_flip_yaml_is_the_bundled_flip_defined_by_its_motion_alone() -> None:
    """The bundled flip is a backflip in place, and its file holds only the keys that define a motion."""
    data, _ = read_yaml(bundled_motions()["flip"])
    assert set(data) <= DEFINING_KEYS
    assert data["rotation"] == {"axis": "pitch", "angle_deg": -360} and data["landing"] == {"target": [0.0, 0.0]}


def test_plan_flip_yaml_plans_the_bundled_flip(card) -> None:
    """`plan flip.yaml` with no such file in the folder plans the bundled flip into runs/flip/plan.npz."""
    work, planned, _ = card
    assert planned.exit_code == 0, planned.output
    assert "plan flip" in planned.stdout and "…" not in planned.stdout
    header, _ = read_header(work / "runs/flip/plan.npz")
    assert Path(header["motion"]["source"]) == bundled_motions()["flip"]
    assert sorted(p.name for p in work.iterdir()) == ["runs"]


def test_track_without_argument_tracks_the_flip_with_vboc(card) -> None:
    """`track --controller vboc` tracks that plan (reused, not planned again) and writes runs/flip/track-vboc.npz;
    its exit code is 0 for a successful jump and 8 for a failed one."""
    work, _, tracked = card
    out = json.loads(tracked.stdout)
    assert out["motion"] == "flip" and out["controller"] == "vboc" and out["plan_reused"] is True
    assert out["plan_path"] == "runs/flip/plan.npz" and out["rollout_path"] == "runs/flip/track-vboc.npz"
    rollout = load_rollout(work / out["rollout_path"])
    assert rollout.metrics.success is out["success"]
    assert tracked.exit_code == (0 if out["success"] else 8), tracked.output
    assert out["liftoff_time"] is not None and out["touchdown_time"] is not None


def test_the_design_card_flip_succeeds(card) -> None:
    """The flip, planned and tracked with the defaults alone, lands upright: exit 0."""
    _, _, tracked = card
    assert tracked.exit_code == 0 and json.loads(tracked.stdout)["success"] is True


def test_a_flip_yaml_in_the_folder_wins_over_the_bundled_one(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A file named flip.yaml in the working folder is the one planned, not the bundled flip."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "flip.yaml").write_text("name: my_flip\nlanding: {target: [0.2, 0.0]}\n")
    result = runner.invoke(app, ["plan", "flip.yaml", "--json"])
    assert result.exit_code == 0, result.output
    out = json.loads(result.stdout)
    assert out["motion"] == "my_flip" and out["target_landing"][0] == pytest.approx(0.2)
