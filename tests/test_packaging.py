"""The wheel carries everything a pip-installed jumpcli needs; the repository stands alone and its docs exist."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import zipfile
from importlib import metadata
from pathlib import Path

import pytest

import jumpcli

ROOT = Path(__file__).resolve().parent.parent


def _pyproject() -> dict:
    """pyproject.toml parsed (tomllib is Python >= 3.11's; skip on 3.10)."""
    tomllib = pytest.importorskip("tomllib")
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def _can_build() -> str | None:
    """Why the wheel cannot be built offline here (None if it can): the build backend's version."""
    try:
        import setuptools
    except ImportError:
        return "setuptools is not installed"
    major = int(setuptools.__version__.split(".")[0])
    return None if major >= 77 else f"setuptools {setuptools.__version__} < 77"


# Every file of every bundled robot's folder (Python's bytecode cache beside the modules is no robot's).
_ROBOT_FILES = sorted(p for p in (ROOT / "jumpcli" / "robots").glob("*/*.*") if p.parent.name != "__pycache__")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> zipfile.ZipFile:
    """The wheel, built by CI's own script (.ci/build-wheel) from a copy of the sources."""
    reason = _can_build()
    if reason is not None:
        pytest.skip(f"cannot build the wheel offline: {reason}")
    dest = tmp_path_factory.mktemp("dist")
    subprocess.run([str(ROOT / ".ci" / "build-wheel"), str(dest)], check=True,
                   env={**os.environ, "PYTHON": sys.executable})
    (path,) = dest.glob("jumpcli-*.whl")
    return zipfile.ZipFile(path)


def test_the_wheel_holds_every_motion_sweep_and_model(wheel: zipfile.ZipFile) -> None:
    """Every bundled motion, every bundled sweep and every bundled robot's files are real files in the wheel, byte for byte."""
    names = set(wheel.namelist())
    wanted = [*sorted((ROOT / "motions").glob("*.yaml")), *sorted((ROOT / "motions" / "sweeps").glob("*.yaml"))]
    assert any(p.parent.name == "sweeps" for p in wanted)
    for path in wanted:
        member = "jumpcli/" + str(path.relative_to(ROOT))
        assert member in names, member
        assert wheel.read(member) == path.read_bytes(), member
    robots = _ROBOT_FILES
    assert {p.parent.name for p in robots} >= {"mini_cheetah", "go1"}
    for path in robots:
        member = str(path.relative_to(ROOT))
        assert wheel.read(member) == path.read_bytes(), member
    for info in wheel.infolist():       # no symlink made it in (jumpcli/motions is one in the checkout)
        assert (info.external_attr >> 16) & 0o170000 != 0o120000, info.filename


def test_the_wheel_metadata_names_the_license_and_the_one_version(wheel: zipfile.ZipFile) -> None:
    """METADATA: SPDX `License-Expression: MIT`, the LICENSE file shipped, the version of jumpcli.__version__."""
    (meta_name,) = [n for n in wheel.namelist() if n.endswith(".dist-info/METADATA")]
    meta = wheel.read(meta_name).decode()
    assert re.search(r"^License-Expression: MIT$", meta, re.M)
    assert re.search(rf"^Version: {re.escape(jumpcli.__version__)}$", meta, re.M)
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in wheel.namelist())
    assert re.search(r"^Requires-Dist: rerun-sdk<0\.42,>=0\.32$", meta, re.M)


def test_the_version_is_written_once() -> None:
    """pyproject.toml reads the version from jumpcli.__version__; the installed metadata agrees."""
    project = _pyproject()["project"]
    assert "version" not in project and "version" in project["dynamic"]
    assert project["license"] == "MIT" and (ROOT / "LICENSE").is_file()
    assert metadata.version("jumpcli") == jumpcli.__version__


def test_every_dependency_is_explained_in_the_readme() -> None:
    """README's Dependencies section lists each dependency of pyproject.toml with its range."""
    project = _pyproject()["project"]
    readme = (ROOT / "README.md").read_text()
    section = readme[readme.index("## Dependencies"):]
    section = section[:section.index("\n## ", 4)]
    deps = [*project["dependencies"], *(d for ds in project["optional-dependencies"].values() for d in ds)]
    for dep in deps:
        name, spec = re.match(r"([A-Za-z0-9_.-]+)(.*)", dep).groups()
        row = next((ln for ln in section.splitlines() if ln.startswith(f"| {name} ")), None)
        assert row is not None, name
        assert spec.replace(",", ", ") in row, (name, spec, row)


# Files of the repository that users and code read.
_TEXT = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), *sorted((ROOT / "jumpcli").rglob("*.py")),
         *_ROBOT_FILES, *sorted((ROOT / "tests").glob("*.py"))]


def test_the_repository_stands_alone() -> None:
    """No file points outside the repository (../shared, /work/shared, mini-cheetah.md); method refs name docs/."""
    this = Path(__file__).resolve()
    for path in _TEXT:
        if path == this:
            continue
        text = path.read_text()
        for bad in ("../shared", "/work/shared", "mini-cheetah.md"):
            assert bad not in text, (path, bad)
        for m in re.finditer(r"(\S*)method\.md", text):
            assert m.group(1).endswith(("docs/", "(", "[")) or path.parent.name == "docs", (path, m.group(0))


def test_the_method_sections_the_code_cites_exist() -> None:
    """Every `docs/method.md sec. N` / `section N` / `§N` cited by code or README is a numbered heading there."""
    headings = set(re.findall(r"^## (\d+)\. ", (ROOT / "docs/method.md").read_text(), re.M))
    assert {"1", "2", "3", "4", "5", "6"} <= headings
    cited = set()
    for path in _TEXT:
        for m in re.finditer(r"method\.md\)?\s*(?:sec\.|section|sections|§)\s*(\d+)(?:\s*-\s*(\d+))?", path.read_text()):
            cited.update(str(n) for n in range(int(m.group(1)), int(m.group(2) or m.group(1)) + 1))
    assert cited and cited <= headings, cited - headings
    assert (ROOT / "docs/model.md").is_file()
