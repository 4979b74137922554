"""What a command's start-up loads (fresh processes, the real entry points): `jumpcli --help` and the CLI
module import no numerical library, and the CLI runs numpy's BLAS on one thread unless the user chose."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from jumpcli.cli import BLAS_THREAD_VARIABLES

HEAVY = ("numpy", "casadi", "yaml", "pydantic", "mujoco", "scipy", "numba", "jumpcli.plan", "jumpcli.batch")


def _run(script: str, **env: str) -> list[str]:
    """Run ``script`` in a fresh interpreter without any BLAS thread variable set (plus ``env``); its stdout lines."""
    clean = {k: v for k, v in os.environ.items() if k not in BLAS_THREAD_VARIABLES}
    proc = subprocess.run([sys.executable, "-c", script], env={**clean, **env}, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.strip().splitlines()


_LOADED = ("import sys\nprint(sorted(m for m in {heavy!r} if m in sys.modules))\n"
           "print(__import__('os').environ.get('OPENBLAS_NUM_THREADS'))\n")


@pytest.mark.parametrize("args", [["--help"], ["batch", "--help"], ["plan", "--help"]])
def test_jumpcli_help_imports_no_numerical_library(args: list[str]) -> None:
    """`jumpcli --help` and a command's help (batch's names the bundled sweeps) load neither numpy, CasADi, YAML,
    pydantic nor any planning module (rich renders the help)."""
    script = (f"from jumpcli.cli import app\ntry:\n    app({args!r})\nexcept SystemExit as e:\n"
              "    assert not e.code, e.code\n" + _LOADED.format(heavy=HEAVY))
    lines = _run(script, COLUMNS="200")
    if args[0] == "batch":
        assert "paper_study" in "\n".join(lines)
    assert lines[-2] == "[]"


@pytest.mark.parametrize("user_setting", [None, "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "GOTO_NUM_THREADS"])
def test_the_cli_asks_for_one_blas_thread_unless_the_user_chose(user_setting: str | None) -> None:
    """Importing the CLI sets OPENBLAS_NUM_THREADS=1 before numpy loads; a thread count the user set (any of
    OpenBLAS's variables) is left as it is."""
    env = {} if user_setting is None else {user_setting: "2"}
    lines = _run("import jumpcli.cli\n" + _LOADED.format(heavy=("numpy",)), **env)
    assert lines[-2] == "[]"
    expected = "1" if user_setting is None else ("2" if user_setting == "OPENBLAS_NUM_THREADS" else "None")
    assert lines[-1] == expected


def test_jumpcli_motions_loads_no_simulator() -> None:
    """`jumpcli motions` lists the sweeps' case counts without building their cases: no MuJoCo, no tracking
    (the user cache warm: the first run fills it, and a cold cache reads the robots' MJCFs with MuJoCo)."""
    script = ("from jumpcli.cli import app\ntry:\n    app(['motions', '--json'])\nexcept SystemExit as e:\n"
              "    assert not e.code, e.code\n" + _LOADED.format(heavy=("mujoco", "jumpcli.run.track", "osqp", "numba")))
    _run(script)
    assert _run(script)[-2] == "[]"
