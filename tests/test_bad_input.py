"""Bad motion files and output paths: one line, exit 2, before any planning or simulating, nothing written."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from jumpcli import yamlio
from jumpcli.cli import app
from jumpcli.errors import InputError
from jumpcli.plan.motion import motion_from_text
from jumpcli.plan.planfile import save_plan

runner = CliRunner()

# A 9 x 9 x ... alias tree: 9^7 (4.8 million) strings once expanded, from a few hundred bytes.
ALIAS_BOMB = "".join(f"l{i}: &l{i} [" + ", ".join([f"*l{i - 1}"] * 9 if i else ['"lol"'] * 9) + "]\n"
                     for i in range(7))


def _one_line(result, code: int, pattern: str) -> str:
    """The single stderr line of a failed command, checked against ``code`` and ``pattern``."""
    assert result.exit_code == code, (result.exit_code, result.output)
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, result.stderr
    assert re.search(pattern, lines[0]), lines[0]
    assert "Traceback" not in result.output
    return lines[0]


@pytest.fixture
def no_work(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail the test if anything is planned or simulated (what the checks must come before)."""
    def refuse(*_a, **_k):
        raise AssertionError("planned or simulated before the bad input was refused")

    monkeypatch.setattr("jumpcli.pipeline.plan_motion", refuse)
    monkeypatch.setattr("jumpcli.run.track.run_track", refuse)
    monkeypatch.setattr("jumpcli.run.running.run_running", refuse)


def _motion(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "m.yaml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("takeoff,field", [
    ("{knots: 60, dt: 0.1}", r"takeoff\.knots: must be between 3 and 51, got 60"),
    ("{knots: 200, dt: 0.2}", r"takeoff\.knots: must be between 3 and 51, got 200"),
    ("{knots: 13, dt: 0.1}", r"takeoff\.dt: must be <= 0\.05 s, got 0\.1"),
    ("{knots: 51, dt: 0.05}", r"takeoff: \(knots - 1\) x dt = 50 x 0\.05 s = 2\.5 s; a takeoff is one push of at most 1 s"),
    ("{dt: 0.001}", r"takeoff\.dt: must be >= 0\.005 s"),
])
def test_takeoffs_that_would_plan_for_minutes_are_refused(tmp_path: Path, no_work, takeoff: str, field: str) -> None:
    """A takeoff longer than one 1 s push, with more than 50 intervals or a step outside 5-50 ms: exit 2, named."""
    result = runner.invoke(app, ["plan", str(_motion(tmp_path, f"name: x\ntakeoff: {takeoff}\n"))])
    _one_line(result, 2, field)
    assert not (tmp_path / "runs").exists()


def test_the_takeoff_limits_keep_the_paper_horizons() -> None:
    """The paper's static (13 x 20 ms) and running (17 x 25 ms) takeoffs and a 1 s push at the limits are accepted."""
    for text in ("{knots: 13, dt: 0.02}", "{knots: 17, dt: 0.025}", "{knots: 51, dt: 0.02}", "{knots: 21, dt: 0.05}"):
        spec = motion_from_text(f"name: x\ntakeoff: {text}\n")
        assert spec.takeoff.duration_s <= 1.0 + 1e-12


@pytest.mark.parametrize("where", ["description", "weights", "unknown_key"])
def test_an_alias_bomb_is_refused_without_expanding_it(tmp_path: Path, where: str) -> None:
    """Aliases that expand past the budget are refused in any key: exit 2 naming the line, nothing planned."""
    text = "name: bomb\n" + ALIAS_BOMB + f"{where}: *l6\n"
    assert len(text) < 600
    result = runner.invoke(app, ["plan", str(_motion(tmp_path, text)), "-o", str(tmp_path / "p.npz")])
    _one_line(result, 2, r"m\.yaml: line \d+, column \d+ malformed YAML: expands to more than \d+ nodes")
    assert not (tmp_path / "p.npz").exists()


def test_huge_files_and_long_lists_are_refused_in_a_moment(tmp_path: Path, no_work) -> None:
    """A 2 MiB description is refused by its size before it is read whole (it planned, after 46 s for 60 MB);
    a list of 60 000 numbers by the node count as it is composed (3 million took 3 minutes)."""
    big = _motion(tmp_path, "name: x\ndescription: " + "a" * (2 * 1024 * 1024) + "\n")
    _one_line(runner.invoke(app, ["plan", str(big)]), 2, r"m\.yaml: larger than 1024 KiB, the most a motion")
    long = _motion(tmp_path, "name: x\nweights: [" + ", ".join(["1"] * 60_000) + "]\n")
    _one_line(runner.invoke(app, ["plan", str(long)]), 2, r"malformed YAML: has more than 50000 nodes")


def test_aliases_within_the_budget_still_work() -> None:
    """An anchor used a few times (a shared terrain box) loads as before."""
    data = yamlio.parse_yaml("a: &box {x: [0, 1], height: 0.1}\nb: [*box, *box]\n", "t.yaml")
    assert data["b"] == [{"x": [0, 1], "height": 0.1}] * 2


@pytest.mark.parametrize("text,pattern", [
    ("name: x\ndescription: " + "[" * 5000 + "]" * 5000 + "\n", r"nested deeper than 64 levels"),
    ("name: x\ndescription: &d [1, *d]\n", r"\*d refers to an enclosing node"),
])
def test_deep_or_recursive_documents_are_refused(tmp_path: Path, text: str, pattern: str) -> None:
    """5000 levels of nesting and a recursive alias give exit 2 and one line, not a RecursionError."""
    _one_line(runner.invoke(app, ["plan", str(_motion(tmp_path, text))]), 2, pattern)


def test_duplicate_keys_are_refused_naming_both_lines(tmp_path: Path) -> None:
    """A key given twice (the last would silently win) is refused with the key and both lines."""
    text = "name: x\nphysics:\n  mu: 1.0\n  f_max: 120\n  mu: 0.5\n"
    _one_line(runner.invoke(app, ["plan", str(_motion(tmp_path, text))]), 2,
              r"m\.yaml: line 5, column 3 malformed YAML: duplicate key 'mu' \(first on line 3, again on line 5\)")


def test_exponents_without_a_dot_are_numbers() -> None:
    """1e5, 1e-4 and -2E3 read as numbers (YAML 1.2), as the README writes them; quoted they stay text."""
    spec = motion_from_text("name: x\nweights: {foot: 1e5, force: 1e-4}\nrotation: {angle_deg: -2E2}\n")
    assert spec.weights.foot == 1e5 and spec.weights.force == 1e-4 and spec.rotation.angle_deg == -200.0
    assert yamlio.parse_yaml("a: '1e5'\nb: 1_000\nc: 12\n", "t") == {"a": "1e5", "b": 1000, "c": 12}
    # With a dot and an unsigned exponent too (YAML 1.1 read 1.5e3 as text, and the checks then refused it).
    assert yamlio.parse_yaml("a: 1.5e3\nb: .5e3\nc: 1.e3\nd: -2.5E-3\ne: 1.2.3e4\n", "t") == {
        "a": 1500.0, "b": 500.0, "c": 1000.0, "d": -0.0025, "e": "1.2.3e4"}


def test_scalars_read_as_yaml_1_2() -> None:
    """YAML 1.1's octal, sexagesimal, yes/no/on/off booleans and timestamps are plain text or decimal here."""
    got = yamlio.parse_yaml("a: 012\nb: 1:30\nc: on\nd: no\ne: 2026-12-17\nf: 0x1F\ng: 0o17\nh: true\ni: .inf\n", "t")
    assert got == {"a": 12, "b": "1:30", "c": "on", "d": "no", "e": "2026-12-17", "f": 31, "g": 15, "h": True,
                   "i": float("inf")}


def test_an_unquoted_contacts_row_with_leading_zeros_says_to_quote_it() -> None:
    """0000 1111 1111 unquoted is the number 11111111: the length error says why."""
    text = "name: x\ncontacts: {FR: 000011111111, FL: 000011111111, HR: 111111111111, HL: 111111111111}\n"
    with pytest.raises(InputError, match=r"contacts\.FR: has 8 entries, takeoff has 12 intervals .*quote the row"):
        motion_from_text(text)
    assert motion_from_text(text.replace("000011111111", "'000011111111'")).contacts[:4, 0].sum() == 0


@pytest.mark.parametrize("name,pattern", [
    ("'..'", r"name: must start with a letter, a digit or '_'"),
    ("'.'", r"name: must start with a letter, a digit or '_'"),
    ("'...'", r"name: must start with a letter, a digit or '_'"),
    (".hidden", r"name: must start with a letter, a digit or '_'"),
    ("'-o'", r"name: must start with a letter, a digit or '_'"),
    ("a" * 256, r"name: too long: 256 characters, at most 100"),
    ("a/b", r"name: use letters, digits"),
])
def test_names_that_cannot_name_a_run_folder_are_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, no_work,
                                                         name: str, pattern: str) -> None:
    """Names of dots (the working folder, runs/), hidden or option-like names and 256 characters: exit 2, up front."""
    monkeypatch.chdir(tmp_path)
    _one_line(runner.invoke(app, ["plan", str(_motion(tmp_path, f"name: {name}\n"))]), 2, pattern)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.yaml"]


def test_a_zero_force_weight_is_refused(tmp_path: Path, no_work) -> None:
    """tracking.force is VBOC's R, which is inverted: 0 is refused up front (exit 2), not a singular-matrix exit 1."""
    _one_line(runner.invoke(app, ["plan", str(_motion(tmp_path, "name: x\ntracking: {force: 0}\n"))]), 2,
              r"tracking\.force: must be > 0, got 0")
    assert motion_from_text("name: x\ntracking: {pos: 0, final_omega: 0}\n").tracking.pos == 0.0


@pytest.mark.parametrize("tracking,pattern", [
    ("{force: 1e-300}", r"tracking\.force: must be at least 1e-12 x the largest tracking weight \(tracking\.landing_pos = 200\)"),
    ("{pos: 1e300}", r"tracking\.pos: must be at most 1e\+12 x tracking\.force \(0\.001\), got 1e\+300"),
])
def test_tracking_weights_beyond_twelve_decades_of_r_are_refused(tmp_path: Path, no_work, tracking: str,
                                                                   pattern: str) -> None:
    """R against the largest tracking weight beyond 1e12 left the Riccati factor indefinite (exit 1, LinAlgError):
    exit 2 up front; within it any scale plans (the weights are relative)."""
    _one_line(runner.invoke(app, ["plan", str(_motion(tmp_path, f"name: x\ntracking: {tracking}\n"))]), 2, pattern)
    assert motion_from_text("name: x\ntracking: {force: 1.0e-9}\n").tracking.force == 1e-9
    assert motion_from_text("name: x\ntracking: {force: 1.0e300, pos: 1.5e300}\n").tracking.pos == 1.5e300


def test_description_must_be_text() -> None:
    """A mapping or list as the description is refused; text and numbers are kept as text."""
    with pytest.raises(InputError, match="description: expected text"):
        motion_from_text("name: x\ndescription: {a: 1}\n")
    assert motion_from_text("name: x\ndescription: 42\n").description == "42"


@pytest.mark.parametrize("name,pattern", [
    ("{a: 1}", r"terrain\.platforms\[0\]\.name: expected a non-empty string, got a mapping"),
    ('"two\\nlines"', r"terrain\.platforms\[0\]\.name: must be one line of printable characters"),
    ("b" * 65, r"terrain\.platforms\[0\]\.name: too long: 65 characters, at most 64"),
])
def test_terrain_names_are_one_short_line(tmp_path: Path, no_work, name: str, pattern: str) -> None:
    """A terrain item's name is quoted in one-line messages: a mapping, a line break or 65 characters is exit 2."""
    text = f"name: x\nterrain:\n  platforms:\n  - {{name: {name}, x: [1.5, 2.0], height: 0.1}}\n"
    _one_line(runner.invoke(app, ["plan", str(_motion(tmp_path, text))]), 2, pattern)
    assert motion_from_text(text.replace(name, "box_1")).terrain.boxes[0].name == "box_1"


# --------------------------------------------------------------------------- output paths


def _unwritable(tmp_path: Path) -> list[tuple[str, Path]]:
    """Output paths that cannot be written: an existing folder, under a file, a virtual file system."""
    (tmp_path / "afolder.npz").mkdir()
    (tmp_path / "afile").write_text("x")
    paths = [("is a folder", tmp_path / "afolder.npz"), ("is a file, not a folder", tmp_path / "afile" / "out.npz")]
    if Path("/proc/self").is_dir():
        paths.append(("cannot write", Path("/proc/jumpcli-no-such-folder/out.npz")))
    return paths


def test_plan_output_that_cannot_be_written_is_refused_before_planning(tmp_path: Path, no_work) -> None:
    """`plan -o` naming a folder, a path under a file or an unwritable place: exit 2 before solving."""
    motion = _motion(tmp_path, "name: x\nlanding: {target: [0.3, 0.0]}\n")
    for problem, out in _unwritable(tmp_path):
        _one_line(runner.invoke(app, ["plan", str(motion), "-o", str(out)]), 2, re.escape(problem))


def test_track_report_and_batch_outputs_are_checked_before_work(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                                no_work, bundled_plans: dict) -> None:
    """`track -o`, `report -o`/`--figure` and `batch -o`/`--figure` refuse unwritable paths before simulating."""
    monkeypatch.chdir(tmp_path)
    plan_path = save_plan(bundled_plans["forward_jump"], tmp_path / "runs" / "forward_jump" / "plan.npz")
    sweep = tmp_path / "s.yaml"
    sweep.write_text("name: s\nbase: forward_jump\ncontrollers: [vboc]\n")
    for problem, out in _unwritable(tmp_path):
        _one_line(runner.invoke(app, ["track", str(plan_path), "-o", str(out)]), 2, re.escape(problem))
        rrd, png, jsonl = out.with_suffix(".rrd"), out.with_suffix(".png"), out.with_suffix(".jsonl")
        if problem == "is a folder":
            for p in (rrd, png, jsonl):
                p.mkdir()
        _one_line(runner.invoke(app, ["report", str(plan_path.parent), "-o", str(rrd)]), 2, re.escape(problem))
        _one_line(runner.invoke(app, ["report", str(plan_path.parent), "--figure", str(png)]), 2, re.escape(problem))
        _one_line(runner.invoke(app, ["batch", str(sweep), "-o", str(jsonl)]), 2, re.escape(problem))
        _one_line(runner.invoke(app, ["batch", str(sweep), "-o", str(tmp_path / "r.jsonl"), "--figure", str(png)]), 2,
                  re.escape(problem))
    assert not (tmp_path / "r.jsonl").exists()
    assert sorted(p.name for p in plan_path.parent.iterdir()) == ["plan.npz"]


def test_track_to_an_existing_folder_is_refused_before_simulating(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                                 no_work, bundled_plans: dict) -> None:
    """The default rollout path being a folder (runs/<motion>/track-vboc.npz/) is refused before simulating."""
    monkeypatch.chdir(tmp_path)
    plan_path = save_plan(bundled_plans["forward_jump"], tmp_path / "runs" / "forward_jump" / "plan.npz")
    (plan_path.parent / "track-vboc.npz").mkdir()
    _one_line(runner.invoke(app, ["track", str(plan_path.parent)]), 2, r"track-vboc\.npz: is a folder")


def test_a_noise_below_its_floor_is_refused() -> None:
    """--noise-com-pos-m 1e-300 squared underflows to 0, which left the COM filter singular (exit 1): refused."""
    from jumpcli.run.track import NOISE_STD_MIN, TrackOptions

    with pytest.raises(InputError, match=r"noise_com_pos_m: expected 0 \(no noise\) or at least 1e-12"):
        TrackOptions(noise_com_pos_m=1e-300)
    assert TrackOptions(noise_com_vel_mps=NOISE_STD_MIN).noise_com_vel_mps == NOISE_STD_MIN
