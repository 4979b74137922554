"""The takeoff NLP's expression graph in the user cache (jumpcli.plan.trajopt, jumpcli.cache): a process that
finds it plans exactly what a rebuilt NLP plans; the key changes with everything the NLP follows from; a
truncated, bit-flipped, foreign or unreadable entry is rebuilt and rewritten, never used; the off switch and an
unwritable folder write nothing; old entries are pruned. Real files in a folder of each test's own."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

from jumpcli import cache
from jumpcli.plan import trajopt
from jumpcli.plan.choices import resolve
from jumpcli.plan.motion import bundled_motions, load_motion
from jumpcli.plan.planner import plan_motion
from jumpcli.plan.reference import build_reference
from jumpcli.robots.params import RobotParams


@pytest.fixture
def cache_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A user cache of this test's own, and no NLP built in this process yet."""
    folder = tmp_path / "cache"
    monkeypatch.setenv(cache.CACHE_DIR_ENV, str(folder))
    monkeypatch.delenv(cache.NO_CACHE_ENV, raising=False)
    trajopt.clear_cache()
    yield folder
    trajopt.clear_cache()


def _assert_same(a: object, b: object, where: str) -> None:
    """Equal bit for bit: arrays (dtype, shape, every entry), numbers, strings, and dataclasses field by field
    (the solver's wall times excepted)."""
    if isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape, where
        assert np.array_equal(a, b, equal_nan=True), where
    elif dataclasses.is_dataclass(a) and not isinstance(a, type):
        for f in dataclasses.fields(a):
            if f.name not in ("solve_time_ms", "build_time_ms"):
                _assert_same(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, (tuple, list)):
        assert type(a) is type(b) and len(a) == len(b), where
        for n, (x, y) in enumerate(zip(a, b)):
            _assert_same(x, y, f"{where}[{n}]")
    elif isinstance(a, float) and np.isnan(a):
        assert isinstance(b, float) and np.isnan(b), where
    else:
        assert a == b, where


def _takeoff_problem(name: str, robot: RobotParams):  # noqa: ANN202 - (spec, ref, args of trajopt._problem)
    spec = load_motion(bundled_motions()[name])
    spec, _ = resolve(spec, robot, None)
    ref = build_reference(spec, robot)
    args = (spec.takeoff.intervals, spec.takeoff.dt_s, ref.contacts.astype(bool).tobytes(), ref.euler_seq,
            spec.weights, robot, "fatrop", trajopt.DEFAULT_MAX_ITER)
    return spec, ref, args


def _solve_fresh(spec, ref, args):  # noqa: ANN001, ANN202 - as a fresh process: no NLP built in this process
    trajopt.clear_cache()
    prob = trajopt._problem(*args)
    return prob, prob.solve(ref, spec)


def _entries(folder: Path) -> list[Path]:
    return sorted(folder.glob(f"{trajopt.NLP_CACHE_KIND}-*.bin"))


@pytest.mark.parametrize("name", ["backflip", "forward_jump", "barrel_roll", "platform_jump", "trot_gap"])
def test_a_plan_from_the_cached_nlp_is_the_rebuilt_plan_bit_for_bit(name: str, robot: RobotParams,
                                                                   cache_folder: Path) -> None:
    """The whole plan (solution, prediction, 500 Hz tracking and Riccati arrays) from an NLP read from the cache
    equals the plan from one built with the cache bypassed, and the one built when the entry was written."""
    spec = load_motion(bundled_motions()[name])
    with cache.bypassed():
        rebuilt = plan_motion(spec, robot)
    assert _entries(cache_folder) == []
    trajopt.clear_cache()
    first = plan_motion(spec, robot)
    assert len(_entries(cache_folder)) == 1
    trajopt.clear_cache()
    again = plan_motion(spec, robot)
    _, _, args = _takeoff_problem(name, robot)
    assert trajopt._problem(*args).from_cache
    for plan, where in ((first, "stored"), (again, "cached")):
        _assert_same(rebuilt.reference, plan.reference, f"{name} {where} reference")
        for field in ("X", "forces_n", "feet_m", "stats", "prediction", "tracking"):
            _assert_same(getattr(rebuilt, field), getattr(plan, field), f"{name} {where} {field}")


def test_a_replans_nlp_with_variable_intervals_comes_back_the_same(robot: RobotParams, cache_folder: Path) -> None:
    """A remaining horizon's NLP (interval lengths as parameters, footholds pinned, warm-started) solves the same
    from the cache as built."""
    spec, ref, _ = _takeoff_problem("forward_jump", robot)
    plan_sol = trajopt.solve_takeoff(spec, ref, robot)
    dt_s = np.full(spec.takeoff.intervals, spec.takeoff.dt_s)
    trajopt.clear_cache()
    built = trajopt.solve_remaining(spec, ref, robot, dt_s, warm=plan_sol)
    trajopt.clear_cache()
    prob = trajopt.remaining_problem(spec, ref.contacts, ref.euler_seq, robot)
    assert prob.from_cache
    _assert_same(built, trajopt.solve_remaining(spec, ref, robot, dt_s, warm=plan_sol), "remaining horizon")


def test_the_key_follows_everything_the_nlp_is_built_from(robot: RobotParams, tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """Another robot (one number of it), weight, interval length, schedule, solver, iteration cap, source file or
    CasADi version is another key; the same arguments are the same key."""
    _, _, args = _takeoff_problem("backflip", robot)
    K, dt, contacts, seq, weights, _, solver, max_iter = args
    key = trajopt._nlp_cache_key(*args)
    assert trajopt._nlp_cache_key(*args) == key
    inertia = robot.inertia_body_kgm2.copy()
    inertia[0, 0] = np.nextafter(inertia[0, 0], 1.0)
    schedule = np.frombuffer(contacts, dtype=bool).copy()
    schedule[-1] = not schedule[-1]
    others = [
        (K, dt, contacts, seq, weights, dataclasses.replace(robot, mass_kg=robot.mass_kg * 1.1), solver, max_iter),
        (K, dt, contacts, seq, weights, dataclasses.replace(robot, inertia_body_kgm2=inertia), solver, max_iter),
        (K, dt, contacts, seq, dataclasses.replace(weights, landing_pos=weights.landing_pos + 1.0), robot, solver,
         max_iter),
        (K, dt * 1.5, contacts, seq, weights, robot, solver, max_iter),
        (K, None, contacts, seq, weights, robot, solver, max_iter),
        (K, dt, schedule.tobytes(), seq, weights, robot, solver, max_iter),
        (K, dt, contacts, seq, weights, robot, "ipopt", max_iter),
        (K, dt, contacts, seq, weights, robot, solver, max_iter + 1),
    ]
    keys = [trajopt._nlp_cache_key(*a) for a in others]
    assert len(set(keys + [key])) == len(others) + 1
    # The code: every module of the planning and robot stages is part of the key; an edit is another key.
    code = {p.name for p in trajopt._nlp_code()}
    assert {"trajopt.py", "srb.py", "euler.py", "so3.py", "motion.py", "params.py", "kinematics.py",
            "constants.py"} <= code
    source = tmp_path / "trajopt.py"
    source.write_text("a = 1\n")
    monkeypatch.setattr(trajopt, "_nlp_code", lambda: (source,))
    edited = [trajopt._nlp_cache_key(*args)]
    source.write_text("a = 2\n")
    edited.append(trajopt._nlp_cache_key(*args))
    monkeypatch.setattr(trajopt.ca, "__version__", "0.0.0")
    edited.append(trajopt._nlp_cache_key(*args))
    assert len(set(edited + [key])) == 4


def test_a_changed_structure_builds_its_own_entry(robot: RobotParams, cache_folder: Path) -> None:
    """A robot 10 % heavier does not get the stored NLP of the robot (its mass is in the dynamics): it builds and
    stores its own, and solves as it does with the cache bypassed."""
    spec, ref, args = _takeoff_problem("forward_jump", robot)
    _solve_fresh(spec, ref, args)
    heavier = dataclasses.replace(robot, mass_kg=robot.mass_kg * 1.1)
    spec_h, ref_h, args_h = _takeoff_problem("forward_jump", heavier)
    prob, sol = _solve_fresh(spec_h, ref_h, args_h)
    assert not prob.from_cache and len(_entries(cache_folder)) == 2
    with cache.bypassed():
        _, rebuilt = _solve_fresh(spec_h, ref_h, args_h)
    _assert_same(rebuilt, sol, "heavier robot")
    prob, again = _solve_fresh(spec_h, ref_h, args_h)
    assert prob.from_cache
    _assert_same(rebuilt, again, "heavier robot, cached")


def _flip_last_byte(data: bytes) -> bytes:
    return data[:-1] + bytes([data[-1] ^ 0x01])


def _foreign_graph(robot: RobotParams) -> tuple[object, bytes]:
    """The metadata and payload of another structure's entry (trot_gap: other knots, another schedule)."""
    spec, ref, args = _takeoff_problem("trot_gap", robot)
    _solve_fresh(spec, ref, args)
    return cache.load_blob(trajopt.NLP_CACHE_KIND, trajopt._nlp_cache_key(*args))


@pytest.mark.parametrize("damage", ["truncated", "payload bit flipped", "header bit flipped", "empty", "garbage",
                                    "another key's header", "unreadable to CasADi", "another structure's graph"])
def test_a_damaged_entry_is_rebuilt_and_rewritten(damage: str, robot: RobotParams, cache_folder: Path) -> None:
    """Whatever is wrong with the entry, the NLP is built (not read), solves as it does with the cache bypassed,
    and the entry is rewritten so that the next process reads it."""
    spec, ref, args = _takeoff_problem("backflip", robot)
    key = trajopt._nlp_cache_key(*args)
    with cache.bypassed():
        _, rebuilt = _solve_fresh(spec, ref, args)
    _solve_fresh(spec, ref, args)
    (entry,) = _entries(cache_folder)
    data = entry.read_bytes()
    if damage == "truncated":
        entry.write_bytes(data[: len(data) // 2])
    elif damage == "payload bit flipped":
        entry.write_bytes(_flip_last_byte(data))
    elif damage == "header bit flipped":
        at = data.index(b'"size"')
        entry.write_bytes(data[:at + 9] + bytes([data[at + 9] ^ 0x01]) + data[at + 10:])
    elif damage == "empty":
        entry.write_bytes(b"")
    elif damage == "garbage":
        entry.write_bytes(os.urandom(4096))
    elif damage == "another key's header":
        header, _, payload = data.partition(b"\n")
        record = json.loads(header)
        record["key"] = "0" * 64
        entry.write_bytes(json.dumps(record).encode() + b"\n" + payload)
    elif damage == "unreadable to CasADi":     # header and checksum right, the graph's text not CasADi's
        meta, _ = cache.load_blob(trajopt.NLP_CACHE_KIND, key)
        text = b"jhpnnagiie" * 100
        cache.store_blob(trajopt.NLP_CACHE_KIND, key, dict(meta, sizes=[len(text) - 10, 10]), zlib.compress(text))
    else:
        cache.store_blob(trajopt.NLP_CACHE_KIND, key, *_foreign_graph(robot))
    prob, sol = _solve_fresh(spec, ref, args)
    assert not prob.from_cache, damage
    _assert_same(rebuilt, sol, damage)
    prob, again = _solve_fresh(spec, ref, args)
    assert prob.from_cache, f"{damage}: the entry was not rewritten"
    _assert_same(rebuilt, again, f"{damage}, rewritten")


def test_the_off_switch_and_an_unwritable_folder_write_nothing(robot: RobotParams, tmp_path: Path,
                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """JUMPCLI_NO_CACHE=1 and a cache folder that cannot be made (under a file): every solve builds, none fails."""
    spec, ref, args = _takeoff_problem("forward_jump", robot)
    monkeypatch.setenv(cache.CACHE_DIR_ENV, str(tmp_path / "cache"))
    monkeypatch.setenv(cache.NO_CACHE_ENV, "1")
    for _ in range(2):
        prob, sol = _solve_fresh(spec, ref, args)
        assert not prob.from_cache and sol.success
    assert not (tmp_path / "cache").exists()
    monkeypatch.delenv(cache.NO_CACHE_ENV)
    (tmp_path / "file").write_text("not a folder")
    monkeypatch.setenv(cache.CACHE_DIR_ENV, str(tmp_path / "file" / "cache"))
    for _ in range(2):
        prob, sol = _solve_fresh(spec, ref, args)
        assert not prob.from_cache and sol.success
    trajopt.clear_cache()


def test_old_entries_are_pruned_least_recently_used_first(cache_folder: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Past BLOB_ENTRIES_KEPT entries of a kind, storing one deletes the least recently used (a hit is a use);
    entries of another kind are left alone."""
    monkeypatch.setattr(cache, "BLOB_ENTRIES_KEPT", 2)
    cache.store_entry("robot", "r" * 64, {"a": 1})
    keys = [c * 64 for c in "abcd"]
    for n, key in enumerate(keys[:2]):
        path = cache.store_blob("nlp", key, {"n": n}, b"payload")
        os.utime(path, ns=(n * 10**9, n * 10**9))            # a stored first, then b
    assert cache.load_blob("nlp", keys[0]) == ({"n": 0}, b"payload")   # a hit: a is now the newest
    cache.store_blob("nlp", keys[2], {"n": 2}, b"payload")
    assert cache.load_blob("nlp", keys[1]) is None
    assert cache.load_blob("nlp", keys[0]) is not None and cache.load_blob("nlp", keys[2]) is not None
    assert cache.load_entry("robot", "r" * 64) == {"a": 1}
    assert len(list(cache_folder.glob("nlp-*.bin"))) == 2


def test_fresh_jumpcli_plan_processes_store_then_read_the_nlp(tmp_path: Path) -> None:
    """Two `jumpcli plan` processes with an empty cache: the first stores the NLP's entry, the second reads it
    (the entry's use time moves) and writes the same plan arrays."""
    folder = tmp_path / "cache"
    env = dict(os.environ, **{cache.CACHE_DIR_ENV: str(folder)})
    env.pop(cache.NO_CACHE_ENV, None)
    outs = [tmp_path / "a.npz", tmp_path / "b.npz"]
    used = []
    for out in outs:
        done = subprocess.run([sys.executable, "-m", "jumpcli", "plan", "forward_jump", "-o", str(out), "--json"],
                              env=env, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        (entry,) = _entries(folder)
        used.append(entry.stat().st_mtime_ns)
        if len(used) == 1:
            os.utime(entry, ns=(0, 0))
            used[0] = 0
    assert used[1] > used[0]
    with np.load(outs[0]) as a, np.load(outs[1]) as b:
        assert sorted(a.files) == sorted(b.files)
        for name in a.files:
            if a[name].dtype.kind in "fiub":
                assert np.array_equal(a[name], b[name], equal_nan=True), name
