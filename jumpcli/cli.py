"""The command line (the only module that imports typer). ``jumpcli --help`` lists the commands in
the order of the workflow: motions, robots, plan, track, report, batch, bench.

Exit codes (the README's table, "Exit codes and errors"):

- 0 success;
- 2 bad input (motion file, option, path; a mistyped choice gets a did-you-mean);
- 3 infeasible motion;
- 4 solver failure;
- 5 unreadable, foreign or other-schema plan, rollout or run file;
- 6 simulation failure (the scene cannot be built, ``track`` diverged or its controller failed: the
  rollout is still written);
- 7 ``batch`` fell short of ``--max-error-pct`` / ``--min-success``;
- 8 ``track``'s jump failed (success false): the rollout is written and the table or JSON printed first;
- 9 ``batch --baseline`` / ``compare`` found a case worse than the baseline past ``--max-regression``
  (its success lost, or its landing error up by more than that many percentage points);
- 10 ``batch`` lost cases (a worker process died): they have no row, ``--resume`` runs them again;
- 1 anything else (an internal error).

When a batch meets several, its exit code is the first of 10, 9, 7.
"""

from __future__ import annotations

import difflib
import json
import os
import sys
import traceback
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

# Before anything imports numpy (this module imports none; a test checks): numpy's OpenBLAS starts a pool of
# threads when it loads, which cost ~60 ms of every command's start-up on a 2-core machine (half of numpy's
# import) and spin beside a batch's worker processes. jumpcli's matrices are 24 x 24 at most, too small for
# BLAS threads to pay (every bundled motion's landing is bit for bit the same on one); a count the user set wins.
BLAS_THREAD_VARIABLES: tuple[str, ...] = ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS")
if not any(os.environ.get(name) for name in BLAS_THREAD_VARIABLES):
    os.environ["OPENBLAS_NUM_THREADS"] = "1"

import typer  # noqa: E402 - after the BLAS thread count, which must precede numpy
from typer.core import TyperCommand, TyperGroup  # noqa: E402

from jumpcli import __version__  # noqa: E402
from jumpcli.bundled import bundled_sweeps  # noqa: E402
from jumpcli.errors import (InfeasibleError, InputError, JumpError, JumpFailedError, LostCasesError, PlanFileError,
                            RegressionError, ShortfallError, SimulationError, SolverError)

# The choices of the options that take one, in the help and checked here (one line, a did-you-mean).
# Their owners are jumpcli.run.track.CONTROLLERS, jumpcli.plan.trajopt (SOLVERS and DEFAULT_SOLVER),
# jumpcli.run.running.CHARGE_CLOCKS and jumpcli.bench; they are kept here so that `jumpcli --help` does
# not import CasADi and MuJoCo, and a test checks they agree.
CONTROLLERS: tuple[str, ...] = ("vboc", "open-loop", "vboc-replan", "vboc-daqp")
SOLVERS: tuple[str, ...] = ("auto", "fatrop", "ipopt")
CHARGE_CLOCKS: tuple[str, ...] = ("cpu", "wall", "none")
RICCATI: tuple[str, ...] = ("discrete", "continuous")
BENCH_SUITES: tuple[str, ...] = ("planning", "tracking", "study", "running", "robustness", "generalisation", "robots",
                                "scaling")
# jumpcli.batch.DEFAULT_CASE_TIMEOUT_S, for the help (a test checks they agree).
CASE_TIMEOUT_DEFAULT_S: float = 300.0

# The --json error object's status, per error class (the first that matches); anything else is internal.
_STATUS_OF: tuple[tuple[type, str], ...] = (
    (InputError, "bad_input"), (InfeasibleError, "infeasible"), (SolverError, "solver_failed"),
    (PlanFileError, "unreadable_file"), (SimulationError, "simulation_failed"), (ShortfallError, "short"),
    (RegressionError, "regressed"), (LostCasesError, "lost"), (JumpError, "error"),
)


def _flags_without_type(params: list[Any]) -> list[Any]:
    """A flag takes no value: typer would show ``<bool>`` after it in the help."""
    for p in params:
        if getattr(p, "is_flag", False) and p.metavar is None:
            p.metavar = ""
    return params


class _Command(TyperCommand):
    def get_params(self, ctx: Any) -> list[Any]:
        return _flags_without_type(super().get_params(ctx))


class _Group(TyperGroup):
    def get_params(self, ctx: Any) -> list[Any]:
        return _flags_without_type(super().get_params(ctx))

    def main(self, args: Sequence[str] | None = None, prog_name: str | None = None, complete_var: str | None = None,
             standalone_mode: bool = True, **extra: Any) -> Any:
        """As typer's, but a usage error (an unknown option, a value that does not parse, a missing argument) is
        one line on stderr, ``error: ...``, like every other bad input, with its exit code (2); typer draws a
        usage box of five lines. With no command at all the help is shown, as before."""
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        argv = list(sys.argv[1:] if args is None else args)
        try:
            rv = super().main(argv, prog_name, complete_var, standalone_mode=False, **extra)
        except typer.Abort:
            typer.echo("error: interrupted", err=True)
            sys.exit(130)
        except Exception as exc:
            # The parser's errors: click's ClickException, vendored by typer from 0.2x on (and then also a
            # TyperException), imported from click before: matched by name to hold for both.
            if not any(c.__name__ == "ClickException" for c in type(exc).__mro__):
                raise
            if type(exc).__name__ == "NoArgsIsHelpError":     # the help is its message (rich: already printed)
                exc.show()
                sys.exit(exc.exit_code)
            ctx = getattr(exc, "ctx", None)
            msg = f"{exc.format_message()} (see '{ctx.command_path if ctx else 'jumpcli'} --help')"
            code = int(getattr(exc, "exit_code", 2))
            typer.echo(f"error: {msg}", err=True)
            if "--json" in argv:
                typer.echo(json.dumps({"status": "bad_input", "error": msg, "exit_code": code}))
            sys.exit(code)
        sys.exit(rv if isinstance(rv, int) else 0)


app = typer.Typer(cls=_Group, add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Plan, track and measure dynamic aerial motions for quadruped robots "
                       "(the MIT Mini Cheetah, a Unitree Go1-class robot, or yours).")


def _metavar(choices: Sequence[str]) -> str:
    return "<" + "|".join(choices) + ">"


def _choice(flag: str, value: str, choices: Sequence[str], what: str) -> str:
    """``value`` if it is one of ``choices``; else InputError naming the flag, with a did-you-mean."""
    if value in choices:
        return value
    near = difflib.get_close_matches(value, choices, n=1)
    if near:
        raise InputError(f"{flag}: unknown {what} {value!r} (did you mean '{near[0]}'?)")
    raise InputError(f"{flag}: expected one of {', '.join(choices)}, got {value!r}")


def _controller(flag: str, value: str) -> str:
    """A built-in controller, or a plugin's (an entry point's name, ``package.module:Name``) that loads;
    else InputError naming the flag (a did-you-mean among the built-in and installed ones)."""
    if value in CONTROLLERS:
        return value
    from jumpcli.control.plugins import plugin_problem

    problem = plugin_problem(value, CONTROLLERS)
    if problem is not None:
        raise InputError(f"{flag}: {problem}")
    return value


def _fail(exc: BaseException, debug: bool, as_json: bool) -> None:
    """One line on stderr (a traceback only with --debug), a JSON status with --json, the error's exit code."""
    code = exc.exit_code if isinstance(exc, JumpError) else 1
    msg = str(exc) if isinstance(exc, JumpError) else f"internal error: {type(exc).__name__}: {exc}"
    if debug:
        traceback.print_exc()
    typer.echo(f"error: {msg}", err=True)
    if as_json:
        status = next((s for cls, s in _STATUS_OF if isinstance(exc, cls)), "internal_error")
        typer.echo(json.dumps({"status": status, "error": msg, "exit_code": code}))
    raise typer.Exit(code)


def _guard(fn: Callable[[], Any], debug: bool, as_json: bool) -> Any:
    try:
        return fn()
    except typer.Exit:
        raise
    except KeyboardInterrupt:
        typer.echo("error: interrupted", err=True)
        raise typer.Exit(130)
    except Exception as exc:  # noqa: BLE001 - every failure becomes one line and an exit code
        _fail(exc, debug, as_json)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"jumpcli {__version__}")
        raise typer.Exit()


@app.callback()
def _main(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version.")) -> None:
    """Plan, track and measure dynamic aerial motions for quadruped robots (the MIT Mini Cheetah, a Unitree
    Go1-class robot, or yours)."""


_DEBUG_HELP = "Show tracebacks."
_ROBOT_HELP = ("The robot: a bundled one's name (`jumpcli robots`) or a robot file (default: the motion file's "
               "`robot`, else mini_cheetah).")


@app.command(cls=_Command)
def motions(as_json: bool = typer.Option(False, "--json", help="Print one JSON object: motions and sweeps.")) -> None:
    """List the bundled motions (static jumps and running jumps) and the bundled sweeps."""
    from jumpcli.report import summary
    from jumpcli.batch import load_sweep
    from jumpcli.plan.motion import bundled_motions, load_motion
    from jumpcli.yamlio import read_yaml

    def run() -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
        rows = []
        for name, path in bundled_motions().items():
            spec = load_motion(path)
            rows.append({"name": name, "kind": "running" if spec.is_running else "static", "gait": spec.gait,
                         "description": spec.description, "path": str(path)})
        sweeps = []
        for name, path in bundled_sweeps().items():
            data, _ = read_yaml(path)
            sweeps.append({"name": name, "cases": load_sweep(path, validate=False).n_cases,
                           "description": " ".join(str(data.get("description", "")).split()), "path": str(path)})
        return rows, sweeps

    rows, sweeps = _guard(run, False, as_json)
    if as_json:
        typer.echo(json.dumps({"motions": rows, "sweeps": sweeps}))
    else:
        summary.print_motions(rows, sweeps)


@app.command(cls=_Command)
def robots(as_json: bool = typer.Option(False, "--json", help="Print one JSON list of the robots.")) -> None:
    """List the bundled robots and what is derived from their MJCFs: mass, stand height, reach, force bound, top speed."""
    from jumpcli import pipeline
    from jumpcli.report import summary

    rows = _guard(pipeline.robot_rows, False, as_json)
    if as_json:
        typer.echo(json.dumps(rows))
    else:
        summary.print_robots(rows)


@app.command(cls=_Command)
def plan(
    motion: str = typer.Argument(..., help="A motion YAML file, or the name of a bundled motion (see `jumpcli motions`)."),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="Plan file to write (default runs/<motion>/plan.npz)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout instead of the summary."),
    solver: str = typer.Option("auto", metavar=_metavar(SOLVERS),
                               help="NLP solver: auto (fatrop, IPOPT if it fails), fatrop or ipopt."),
    max_iter: int = typer.Option(300, min=1, help="Iteration cap of the NLP solver (bounds the solve time)."),
    riccati: str = typer.Option("discrete", metavar=_metavar(RICCATI),
                                help="Tracking matrices: discrete (the 500 Hz sampled system's recursion) or "
                                     "continuous (the paper's RK4 integration)."),
    robot: Optional[str] = typer.Option(None, "--robot", help=_ROBOT_HELP),
    debug: bool = typer.Option(False, "--debug", help=_DEBUG_HELP),
) -> None:
    """Plan a motion: reference, takeoff optimisation, SO(3) linearisation and Riccati matrices."""
    from jumpcli import pipeline

    def run() -> Any:
        return pipeline.plan_file(motion, output, solver=_choice("--solver", solver, SOLVERS, "solver"),
                                  max_iter=max_iter, riccati=_choice("--riccati", riccati, RICCATI, "method"),
                                  robot=robot)

    result = _guard(run, debug, as_json)
    if as_json:
        typer.echo(json.dumps(pipeline.plan_summary(result.plan, result.path)))
    else:
        from jumpcli.report import summary

        summary.print_plan(result.plan, result.path)


def _vector3(text: str, option: str) -> tuple[float, float, float]:
    try:
        parts = tuple(float(x) for x in text.split(","))
    except ValueError:
        parts = ()
    if len(parts) != 3:
        raise InputError(f"{option}: expected three comma-separated numbers like 0,1,0, got {text!r}")
    return parts  # type: ignore[return-value]


@app.command(cls=_Command)
def track(
    target: Optional[str] = typer.Argument(None, help="A plan file, a run folder, or a motion file / bundled motion "
                                                      "(its up-to-date plan in runs/<motion>/ reused, else planned "
                                                      "there first). Default: the most recent plan."),
    controller: str = typer.Option("vboc", "--controller", "-c", metavar=_metavar(CONTROLLERS),
                                   help="vboc (feedback), open-loop, vboc-replan (vboc on a plan re-solved "
                                        "through the takeoff), or a controller of your own: an installed "
                                        "jumpcli.controllers entry point's name or package.module:Name."),
    push_force: float = typer.Option(0.0, help="Push on the trunk, N (0: none)."),
    push_direction: str = typer.Option("0,1,0", help="Its direction, world frame, x,y,z."),
    push_start: float = typer.Option(0.1, help="When it starts, s after the start of takeoff."),
    push_duration: float = typer.Option(0.05, help="How long it lasts, s."),
    payload_kg: float = typer.Option(0.0, help="Extra mass on the trunk of the simulated robot, kg."),
    mass_scale: float = typer.Option(1.0, help="Scale every simulated body's mass (the plan keeps the nominal model)."),
    inertia_scale: float = typer.Option(1.0, help="Scale every simulated body's inertia."),
    friction: Optional[float] = typer.Option(None, help="Ground friction (default: the motion's physics.mu)."),
    delay_ticks: int = typer.Option(0, help="The controller sees the state this many 2 ms ticks late."),
    noise_com_pos_m: float = typer.Option(0.0, help="Observation noise: std of the COM position the controllers "
                                                    "see, m (white Gaussian, per tick and axis; 0: none)."),
    noise_rot_rad: float = typer.Option(0.0, help="Observation noise: std of the trunk rotation seen, rad (a random "
                                                  "rotation vector per tick)."),
    noise_com_vel_mps: float = typer.Option(0.0, help="Observation noise: std of the COM velocity seen, m/s."),
    noise_omega_radps: float = typer.Option(0.0, help="Observation noise: std of the body angular velocity seen, "
                                                      "rad/s."),
    noise_foot_pos_m: float = typer.Option(0.0, help="Observation noise: std of each foot position seen, m."),
    seed: int = typer.Option(0, help="Seed of every random draw of the run (the observation noise)."),
    replan_rate_hz: float = typer.Option(0.0, help="vboc-replan: replans per second of takeoff (at most 500); "
                                              "0: each as soon as the one before is ready."),
    replan_latency_s: float = typer.Option(0.0, "--replan-latency-s", "--replan-latency",
                                           help="vboc-replan: added to each replan's charged time, s."),
    replan_clock: str = typer.Option("cpu", metavar=_metavar(CHARGE_CLOCKS),
                                     help="vboc-replan: the time charged for each replan: cpu, wall or none "
                                          "(only --replan-latency)."),
    speed: Optional[float] = typer.Option(None, help="Running jumps: run-up speed, m/s (default: the motion's "
                                                     "initial.speed)."),
    plan_latency: Optional[float] = typer.Option(None, help="Running jumps: added to the planning time charged "
                                                            "to the run, s (default: the motion's run.plan_latency)."),
    charge_clock: str = typer.Option("cpu", metavar=_metavar(CHARGE_CLOCKS),
                                     help="Running jumps: the planning time charged to the run: cpu, wall "
                                          "or none (only --plan-latency)."),
    replan: bool = typer.Option(False, "--replan", help="A motion: plan it again even if runs/<motion>/plan.npz "
                                                        "is up to date."),
    solver: Optional[str] = typer.Option(None, metavar=_metavar(SOLVERS),
                                         help="A motion: the NLP solver when it is planned (default auto); "
                                              "given, a plan made with another is not reused."),
    max_iter: Optional[int] = typer.Option(None, min=1, help="A motion: the solver's iteration cap when it is "
                                                             "planned (default 300); given, as --solver."),
    output: Optional[Path] = typer.Option(None, "-o", "--output",
                                          help="Rollout file (default <run folder>/track-<controller>.npz)."),
    robot: Optional[str] = typer.Option(None, "--robot", help=_ROBOT_HELP + " A plan file must have been "
                                                                            "planned for it (else exit 2)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout instead of the table."),
    debug: bool = typer.Option(False, "--debug", help=_DEBUG_HELP),
) -> None:
    """Run a plan on the simulated robot (MuJoCo, 500 Hz control) and measure the landing; exit 8 if the jump fails."""
    from jumpcli import pipeline

    def run() -> Any:
        ctrl = _controller("--controller", controller)
        clock = _choice("--charge-clock", charge_clock, CHARGE_CLOCKS, "clock")
        if solver is not None:
            _choice("--solver", solver, SOLVERS, "solver")
        opts = {"friction": friction, "mass_scale": mass_scale, "inertia_scale": inertia_scale,
                "payload_kg": payload_kg, "delay_ticks": delay_ticks, "seed": seed,
                "push": {"force_n": push_force, "direction": _vector3(push_direction, "--push-direction"),
                         "start_s": push_start, "duration_s": push_duration},
                "noise": {"com_pos_m": noise_com_pos_m, "rot_rad": noise_rot_rad, "com_vel_mps": noise_com_vel_mps,
                          "omega_radps": noise_omega_radps, "foot_pos_m": noise_foot_pos_m},
                "replan": {"rate_hz": replan_rate_hz, "latency_s": replan_latency_s,
                           "clock": _choice("--replan-clock", replan_clock, CHARGE_CLOCKS, "clock")}}
        options = pipeline.track_options(ctrl, opts)   # bad options fail before planning
        run_opts = pipeline.run_options(speed, plan_latency, clock)
        return pipeline.track_file(target, options, output, solver=solver, max_iter=max_iter, replan=replan,
                                   run_opts=run_opts, robot=robot)

    result = _guard(run, debug, as_json)
    if result.plan_stale is not None:
        typer.echo(f"note: {result.plan_path} planned again ({result.plan_stale})", err=True)
    out = pipeline.track_summary(result)
    if as_json:
        typer.echo(json.dumps(out))
    else:
        from jumpcli.report import summary

        summary.print_track(out)
    if result.rollout.status != "ok":
        what = "the controller failed" if result.rollout.status == "controller_failed" else \
            f"simulation {result.rollout.status}"
        typer.echo(f"error: {result.path}: {what}: {result.rollout.status_message}", err=True)
        raise typer.Exit(SimulationError.exit_code)
    if not result.rollout.metrics.success:
        from jumpcli.report.summary import failure_headline

        typer.echo(f"error: {result.path}: the jump failed: {failure_headline(out)}", err=True)
        raise typer.Exit(JumpFailedError.exit_code)


@app.command(cls=_Command)
def report(
    run: list[Path] = typer.Argument(None, help="Run folders, plan or rollout files (default: the latest run)."),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="Recording to write, for one run "
                                                                          "(default <run folder>/report.rrd)."),
    spawn: bool = typer.Option(False, "--spawn", help="Also open the Rerun viewer."),
    connect: Optional[str] = typer.Option(None, "--connect", help="Also stream to a running viewer at this gRPC URL."),
    no_recording: bool = typer.Option(False, "--no-recording", help="Only print the table."),
    as_json: bool = typer.Option(False, "--json", help="Print the landing rows as a JSON list."),
    markdown: bool = typer.Option(False, "--markdown", help="Print the landing rows as a Markdown table."),
    figure: Optional[Path] = typer.Option(None, "--figure", help="Also draw the paper's Fig. 6 (PNG): the running "
                                                                 "jump's takeoff, reference vs VBOC vs open loop."),
    debug: bool = typer.Option(False, "--debug", help=_DEBUG_HELP),
) -> None:
    """Write a Rerun recording of each run and print its landing results."""
    from jumpcli import pipeline
    from jumpcli.report import summary

    results = _guard(lambda: pipeline.report_runs(run or [], record=not no_recording, output=output,
                                                  spawn=spawn, connect=connect, figure=figure), debug, as_json)
    rows = [r for res in results for r in res.rows]
    if as_json:
        typer.echo(json.dumps(rows))
    elif markdown:
        typer.echo(summary.landing_markdown(rows))
    else:
        summary.print_landings(rows)
    for res in results:
        if res.recording_path is not None:
            typer.echo(f"recording: {res.recording_path}", err=True)
    if figure is not None:
        typer.echo(f"figure: {figure}", err=True)


def _check_reports(junit: Path | None, summary_md: Path | None) -> None:
    """Refuse, before any work, a ``--junit`` that is not a writable ``.xml``, a ``--summary-md`` not a ``.md``."""
    from jumpcli.atomic import check_writable

    if junit is not None:
        check_writable(junit, "--junit", (".xml",))
    if summary_md is not None:
        check_writable(summary_md, "--summary-md", (".md",))


def _regression_exit(cmp: Any, results: Path) -> None:
    """With a ``--max-regression`` exceeded: one line per regressed case on stderr (then exit 9 follows)."""
    for line in cmp.regression_lines():
        typer.echo(f"error: {results}: regressed against {cmp.baseline}: {line}", err=True)


_MAX_REGRESSION_HELP = ("Exit 9 if a case lost its success, or its landing error grew by more than this many "
                        "percentage points, against the baseline.")


@app.command(cls=_Command)
def batch(
    sweep: Path = typer.Argument(..., help="A sweep YAML file (a base motion and values to vary, or motion files), "
                                           f"or a bundled sweep: {', '.join(bundled_sweeps()) or 'none'} "
                                           "(see `jumpcli motions`)."),
    controllers: Optional[str] = typer.Option(None, "--controllers", help="Comma-separated, e.g. vboc,open-loop "
                                                                           "or vboc,my_pkg.ctrl:Mine "
                                                                           "(default: the sweep's)."),
    workers: int = typer.Option(0, "--workers", "-j", min=0, help="Worker processes (0: one per core)."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Run the cases on the Dask cluster whose "
                                                                      "scheduler is at this address "
                                                                      "(tcp://HOST:PORT; the dask extra)."),
    output: Optional[Path] = typer.Option(None, "-o", "--output",
                                          help="Results file, .jsonl or .csv (default runs/batch/<sweep>.jsonl)."),
    resume: bool = typer.Option(False, "--resume", help="Continue an existing results file, skipping finished cases."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Start an existing results file afresh."),
    keep_rollouts: bool = typer.Option(False, "--keep-rollouts", help="Keep each case's plan and rollout in a run "
                                                                      "folder under <results>-rollouts/ (for "
                                                                      "`jumpcli report`)."),
    max_error_pct: Optional[float] = typer.Option(None, help="Exit 7 if a controller's mean landing error % is above."),
    min_success: Optional[float] = typer.Option(None, help="Exit 7 if a controller's success rate (0-1) is below."),
    baseline: Optional[Path] = typer.Option(None, "--baseline", help="Compare case by case with this earlier "
                                                                     "results file (.jsonl or .csv)."),
    max_regression: Optional[float] = typer.Option(None, help=_MAX_REGRESSION_HELP),
    junit: Optional[Path] = typer.Option(None, "--junit", help="Also write JUnit XML (.xml): a test case per jump "
                                                               "and controller."),
    summary_md: Optional[Path] = typer.Option(None, "--summary-md", help="Also write the summary (and the "
                                                                         "comparison) as Markdown (.md)."),
    figure: Optional[Path] = typer.Option(None, help="Also draw error against desired landing position (PNG)."),
    compare_paper: bool = typer.Option(False, "--compare-paper", help="Show the paper's 40-jump figures beside."),
    robot: Optional[str] = typer.Option(None, "--robot", help="Run every case on this robot (a bundled name or a "
                                                              "robot file), over the motions' own `robot`."),
    case_timeout: Optional[float] = typer.Option(None, "--case-timeout", metavar="SECONDS",
                                                 help="Stop a case still running after this long (its worker "
                                                      "process killed and replaced) and record it as failed, "
                                                      f"'timed out after N s' (default {CASE_TIMEOUT_DEFAULT_S:g}; 0: no "
                                                      "limit; not with --scheduler)."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON instead of the table."),
    debug: bool = typer.Option(False, "--debug", help=_DEBUG_HELP),
) -> None:
    """Plan and track many jumps (a sweep), stream results, summarise per controller; compare with a baseline."""
    import os

    from jumpcli import baseline as baseline_mod
    from jumpcli import batch as batch_mod
    from jumpcli.report import summary
    from jumpcli.atomic import check_writable

    def prepare() -> Any:
        batch_mod.check_thresholds(max_error_pct, min_success)
        batch_mod.check_case_timeout(case_timeout)
        baseline_mod.check_max_regression(max_regression)
        if max_regression is not None and baseline is None:
            raise InputError("--max-regression: compares with a baseline; give --baseline OLD.jsonl")
        if scheduler is not None:
            from jumpcli.cluster import check_scheduler_address

            check_scheduler_address(scheduler)
            if workers:
                raise InputError("--workers: with --scheduler the cluster's workers run the cases; give one of them")
            if case_timeout:
                raise InputError("--case-timeout: stops local worker processes; with --scheduler the cases run on "
                                 "the cluster, where this process cannot stop them")
        ctrl = [c.strip() for c in controllers.split(",") if c.strip()] if controllers else None
        for c in ctrl or ():
            _controller("--controllers", c)
        if scheduler is None:
            # The local pool's fork server imports and warms up (about 1.6 s of CPU) while this process reads and
            # checks the sweep (0.5 s for the paper's study); it ends with this process if the sweep is refused.
            batch_mod.start_workers()
        sw = batch_mod.load_sweep(sweep, ctrl, robot=robot)
        path = output or Path("runs") / "batch" / f"{sw.name}.jsonl"
        batch_mod.check_results_path(path, resume, overwrite)
        base_rows = None
        if baseline is not None:
            if baseline.exists() and path.exists() and baseline.resolve() == path.resolve():
                raise InputError(f"--baseline: {baseline} is the results file this batch writes; compare with "
                                 f"an earlier one")
            base_rows = baseline_mod.read_results_file(baseline, "baseline")
        _check_reports(junit, summary_md)
        if figure is not None:
            check_writable(figure, "--figure", (".png",))
            from jumpcli.report.figures import require_matplotlib

            require_matplotlib()
        return sw, batch_mod.expand_cases(sw), path, base_rows

    sw, cases, path, base_rows = _guard(prepare, debug, as_json)

    def run() -> tuple[list[dict[str, Any]], list[Any]]:
        done = {r["case_id"] for r in batch_mod.read_results(path)} if resume else set()
        todo = sum(c.case_id not in done for c in cases)

        def go(executor: Any, n: int) -> list[dict[str, Any]]:
            with summary.BatchProgress(todo, f"{sw.name}: {todo} cases, {n} workers") as bar:
                return batch_mod.run_batch(cases, path, executor=executor, workers=n, resume=resume,
                                           overwrite=overwrite, keep_rollouts=keep_rollouts,
                                           case_timeout_s=case_timeout if executor is None else None, on_result=bar)

        try:
            if scheduler is None:
                return go(None, workers or os.cpu_count() or 1), []
            from jumpcli.cluster import dask_executor

            with dask_executor(scheduler) as (executor, n):
                return go(executor, n), []
        except LostCasesError as exc:       # the rows it has are written; report them, then exit 10
            return exc.rows, exc.lost

    rows, lost = _guard(run, debug, as_json)
    agg = batch_mod.summarise(rows)
    if figure is not None:
        from jumpcli.report import figures

        _guard(lambda: figures.plot_landing_study(rows, figure, title=sw.name), debug, as_json)
    short = batch_mod.shortfalls(agg, max_error_pct, min_success)
    cmp = None if base_rows is None else baseline_mod.compare_rows(
        base_rows, rows, baseline_name=str(baseline), results_name=str(path), max_regression_pp=max_regression)
    lost_lines = [f"{case.label} ({case.controller}): {reason}" for case, reason in lost]
    title = f"{sw.name} ({len(rows)} cases) -> {path}"

    def reports() -> None:
        if junit is not None:
            from jumpcli.report.junit import write_junit

            write_junit(junit, rows, name=sw.name, comparison=cmp, lost=lost)
        if summary_md is not None:
            from jumpcli.atomic import write_text_atomic

            write_text_atomic(summary_md, baseline_mod.batch_markdown(title, agg, comparison=cmp, shortfalls=short,
                                                                      lost=lost_lines))

    _guard(reports, debug, as_json)
    status = "lost" if lost else "regressed" if cmp is not None and cmp.fails else "short" if short else "ok"
    if as_json:
        import dataclasses

        typer.echo(json.dumps({"status": status, "results_path": str(path),
                               "summary": [dataclasses.asdict(s) for s in agg], "shortfalls": short,
                               "comparison": None if cmp is None else cmp.as_dict(), "lost": lost_lines}))
    else:
        summary.print_batch_summary(agg, title=title, paper=compare_paper)
        if cmp is not None:
            summary.print_comparison(cmp)
        for what, p in (("figure", figure), ("junit", junit), ("summary", summary_md)):
            if p is not None:
                typer.echo(f"{what}: {p}", err=True)
    for w in (cmp.warnings if cmp is not None else ()):
        typer.echo(f"warning: {w}", err=True)
    for r in rows:          # a failed case like any other, named here: what stopped it was the batch's limit
        if r.get("status") == "timed_out":
            typer.echo(f"warning: {path}: {r['label']} ({r['controller']}): {r['error']}", err=True)
    for line in short:
        typer.echo(f"error: {sw.source}: {line}", err=True)
    if cmp is not None and cmp.fails:
        _regression_exit(cmp, path)
    if lost:
        for line in lost_lines:
            typer.echo(f"error: {path}: lost {line}", err=True)
        typer.echo(f"error: {path}: {len(lost)} cases lost (their workers died); --resume runs them again", err=True)
        raise typer.Exit(LostCasesError.exit_code)
    if cmp is not None and cmp.fails:
        raise typer.Exit(RegressionError.exit_code)
    if short:
        raise typer.Exit(ShortfallError.exit_code)


@app.command(cls=_Command)
def compare(
    baseline: Path = typer.Argument(..., help="The earlier results file (.jsonl or .csv): the baseline."),
    results: Path = typer.Argument(..., help="The results file to judge against it."),
    max_regression: Optional[float] = typer.Option(None, help=_MAX_REGRESSION_HELP),
    junit: Optional[Path] = typer.Option(None, "--junit", help="Also write JUnit XML (.xml): a test case per case "
                                                               "of RESULTS, its regression a failure."),
    as_json: bool = typer.Option(False, "--json", help="Print the comparison as JSON."),
    markdown: bool = typer.Option(False, "--markdown", help="Print the comparison as Markdown (a pull-request "
                                                            "comment)."),
    debug: bool = typer.Option(False, "--debug", help=_DEBUG_HELP),
) -> None:
    """Compare two batch results files case by case: success and landing error, regressions and improvements."""
    from jumpcli import baseline as baseline_mod

    def run() -> Any:
        baseline_mod.check_max_regression(max_regression)
        _check_reports(junit, None)
        before = baseline_mod.read_results_file(baseline, "baseline")
        after = baseline_mod.read_results_file(results, "results file")
        cmp = baseline_mod.compare_rows(before, after, baseline_name=str(baseline), results_name=str(results),
                                        max_regression_pp=max_regression)
        if junit is not None:
            from jumpcli.report.junit import write_junit

            write_junit(junit, after, name=results.stem, comparison=cmp)
        return cmp

    cmp = _guard(run, debug, as_json)
    if as_json:
        typer.echo(json.dumps(cmp.as_dict()))
    elif markdown:
        typer.echo(baseline_mod.comparison_markdown(cmp), nl=False)
    else:
        from jumpcli.report import summary

        summary.print_comparison(cmp)
    for w in cmp.warnings:
        typer.echo(f"warning: {w}", err=True)
    if cmp.fails:
        _regression_exit(cmp, results)
        raise typer.Exit(RegressionError.exit_code)


@app.command(cls=_Command)
def bench(
    repeats: int = typer.Option(10, min=1, help="Solves per motion after the warm-up."),
    output: Path = typer.Option(Path("BENCHMARKS.md"), "-o", "--output", help="Markdown report to write."),
    data_dir: Path = typer.Option(Path("benchmarks"), help="Folder for the CSV/JSON data."),
    solver: str = typer.Option("auto", metavar=_metavar(SOLVERS),
                               help="NLP solver to time (the baseline, IPOPT, is always timed too)."),
    suite: str = typer.Option("all", metavar=_metavar((*BENCH_SUITES, "all")),
                              help="planning, tracking, study, running, robustness, generalisation, robots "
                                   "(the same motions on every bundled robot) or all."),
    motion: Optional[str] = typer.Option(None, "--motion", help="Only this bundled motion (planning, tracking, "
                                                                  "running and robustness suites; a quick check)."),
    debug: bool = typer.Option(False, "--debug", help=_DEBUG_HELP),
) -> None:
    """Measure planning (Table I), tracking (tick, speed, landing), the 40-jump study, running jumps and robustness; write BENCHMARKS.md."""
    from jumpcli import bench as bench_mod

    def run() -> None:
        chosen_suite = _choice("--suite", suite, (*BENCH_SUITES, "all"), "suite")
        chosen_solver = _choice("--solver", solver, SOLVERS, "solver")
        chosen = BENCH_SUITES if chosen_suite == "all" else (chosen_suite,)
        only = bench_mod.bench_motions(motion, chosen)
        if "planning" in chosen:
            bench_mod.run_planning_bench(repeats, output, data_dir, chosen_solver, motions=only)
        if "tracking" in chosen and (only is None or set(only) & set(bench_mod.STATIC_MOTIONS)):
            bench_mod.run_tracking_bench(output, data_dir, motions=only)
        if "study" in chosen and only is None:
            bench_mod.run_study_bench(output, data_dir)
        if "running" in chosen and (only is None or set(only) & set(bench_mod.RUNNING_MOTIONS)):
            bench_mod.run_running_bench(output, data_dir, motions=only)
        if "robustness" in chosen and (only is None or set(only) & set(bench_mod.robustness_motions())):
            bench_mod.run_robustness_bench(output, data_dir, motions=only)
        if "generalisation" in chosen and only is None:
            bench_mod.run_generalisation_bench(output, data_dir)
        if "robots" in chosen and only is None:
            bench_mod.run_robots_bench(output, data_dir)
        if "scaling" in chosen and only is None:
            bench_mod.run_scaling_bench(output, data_dir)
        typer.echo(f"wrote {output} and {data_dir}/", err=True)

    _guard(run, debug, False)


def main() -> None:
    """Console-script entry point (also ``python -m jumpcli``)."""
    app(prog_name="jumpcli")


if __name__ == "__main__":
    main()
