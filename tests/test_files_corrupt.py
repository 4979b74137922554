"""Corrupt plan and rollout files, many ways: every one exits 5 with one plain line, none crashes or is believed."""

from __future__ import annotations

import json
import pickle
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
from typer.testing import CliRunner

from jumpcli.cli import app
from jumpcli.errors import PlanFileError
from jumpcli.plan.planfile import load_plan, plan_to_arrays, save_plan
from jumpcli.run.rollout import load_rollout, save_rollout

runner = CliRunner()

Arrays = dict[str, np.ndarray]


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory, bundled_plans: dict, trot_gap_runs: dict) -> dict[str, Path]:
    """A good plan (trot_gap's) and a good running rollout with its tracked plan, in one run folder."""
    d = tmp_path_factory.mktemp("good")
    plan = save_plan(bundled_plans["trot_gap"], d / "plan.npz")
    rollout = save_rollout(trot_gap_runs["vboc"].rollout, d / "track-vboc.npz")
    return {"plan": plan, "rollout": rollout}


def _arrays(path: Path) -> Arrays:
    with np.load(path, allow_pickle=False) as npz:
        return {k: npz[k] for k in npz.files}


def _header(arrays: Arrays, key: str = "header") -> dict:
    return json.loads(str(arrays[key]))


def _with_header(arrays: Arrays, edit: Callable[[dict], None], key: str = "header") -> Arrays:
    header = _header(arrays, key)
    edit(header)
    return {**arrays, key: np.array(json.dumps(header))}


def _report(target: Path):
    return runner.invoke(app, ["report", str(target), "--no-recording", "--json"])


def _assert_refused(result, path: Path) -> str:
    """Exit 5, one line on stderr naming the file, no traceback and no numpy pickle advice."""
    assert result.exit_code == 5, (result.exit_code, result.output)
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(f"error: {path}"), lines[0]
    assert "allow_pickle" not in result.output and "Traceback" not in result.output
    return lines[0]


def _plan_case(tmp_path: Path, name: str) -> tuple[Path, Path]:
    """A fresh run folder holding only ``plan.npz`` (to be written by the caller)."""
    d = tmp_path / name
    d.mkdir()
    return d / "plan.npz", d / "plan.npz"


def _rollout_case(tmp_path: Path, name: str, good_plan: Path) -> tuple[Path, Path]:
    """A fresh run folder with the good plan and a ``track-vboc.npz`` to be written by the caller."""
    d = tmp_path / name
    d.mkdir()
    (d / "plan.npz").write_bytes(good_plan.read_bytes())
    return d / "track-vboc.npz", d / "track-vboc.npz"


def _byte_corruptions(data: bytes) -> dict[str, bytes]:
    """Empty, truncated, garbage and zip-looking garbage versions of a file's bytes."""
    n = len(data)
    out = {"empty": b"", "garbage": b"not a plan at all\n" * 40, "zip magic then garbage": b"PK\x03\x04" + b"\x00" * 200}
    for cut in (1, 4, 30, 100, n // 4, n // 2, n - 100, n - 22, n - 1):
        out[f"truncated to {cut} bytes"] = data[:cut]
    return out


def _flips(data: bytes, count: int = 40) -> dict[str, bytes]:
    """``count`` single-bit flips spread over the file."""
    out = {}
    for off in np.linspace(0, len(data) - 1, count).astype(int):
        flipped = bytearray(data)
        flipped[off] ^= 1 << (int(off) % 8)
        out[f"bit flip at byte {off}"] = bytes(flipped)
    return out


def test_good_files_load(good: dict[str, Path]) -> None:
    """The uncorrupted plan and rollout report with exit 0 (the control for every case below)."""
    assert _report(good["rollout"]).exit_code == 0
    assert _report(good["plan"]).exit_code == 0


@pytest.mark.parametrize("kind", ["plan", "rollout"])
def test_damaged_bytes_exit_5(tmp_path: Path, good: dict[str, Path], kind: str) -> None:
    """Empty, truncated and garbage files (also garbage named .npz): exit 5, one line, no pickle hint."""
    data = good[kind].read_bytes()
    for i, (what, bad) in enumerate(_byte_corruptions(data).items()):
        path, target = (_plan_case(tmp_path, f"c{i}") if kind == "plan"
                        else _rollout_case(tmp_path, f"c{i}", good["plan"]))
        path.write_bytes(bad)
        _assert_refused(_report(target), path)
    npy = tmp_path / "npy" / "plan.npz"
    npy.parent.mkdir()
    with npy.open("wb") as fh:
        np.save(fh, np.zeros(3))
    assert "not an .npz archive" in _assert_refused(_report(npy), npy)


@pytest.mark.parametrize("kind", ["plan", "rollout"])
def test_a_file_unpacking_past_the_budget_is_refused_before_reading(monkeypatch: pytest.MonkeyPatch,
                                                                     good: dict[str, Path], kind: str) -> None:
    """The members' declared sizes are summed before any is read: a 2 MB file of zeros unpacking to 1.6 GB took
    16 s and 1.6 GB before its shape was refused. With the budget below this good file's size it is refused."""
    from jumpcli.plan import planfile

    monkeypatch.setattr(planfile, "MAX_UNPACKED_BYTES", 2**20)
    monkeypatch.setattr(np, "load", lambda *a, **k: pytest.fail("read before the size check"))
    with pytest.raises(PlanFileError, match=r"its arrays unpack to \d+ MiB, more than the 1 MiB"):
        planfile.peek_header(good[kind])


@pytest.mark.parametrize("kind", ["plan", "rollout"])
def test_bit_flips_are_refused_or_harmless(tmp_path: Path, good: dict[str, Path], kind: str) -> None:
    """Each of 40 single-bit flips either exits 5 with one line or leaves the content bit-identical (zip metadata)."""
    data = good[kind].read_bytes()
    loader = load_plan if kind == "plan" else load_rollout
    original = _arrays(good[kind])
    refused = 0
    for i, (what, bad) in enumerate(_flips(data).items()):
        path, target = (_plan_case(tmp_path, f"f{i}") if kind == "plan"
                        else _rollout_case(tmp_path, f"f{i}", good["plan"]))
        path.write_bytes(bad)
        result = _report(target)
        if result.exit_code == 5:
            _assert_refused(result, path)
            refused += 1
            continue
        assert result.exit_code == 0, (what, result.output)
        loader(path)
        back = _arrays(path)
        assert back.keys() == original.keys(), what
        for key in original:
            np.testing.assert_array_equal(back[key], original[key], err_msg=f"{what}: {key}")
    assert refused >= 30, refused          # the flips that land in compressed data are all caught


def _plan_edits(arrays: Arrays) -> dict[str, Arrays]:
    """A plan's arrays corrupted one field at a time: header types, shapes, dtypes, non-finite values."""
    a = arrays
    p = _header(a)
    text = p["motion"]["text"]

    def drop(key: str) -> Arrays:
        return {k: v for k, v in a.items() if k != key}

    def nan_in(key: str, fill: float = np.nan, everywhere: bool = True) -> Arrays:
        v = a[key].astype(float).copy()
        if everywhere:
            v[...] = fill
        else:
            v.flat[v.size // 2] = fill
        return {**a, key: v}

    edits: dict[str, Arrays] = {
        "schema_version true": _with_header(a, lambda h: h.update(schema_version=True)),
        "schema_version '1'": _with_header(a, lambda h: h.update(schema_version="1")),
        "schema_version 1.0": _with_header(a, lambda h: h.update(schema_version=1.0)),
        "kind a number": _with_header(a, lambda h: h.update(kind=5)),
        "no header": drop("header"),
        "header not JSON": {**a, "header": np.array("{not json")},
        "header a JSON list": {**a, "header": np.array("[1, 2]")},
        "header nested too deep": {**a, "header": np.array('{"a":' * 100_000 + "1" + "}" * 100_000)},
        "header a 2-D array": {**a, "header": np.array([["{}"]])},
        "header a number array": {**a, "header": np.zeros(3)},
        "motion a number": _with_header(a, lambda h: h.update(motion=3)),
        "motion text a number": _with_header(a, lambda h: h["motion"].update(text=5)),
        "motion text changed": _with_header(a, lambda h: h["motion"].update(text=text.replace("trot", "bound"))),
        "dependencies a list": _with_header(a, lambda h: h.update(dependencies=["numpy"])),
        "stats a string": _with_header(a, lambda h: h.update(stats="fine")),
        "stats.iterations a string": _with_header(a, lambda h: h["stats"].update(iterations="many")),
        "stats.iterations true": _with_header(a, lambda h: h["stats"].update(iterations=True)),
        "stats.success a string": _with_header(a, lambda h: h["stats"].update(success="yes")),
        "stats.solver missing": _with_header(a, lambda h: h["stats"].pop("solver")),
        "prediction.flight_time_s NaN": _with_header(a, lambda h: h["prediction"].update(flight_time_s=float("nan"))),
        "tracking.ctrl_dt_s negative": _with_header(a, lambda h: h["tracking"].update(ctrl_dt_s=-0.002)),
        "tracking.ctrl_dt_s a string": _with_header(a, lambda h: h["tracking"].update(ctrl_dt_s="2 ms")),
        "reference.euler_seq abc": _with_header(a, lambda h: h["reference"].update(euler_seq="abc")),
        "plan.X of shape (3,)": {**a, "plan.X": np.zeros(3)},
        "plan.X one knot short": {**a, "plan.X": a["plan.X"][:-1]},
        "tracking.B of shape (2, 2)": {**a, "tracking.B": np.zeros((2, 2))},
        "tracking.A one sample short": {**a, "tracking.A": a["tracking.A"][:-1]},
        "tracking.t_s 2-D": {**a, "tracking.t_s": a["tracking.t_s"][:, None]},
        "reference.x0 of 13": {**a, "reference.x0": np.zeros(13)},
        "tracking.P all NaN": nan_in("tracking.P"),
        "tracking.P one inf": nan_in("tracking.P", np.inf, everywhere=False),
        "plan.forces_n one NaN": nan_in("plan.forces_n", everywhere=False),
        "tracking.contact floats": {**a, "tracking.contact": a["tracking.contact"].astype(float)},
        "tracking.P strings": {**a, "tracking.P": np.full(a["tracking.P"].shape, "x")},
        "plan.forces_n missing": drop("plan.forces_n"),
        "tracking.t_s missing": drop("tracking.t_s"),
        "tracking.P missing": drop("tracking.P"),
        "prediction.liftoff_R missing": drop("prediction.liftoff_R"),
    }
    return edits


def test_plan_fields_corrupted_one_at_a_time_exit_5(tmp_path: Path, good: dict[str, Path]) -> None:
    """Wrong header types (schema_version true), shapes (X (3,), B (2, 2)), dtypes, NaN (all of P): exit 5 each."""
    arrays = _arrays(good["plan"])
    for i, (what, bad) in enumerate(_plan_edits(arrays).items()):
        path, target = _plan_case(tmp_path, f"e{i}")
        np.savez(path, **bad)
        line = _assert_refused(_report(target), path)
        assert "corrupt" in line or ":" in line, (what, line)


def test_a_pickled_object_array_exits_5_without_the_pickle_hint(tmp_path: Path, good: dict[str, Path]) -> None:
    """An object array (it needs pickle to load) in a plan or rollout: exit 5, plain words."""
    for name, src in (("plan", good["plan"]), ("rollout", good["rollout"])):
        arrays = _arrays(src)
        arrays["plan.X" if name == "plan" else "tick.t_s"] = np.array([{"evil": pickle.dumps(1)}], dtype=object)
        path, target = (_plan_case(tmp_path, name) if name == "plan" else _rollout_case(tmp_path, name, good["plan"]))
        np.savez(path, **arrays, allow_pickle=True)
        assert "Python object array" in _assert_refused(_report(target), path)


def _rollout_edits(arrays: Arrays) -> dict[str, Arrays]:
    """A rollout's arrays corrupted one field at a time (ticks, header, scene, its tracked plan)."""
    a = arrays
    n = a["tick.t_s"].shape[0]

    def drop(key: str) -> Arrays:
        return {k: v for k, v in a.items() if k != key}

    com = a["tick.com_pos_m"].copy()
    com[n // 2, 2] = np.nan
    phase = a["tick.phase"].copy()
    phase[0] = 9
    tracked_p = a["tracked.tracking.P"].copy()
    tracked_p[...] = np.nan
    return {
        "status unknown": _with_header(a, lambda h: h.update(status="weird")),
        "status a number": _with_header(a, lambda h: h.update(status=0)),
        "takeoff_start past the end": _with_header(a, lambda h: h.update(takeoff_start=n + 5)),
        "takeoff_start a float": _with_header(a, lambda h: h.update(takeoff_start=3.5)),
        "ctrl_dt_s a string": _with_header(a, lambda h: h.update(ctrl_dt_s="fast")),
        "ctrl_dt_s zero": _with_header(a, lambda h: h.update(ctrl_dt_s=0.0)),
        "n_substeps zero": _with_header(a, lambda h: h.update(n_substeps=0)),
        "options a list": _with_header(a, lambda h: h.update(options=[1])),
        "run a string": _with_header(a, lambda h: h.update(run="on time")),
        "final_qpos of 3": _with_header(a, lambda h: h.update(final_qpos=[0.0, 0.0, 0.0])),
        "target_landing_m strings": _with_header(a, lambda h: h.update(target_landing_m=["a", "b", "c"])),
        "start_com_m missing": _with_header(a, lambda h: h.pop("start_com_m")),
        "schema_version true": _with_header(a, lambda h: h.update(schema_version=True)),
        "tick.qpos of 3 columns": {**a, "tick.qpos": a["tick.qpos"][:, :3]},
        "tick.qvel one tick short": {**a, "tick.qvel": a["tick.qvel"][:-1]},
        "tick.R_world_body (n, 9)": {**a, "tick.R_world_body": a["tick.R_world_body"].reshape(n, 9)},
        "tick.com_pos_m NaN": {**a, "tick.com_pos_m": com},
        "tick.phase code 9": {**a, "tick.phase": phase},
        "tick.phase floats": {**a, "tick.phase": a["tick.phase"].astype(float)},
        "tick.foot_contact floats": {**a, "tick.foot_contact": a["tick.foot_contact"].astype(float)},
        "tick.t_s missing": drop("tick.t_s"),
        "tick.feet_m missing": drop("tick.feet_m"),
        "scene_mjcf missing": drop("scene_mjcf"),
        "scene_mjcf an array": {**a, "scene_mjcf": np.zeros(3)},
        "tracked plan's P NaN": {**a, "tracked.tracking.P": tracked_p},
        "tracked plan's header missing": drop("tracked.header"),
        "tracked plan's schema_version true": _with_header(a, lambda h: h.update(schema_version=True),
                                                           "tracked.header"),
        "tracked plan's X of shape (3,)": {**a, "tracked.plan.X": np.zeros(3)},
    }


def test_rollout_fields_corrupted_one_at_a_time_exit_5(tmp_path: Path, good: dict[str, Path]) -> None:
    """Wrong header types, tick shapes and dtypes, NaN state, bad phase codes, a corrupt tracked plan: exit 5 each."""
    arrays = _arrays(good["rollout"])
    assert np.isnan(arrays["tick.error_state"]).any()     # NaN outside takeoff is by design, and loads
    for i, (what, bad) in enumerate(_rollout_edits(arrays).items()):
        path, target = _rollout_case(tmp_path, f"e{i}", good["plan"])
        np.savez(path, **bad)
        _assert_refused(_report(target), path)


def test_a_plan_with_nan_riccati_is_refused_before_tracking(tmp_path: Path, good: dict[str, Path],
                                                           bundled_plans: dict) -> None:
    """`track` on a plan whose P is NaN exits 5 at load; before, it tracked 'successfully' with QP failures."""
    arrays = plan_to_arrays(bundled_plans["forward_jump"])
    arrays["tracking.P"] = np.full_like(arrays["tracking.P"], np.nan)
    path = tmp_path / "nan" / "plan.npz"
    path.parent.mkdir()
    np.savez(path, **arrays)
    result = runner.invoke(app, ["track", str(path), "--json"])
    assert "tracking.P: not finite" in _assert_refused(result, path)
    assert sorted(p.name for p in path.parent.iterdir()) == ["plan.npz"]
