"""The command line (the only module that imports typer). ``jumpcli --help`` lists the commands.

Exit codes: 0 success; 2 bad input (motion file, option, path); 3 infeasible motion;
4 solver failure; 5 unreadable or foreign plan/run file; 6 simulation failure; 1 anything else.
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
    debug: bool = typer.Option(False, "--debug", help="Show tracebacks."),
) -> None:
    """Time planning on every bundled motion (the paper's Table I) and write BENCHMARKS.md."""
    from jumpcli import bench as bench_mod

    _guard(lambda: bench_mod.run_planning_bench(repeats, output, data_dir, solver), debug, False)


def main() -> None:
    """Console-script entry point."""
    try:
        app()
    except SystemExit:
        raise
    sys.exit(0)


if __name__ == "__main__":
    main()
