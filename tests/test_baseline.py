"""Baselines: `batch --baseline` and `compare` case by case, `--max-regression` tripped by a deliberately
worsened controller (exit 9), JUnit XML and Markdown for CI, and the provenance every row records."""

from __future__ import annotations

import copy
import hashlib
import json
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from typer.testing import CliRunner

from jumpcli import __version__
from jumpcli.baseline import compare_rows, read_results_file
from jumpcli.batch import expand_cases, load_sweep, read_results
from jumpcli.cli import app
from jumpcli.plan.motion import motion_from_text
from jumpcli.plan.planfile import dependency_versions
from jumpcli.robots.description import default_robot

runner = CliRunner()
CTRL = "my_ctrl:Ctrl"
GOOD = "from pd_com_controller import PDComController as Ctrl\n"
# The same controller with a push 10 % weaker: the jump lands short.
WORSE = '''import dataclasses
from pd_com_controller import PDComController


class Ctrl(PDComController):
    def command(self, t_s, state):
        cmd = super().command(t_s, state)
        return dataclasses.replace(cmd, forces_world_n=0.9 * cmd.forces_world_n)
'''


def _batch(mp: pytest.MonkeyPatch, code_dir: Path, args: list[str]):
    """`jumpcli batch smoke --controllers vboc,my_ctrl:Ctrl ARGS` with my_ctrl.py from ``code_dir`` (here and in
    the workers: a fresh import of the module, as a new checkout of the code would give)."""
    import os

    mp.syspath_prepend(str(code_dir))
    mp.setenv("PYTHONPATH", f"{code_dir}{os.pathsep}{os.environ['PYTHONPATH']}")
    sys.modules.pop("my_ctrl", None)
    try:
        return runner.invoke(app, ["batch", "smoke", "--controllers", f"vboc,{CTRL}", "-j", "2", *args])
    finally:
        sys.modules.pop("my_ctrl", None)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory, plugin_path: Path) -> dict:
    """The smoke jump under VBOC and my_ctrl:Ctrl: a baseline; the same code again against it; then my_ctrl
    worsened, against it with --max-regression 1. Each with JUnit and Markdown reports."""
    work = tmp_path_factory.mktemp("baseline")
    good, worse = work / "good", work / "worse"
    for folder, code in ((good, GOOD), (worse, WORSE)):
        folder.mkdir()
        (folder / "my_ctrl.py").write_text(code)
    out = {"work": work}
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(work)
        out["base"] = _batch(mp, good, ["-o", "base.jsonl"])
    for name, code_dir, pp in (("same", good, "0"), ("worse", worse, "1")):
        with pytest.MonkeyPatch.context() as mp:
            mp.chdir(work)
            out[name] = _batch(mp, code_dir, ["-o", f"{name}.jsonl", "--baseline", "base.jsonl",
                                              "--max-regression", pp, "--junit", f"{name}.xml",
                                              "--summary-md", f"{name}.md", "--json"])
    return out


def test_the_same_code_is_unchanged_against_its_baseline(runs: dict) -> None:
    """Run again, the same controllers give the same rows: every case unchanged, no warning, exit 0 even
    with --max-regression 0; the JUnit file has one passing test case per jump and controller."""
    assert runs["base"].exit_code == 0, runs["base"].output
    result = runs["same"]
    assert result.exit_code == 0, result.output
    cmp = json.loads(result.stdout)["comparison"]
    assert cmp["compared"] == 2 and cmp["counts"]["unchanged"] == 2 and cmp["warnings"] == []
    assert all(c["delta_pp"] == 0.0 for c in cmp["cases"])
    root = ET.parse(runs["work"] / "same.xml").getroot()
    cases = root.findall("testsuite/testcase")
    assert root.get("tests") == "2" and root.get("failures") == "0" and root.get("errors") == "0"
    assert {c.get("classname") for c in cases} == {"jumpcli.smoke.vboc", f"jumpcli.smoke.{CTRL}"}
    assert all(c.find("failure") is None and "landing error" in c.findtext("system-out") for c in cases)


def test_a_worsened_controller_trips_max_regression(runs: dict) -> None:
    """my_ctrl with a weaker push lands short: its case regresses past 1 pp (exit 9, one line naming it), VBOC's
    is unchanged; the JUnit failure and the Markdown carry the reason and the numbers."""
    result, work = runs["worse"], runs["work"]
    assert result.exit_code == 9, result.output
    out = json.loads(result.stdout)
    assert out["status"] == "regressed"
    cases = {c["controller"]: c for c in out["comparison"]["cases"]}
    assert cases["vboc"]["verdict"] == "unchanged"
    mine = cases[CTRL]
    assert mine["verdict"] == "regressed" and mine["delta_pp"] > 1.0
    lines = [ln for ln in result.stderr.splitlines() if ln.startswith("error:")]
    assert lines == [f"error: worse.jsonl: regressed against base.jsonl: {mine['label']} ({CTRL}): landing error "
                     f"{mine['error_pct_before']:.2f} % -> {mine['error_pct_after']:.2f} % "
                     f"({mine['delta_pp']:+.2f} pp > --max-regression 1 pp)"]
    root = ET.parse(work / "worse.xml").getroot()
    failure = root.find(f"testsuite/testcase[@classname='jumpcli.smoke.{CTRL}']/failure")
    assert failure.get("type") == "regression" and f"{mine['delta_pp']:+.2f} pp" in failure.get("message")
    assert f"{mine['error_pct_after']:.2f} % of 0.300 m" in failure.text
    assert root.find("testsuite/testcase[@classname='jumpcli.smoke.vboc']/failure") is None
    md = (work / "worse.md").read_text()
    assert f"| {CTRL} | yes -> yes | {mine['error_pct_before']:.2f} -> {mine['error_pct_after']:.2f} % | " \
           f"{mine['delta_pp']:+.2f} pp | **regressed** |" in md
    assert "| vboc | 1 | 1/1 |" in md


def test_compare_prints_the_same_comparison(runs: dict, monkeypatch: pytest.MonkeyPatch) -> None:
    """`jumpcli compare A B` is the batch's comparison: the same JSON, the same Markdown, exit 9 past
    --max-regression; its table fits 80 columns; --junit writes the regression as a failure."""
    monkeypatch.chdir(runs["work"])
    batch_cmp = json.loads(runs["worse"].stdout)["comparison"]
    as_json = runner.invoke(app, ["compare", "base.jsonl", "worse.jsonl", "--max-regression", "1", "--json"])
    assert as_json.exit_code == 9 and json.loads(as_json.stdout) == batch_cmp
    md = runner.invoke(app, ["compare", "base.jsonl", "worse.jsonl", "--max-regression", "1", "--markdown"])
    assert md.stdout in (runs["work"] / "worse.md").read_text()
    table = runner.invoke(app, ["compare", "base.jsonl", "worse.jsonl", "--junit", "c.xml"])
    assert table.exit_code == 0, table.output          # no threshold: reported, not failed
    assert "1 regressed, 0 improved, 1 unchanged" in " ".join(table.stdout.split())
    assert max(len(line) for line in table.stdout.splitlines()) <= 80
    assert ET.parse("c.xml").getroot().get("failures") == "1"


def test_rows_record_their_provenance(runs: dict) -> None:
    """Each row records jumpcli's and its dependencies' versions, the robot MJCF's sha256, the motion's sha256,
    the seed, and where the controller came from."""
    rows = read_results(runs["work"] / "base.jsonl")
    motion_text = expand_cases(load_sweep(Path("smoke")))[0].motion_text       # the smoke sweep's one motion
    for row in rows:
        p = row["provenance"]
        assert p["jumpcli_version"] == __version__ and p["dependencies"] == dependency_versions()
        assert p["robot"]["mjcf_sha256"] == hashlib.sha256(default_robot().mjcf_path.read_bytes()).hexdigest()
        assert p["motion_sha256"] == motion_from_text(motion_text).sha256 and p["seed"] == 0
    origin = {r["controller"]: r["provenance"]["controller"] for r in rows}
    assert origin["vboc"] == {"name": "vboc", "kind": "built-in"}
    assert origin[CTRL] == {"name": CTRL, "kind": "module", "target": CTRL, "distribution": None, "version": None}


def test_a_baseline_made_otherwise_is_a_warning_naming_what_changed(runs: dict) -> None:
    """A baseline from another jumpcli, mujoco and robot model, and a case whose motion changed (so another case
    id: matched by its label), is compared with warnings naming each difference."""
    rows = read_results(runs["work"] / "base.jsonl")
    old = copy.deepcopy(rows)
    for r in old:
        r["provenance"].update(jumpcli_version="0.0.1")
        r["provenance"]["dependencies"]["mujoco"] = "3.2.0"
        r["provenance"]["robot"]["mjcf_sha256"] = "0" * 64
    old[0].update(case_id="0123456789abcdef")
    old[0]["provenance"]["motion_sha256"] = "f" * 64
    cmp = compare_rows(old, rows, baseline_name="old.jsonl")
    assert {c.controller: c.matched_by for c in cmp.cases} == {rows[0]["controller"]: "label",
                                                                rows[1]["controller"]: "case_id"}
    text = "\n".join(cmp.warnings)
    mujoco = dependency_versions()["mujoco"]
    assert (f"old.jsonl was made under other conditions: jumpcli 0.0.1 -> {__version__}; mujoco 3.2.0 -> {mujoco}; "
            f"robot MJCF sha256 000000000000 -> {rows[0]['provenance']['robot']['mjcf_sha256'][:12]}") in text
    assert (f"motion sha256 differs in 1 case: {rows[0]['label']} ({rows[0]['controller']}): ffffffffffff -> "
            f"{rows[0]['provenance']['motion_sha256'][:12]}") in text


def test_verdicts_success_landing_and_threshold(runs: dict) -> None:
    """A success lost regresses whatever the threshold; one gained improves; a change within the threshold is
    unchanged; a case that landed before and not now regresses."""
    rows = read_results(runs["work"] / "base.jsonl")[:1]          # one case
    failed = copy.deepcopy(rows)
    failed[0].update(success=False, failures=["trunk touched the ground"])
    shifted = copy.deepcopy(rows)
    shifted[0]["landing_error_pct"] += 0.5
    not_landed = copy.deepcopy(failed)
    not_landed[0].update(touchdown_com=None, landing_error_pct=None)
    verdict = lambda before, after, pp=None: compare_rows(before, after, max_regression_pp=pp).cases[0]  # noqa: E731
    lost = verdict(rows, failed, 100.0)
    assert lost.verdict == "regressed" and lost.reason == "success lost: trunk touched the ground"
    assert verdict(failed, rows).verdict == "improved"
    assert verdict(rows, shifted, 1.0).verdict == "unchanged" and verdict(rows, shifted).verdict == "regressed"
    assert verdict(failed, not_landed).verdict == "regressed"
    assert compare_rows(rows, shifted, max_regression_pp=1.0).fails is False
    assert compare_rows(rows, failed, max_regression_pp=1.0).fails is True


@pytest.mark.parametrize("args,code,needle", [
    (["compare", "nope.jsonl", "base.jsonl"], 2, "nope.jsonl: no such baseline"),
    (["compare", "base.jsonl", "garbage.jsonl"], 5, "garbage.jsonl: row 1: not a jumpcli batch row"),
    (["compare", "base.jsonl", "base.jsonl", "--max-regression", "-1"], 2, "--max-regression: expected a finite"),
    (["compare", "base.jsonl", "base.jsonl", "--junit", "j.txt"], 2, "j.txt: --junit must end in .xml"),
    (["batch", "smoke", "-o", "x.jsonl", "--max-regression", "1"], 2, "--max-regression: compares with a baseline"),
    (["batch", "smoke", "-o", "x.jsonl", "--baseline", "nope.jsonl"], 2, "nope.jsonl: no such baseline"),
    (["batch", "smoke", "-o", "base.jsonl", "--resume", "--baseline", "base.jsonl"], 2,
     "--baseline: base.jsonl is the results file this batch writes"),
    (["batch", "smoke", "-o", "x.jsonl", "--summary-md", "s.txt"], 2, "s.txt: --summary-md must end in .md"),
])
def test_bad_comparison_input_is_one_line(runs: dict, monkeypatch: pytest.MonkeyPatch, args: list[str], code: int,
                                          needle: str) -> None:
    """Missing, foreign or self-compared files, a bad threshold or report path: one line, its exit code, before
    any case runs (no results file written)."""
    monkeypatch.chdir(runs["work"])
    Path("garbage.jsonl").write_text('{"hello": 1}\n')
    result = runner.invoke(app, args)
    assert result.exit_code == code, result.output
    assert needle in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert not Path("x.jsonl").exists()


def test_read_results_file_refuses_an_empty_file(tmp_path: Path) -> None:
    """A results file with no rows is no baseline: refused, naming it."""
    empty = tmp_path / "e.jsonl"
    empty.write_text("")
    with pytest.raises(Exception, match="e.jsonl: baseline holds no rows"):
        read_results_file(empty, "baseline")


def test_the_ci_figure_of_one_target_is_readable(runs: dict) -> None:
    """The landing-study figure of a one-target sweep (CI's): each plane panel at most twice as wide as high
    (its y range was a sliver, the figure some 160 inches wide)."""
    pytest.importorskip("matplotlib")
    import matplotlib.pyplot as plt

    from jumpcli.report.figures import draw_landing_study

    fig = draw_landing_study(read_results(runs["work"] / "base.jsonl"))
    try:
        planes = [ax for ax in fig.axes if ax.get_xlabel() == "desired landing x (m)"]
        assert len(planes) == 2
        for ax in planes:
            (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
            assert (x1 - x0) / (y1 - y0) <= 2.0 + 1e-9
        assert fig.get_size_inches()[0] < 30
    finally:
        plt.close(fig)
