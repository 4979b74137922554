"""Human-readable terminal output (rich tables) for the commands."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table

from jumpcli.planner import Plan

console = Console()


def _vec(a: np.ndarray, unit: str) -> str:
    return "(" + ", ".join(f"{v:+.3f}" for v in np.ravel(a)) + f") {unit}"


def print_plan(plan: Plan, path: Path) -> None:
    """Summary of a plan: solver, liftoff, predicted landing against the target."""
    st, pr = plan.stats, plan.prediction
    t = Table(title=f"plan {plan.spec.name}", show_header=False)
    t.add_column("what", style="bold")
    t.add_column("value")
    t.add_row("solver", f"{st.solver}: {st.status}, {st.iterations} iterations")
    t.add_row("solve time", f"{st.solve_time_ms:.1f} ms (build {st.build_time_ms:.0f} ms)")
    t.add_row("takeoff", f"{plan.spec.takeoff.knots} knots x {plan.spec.takeoff.dt_s * 1e3:.0f} ms = {pr.liftoff_time_s:.3f} s")
    t.add_row("liftoff velocity", _vec(pr.liftoff_com_vel_mps, "m/s"))
    t.add_row("liftoff angular velocity", _vec(pr.liftoff_omega_body_radps, "rad/s (body)"))
    t.add_row("flight time", f"{pr.flight_time_s:.3f} s")
    t.add_row("predicted landing", _vec(pr.touchdown_com_pos_m, "m"))
    t.add_row("target landing", _vec(plan.target_landing_m, "m"))
    t.add_row("rotation", f"{pr.rotation_deg:+.1f} deg predicted, {plan.spec.rotation.angle_deg:+.1f} deg asked")
    t.add_row("plan file", str(path))
    console.print(t)


def print_motions(rows: list[dict[str, Any]]) -> None:
    t = Table(title="bundled motions")
    for col in ("name", "gait", "description"):
        t.add_column(col)
    for r in rows:
        t.add_row(r["name"], r["gait"], r["description"])
    console.print(t)


def _fmt(v: Any, spec: str = "+.3f", none: str = "-") -> str:
    if v is None:
        return none
    if isinstance(v, (list, tuple)):
        return "(" + ", ".join(format(float(x), spec) for x in v) + ")"
    return format(float(v), spec)


def print_track(out: dict[str, Any]) -> None:
    """The rich table of one ``track`` run (``out`` is the ``track --json`` object)."""
    t = Table(title=f"track {out['motion']} with {out['controller']}", show_header=False)
    t.add_column("what", style="bold")
    t.add_column("value")
    ok = out["success"]
    t.add_row("result", ("[green]success[/green]" if ok else "[red]failed[/red]: " + "; ".join(out["failures"]))
              + ("" if out["status"] == "ok" else f" (simulation {out['status']}: {out['status_message']})"))
    run = out.get("run")
    if run:
        # A running jump: what the trigger did (planned from the measured run-up, time charged).
        dist = run.get("trigger_distance_m")
        t.add_row("running jump", f"{run.get('gait')} at {run.get('speed_mps')} m/s, jump {out.get('jump')}"
                  + (f", triggered {dist:.2f} m before the obstacle" if dist is not None else "")
                  + (f", planning charged {run['planning_ms']:.0f} ms" if run.get("planning_ms") is not None else ""))
    t.add_row("liftoff / touchdown", f"{_fmt(out['liftoff_time'], '.3f')} s / {_fmt(out['touchdown_time'], '.3f')} s")
    t.add_row("touchdown COM", f"{_fmt(out['touchdown_com'])} m")
    t.add_row("target COM", f"{_fmt(out['target_landing'])} m")
    t.add_row("landing error", f"{_fmt(out['landing_error_m'])} m, "
              + (f"{out['landing_error_pct']:.2f} % of {out['jump_distance_m']:.3f} m"
                 if out["landing_error_pct"] is not None else "in place (no % below 5 cm)"))
    t.add_row("liftoff velocity error", f"{_fmt(out['liftoff_velocity_error'])} m/s")
    t.add_row("max orientation error", f"{_fmt(out['max_orientation_error_deg'], '.1f')} deg (takeoff)")
    t.add_row("torque saturation", f"{out['torque_saturation_ticks']} takeoff ticks")
    t.add_row("QP failures", str(out["qp_failures"]))
    tick = out["tick_time_us"]
    t.add_row("controller tick", f"median {_fmt(tick['median'], '.0f')} us, p99 {_fmt(tick['p99'], '.0f')} us")
    t.add_row("speed", f"{_fmt(out['real_time_factor'], '.1f')}x real time")
    t.add_row("rollout file", str(out["rollout_path"]))
    console.print(t)


LANDING_COLUMNS: tuple[tuple[str, str], ...] = (
    ("motion", "motion"), ("controller", "controller"), ("target (m)", "target_landing"),
    ("touchdown (m)", "touchdown_com"), ("error (m)", "landing_error_m"), ("error %", "landing_error_pct"),
    ("success", "success"), ("solve (ms)", "solve_time_ms"),
)


def _cell(row: dict[str, Any], key: str) -> str:
    v = row.get(key)
    if key == "success":
        return "yes" if v else "no"
    if key == "landing_error_pct":
        return _fmt(v, ".2f")
    if key == "solve_time_ms":
        return _fmt(v, ".1f")
    if isinstance(v, (list, tuple)):
        return _fmt(v, "+.3f")
    return "-" if v is None else str(v)


def landing_markdown(rows: list[dict[str, Any]]) -> str:
    """The landing rows as a Markdown table."""
    head = "| " + " | ".join(h for h, _ in LANDING_COLUMNS) + " |"
    sep = "|" + "|".join("---" for _ in LANDING_COLUMNS) + "|"
    body = ["| " + " | ".join(_cell(r, k) for _, k in LANDING_COLUMNS) + " |" for r in rows]
    return "\n".join([head, sep, *body])


def print_landings(rows: list[dict[str, Any]], title: str = "landing results") -> None:
    """The landing rows as a rich table."""
    t = Table(title=title)
    for h, _ in LANDING_COLUMNS:
        t.add_column(h, justify="right" if h.endswith(")") or h.endswith("%") else "left")
    for r in rows:
        t.add_row(*(_cell(r, k) for _, k in LANDING_COLUMNS), style=None if r.get("success") else "red")
    console.print(t)


# The paper's 40-jump study (Fig. 5): mean landing error, % of the jump distance.
PAPER_MEAN_ERROR_PCT: dict[str, float] = {"vboc": 11.78, "open-loop": 19.2}


def print_batch_summary(summary: list[Any], title: str = "batch summary", paper: bool = False) -> None:
    """Per-controller aggregates of a batch (:class:`jumpcli.batch.ControllerSummary`).

    Errors are landing errors in % of the planned jump distance; solve is the mean plan solve time.
    """
    t = Table(title=title, caption="landing error, % of the jump distance" + ("; paper: ICRA 2021, 40 jumps"
                                                                               if paper else ""))
    cols = ["controller", "cases", "success", "mean %", "median %", "max %", "solve ms", "failed"]
    if paper:
        cols.append("paper %")
    for c in cols:
        t.add_column(c, justify="left" if c == "controller" else "right")
    for s in summary:
        cells = [s.controller, str(s.count), f"{s.succeeded}/{s.count}",
                 _fmt(s.mean_error_pct, ".2f"), _fmt(s.median_error_pct, ".2f"), _fmt(s.max_error_pct, ".2f"),
                 _fmt(s.mean_solve_time_ms, ".1f"), str(s.failures)]
        if paper:
            cells.append(_fmt(PAPER_MEAN_ERROR_PCT.get(s.controller), ".2f"))
        t.add_row(*cells)
    console.print(t)


class BatchProgress:
    """A rich progress bar over a batch's cases; call the instance with each finished row."""

    def __init__(self, total: int, description: str) -> None:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        self.progress = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                 TimeElapsedColumn(), TextColumn("{task.fields[last]}"),
                                 console=Console(stderr=True), transient=False)
        self.task = self.progress.add_task(description, total=total, last="")

    def __enter__(self) -> "BatchProgress":
        self.progress.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.progress.stop()

    def __call__(self, row: dict[str, Any]) -> None:
        ok = "ok" if row.get("success") else f"FAILED ({row.get('status', '?')})"
        self.progress.update(self.task, advance=1, last=f"{row.get('label', '')[:50]} {row['controller']}: {ok}")
