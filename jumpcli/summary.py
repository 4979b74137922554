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
