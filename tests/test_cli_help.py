"""The help a user reads: commands in workflow order, flags without a type, every choice shown, the bundled
sweeps listed, `python -m jumpcli`, and the choices agreeing with the modules that own them."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest
from typer.testing import CliRunner

from jumpcli import cli
from jumpcli.cli import app

runner = CliRunner()
COMMANDS = ("motions", "robots", "plan", "track", "report", "batch", "compare", "bench")
WIDE = {"COLUMNS": "200"}          # so that no type column wraps in the checks below


def _help(*args: str) -> str:
    result = runner.invoke(app, [*args, "--help"], env=WIDE)
    assert result.exit_code == 0, result.output
    return result.stdout


def test_commands_are_listed_in_workflow_order() -> None:
    """`jumpcli --help` lists motions, robots, plan, track, report, batch, compare, bench, in that order."""
    text = _help()
    listed = [m.group(1) for m in re.finditer(r"^│ (\w+) ", text.split("Commands")[1], re.M)]
    assert tuple(listed) == COMMANDS


@pytest.mark.parametrize("command", ("", *COMMANDS))
def test_flags_show_no_bool_type(command: str) -> None:
    """No option in any help shows a `<bool>` type: a flag takes no value (--json, --debug, --help, --version)."""
    text = _help(*([command] if command else []))
    assert "<bool>" not in text
    assert re.search(r"--help\s+Show this message", text)


@pytest.mark.parametrize("command,option,choices", [
    ("track", "--controller", cli.CONTROLLERS), ("track", "--solver", cli.SOLVERS),
    ("track", "--charge-clock", cli.CHARGE_CLOCKS), ("plan", "--solver", cli.SOLVERS), ("plan", "--riccati", cli.RICCATI),
    ("bench", "--solver", cli.SOLVERS), ("bench", "--suite", (*cli.BENCH_SUITES, "all")),
])
def test_choices_are_shown(command: str, option: str, choices: tuple[str, ...]) -> None:
    """Each option with choices shows them all, on its own help line."""
    line = next(ln for ln in _help(command).splitlines() if re.search(rf"{option}\b", ln))
    assert "<" + "|".join(choices) + ">" in line


def test_batch_help_and_motions_list_the_bundled_sweeps() -> None:
    """`batch --help` names every bundled sweep (`jumpcli motions` does too: tests/test_cli_plan.py)."""
    from jumpcli.batch import bundled_sweeps

    text = " ".join(_help("batch").split())
    names = list(bundled_sweeps())
    assert names and f"bundled sweep: {', '.join(names)}" in text


def test_choices_agree_with_their_owners() -> None:
    """The CLI's lists of choices are the controllers, solvers, clocks and bench suites the modules accept."""
    from jumpcli.batch import CONTROLLER_NAMES
    from jumpcli.run.running import CHARGE_CLOCKS
    from jumpcli.run.track import CONTROLLERS
    from jumpcli.plan.trajopt import DEFAULT_SOLVER, SOLVERS

    assert cli.CONTROLLERS == tuple(CONTROLLERS) == CONTROLLER_NAMES
    assert set(cli.SOLVERS) == {DEFAULT_SOLVER, *SOLVERS}
    from jumpcli.plan.planner import RICCATI_METHODS
    assert set(cli.RICCATI) == set(RICCATI_METHODS)
    assert cli.CHARGE_CLOCKS == CHARGE_CLOCKS
    from jumpcli.bench import SUITES

    assert cli.BENCH_SUITES == SUITES
    from jumpcli.batch import DEFAULT_CASE_TIMEOUT_S

    assert cli.CASE_TIMEOUT_DEFAULT_S == DEFAULT_CASE_TIMEOUT_S


def test_mistyped_suite_and_controllers_get_a_did_you_mean(tmp_path, monkeypatch) -> None:
    """`bench --suite plannin` and `batch --controllers vbco`: one line with a did-you-mean, exit 2, nothing written."""
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["bench", "--suite", "plannin"])
    assert result.exit_code == 2
    assert result.stderr.strip() == "error: --suite: unknown suite 'plannin' (did you mean 'planning'?)"
    result = runner.invoke(app, ["batch", "paper_study", "--controllers", "vboc,open-lop"])
    assert result.exit_code == 2
    assert result.stderr.strip() == "error: --controllers: unknown controller 'open-lop' (did you mean 'open-loop'?)"
    assert list(tmp_path.iterdir()) == []


def test_python_m_jumpcli_is_the_same_command(tmp_path) -> None:
    """`python -m jumpcli` runs the CLI under the name jumpcli, with its exit codes."""
    run = subprocess.run([sys.executable, "-m", "jumpcli", "--version"], capture_output=True, text=True,
                         cwd=tmp_path, timeout=120)
    assert run.returncode == 0 and run.stdout.strip() == f"jumpcli {cli.__version__}"
    run = subprocess.run([sys.executable, "-m", "jumpcli", "track", "-c", "vbco"], capture_output=True, text=True,
                         cwd=tmp_path, timeout=120)
    assert run.returncode == 2
    assert run.stderr.strip() == "error: --controller: unknown controller 'vbco' (did you mean 'vboc'?)"
    run = subprocess.run([sys.executable, "-m", "jumpcli", "--help"], capture_output=True, text=True,
                         cwd=tmp_path, timeout=120)
    assert run.returncode == 0 and "Usage: jumpcli " in run.stdout


@pytest.mark.parametrize("args,line", [
    (["track", "--max-iter", "1.5"], "error: Invalid value for '--max-iter': '1.5' is not a valid int range. "
                                     "(see 'jumpcli track --help')"),
    (["plan"], "error: Missing argument 'motion'. (see 'jumpcli plan --help')"),
    (["nosuch"], "error: No such command 'nosuch'. (see 'jumpcli --help')"),
    (["plan", "x", "--nosuch"], "error: No such option: --nosuch (see 'jumpcli plan --help')"),
])
def test_usage_errors_are_one_line_and_exit_2(tmp_path, args: list[str], line: str) -> None:
    """The parser's own errors (a value that does not parse, a missing argument, an unknown command or option)
    are one line on stderr like every other bad input, not typer's five-line box; exit 2."""
    run = subprocess.run([sys.executable, "-m", "jumpcli", *args], capture_output=True, text=True, cwd=tmp_path,
                         timeout=120)
    assert run.returncode == 2 and run.stderr.strip() == line, (run.returncode, run.stderr)
    assert run.stdout == ""
