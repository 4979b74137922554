"""The plan file round-trips, loads without pickle, and refuses foreign or other-schema files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from jumpcli.plan import planfile
from jumpcli.errors import PlanFileError
from jumpcli.plan.planfile import SCHEMA_VERSION, load_plan, plan_to_arrays, save_plan, write_atomic


def test_round_trip(tmp_path, bundled_plans):
    """Every array and scalar of a saved plan loads back equal, with allow_pickle=False."""
    plan = bundled_plans["trot_gap"]
    path = save_plan(plan, tmp_path / "plan.npz")
    back = load_plan(path)
    a, b = plan_to_arrays(plan), plan_to_arrays(back)
    assert set(a) == set(b)
    for key in a:
        if key != "header":
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    ha, hb = json.loads(str(a["header"])), json.loads(str(b["header"]))
    ha.pop("created_utc"), hb.pop("created_utc")
    assert ha == hb
    assert back.spec.sha256 == plan.spec.sha256 and back.spec.name == "trot_gap"
    with np.load(path, allow_pickle=False) as npz:
        assert "tracking.P" in npz.files


def test_header_records_versions_and_motion(tmp_path, bundled_plans):
    """The header names the schema, jumpcli and dependency versions and the motion's text and hash."""
    path = save_plan(bundled_plans["spin180"], tmp_path / "plan.npz")
    with np.load(path, allow_pickle=False) as npz:
        header = json.loads(str(npz["header"]))
    assert header["schema_version"] == SCHEMA_VERSION and header["kind"] == "jumpcli-plan"
    assert header["dependencies"]["casadi"] != "missing"
    assert "spin" in header["motion"]["text"] and len(header["motion"]["sha256"]) == 64


def test_wrong_schema_version_refused(tmp_path, bundled_plans):
    """A plan file of another schema version is refused with a clear message."""
    arrays = plan_to_arrays(bundled_plans["spin180"])
    header = json.loads(str(arrays["header"]))
    header["schema_version"] = SCHEMA_VERSION + 1
    arrays["header"] = np.array(json.dumps(header))
    path = tmp_path / "plan.npz"
    write_atomic(path, arrays)
    with pytest.raises(PlanFileError, match="schema_version"):
        load_plan(path)


def test_foreign_files_refused(tmp_path):
    """A non-npz file, an npz without a header and a missing file are all refused."""
    junk = tmp_path / "junk.npz"
    junk.write_text("not a zip")
    with pytest.raises(PlanFileError, match="not a jumpcli file"):
        load_plan(junk)
    other = tmp_path / "other.npz"
    np.savez(other, x=np.zeros(3))
    with pytest.raises(PlanFileError, match="no header"):
        load_plan(other)
    with pytest.raises(PlanFileError, match="no such file"):
        load_plan(tmp_path / "missing.npz")


def test_atomic_write_leaves_nothing_on_failure(tmp_path):
    """A write that fails midway leaves neither the target nor a temporary file."""

    class Boom:
        def __array__(self, *a, **k):
            raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        write_atomic(tmp_path / "plan.npz", {"header": np.array("{}"), "x": Boom()})
    assert list(tmp_path.iterdir()) == []
