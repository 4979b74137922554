"""The user cache of measured robots (jumpcli.cache, jumpcli.sim.measure): exact records, keys that follow
every input file, a warm `jumpcli plan` that imports no MuJoCo, unreadable entries rewritten, the off switch."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from jumpcli import cache
from jumpcli.robots.description import bundled_robots, load_robot_file, resolve_robot
from jumpcli.robots.kinematics import LegGeometry
from jumpcli.robots.params import RobotParams, params_from_record, params_record
from jumpcli.sim import measure
from jumpcli.sim.mjcf import mjcf_inputs


def _assert_same(a: object, b: object, where: str) -> None:
    if isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape, where
        assert np.array_equal(a, b, equal_nan=True), where
    elif isinstance(a, (RobotParams, LegGeometry)):
        for name in a.__dataclass_fields__:
            _assert_same(getattr(a, name), getattr(b, name), f"{where}.{name}")
    else:
        assert type(a) is type(b) and a == b, where


@pytest.mark.parametrize("name", sorted(bundled_robots()))
def test_a_record_gives_back_every_measured_number_exactly(name: str) -> None:
    """params_from_record(params_record(p)) through JSON is p, bit for bit, every field and dtype."""
    params = measure.measure_robot(resolve_robot(name))
    back = params_from_record(json.loads(json.dumps(params_record(params))))
    _assert_same(params, back, name)


def _copy_robot(tmp_path: Path) -> Path:
    folder = tmp_path / "robot"
    shutil.copytree(bundled_robots()["mini_cheetah"].parent, folder)
    return folder / "robot.yaml"


def test_the_key_follows_the_mjcf_its_includes_and_the_robot_file(tmp_path: Path) -> None:
    """An edited MJCF, an edited included file or another robot-file field is another key; a copy in another
    folder with the same bytes keeps the key of its own path."""
    robot_file = _copy_robot(tmp_path)
    mjcf = robot_file.parent / "mini_cheetah.xml"
    # The model moved into an included file: the MJCF the robot file names only includes it.
    (robot_file.parent / "body.xml").write_text(mjcf.read_text())
    mjcf.write_text('<mujoco model="wrapped">\n  <include file="body.xml"/>\n</mujoco>\n')
    assert mjcf_inputs(mjcf, str(robot_file)) == [mjcf, robot_file.parent / "body.xml"]
    keys = [measure.cache_key(load_robot_file(robot_file))]
    body = robot_file.parent / "body.xml"
    body.write_text(body.read_text().replace('mass="3.3"', 'mass="3.4"', 1))
    keys.append(measure.cache_key(load_robot_file(robot_file)))
    mjcf.write_text(mjcf.read_text().replace("wrapped", "wrapped2"))
    keys.append(measure.cache_key(load_robot_file(robot_file)))
    robot_file.write_text(robot_file.read_text().replace("stand_keyframe: stand", "stand_keyframe: home"))
    keys.append(measure.cache_key(load_robot_file(robot_file)))
    assert len(set(keys)) == len(keys)
    assert measure.cache_key(load_robot_file(robot_file)) == keys[-1]


def test_an_edited_mjcf_is_measured_again_and_both_entries_stay(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """After the trunk's mass changes in the MJCF, robot_params gives the new mass, not the cached one, and
    the cache holds one entry per version of the file."""
    monkeypatch.setenv(cache.CACHE_DIR_ENV, str(tmp_path / "cache"))
    robot_file = _copy_robot(tmp_path)
    before = measure.robot_params(load_robot_file(robot_file))
    mjcf = robot_file.parent / "mini_cheetah.xml"
    mjcf.write_text(mjcf.read_text().replace('mass="3.3"', 'mass="3.8"', 1))
    after = measure.robot_params(load_robot_file(robot_file))
    assert after.mass_kg == pytest.approx(before.mass_kg + 0.5)
    assert len(list((tmp_path / "cache").glob("robot-*.json"))) == 2


def test_an_unreadable_entry_is_measured_again_and_rewritten(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A truncated or foreign entry is ignored: the robot is measured and the entry rewritten readable."""
    monkeypatch.setenv(cache.CACHE_DIR_ENV, str(tmp_path))
    desc = resolve_robot("mini_cheetah")
    key = measure.cache_key(desc)
    reference = measure.measure_robot(desc)
    for junk in ('{"key": "', json.dumps({"key": key, "value": {"mass_kg": 1.0}})):
        entry = cache.store_entry(measure.CACHE_KIND, key, {})
        entry.write_text(junk)
        _assert_same(reference, measure._cached_or_measured(desc), "remeasured")
        _assert_same(reference, params_from_record(cache.load_entry(measure.CACHE_KIND, key)), "rewritten")


def test_the_off_switch_reads_and_writes_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """JUMPCLI_NO_CACHE=1: no folder, store_entry writes nothing, load_entry finds nothing."""
    monkeypatch.setenv(cache.CACHE_DIR_ENV, str(tmp_path))
    cache.store_entry("robot", "k" * 64, {"a": 1})
    assert cache.load_entry("robot", "k" * 64) == {"a": 1}
    monkeypatch.setenv(cache.NO_CACHE_ENV, "1")
    assert cache.cache_dir() is None
    assert cache.store_entry("robot", "j" * 64, {"a": 1}) is None
    assert cache.load_entry("robot", "k" * 64) is None
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"robot-{'k' * 32}.json"]


def test_the_folder_follows_xdg_cache_home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Without JUMPCLI_CACHE_DIR the cache is $XDG_CACHE_HOME/jumpcli, else ~/.cache/jumpcli."""
    monkeypatch.delenv(cache.CACHE_DIR_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cache.cache_dir() == tmp_path / "jumpcli"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache.cache_dir() == tmp_path / "home" / ".cache" / "jumpcli"


def test_a_warm_jumpcli_plan_imports_no_mujoco(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """With the robot's measurement cached, `jumpcli plan` in a fresh process plans and writes its file
    without importing mujoco (nor osqp, numba, rerun, matplotlib, dask, scipy, pydantic, nor the batch module)."""
    monkeypatch.setenv(cache.CACHE_DIR_ENV, str(tmp_path / "cache"))
    desc = resolve_robot("mini_cheetah")
    cache.store_entry(measure.CACHE_KIND, measure.cache_key(desc), params_record(measure.robot_params(desc)))
    env = dict(os.environ)
    out = tmp_path / "plan.npz"
    script = ("import sys\nfrom jumpcli.cli import app\n"
              f"try:\n    app(['plan', 'forward_jump', '-o', {str(out)!r}, '--json'])\nexcept SystemExit as e:\n"
              "    assert not e.code, e.code\n"
              "heavy = sorted(m for m in ('mujoco', 'osqp', 'numba', 'rerun', 'matplotlib', 'dask', 'scipy', 'pydantic',\n"
              "                          'jumpcli.batch') if m in sys.modules)\n"
              "print('HEAVY', heavy)\n")
    proc = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert out.is_file()
    assert proc.stdout.strip().splitlines()[-1] == "HEAVY []"


def test_dependency_versions_match_importlib_metadata_and_are_read_once(monkeypatch: pytest.MonkeyPatch) -> None:
    """Each dependency's version is what importlib.metadata reports; sys.path is listed once per process, so
    the second header costs no lookup; a name no dist-info folder spells falls back to importlib.metadata."""
    from importlib import metadata

    from jumpcli.plan.planfile import DEPENDENCIES, dependency_versions

    listed: list[str] = []
    real_listdir = cache.os.listdir
    monkeypatch.setattr(cache.os, "listdir", lambda folder: listed.append(folder) or real_listdir(folder))
    cache.package_version.cache_clear()
    cache._dist_info_versions.cache_clear()
    first = dependency_versions()
    n_listed = len(listed)
    assert 0 < n_listed <= len(sys.path)           # each sys.path entry at most once, for every name
    first["numpy"] = "edited"                      # a caller's copy: the cached answer is unchanged
    second = dependency_versions()
    assert len(listed) == n_listed
    assert second == {name: metadata.version(name) for name in DEPENDENCIES}
    assert cache.package_version("no-such-distribution-jumpcli") == "missing"
