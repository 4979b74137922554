"""The commands' work, free of any CLI: resolve inputs, run the stages, write the files."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from jumpcli.motion import load_motion, resolve_motion_path
from jumpcli.planfile import save_plan
from jumpcli.planner import Plan, plan_motion
from jumpcli.trajopt import DEFAULT_MAX_ITER, DEFAULT_SOLVER

RUNS_DIR = Path("runs")


@dataclass(frozen=True)
class PlanResult:
    """A computed plan and where it was written."""

    plan: Plan
    path: Path


def default_plan_path(motion_name: str) -> Path:
    return RUNS_DIR / motion_name / "plan.npz"


def plan_file(motion: str, output: Path | None = None, solver: str = DEFAULT_SOLVER,
              max_iter: int = DEFAULT_MAX_ITER) -> PlanResult:
    """Plan the motion file or bundled motion ``motion``; write the plan file (atomically)."""
    spec = load_motion(resolve_motion_path(motion))
    plan = plan_motion(spec, solver=solver, max_iter=max_iter)
    path = output if output is not None else default_plan_path(spec.name)
    save_plan(plan, path)
    return PlanResult(plan=plan, path=path)


def _list(a: np.ndarray) -> list[float]:
    return [round(float(v), 6) for v in np.ravel(a)]


def plan_summary(plan: Plan, path: Path) -> dict[str, Any]:
    """The ``plan --json`` object."""
    pr = plan.prediction
    st = plan.stats
    return {
        "status": "ok",
        "motion": plan.spec.name,
        "solver": st.solver,
        "solver_status": st.status,
        "solve_time_ms": round(st.solve_time_ms, 3),
        "build_time_ms": round(st.build_time_ms, 3),
        "iterations": st.iterations,
        "plan_path": str(path),
        "liftoff_time_s": round(pr.liftoff_time_s, 6),
        "liftoff_velocity": _list(pr.liftoff_com_vel_mps),
        "liftoff_omega_body": _list(pr.liftoff_omega_body_radps),
        "flight_time_s": round(pr.flight_time_s, 6),
        "predicted_landing": _list(pr.touchdown_com_pos_m),
        "target_landing": _list(plan.target_landing_m),
        "predicted_rotation_deg": round(pr.rotation_deg, 3),
        "target_rotation_deg": plan.spec.rotation.angle_deg,
        "riccati_substeps": plan.tracking.riccati_substeps,
    }
