"""Human-readable terminal output (rich tables) for the commands.

Every table fits an 80-column terminal (a pipe, a CI log: rich's width when stdout is not a
terminal, or ``COLUMNS``): long cells wrap instead of being cut, no column is wider than it
needs, and vectors in the landing table are written two to a cell line. A console is made per
call so that the width is the one in force when the command prints.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np
from rich import box
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from jumpcli.plan.planner import Plan

# Below this planned horizontal distance a jump is "in place": no % of the distance (metrics' rule).
IN_PLACE_BELOW_M: float = 0.05


def _console(stderr: bool = False) -> Console:
    return Console(stderr=stderr)


def _table(title: str | None = None, *, show_header: bool = True, caption: str | None = None) -> Table:
    """A table that wraps rather than cuts: simple rules, one space between columns."""
    return Table(title=title, caption=caption, show_header=show_header, box=box.SIMPLE_HEAD, pad_edge=False,
                 padding=(0, 1), collapse_padding=True, title_justify="left", caption_justify="left")


def _column(t: Table, header: str, *, right: bool = False, bold: bool = False, no_wrap: bool = False) -> None:
    # fold: a word longer than its column is broken across lines, never replaced by an ellipsis.
    t.add_column(header, justify="right" if right else "left", overflow="fold", no_wrap=no_wrap,
                 style="bold" if bold else None)


def _vec(a: np.ndarray, unit: str) -> str:
    return "(" + ", ".join(f"{v:+.3f}" for v in np.ravel(a)) + f") {unit}"


def _xy(v: Sequence[float] | None) -> str:
    return "-" if v is None else f"{float(v[0]):.3f}, {float(v[1]):.3f}"


def print_plan(plan: Plan, path: Path, note: str | None = None) -> None:
    """Summary of a plan: solver, liftoff, predicted landing against the target."""
    st, pr = plan.stats, plan.prediction
    t = _table(f"plan {plan.spec.name}", show_header=False)
    _column(t, "what", bold=True, no_wrap=True)
    _column(t, "value")
    t.add_row("robot", plan.spec.robot.name)
    t.add_row("solver", f"{st.solver}: {st.status}, {st.iterations} iterations")
    t.add_row("solve time", f"{st.solve_time_ms:.1f} ms (build {st.build_time_ms:.0f} ms)")
    t.add_row("takeoff", f"{plan.spec.takeoff.knots} knots x {plan.spec.takeoff.dt_s * 1e3:.0f} ms = "
                         f"{pr.liftoff_time_s:.3f} s")
    t.add_row("liftoff velocity", _vec(pr.liftoff_com_vel_mps, "m/s"))
    t.add_row("liftoff angular velocity", _vec(pr.liftoff_omega_body_radps, "rad/s (body)"))
    t.add_row("flight time", f"{pr.flight_time_s:.3f} s")
    t.add_row("predicted landing", _vec(pr.touchdown_com_pos_m, "m"))
    t.add_row("target landing", _vec(plan.target_landing_m, "m"))
    t.add_row("rotation", f"{pr.rotation_deg:+.1f} deg predicted, {plan.spec.rotation.angle_deg:+.1f} deg asked")
    t.add_row("tracking matrices", f"{plan.tracking.riccati} Riccati")
    for c in plan.choices:
        t.add_row(f"chosen {c.key}", f"{c.value:g}: {c.rule}")
    t.add_row("plan file", str(path) + (f" ({note})" if note else ""))
    _console().print(t)


def print_robots(rows: list[dict[str, Any]]) -> None:
    """The bundled robots and what is derived from their MJCFs (``jumpcli robots``)."""
    t = _table("bundled robots (robot: NAME in a motion file, --robot NAME)")
    for h in ("name", "mass", "stand", "reach", "f_max", "top speed", "description"):
        _column(t, h, no_wrap=h != "description")
    for r in rows:
        t.add_row(r["name"], f"{r['mass_kg']:.2f} kg", f"{r['com_height_stand_m']:.3f} m",
                  f"{r['leg_reach_m']:.3f} m", f"{r['f_max_n']:g} N", f"{r['top_speed_mps']:g} m/s", r["description"])
    _console().print(t)


def print_motions(motions: list[dict[str, Any]], sweeps: list[dict[str, Any]]) -> None:
    """The bundled motions (static or running) and the bundled sweeps (``jumpcli batch NAME``)."""
    out = _console()
    t = _table("bundled motions (jumpcli plan / track NAME)")
    for h in ("name", "kind", "gait", "description"):
        _column(t, h, no_wrap=h != "description")
    for r in motions:
        t.add_row(r["name"], r["kind"], r["gait"], r["description"])
    out.print(t)
    s = _table("bundled sweeps (jumpcli batch NAME)")
    for h in ("name", "cases", "description"):
        _column(s, h, right=h == "cases", no_wrap=h != "description")
    for r in sweeps:
        s.add_row(r["name"], str(r["cases"]), r["description"])
    out.print(s)


def _fmt(v: Any, spec: str = "+.3f", none: str = "-") -> str:
    if v is None:
        return none
    if isinstance(v, (list, tuple)):
        return "(" + ", ".join(format(float(x), spec) for x in v) + ")"
    return format(float(v), spec)


def failure_headline(row: dict[str, Any]) -> str | None:
    """What went wrong first (metrics list it first), or None for a success."""
    if row.get("success"):
        return None
    failures = row.get("failures") or []
    return str(failures[0]) if failures else f"simulation {row.get('status')}"


def _landing_error_text(out: dict[str, Any]) -> str:
    if out["touchdown_com"] is None:
        return "- (no touchdown)"
    err = f"{_fmt(out['landing_error_m'])} m"
    if out["landing_error_pct"] is not None:
        return f"{err}, {out['landing_error_pct']:.2f} % of {out['jump_distance_m']:.3f} m"
    if out["jump_distance_m"] < IN_PLACE_BELOW_M:
        return f"{err} (in place: no % of a jump under {IN_PLACE_BELOW_M * 100:.0f} cm)"
    return err


def perturbation_rows(options: dict[str, Any]) -> list[tuple[str, str]]:
    """What ``track`` ran the robot under (the rollout's ``options``), as (what, value) rows."""
    force = float(options.get("push_force_n") or 0.0)
    if force > 0.0:
        push = (f"{force:g} N along {_fmt(options.get('push_direction'), '+.2f')} (world) from "
                f"{float(options['push_start_s']):g} s for {float(options['push_duration_s']):g} s after "
                f"takeoff start")
    else:
        push = "none"
    model = (f"mass x{float(options.get('mass_scale', 1.0)):g}, inertia x{float(options.get('inertia_scale', 1.0)):g}, "
             f"payload {float(options.get('payload_kg', 0.0)):g} kg")
    mu = options.get("friction_mu")
    friction = "the motion's physics.mu" if mu is None else f"{float(mu):g}"
    noise = {k[len("noise_"):]: float(v) for k, v in options.items() if k.startswith("noise_") and v}
    seen = f"{int(options.get('state_delay_ticks', 0))} ticks late, noise " + (
        ", ".join(f"{k} {v:g}" for k, v in noise.items()) if noise else "none")
    return [("push", push), ("robot model", model), ("friction", friction), ("state seen", seen),
            ("seed", str(options.get("seed", 0)))]


def print_track(out: dict[str, Any]) -> None:
    """The rich table of one ``track`` run (``out`` is the ``track --json`` object)."""
    t = _table(f"track {out['motion']} with {out['controller']}", show_header=False)
    _column(t, "what", bold=True, no_wrap=True)
    _column(t, "value")
    ok = out["success"]
    t.add_row("robot", str(out.get("robot")))
    t.add_row("result", ("[green]success[/green]" if ok else "[red]failed[/red]: " + "; ".join(out["failures"]))
              + ("" if out["status"] == "ok" else f" (simulation {out['status']}: {out['status_message']})"))
    run = out.get("run")
    if run:
        # A running jump: what the trigger did (planned from the measured run-up, time charged).
        dist = run.get("trigger_distance_m")
        t.add_row("running jump", f"{run.get('gait')} at {run.get('speed_mps')} m/s, jump {out.get('jump')}"
                  + (f", triggered {dist:.2f} m before the "
                     f"{'touchdown mark' if (run.get('obstacle') or {}).get('open_ground') else 'obstacle'}"
                     if dist is not None else "")
                  + (f", planning charged {run['planning_ms']:.0f} ms" if run.get("planning_ms") is not None else ""))
    t.add_row("liftoff / touchdown", f"{_fmt(out['liftoff_time'], '.3f')} s / {_fmt(out['touchdown_time'], '.3f')} s")
    t.add_row("touchdown COM", f"{_fmt(out['touchdown_com'])} m")
    t.add_row("target COM", f"{_fmt(out['target_landing'])} m")
    t.add_row("landing error", _landing_error_text(out))
    t.add_row("liftoff velocity error", f"{_fmt(out['liftoff_velocity_error'])} m/s")
    t.add_row("max orientation error", f"{_fmt(out['max_orientation_error_deg'], '.1f')} deg (takeoff)")
    t.add_row("torque saturation", f"{out['torque_saturation_ticks']} takeoff ticks")
    t.add_row("QP failures", str(out["qp_failures"]))
    tick = out["tick_time_us"]
    t.add_row("controller tick", f"median {_fmt(tick['median'], '.0f')} us, p99 {_fmt(tick['p99'], '.0f')} us")
    t.add_row("speed", f"{_fmt(out['real_time_factor'], '.1f')}x real time")
    rp = out.get("replan")
    if rp:
        # vboc-replan: how its replans went (time charged per replan, ms).
        t.add_row("replans", f"{rp['count']} ({_fmt(rp.get('rate_hz'), '.0f')} Hz): {rp['accepted']} accepted, "
                  f"{rp['dropped']} dropped, {rp['failed']} failed; charged median "
                  f"{_fmt(rp['solve_ms_median'], '.1f')} ms, p99 {_fmt(rp['solve_ms_p99'], '.1f')} ms")
    for what, value in perturbation_rows(out.get("options") or {}):
        t.add_row(what, value)
    t.add_row("plan file", f"{out['plan_path']} ({'reused' if out.get('plan_reused') else 'planned now'})")
    t.add_row("rollout file", str(out["rollout_path"]))
    _console().print(t)


# Landing table: the terminal's header (two lines where the cell has two), the Markdown header, and
# the row key the cell is made of (see _landing_cell).
LANDING_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("motion", "motion", "motion"), ("controller", "controller", "controller"),
    ("target xy (m)\nlanded xy (m)", "target / landed xy (m)", "landing"),
    ("error (m)\nerror %", "error (m) / %", "error"), ("solve\n(ms)", "solve (ms)", "solve_time_ms"),
    ("result", "result", "result"),
)


def _landing_cell(row: dict[str, Any], key: str, sep: str) -> str:
    """One landing-table cell; ``sep`` joins the lines of a two-line cell (a newline, or `` / ``)."""
    if key == "landing":
        return f"{_xy(row.get('target_landing'))}{sep}{_xy(row.get('touchdown_com'))}"
    if key == "error":
        pct = row.get("landing_error_pct")
        in_place = row.get("touchdown_com") is not None and row.get("jump_distance_m", 0.0) < IN_PLACE_BELOW_M
        return (f"{_fmt(row.get('landing_error_horizontal_m'), '.3f')}{sep}"
                + (f"{pct:.2f} %" if pct is not None else "in place" if in_place else "-"))
    if key == "solve_time_ms":
        return _fmt(row.get(key), ".1f")
    if key == "result":
        reason = failure_headline(row)
        return "success" if reason is None else f"failed: {reason}"
    v = row.get(key)
    return "-" if v is None else str(v)


def landing_markdown(rows: list[dict[str, Any]]) -> str:
    """The landing rows as a Markdown table."""
    head = "| " + " | ".join(md for _, md, _ in LANDING_COLUMNS) + " |"
    sep = "|" + "|".join("---" for _ in LANDING_COLUMNS) + "|"
    body = ["| " + " | ".join(_landing_cell(r, k, " / ").replace("|", "\\|") for _, _, k in LANDING_COLUMNS) + " |"
            for r in rows]
    return "\n".join([head, sep, *body])


def print_landings(rows: list[dict[str, Any]], title: str = "landing results") -> None:
    """The landing rows as a rich table: target over touchdown, error in m over %, the failure reason."""
    t = _table(title)
    for h, _, key in LANDING_COLUMNS:
        # A plugin's controller name (package.module:Name) may be long: it wraps rather than squeeze the result.
        _column(t, h, right=key in ("landing", "error", "solve_time_ms"), no_wrap=key not in ("result", "controller"))
    for r in rows:
        t.add_row(*(_landing_cell(r, k, "\n") for _, _, k in LANDING_COLUMNS), style=None if r.get("success") else "red")
    _console().print(t)


# The paper's 40-jump study (Fig. 5): mean landing error, % of the jump distance.
PAPER_MEAN_ERROR_PCT: dict[str, float] = {"vboc": 11.78, "open-loop": 19.2}


def print_batch_summary(summary: list[Any], title: str = "batch summary", paper: bool = False) -> None:
    """Per-controller aggregates of a batch (:class:`jumpcli.batch.ControllerSummary`).

    Errors are landing errors in % of the planned jump distance; solve is the mean plan solve time.
    """
    t = _table(title, caption="landing error, % of the jump distance" + ("; paper: ICRA 2021, 40 jumps"
                                                                          if paper else ""))
    cols = ["controller", "cases", "success", "mean %", "median %", "max %", "solve ms", "failed"]
    if paper:
        cols.append("paper %")
    for c in cols:
        _column(t, c, right=c != "controller")
    for s in summary:
        cells = [s.name, str(s.count), f"{s.succeeded}/{s.count}",
                 _fmt(s.mean_error_pct, ".2f"), _fmt(s.median_error_pct, ".2f"), _fmt(s.max_error_pct, ".2f"),
                 _fmt(s.mean_solve_time_ms, ".1f"), str(s.failures)]
        if paper:
            cells.append(_fmt(PAPER_MEAN_ERROR_PCT.get(s.controller), ".2f"))
        t.add_row(*cells)
    _console().print(t)


def print_comparison(cmp: Any) -> None:
    """A :class:`jumpcli.baseline.Comparison` as a table: a row per case, regressions first (red), then
    improvements (green); the headline as its title."""
    from jumpcli.baseline import VERDICTS, change_cells

    order = {v: i for i, v in enumerate(VERDICTS)}
    t = _table(cmp.headline(), caption="success and landing error: baseline -> now (% of the jump distance; "
                                       "cm for a jump in place)")
    for c in ("case / controller", "success", "landing error", "change", "verdict"):
        _column(t, c, right=c == "change", no_wrap=c != "case / controller")
    style = {"regressed": "red", "improved": "green"}
    for c in sorted(cmp.cases, key=lambda c: order[c.verdict]):
        t.add_row(f"{escape(c.label)}\n  {escape(c.controller)}", *change_cells(c), c.verdict,
                  style=style.get(c.verdict))
    _console().print(t)


class BatchProgress:
    """A rich progress bar over a batch's cases; call the instance with each finished row."""

    def __init__(self, total: int, description: str) -> None:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        self.progress = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                 TimeElapsedColumn(), TextColumn("{task.fields[last]}"),
                                 console=_console(stderr=True), transient=False)
        self.task = self.progress.add_task(description, total=total, last="")

    def __enter__(self) -> "BatchProgress":
        self.progress.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.progress.stop()

    def __call__(self, row: dict[str, Any]) -> None:
        ok = "ok" if row.get("success") else f"FAILED ({row.get('status', '?')})"
        self.progress.update(self.task, advance=1, last=f"{row.get('label', '')[:50]} {row['controller']}: {ok}")
