"""The scaling bench: its re-gridded motions plan, and its BENCHMARKS.md section says what the rows hold."""

from __future__ import annotations

import pytest

from jumpcli.bench import _scaled_spec, _scaling_markdown, _scaling_row


def test_a_regridded_takeoff_keeps_its_duration_and_plans() -> None:
    """The scaling motion re-gridded to 17 knots over 0.24 s has 16 intervals of 15 ms, and its row holds a converged
    fatrop solve, the IPOPT baseline and the whole plan stage."""
    spec = _scaled_spec(17, 0.24)
    assert spec.takeoff.knots == 17 and spec.takeoff.duration_s == pytest.approx(0.24, abs=1e-5)
    row = _scaling_row(17, 0.24, repeats=1)
    assert row["error"] is None and row["converged"]
    # Each a time measured (positive); not compared: separate timings on a shared machine (the plan stage, which
    # contains a solve, measured 66.2 ms against its solve's 68.2 under load), and tests never assert on time.
    assert row["median_ms"] > 0 and row["ipopt_median_ms"] > 0 and row["plan_median_ms"] > 0


def test_the_scaling_section_lists_every_grid_a_refusal_and_the_speed_up() -> None:
    """Every row appears in its table (a grid that could not be planned with its reason), and the workers table gives
    the speed-up against one worker, the cases' own time and each worker's time outside its cases."""
    ok = {"knots": 13, "duration_s": 0.24, "dt_s": 0.02, "solver": "fatrop", "median_ms": 8.0, "iterations": 9,
          "build_ms": 300.0, "converged": True, "ipopt_median_ms": 40.0, "ipopt_iterations": 14,
          "plan_median_ms": 35.0, "error": None}
    bad = {"knots": 33, "duration_s": 0.24, "dt_s": 0.0075, "error": "InfeasibleError: no push reaches"}
    res = {"meta": {"date_utc": "today", "machine": "here", "motion": "forward_jump", "repeats": 5,
                    "sweep": "paper_study"},
           "knots": [ok, bad], "duration": [ok],
           "workers": [{"workers": 1, "cases": 16, "wall_s": 20.0, "cases_sum_s": 19.0, "ceiling_wall_s": 10.0},
                       {"workers": 2, "cases": 16, "wall_s": 12.5, "cases_sum_s": 22.0, "ceiling_wall_s": 5.5}]}
    md = _scaling_markdown(res)
    assert "| 13 | 0.24 | 0.0200 | 8.0 | 9 | 40.0 | 14 | 300 | 35.0 |" in md
    assert "| 33 | 0.24 | 0.0075 | InfeasibleError: no push reaches |" in md
    assert "| 2 | 12.5 | 1.60x | 22.0 | 1.50 | 5.5 | 1.82x |" in md
    assert "| 1 | 20.0 | 1.00x | 19.0 | 1.00 | 10.0 | 1.00x |" in md


def test_the_machine_ceiling_runs_its_tasks_through_the_batch_pool() -> None:
    """The ceiling's task is deterministic work, and the batch runner's own pool runs it for every case of the sweep,
    one row per case in case order (its wall time is positive)."""
    from pathlib import Path

    from jumpcli.batch import cpu_task, expand_cases, load_sweep
    from jumpcli.bench import _loops_for, _machine_wall

    assert cpu_task(1000) == sum(i * i for i in range(1000)) % 1_000_003
    assert _loops_for(0.01) >= 1
    cases = expand_cases(load_sweep(Path("smoke")))
    rows, wall = _machine_wall(2, cases, 1000)
    assert [r["case_id"] for r in rows] == [c.case_id for c in cases]
    assert {r["status"] for r in rows} == {"ok"} and wall > 0.0


def test_the_scaling_section_says_how_workers_start_and_what_a_fresh_batch_costs() -> None:
    """The workers' start method is named, and a fresh process's first batch is its wall time, the case's own share
    and what the rest is (the fork server's start-up once per process, or a spawned worker's in every batch)."""
    res = {"meta": {"date_utc": "today", "machine": "here", "motion": "forward_jump", "repeats": 5,
                    "sweep": "paper_study", "worker_start": "forkserver"},
           "knots": [], "duration": [],
           "workers": [{"workers": 1, "cases": 16, "wall_s": 2.0, "cases_sum_s": 1.9, "ceiling_wall_s": 2.0}],
           "fresh_first_batch": {"wall_s": 1.5, "case_s": 0.2, "runs": [{}, {}, {}]}}
    md = " ".join(_scaling_markdown(res).split())
    assert "its workers started by forkserver" in md
    assert "median of 3): 1.50 s from the pool's start to its row, the case's own 0.20 s of it; the rest is the " \
           "fork server's start-up and warm-up, paid once per process" in md
    res["meta"]["worker_start"] = "spawn"
    assert "the rest is the spawned worker's start-up, which each batch above pays too" in " ".join(
        _scaling_markdown(res).split())


def test_a_fresh_first_batch_is_timed_in_a_new_process() -> None:
    """The smoke sweep's VBOC case alone in a new Python process: its batch's wall time covers the case's own."""
    from pathlib import Path

    from jumpcli.batch import expand_cases, load_sweep
    from jumpcli.bench import _fresh_first_batch

    (case,) = [c for c in expand_cases(load_sweep(Path("smoke"))) if c.controller == "vboc"]
    fresh = _fresh_first_batch(case)
    assert fresh["wall_s"] >= fresh["case_s"] >= 0.0
