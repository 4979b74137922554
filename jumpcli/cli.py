"""The command line (the only module that imports typer). ``jumpcli --help`` lists the commands.

Exit codes: 0 success; 2 bad input (motion file, option, path); 3 infeasible motion;
4 solver failure; 5 unreadable or foreign plan/run file; 6 simulation failure; 7 a batch fell
short of its thresholds; 1 anything else.
"""

from __future__ import annotations

import json
import sys
import traceback
from pathlib import Path
from typing import Any, Callable, Optional

import typer

from jumpcli import __version__
from jumpcli.errors import InfeasibleError, JumpError, SolverError

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Plan, track and measure dynamic aerial motions for the MIT Mini Cheetah.")

_STATUS_OF = {InfeasibleError: "infeasible", SolverError: "solver_failed"}


def _fail(exc: BaseException, debug: bool, as_json: bool) -> None:
    """One line on stderr (a traceback only with --debug), a JSON status with --json, the error's exit code."""
    code = exc.exit_code if isinstance(exc, JumpError) else 1
    msg = str(exc) if isinstance(exc, JumpError) else f"internal error: {type(exc).__name__}: {exc}"
    if debug:
        traceback.print_exc()
    typer.echo(f"error: {msg}", err=True)
    if as_json:
        status = next((s for cls, s in _STATUS_OF.items() if isinstance(exc, cls)), "error")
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
    """Plan, track and measure dynamic aerial motions for the MIT Mini Cheetah."""


@app.command()
def plan(
    motion: str = typer.Argument(..., help="A motion YAML file, or the name of a bundled motion (see `jumpcli motions`)."),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="Plan file to write (default runs/<motion>/plan.npz)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout instead of the summary."),
    solver: str = typer.Option("auto", help="NLP solver: auto (fatrop, IPOPT if it fails), fatrop or ipopt."),
    max_iter: int = typer.Option(300, min=1, help="Iteration cap of the NLP solver (bounds the solve time)."),
    debug: bool = typer.Option(False, "--debug", help="Show tracebacks."),
) -> None:
    """Plan a motion: reference, takeoff optimisation, SO(3) linearisation and Riccati matrices."""
    from jumpcli import pipeline

    result = _guard(lambda: pipeline.plan_file(motion, output, solver=solver, max_iter=max_iter), debug, as_json)
    if as_json:
        typer.echo(json.dumps(pipeline.plan_summary(result.plan, result.path)))
    else:
        from jumpcli import summary

        summary.print_plan(result.plan, result.path)


@app.command()
def motions(as_json: bool = typer.Option(False, "--json", help="Print a JSON list.")) -> None:
    """List the bundled motions."""
    from jumpcli import summary
    from jumpcli.motion import bundled_motions, load_motion

    rows = []
    for name, path in bundled_motions().items():
        spec = load_motion(path)
        rows.append({"name": name, "gait": spec.gait, "description": spec.description, "path": str(path)})
    if as_json:
        typer.echo(json.dumps(rows))
    else:
        summary.print_motions(rows)


@app.command()
def bench(
    repeats: int = typer.Option(10, min=1, help="Solves per motion after the warm-up."),
    output: Path = typer.Option(Path("BENCHMARKS.md"), "-o", "--output", help="Markdown report to write."),
    data_dir: Path = typer.Option(Path("benchmarks"), help="Folder for the CSV/JSON data."),
    solver: str = typer.Option("auto", help="NLP solver to time (the baseline, IPOPT, is always timed too)."),
    suite: str = typer.Option("all", help="planning, tracking, study, running or all."),
    motion: Optional[str] = typer.Option(None, "--motion", help="Only this bundled motion (planning, tracking and "
                                                                  "running suites; a quick check)."),
    debug: bool = typer.Option(False, "--debug", help="Show tracebacks."),
) -> None:
    """Measure planning (Table I), tracking (tick, speed, landing), the 40-jump study and running jumps; write BENCHMARKS.md."""
    from jumpcli import bench as bench_mod
    from jumpcli.errors import InputError

    suites = ("planning", "tracking", "study", "running")

    def run() -> None:
        if suite not in (*suites, "all"):
            raise InputError(f"--suite: expected one of {', '.join(suites)}, all; got {suite!r}")
        chosen = suites if suite == "all" else (suite,)
        only = bench_mod.bench_motions(motion, chosen)
        if "planning" in chosen:
            bench_mod.run_planning_bench(repeats, output, data_dir, solver, motions=only)
        if "tracking" in chosen and (only is None or set(only) & set(bench_mod.STATIC_MOTIONS)):
            bench_mod.run_tracking_bench(output, data_dir, motions=only)
        if "study" in chosen and only is None:
            bench_mod.run_study_bench(output, data_dir)
        if "running" in chosen and (only is None or set(only) & set(bench_mod.RUNNING_MOTIONS)):
            bench_mod.run_running_bench(output, data_dir, motions=only)
        typer.echo(f"wrote {output} and {data_dir}/", err=True)

    _guard(run, debug, False)


def _vector3(text: str, option: str) -> tuple[float, float, float]:
    from jumpcli.errors import InputError

    try:
        parts = tuple(float(x) for x in text.split(","))
    except ValueError:
        parts = ()
    if len(parts) != 3:
        raise InputError(f"{option}: expected three comma-separated numbers like 0,1,0, got {text!r}")
    return parts  # type: ignore[return-value]


@app.command()
def track(
    target: Optional[str] = typer.Argument(None, help="A plan file, a run folder, or a motion file / bundled motion "
                                                      "(planned first). Default: the most recent plan."),
    controller: str = typer.Option("vboc", "--controller", "-c", help="vboc (feedback) or open-loop."),
    push_force: float = typer.Option(0.0, help="Push on the trunk, N (0: none)."),
    push_direction: str = typer.Option("0,1,0", help="Its direction, world frame, x,y,z."),
    push_start: float = typer.Option(0.1, help="When it starts, s after the start of takeoff."),
    push_duration: float = typer.Option(0.05, help="How long it lasts, s."),
    payload_kg: float = typer.Option(0.0, help="Extra mass on the trunk of the simulated robot, kg."),
    mass_scale: float = typer.Option(1.0, help="Scale every simulated body's mass (the plan keeps the nominal model)."),
    inertia_scale: float = typer.Option(1.0, help="Scale every simulated body's inertia."),
    friction: Optional[float] = typer.Option(None, help="Ground friction (default: the motion's physics.mu)."),
    delay_ticks: int = typer.Option(0, help="The controller sees the state this many 2 ms ticks late."),
    seed: int = typer.Option(0, help="Seed of every random draw of the run."),
    speed: Optional[float] = typer.Option(None, help="Running jumps: run-up speed, m/s (default: the motion's "
                                                     "initial.speed)."),
    plan_latency: Optional[float] = typer.Option(None, help="Running jumps: added to the planning time charged "
                                                            "to the run, s (default: the motion's run.plan_latency)."),
    charge_clock: str = typer.Option("cpu", help="Running jumps: the planning time charged to the run: cpu, wall "
                                                 "or none (only --plan-latency)."),
    output: Optional[Path] = typer.Option(None, "-o", "--output",
                                          help="Rollout file (default <run folder>/track-<controller>.npz)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout instead of the table."),
    debug: bool = typer.Option(False, "--debug", help="Show tracebacks."),
) -> None:
    """Run a plan on the simulated Mini Cheetah (MuJoCo, 500 Hz control) and measure the landing."""
    from jumpcli import pipeline

    def run() -> Any:
        opts = {"friction": friction, "mass_scale": mass_scale, "inertia_scale": inertia_scale,
                "payload_kg": payload_kg, "delay_ticks": delay_ticks, "seed": seed,
                "push": {"force_n": push_force, "direction": _vector3(push_direction, "--push-direction"),
                         "start_s": push_start, "duration_s": push_duration}}
        options = pipeline.track_options(controller, opts)   # bad options fail before planning
        run_opts = pipeline.run_options(speed, plan_latency, charge_clock)
        return pipeline.track_file(target, options, output, run_opts=run_opts)

    result = _guard(run, debug, as_json)
    out = pipeline.track_summary(result)
    if as_json:
        typer.echo(json.dumps(out))
    else:
        from jumpcli import summary

        summary.print_track(out)
    if result.rollout.status != "ok":
        typer.echo(f"error: {result.path}: simulation {result.rollout.status}: {result.rollout.status_message}",
                   err=True)
        raise typer.Exit(6)


@app.command()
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
    debug: bool = typer.Option(False, "--debug", help="Show tracebacks."),
) -> None:
    """Write a Rerun recording of each run and print its landing results."""
    from jumpcli import pipeline, summary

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


@app.command()
def batch(
    sweep: Path = typer.Argument(..., help="A sweep YAML file (a base motion and values to vary, or motion files), or a bundled sweep name (paper_study)."),
    controllers: Optional[str] = typer.Option(None, "--controllers", help="Comma-separated, e.g. vboc,open-loop "
                                                                           "(default: the sweep's)."),
    workers: int = typer.Option(0, "--workers", "-j", min=0, help="Worker processes (0: one per core)."),
    output: Optional[Path] = typer.Option(None, "-o", "--output",
                                          help="Results file, .jsonl or .csv (default runs/batch/<sweep>.jsonl)."),
    resume: bool = typer.Option(False, "--resume", help="Continue an existing results file, skipping finished cases."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Start an existing results file afresh."),
    keep_rollouts: bool = typer.Option(False, "--keep-rollouts", help="Keep each case's plan and rollout in a run "
                                                                      "folder under <results>-rollouts/ (for "
                                                                      "`jumpcli report`)."),
    max_error_pct: Optional[float] = typer.Option(None, help="Exit 7 if a controller's mean landing error % is above."),
    min_success: Optional[float] = typer.Option(None, help="Exit 7 if a controller's success rate (0-1) is below."),
    figure: Optional[Path] = typer.Option(None, help="Also draw error against desired landing position (PNG)."),
    compare_paper: bool = typer.Option(False, "--compare-paper", help="Show the paper's 40-jump figures beside."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON instead of the table."),
    debug: bool = typer.Option(False, "--debug", help="Show tracebacks."),
) -> None:
    """Plan and track many jumps (a sweep), stream results, summarise per controller."""
    import os

    from jumpcli import batch as batch_mod
    from jumpcli import summary
    from jumpcli.atomic import check_writable
    from jumpcli.errors import ShortfallError

    def prepare() -> Any:
        batch_mod.check_thresholds(max_error_pct, min_success)
        ctrl = [c.strip() for c in controllers.split(",") if c.strip()] if controllers else None
        sw = batch_mod.load_sweep(sweep, ctrl)
        path = output or Path("runs") / "batch" / f"{sw.name}.jsonl"
        batch_mod.check_results_path(path, resume, overwrite)
        if figure is not None:
            check_writable(figure, "--figure", (".png",))
            from jumpcli.figures import require_matplotlib

            require_matplotlib()
        return sw, batch_mod.expand_cases(sw), path

    sw, cases, path = _guard(prepare, debug, as_json)
    n_workers = workers or os.cpu_count() or 1

    def run() -> Any:
        done = {r["case_id"] for r in batch_mod.read_results(path)} if resume else set()
        todo = sum(c.case_id not in done for c in cases)
        with summary.BatchProgress(todo, f"{sw.name}: {todo} cases, {n_workers} workers") as bar:
            return batch_mod.run_batch(cases, path, workers=n_workers, resume=resume, overwrite=overwrite,
                                       keep_rollouts=keep_rollouts, on_result=bar)

    rows = _guard(run, debug, as_json)
    agg = batch_mod.summarise(rows)
    if figure is not None:
        from jumpcli import figures

        _guard(lambda: figures.plot_landing_study(rows, figure, title=sw.name), debug, as_json)
    short = batch_mod.shortfalls(agg, max_error_pct, min_success)
    if as_json:
        import dataclasses

        typer.echo(json.dumps({"status": "ok" if not short else "short", "results_path": str(path),
                               "summary": [dataclasses.asdict(s) for s in agg], "shortfalls": short}))
    else:
        summary.print_batch_summary(agg, title=f"{sw.name} ({len(rows)} cases) -> {path}", paper=compare_paper)
        if figure is not None:
            typer.echo(f"figure: {figure}", err=True)
    if short:
        for line in short:
            typer.echo(f"error: {sw.source}: {line}", err=True)
        raise typer.Exit(ShortfallError.exit_code)


def main() -> None:
    """Console-script entry point."""
    try:
        app()
    except SystemExit:
        raise
    sys.exit(0)


if __name__ == "__main__":
    main()
