"""`batch --scheduler`: the cases on a real Dask cluster on this machine (two worker processes) give the rows
a local run gives; a worker killed mid-case loses only that case (exit 10), which --resume runs again."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Iterator

import pytest
from typer.testing import CliRunner

from jumpcli.batch import read_results
from jumpcli.cli import app

distributed = pytest.importorskip("distributed")     # the dask extra (`make install` has it)

runner = CliRunner()
# What differs between identical runs: wall-clock timings.
TIMING_KEYS = {"wall_time_s", "solve_time_ms", "tick_time_us_median", "real_time_factor"}


@pytest.fixture(scope="module")
def cluster(plugin_path: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, Path]]:
    """A LocalCluster of two single-thread worker processes (address, and the marker file DiesOnce looks for).

    Its scheduler gives a task up at the first worker that dies under it (``allowed-failures`` 0; Dask's
    default runs it again up to three times), so that a lost case is seen."""
    import dask

    marker = tmp_path_factory.mktemp("cluster") / "died-once"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("JUMPCLI_TEST_DIES_ONCE", str(marker))      # before the workers start: they inherit it
        with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
            cl = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                          dashboard_address=None)
        try:
            yield cl.scheduler_address, marker
        finally:
            cl.close()


def test_rows_on_a_dask_cluster_equal_a_local_run(cluster: tuple[str, Path], tmp_path: Path) -> None:
    """The smoke sweep on the cluster and on local worker processes: the same rows but for the timings, streamed
    to the results file on this machine."""
    address, _ = cluster
    local, remote = tmp_path / "local.jsonl", tmp_path / "dask.jsonl"
    assert runner.invoke(app, ["batch", "smoke", "-o", str(local), "-j", "2"]).exit_code == 0
    result = runner.invoke(app, ["batch", "smoke", "-o", str(remote), "--scheduler", address, "--json"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["status"] == "ok"

    def strip(rows: list[dict]) -> dict[str, dict]:
        return {r["case_id"]: {k: v for k, v in r.items() if k not in TIMING_KEYS} for r in rows}

    rows = read_results(remote)
    assert len(rows) == 2 and strip(rows) == strip(read_results(local))


def test_a_worker_lost_mid_case_loses_only_its_case(cluster: tuple[str, Path], tmp_path: Path) -> None:
    """DiesOnce kills its worker on its first tick: that case has no row (exit 10, named, a JUnit error), VBOC's
    case is written; --resume on the cluster runs the lost case alone (it lives this time)."""
    address, marker = cluster
    out, junit = tmp_path / "r.jsonl", tmp_path / "r.xml"
    args = ["batch", "smoke", "--controllers", "vboc,plugin_controllers:DiesOnce", "-o", str(out),
            "--scheduler", address, "--junit", str(junit)]
    first = runner.invoke(app, args)
    assert first.exit_code == 10, first.output
    assert marker.exists()
    assert [r["controller"] for r in read_results(out)] == ["vboc"]
    assert "lost forward_jump[landing.target=[0.3, 0.0]] (plugin_controllers:DiesOnce): KilledWorker" in first.stderr
    assert "1 cases lost (their workers died); --resume runs them again" in first.stderr
    assert 'type="lost"' in junit.read_text()
    kept = out.read_text()
    second = runner.invoke(app, [*args, "--resume", "--json"])
    assert second.exit_code == 0, second.output
    assert out.read_text().startswith(kept)          # VBOC's row untouched, the lost case appended
    rows = read_results(out)
    assert [r["controller"] for r in rows] == ["vboc", "plugin_controllers:DiesOnce"] and rows[1]["success"]


def test_a_scheduler_nobody_answers_is_bad_input(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A malformed address, --workers beside --scheduler, or an address where no scheduler answers (within a
    connection timeout shortened to 1 s): one line, exit 2, no results file."""
    bad = runner.invoke(app, ["batch", "smoke", "-o", str(tmp_path / "x.jsonl"), "--scheduler", "localhost:8786"])
    assert bad.exit_code == 2 and "--scheduler: expected a Dask scheduler address like tcp://HOST:8786" in bad.stderr
    both = runner.invoke(app, ["batch", "smoke", "-o", str(tmp_path / "x.jsonl"), "--scheduler", "tcp://127.0.0.1:9",
                               "-j", "2"])
    assert both.exit_code == 2 and "--workers: with --scheduler" in both.stderr
    monkeypatch.setattr("jumpcli.cluster.CONNECT_TIMEOUT_S", 1.0)
    nobody = runner.invoke(app, ["batch", "smoke", "-o", str(tmp_path / "x.jsonl"), "--scheduler", "tcp://127.0.0.1:9"])
    assert nobody.exit_code == 2, nobody.output
    assert nobody.stderr.startswith("error: --scheduler: no Dask scheduler answers at tcp://127.0.0.1:9 (")
    assert len(nobody.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.jsonl").exists()
