"""Commands and options no other test reaches: `bench` (one motion), `batch --compare-paper`, and the
model changes of `track` (--mass-scale, --inertia-scale, --payload-kg) as the simulated model has them."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import mujoco
import numpy as np
import pytest
from typer.testing import CliRunner

from jumpcli.cli import app
from jumpcli.sim.measure import mini_cheetah
from jumpcli.robots.description import resolve_robot
from jumpcli.sim.scene import PAYLOAD_BODY

runner = CliRunner()
WIDE = {"COLUMNS": "200"}          # tables at full width: no cell cut


def test_bench_runs_one_motion_into_the_folder_given(tmp_path: Path) -> None:
    """`bench --motion forward_jump` (planning, then tracking, one solve each) writes its sections and data
    where told, one row for that motion (and its replanned rollout), and nothing else; a motion that is not bundled is exit 2."""
    out, data = tmp_path / "B.md", tmp_path / "data"
    for suite in ("planning", "tracking"):
        result = runner.invoke(app, ["bench", "--suite", suite, "--motion", "forward_jump", "--repeats", "1",
                                     "-o", str(out), "--data-dir", str(data)])
        assert result.exit_code == 0, result.output
    text = out.read_text()
    assert "## Planning speed" in text and "## Tracking" in text and "| forward_jump |" in text
    assert "| backflip |" not in text
    with (data / "planning.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["motion"] for r in rows] == ["forward_jump"] and rows[0]["converged"] == "True"
    tracking = json.loads((data / "tracking.json").read_text())["rows"]
    # The paper's VBOC (OSQP), the same QP on DAQP (the exact path) and open loop.
    assert {(r["motion"], r["controller"]) for r in tracking} == {("forward_jump", "vboc"), ("forward_jump", "vboc-daqp"),
                                                                  ("forward_jump", "open-loop")}
    # Beside them, the same motion replanned (vboc-replan, its time charged): its replans counted and timed.
    (replanned,) = json.loads((data / "tracking.json").read_text())["replanning"]
    assert replanned["motion"] == "forward_jump" and replanned["success"] is True
    assert replanned["replans"] >= 2 and replanned["replans_accepted"] >= 1 and replanned["replan_accepted_rate_hz"] > 0
    assert "### Replanning during takeoff" in text
    bad = runner.invoke(app, ["bench", "--motion", "moonwalk", "-o", str(tmp_path / "C.md")])
    assert bad.exit_code == 2 and "--motion" in bad.stderr and not (tmp_path / "C.md").exists()


def test_compare_paper_adds_the_papers_figures(tmp_path: Path) -> None:
    """`batch --compare-paper` shows the paper's mean errors (11.78 % VBOC, 19.2 % open loop) beside ours;
    without it they are not shown."""
    sweep = tmp_path / "one.yaml"
    sweep.write_text("name: one\nbase: forward_jump\ncontrollers: [vboc, open-loop]\n"
                     "vary:\n  landing.target: [[0.3, 0.0]]\n")
    results = tmp_path / "one.jsonl"
    with_paper = runner.invoke(app, ["batch", str(sweep), "-o", str(results), "-j", "1", "--compare-paper"], env=WIDE)
    assert with_paper.exit_code == 0, with_paper.output
    assert "11.78" in with_paper.stdout and "19.20" in with_paper.stdout
    plain = runner.invoke(app, ["batch", str(sweep), "-o", str(results), "--resume"], env=WIDE)
    assert plain.exit_code == 0, plain.output
    assert "vboc" in plain.stdout and "11.78" not in plain.stdout and "19.20" not in plain.stdout


def test_model_options_change_the_simulated_model_as_asked(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """--mass-scale 1.1 --inertia-scale 1.2 --payload-kg 2: the rollout's compiled scene has every body's
    mass times 1.1, its inertia times 1.32, and a 2 kg payload on the trunk with its box inertia."""
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["track", "forward_jump", "-c", "open-loop", "--mass-scale", "1.1",
                                 "--inertia-scale", "1.2", "--payload-kg", "2", "-o", "out.npz", "--json"])
    assert (tmp_path / "out.npz").is_file(), result.output
    with np.load(tmp_path / "out.npz", allow_pickle=False) as npz:
        header = json.loads(str(npz["header"]))
        scene = str(npz["scene_mjcf"])
    assert (header["options"]["mass_scale"], header["options"]["inertia_scale"], header["options"]["payload_kg"]) \
        == (1.1, 1.2, 2.0)
    nominal = mujoco.MjModel.from_xml_path(str(resolve_robot("mini_cheetah").mjcf_path))
    model = mujoco.MjModel.from_xml_string(scene)
    for b in range(1, nominal.nbody):
        name = mujoco.mj_id2name(nominal, mujoco.mjtObj.mjOBJ_BODY, b)
        got = model.body(name)
        assert got.mass[0] == pytest.approx(1.1 * nominal.body_mass[b], rel=1e-12), name
        np.testing.assert_allclose(got.inertia, 1.1 * 1.2 * nominal.body_inertia[b], rtol=1e-9, err_msg=name)
    payload = model.body(PAYLOAD_BODY)
    assert payload.mass[0] == pytest.approx(2.0)
    assert mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(payload.parentid[0])) == "trunk"
    a, b, c = mini_cheetah().payload_box_m
    np.testing.assert_allclose(sorted(payload.inertia), sorted([2.0 * (b * b + c * c) / 12, 2.0 * (a * a + c * c) / 12,
                                                                2.0 * (a * a + b * b) / 12]), rtol=1e-9)
    total = float(model.body_mass[model.body_rootid == model.body("trunk").id].sum())
    assert total == pytest.approx(1.1 * float(nominal.body_mass.sum()) + 2.0)
    assert header["effective"]["robot_mass_kg"] == pytest.approx(total)
