"""The Fig. 6 comparison (jumpcli.report.comparison) holds the runs' own numbers; its PNG (jumpcli.report.figures) is written or nothing is.

Uses the session's trot_gap running jumps (tests/conftest.py), VBOC and open loop.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

from jumpcli.plan import so3
from jumpcli.report.comparison import (
    COMPARISON_WINDOW_S,
    FIG6_LAYOUT,
    KIND_OPTIMIZATION,
    KIND_REFERENCE,
    KIND_ROLLOUT,
    QUANTITIES,
    TakeoffComparison,
    takeoff_comparison,
    takeoff_start_sim_s,
    tracked_plan,
)
from jumpcli.errors import InputError
from jumpcli.plan.euler import euler_from_rotation
from jumpcli.report.figures import draw_takeoff_comparison, plot_takeoff_comparison
from jumpcli.run.rollout import PHASE_RUNUP, PHASE_TAKEOFF, Rollout, load_rollout, save_rollout

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def rollouts(trot_gap_runs) -> list[Rollout]:
    return [trot_gap_runs[c].rollout for c in ("vboc", "open-loop")]


@pytest.fixture(scope="module")
def comparison(rollouts) -> TakeoffComparison:
    return takeoff_comparison(rollouts)


def test_tracked_plan_is_the_plan_the_run_tracked(trot_gap_runs, rollouts, tmp_path: Path) -> None:
    """The rollout keeps the run's own plan (its start is the trigger's prediction) through its file, and that
    plan reproduces every takeoff tick's recorded error state."""
    for controller, ro in zip(("vboc", "open-loop"), rollouts):
        run = trot_gap_runs[controller]
        assert run.plan is not None
        plan = tracked_plan(load_rollout(save_rollout(ro, tmp_path / f"{controller}.npz")))
        np.testing.assert_array_equal(plan.X, run.plan.X)
        np.testing.assert_array_equal(plan.reference.x_ref, run.plan.reference.x_ref)
        np.testing.assert_array_equal(plan.tracking.com_pos_m, run.plan.tracking.com_pos_m)
        used = [a for a in ro.run["attempts"] if a["cycle_start_s"] == ro.run["takeoff_start_time_s"]][-1]
        np.testing.assert_allclose(plan.X[0, 0:3], used["predicted_com_m"], atol=1e-12)
        np.testing.assert_allclose(plan.X[0, 6:9], used["predicted_com_vel_mps"], atol=1e-12)
        i0, tr = ro.takeoff_start, plan.tracking
        k = np.flatnonzero(np.isfinite(ro.error_state[i0:i0 + len(tr.t_s), 0]))    # the takeoff's ticks
        assert len(k) > 150
        np.testing.assert_allclose(ro.com_pos_m[i0 + k] - tr.com_pos_m[k], ro.error_state[i0 + k, 0:3], atol=1e-9)
        # The attitude error is about the attitude the controller saw (the whole robot's); it starts at the trunk's.
        eta = so3.log(np.swapaxes(tr.R[k], -1, -2) @ ro.R_control_world_body[i0 + k])
        np.testing.assert_allclose(eta, ro.error_state[i0 + k, 3:6], atol=1e-9)
        np.testing.assert_allclose(ro.R_control_world_body[i0 + k[0]], ro.R_world_body[i0 + k[0]], atol=1e-12)


def test_comparison_series_are_the_runs_numbers(comparison, rollouts) -> None:
    """One plan (both runs share the run-up): its reference and knots, then each rollout over 0..1 s from its takeoff."""
    assert [(s.source, s.kind) for s in comparison.series] == [
        ("reference", KIND_REFERENCE), ("optimization", KIND_OPTIMIZATION),
        ("vboc", KIND_ROLLOUT), ("open_loop", KIND_ROLLOUT)]
    assert [s.label for s in comparison.series] == ["Reference", "Optimization", "VBOC", "Open loop"]
    assert comparison.notes == () and comparison.window_s == COMPARISON_WINDOW_S
    seq = comparison.euler_seq
    for s, ro in zip(comparison.of_kind(KIND_ROLLOUT), rollouts):
        assert set(s.values) == set(QUANTITIES)
        assert s.takeoff_start_sim_s == pytest.approx(float(ro.t_s[ro.takeoff_start]), abs=1e-12)
        sel = np.flatnonzero((ro.t_takeoff_s > -1e-9) & (ro.t_takeoff_s < COMPARISON_WINDOW_S + 1e-9))
        np.testing.assert_allclose(s.t_s, ro.t_takeoff_s[sel], atol=1e-12)
        assert s.t_s[0] == pytest.approx(0.0, abs=1e-12) and s.t_s[-1] == pytest.approx(COMPARISON_WINDOW_S)
        np.testing.assert_array_equal(s.values["com_x_m"], ro.com_pos_m[sel, 0])
        np.testing.assert_array_equal(s.values["com_z_m"], ro.com_pos_m[sel, 2])
        np.testing.assert_array_equal(s.values["vel_x_mps"], ro.com_vel_mps[sel, 0])
        np.testing.assert_array_equal(s.values["vel_z_mps"], ro.com_vel_mps[sel, 2])
        np.testing.assert_array_equal(s.values["pitch_rate_degps"], np.degrees(ro.omega_body_radps[sel, 1]))
        pitch = [np.degrees(euler_from_rotation(R, seq)[seq.index("y")]) for R in ro.R_world_body[sel]]
        np.testing.assert_allclose(s.values["pitch_deg"], pitch, atol=1e-9)     # small angles: no unwrapping
    plan = comparison.plans["reference"]
    opt = comparison.of_kind(KIND_OPTIMIZATION)[0]
    np.testing.assert_allclose(opt.t_s, plan.t_knots_s)
    np.testing.assert_array_equal(opt.values["com_z_m"], plan.X[:, 2])
    np.testing.assert_array_equal(opt.values["vel_x_mps"], plan.X[:, 6])
    np.testing.assert_array_equal(opt.values["pitch_rate_degps"], np.degrees(plan.X[:, 10]))
    # The reference: its knots over takeoff, then its ballistic flight, which lands on the target.
    ref_series, ref = comparison.of_kind(KIND_REFERENCE)[0], plan.reference
    n = len(ref.t_knots_s)
    np.testing.assert_array_equal(ref_series.values["com_x_m"][:n], ref.x_ref[:, 0])
    np.testing.assert_array_equal(ref_series.values["vel_z_mps"][:n], ref.x_ref[:, 8])
    assert ref_series.t_s[-1] == pytest.approx(ref.t_knots_s[-1] + ref.flight_time_s)
    assert ref_series.values["com_x_m"][-1] == pytest.approx(ref.target_com_world_m[0], abs=1e-9)
    assert ref_series.values["com_z_m"][-1] == pytest.approx(ref.target_com_world_m[2], abs=1e-9)
    assert np.all(np.diff(ref_series.t_s) > 0)


def test_no_running_jump_or_several_motions_is_an_input_error(rollouts) -> None:
    """Static rollouts only, running ones that never took off, or two motions: one InputError naming it."""
    ro = rollouts[0]
    static = dataclasses.replace(ro, run=None)
    with pytest.raises(InputError, match="no running jump among the given runs"):
        takeoff_comparison([static])
    refused = dataclasses.replace(ro, phase=np.where(ro.phase == PHASE_TAKEOFF, PHASE_RUNUP, ro.phase).astype(np.int8),
                                  run={**ro.run, "jump": "refused"})
    with pytest.raises(InputError, match="no running jump took off.*refused"):
        takeoff_comparison([refused, static])
    other = dataclasses.replace(rollouts[1], motion="trot_hurdle", motion_sha256="0" * 64)
    with pytest.raises(InputError, match="2 motions"):
        takeoff_comparison([ro, other])


def test_rollout_without_its_plan_is_a_note_not_a_failure(rollouts) -> None:
    """A rollout that does not hold its tracked plan (an older file) keeps its own curves; the note says why."""
    old = dataclasses.replace(rollouts[0], tracked_plan=None)
    with pytest.raises(InputError, match="does not hold the plan it tracked"):
        tracked_plan(old)
    c = takeoff_comparison([old])
    assert [s.kind for s in c.series] == [KIND_ROLLOUT]
    assert len(c.notes) == 1 and "re-run it" in c.notes[0]
    assert c.series[0].takeoff_start_sim_s == pytest.approx(takeoff_start_sim_s(old))


def test_series_carry_touchdowns_failures_and_the_obstacle(comparison, rollouts) -> None:
    """Each rollout's curve knows its measured touchdown and, if it failed, what went wrong first; the reference
    its predicted touchdown (the end of its flight); the comparison the motion's obstacle."""
    for s, ro in zip(comparison.of_kind(KIND_ROLLOUT), rollouts):
        m = ro.metrics
        assert s.touchdown_t_s == (None if m.touchdown_time_s is None else pytest.approx(m.touchdown_time_s))
        assert s.failure == (None if m.success else m.failures[0])
    ref = comparison.of_kind(KIND_REFERENCE)[0]
    plan = comparison.plans["reference"]
    assert ref.touchdown_t_s == pytest.approx(plan.reference.t_knots_s[-1] + plan.reference.flight_time_s)
    ob = comparison.obstacle
    assert ob is not None and ob.kind == "gap" and ob.far_edge_m - ob.near_edge_m == pytest.approx(0.25)


def test_figure_draws_one_unit_per_angle_touchdowns_the_failure_and_the_gap(comparison) -> None:
    """Pitch in deg and pitch rate in deg/s; a triangle at each touchdown on its curve; a failed run's label says
    it failed and why; the gap's x extent as a band on the COM x panel."""
    from matplotlib.patches import Polygon, Rectangle

    fig = draw_takeoff_comparison(comparison)
    axes = {ax.get_ylabel(): ax for ax in fig.axes}
    assert axes.keys() >= {"pitch (deg)", "pitch rate (deg/s)"} and len(fig.axes) == 6
    rate = axes["pitch rate (deg/s)"]
    vboc = next(s for s in comparison.of_kind(KIND_ROLLOUT) if s.controller == "vboc")
    drawn = next(line for line in rate.get_lines() if line.get_label().startswith("VBOC"))
    np.testing.assert_array_equal(drawn.get_ydata(), vboc.values["pitch_rate_degps"])
    for s in comparison.series:
        if s.touchdown_t_s is not None and s.touchdown_t_s <= comparison.window_s:
            marks = [ln for ln in rate.get_lines() if ln.get_marker() == "v"
                     and ln.get_xdata()[0] == pytest.approx(s.touchdown_t_s)]
            assert len(marks) == 1, s.label
            assert marks[0].get_ydata()[0] == pytest.approx(np.interp(s.touchdown_t_s, s.t_s, s.values["pitch_rate_degps"]))
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    for s in comparison.of_kind(KIND_ROLLOUT):
        expected = s.label if s.failure is None else f"{s.label}: FAILED, {s.failure}"
        assert expected in legend
    assert any(s.failure for s in comparison.of_kind(KIND_ROLLOUT)), "open loop is expected to fail trot_gap"
    ob = comparison.obstacle
    band = [p for p in axes["COM x (m)"].patches if isinstance(p, (Polygon, Rectangle))]
    assert len(band) == 1
    patch = band[0]
    ys = (patch.get_xy()[:, 1] if isinstance(patch, Polygon)                  # matplotlib < 3.9 draws a polygon
          else np.array([patch.get_y(), patch.get_y() + patch.get_height()]))
    np.testing.assert_allclose([ys.min(), ys.max()], [ob.near_edge_m, ob.far_edge_m])
    assert f"gap: x {ob.near_edge_m:.2f}-{ob.far_edge_m:.2f} m" in legend
    assert [[ax.get_ylabel() for ax in row] for row in np.asarray(fig.axes).reshape(2, 3)] == [
        [{"com_x_m": "COM x (m)", "com_z_m": "COM z (m)", "pitch_deg": "pitch (deg)", "vel_x_mps": "COM velocity x (m/s)",
          "vel_z_mps": "COM velocity z (m/s)", "pitch_rate_degps": "pitch rate (deg/s)"}[q] for q in row] for row in FIG6_LAYOUT]
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_figure_is_a_png_written_atomically(comparison, tmp_path: Path) -> None:
    """plot_takeoff_comparison writes a PNG at the path (parents created) and leaves no temporary file."""
    path = tmp_path / "figs" / "fig6.png"
    assert plot_takeoff_comparison(comparison, path) == path
    assert path.read_bytes()[:8] == PNG_MAGIC
    assert [p.name for p in path.parent.iterdir()] == ["fig6.png"]


def test_figure_without_matplotlib_writes_nothing(comparison, tmp_path: Path, monkeypatch) -> None:
    """Without matplotlib the figure is an InputError naming the extra to install; nothing is written."""
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(InputError, match=r"jumpcli\[plot\]"):
        plot_takeoff_comparison(comparison, tmp_path / "fig6.png")
    assert list(tmp_path.iterdir()) == []
