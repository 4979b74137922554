"""Controllers of other packages: the example PD-on-COM controller through `track` and `batch` (by
package.module:Name and by entry point), bad names refused, and a controller that raises, returns NaN
or the wrong shape recorded as that case's failure, never a crash."""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from importlib.metadata import EntryPoint
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from jumpcli.batch import read_results
from jumpcli.cli import app
from jumpcli.control.takeoff import Controller
from jumpcli.control.plugins import (ENTRY_POINT_GROUP, CheckedController, PluginError, controller_entry_points,
                             controller_origin, load_factory)
from jumpcli.run.rollout import PHASE_TAKEOFF, load_rollout
from jumpcli.run.track import TrackOptions, make_controller

runner = CliRunner()
EXAMPLE = "pd_com_controller:PDComController"


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One folder for the module's `track` runs: forward_jump is planned there once and its plan reused."""
    return tmp_path_factory.mktemp("plugins")


def test_example_controller_jumps_through_track(plugin_path: Path, work: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """`track -c pd_com_controller:PDComController` lands the forward jump; the rollout names it and times its
    ticks as the built-ins' are timed (every takeoff tick, no other)."""
    monkeypatch.chdir(work)
    result = runner.invoke(app, ["track", "forward_jump", "-c", EXAMPLE, "--json"])
    assert result.exit_code == 0, result.output
    out = json.loads(result.stdout)
    assert out["success"] and out["controller"] == EXAMPLE
    assert Path(out["rollout_path"]).name == "track-pd_com_controller_PDComController.npz"
    rollout = load_rollout(Path(out["rollout_path"]))
    assert rollout.controller == EXAMPLE and rollout.status == "ok"
    timed = np.isfinite(rollout.tick_time_us)
    assert timed.any() and np.array_equal(timed, rollout.phase == PHASE_TAKEOFF)
    assert out["tick_time_us"]["median"] > 0


def test_entry_point_from_the_examples_pyproject_is_found(plugin_path: Path, tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch, bundled_plans) -> None:
    """The entry point the example's pyproject.toml declares, installed as pip would (a dist-info folder on
    the path), is found by name: it validates as a track option and makes the example's controller."""
    tomllib = pytest.importorskip("tomllib")      # Python 3.11+
    project = tomllib.loads((plugin_path / "pyproject.toml").read_text())["project"]
    declared = project["entry-points"][ENTRY_POINT_GROUP]
    dist = tmp_path / f"pd_com_controller-{project['version']}.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {project['name']}\nVersion: {project['version']}\n")
    (dist / "top_level.txt").write_text("pd_com_controller\n")
    (dist / "entry_points.txt").write_text(f"[{ENTRY_POINT_GROUP}]\n"
                                           + "".join(f"{k} = {v}\n" for k, v in declared.items()))
    monkeypatch.syspath_prepend(str(tmp_path))
    assert controller_entry_points()["pd-com"].value == EXAMPLE
    assert TrackOptions(controller="pd-com").controller == "pd-com"
    ctrl = make_controller("pd-com", bundled_plans["forward_jump"])
    from pd_com_controller import PDComController

    assert isinstance(ctrl, CheckedController) and isinstance(ctrl, Controller)
    assert isinstance(ctrl.inner, PDComController)
    assert controller_origin("pd-com") == {"kind": "entry point", "target": EXAMPLE,
                                           "distribution": project["name"], "version": project["version"]}


def test_entry_point_lookup_loads_and_names_a_broken_one(plugin_path: Path) -> None:
    """Given EntryPoint objects, the lookup loads the one named and names a broken one's error."""
    from pd_com_controller import PDComController

    eps = {"pd": EntryPoint(name="pd", value=EXAMPLE, group=ENTRY_POINT_GROUP),
           "gone": EntryPoint(name="gone", value="no_such_pkg_xyz:Ctrl", group=ENTRY_POINT_GROUP)}
    assert load_factory("pd", entry_points=eps) is PDComController
    with pytest.raises(PluginError, match=r"gone: entry point .*'no_such_pkg_xyz:Ctrl' cannot be loaded "
                                          r"\(ModuleNotFoundError"):
        load_factory("gone", entry_points=eps)


@pytest.mark.parametrize("name,message", [
    ("no_such_pkg_xyz:Ctrl", r"--controller: no_such_pkg_xyz:Ctrl: cannot import 'no_such_pkg_xyz' "
                             r"\(ModuleNotFoundError"),
    ("plugin_controllers:Missing", r"--controller: plugin_controllers:Missing: module 'plugin_controllers': has "
                                   r"no attribute 'Missing'"),
    ("plugin_controllers:NOT_CALLABLE", r"--controller: plugin_controllers:NOT_CALLABLE: is a int, not a factory"),
    ("a:b:c", r"--controller: 'a:b:c': expected package.module:Name"),
    ("qqqq", r"--controller: unknown controller 'qqqq'; known: vboc, open-loop, .*or package.module:Name"),
])
def test_bad_controller_names_are_one_line_and_exit_2(plugin_path: Path, tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch, name: str,
                                                      message: str) -> None:
    """A name that names no usable controller is refused before planning: one line, exit 2, nothing written."""
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["track", "forward_jump", "-c", name])
    assert result.exit_code == 2, result.output
    assert len(result.stderr.strip().splitlines()) == 1
    assert re.search(message, result.stderr), result.stderr
    assert not any(tmp_path.iterdir())


def test_a_sweeps_unknown_controller_names_the_file_and_field(plugin_path: Path, tmp_path: Path) -> None:
    """A sweep file's `controllers:` takes plugin names, and refuses one that loads nothing, naming the file."""
    sweep = tmp_path / "s.yaml"
    sweep.write_text("base: forward_jump\ncontrollers: [vboc, plugin_controllers:Nope]\n")
    result = runner.invoke(app, ["batch", str(sweep), "-o", str(tmp_path / "r.jsonl")])
    assert result.exit_code == 2
    assert f"{sweep}: controllers: plugin_controllers:Nope: module 'plugin_controllers': has no attribute" \
        in result.stderr
    assert not (tmp_path / "r.jsonl").exists()


BROKEN = {
    "plugin_controllers:Raises": ("controller_failed", "command() at t = 0.010 s raised ZeroDivisionError: gain "
                                                       "schedule divided by zero"),
    "plugin_controllers:NaNForces": ("controller_failed", "command() at t = 0.010 s returned non-finite "
                                                          "forces_world_n"),
    "plugin_controllers:WrongShape": ("controller_failed", "command() at t = 0.000 s returned forces_world_n of "
                                                           "shape (3, 3), expected (4, 3)"),
    "plugin_controllers:NotACommand": ("controller_failed", "command() at t = 0.000 s returned a ndarray, expected "
                                                            "a jumpcli.control.takeoff.ForceCommand"),
    "plugin_controllers:ResetRaises": ("controller_failed", "reset() raised RuntimeError: no warm start to reset"),
    "plugin_controllers:factory_raises": ("ControllerError", "its factory factory_raises(plan) raised ValueError: "
                                                             "this plan is not for me"),
}


def test_broken_controllers_are_failed_cases_of_a_batch_that_goes_on(plugin_path: Path, tmp_path: Path) -> None:
    """A controller that raises, returns NaN, the wrong shape or no ForceCommand, fails to reset or to be made:
    each is a failed row naming the controller, the tick and the problem; the batch finishes (exit 0)."""
    out = tmp_path / "broken.jsonl"
    junit = tmp_path / "broken.xml"
    result = runner.invoke(app, ["batch", "smoke", "--controllers", ",".join(BROKEN), "-o", str(out), "-j", "2",
                                 "--junit", str(junit), "--json"])
    assert result.exit_code == 0, result.output
    rows = {r["controller"]: r for r in read_results(out)}
    assert set(rows) == set(BROKEN)
    for name, (status, problem) in BROKEN.items():
        row = rows[name]
        assert row["status"] == status and row["success"] is False
        reason = row["failures"][0] if status == "controller_failed" else row["error"]
        expected = f"controller {name}: {problem}"
        assert reason.startswith(f"controller failed: {expected}" if status == "controller_failed" else expected), \
            reason
    errors = ET.parse(junit).getroot().findall("testsuite/testcase/error")     # JUnit: each an error, with why
    assert sorted((e.get("type"), e.get("message").split(": ", 1)[1]) for e in errors) == sorted(
        (status, rows[name]["error"] if status != "controller_failed" else rows[name]["failures"][0])
        for name, (status, _) in BROKEN.items())


def test_track_with_a_failing_controller_writes_the_rollout_and_exits_6(plugin_path: Path, work: Path,
                                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """`track` with a controller returning NaN: the rollout is written (status controller_failed, the takeoff
    ticks before the failure kept), one line names the problem, exit 6."""
    monkeypatch.chdir(work)
    result = runner.invoke(app, ["track", "forward_jump", "-c", "plugin_controllers:NaNForces"])
    assert result.exit_code == 6, result.output
    path = work / "runs" / "forward_jump" / "track-plugin_controllers_NaNForces.npz"
    assert result.stderr.strip().splitlines()[-1] == (
        f"error: {path.relative_to(work)}: the controller failed: controller plugin_controllers:NaNForces: "
        f"command() at t = 0.010 s returned non-finite forces_world_n (NaN or infinity)")
    rollout = load_rollout(path)
    assert rollout.status == "controller_failed" and not rollout.metrics.success
    assert int((rollout.phase == PHASE_TAKEOFF).sum()) == 5      # ticks 0-8 ms completed, the 10 ms one failed
    report = runner.invoke(app, ["report", "runs/forward_jump", "--no-recording"])
    assert report.exit_code == 0, report.output                 # the long name wraps; the reason stays readable
    assert "non-finite" in report.stdout and max(len(line) for line in report.stdout.splitlines()) <= 80
