"""Imported by the local batch pool's fork server (:class:`jumpcli.batch._LocalPool`, Linux), once, before it
forks the first worker: it does there what every worker would otherwise do at the start of its first case.

A worker started afresh (multiprocessing's "spawn") spent about 1.1 s in its first case beyond an ordinary one: the
imports of SciPy, OSQP, MuJoCo and CasADi, numba's cached kernels loaded on their first call (0.36 s, most of it
numba's typing registries), the first NLP built from its cached graph (0.09 s). Here one bundled case (the Mini
Cheetah's forward jump with VBOC) runs through :func:`jumpcli.batch.run_cases`; every worker forked from this process
afterwards has all of it in memory (copy on write) and starts its first case as warm as its tenth. What other
paths load beyond it (DAQP for ``vboc-daqp``, the run-up gait's kernels of a running jump) each worker still loads
in its first case of them. A case's result does not depend on the cases its process ran before (a worker runs many in
turn, and a batch's rows are the same on any number of workers), so neither does it on this one.

Rules the fork server keeps, each checked here:

- It forks safely only while it has one thread (fork copies the calling thread alone). BLAS runs on one thread as
  the CLI runs it, unless a thread count is set; a server that still has another thread after the warm-up exits,
  and the pool starts its workers with "spawn".
- It ends with the batch that started it: ``PR_SET_PDEATHSIG`` (the pool starts it only from the main thread; the
  workers it forks hold its "alive" pipe, so without the signal it would wait for them), and its workers, forked
  with the same signal armed, end with it.
- The warm-up is best effort: an error in it is dropped (a case meets it again and records it in its row), and
  a warm-up still running after the default per-case limit ends the server (SIGALRM), the pool then starting its
  workers with "spawn".
"""

from __future__ import annotations

import os
import signal

# BLAS thread counts a user may set (the CLI's rule, jumpcli.cli.BLAS_THREAD_VARIABLES); without one, one thread.
_BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS")
# The bundled motion and the controllers of the warm-up case (open loop's first case after VBOC's loads no module and
# no kernel more: measured).
WARM_UP_MOTION = "forward_jump"
WARM_UP_CONTROLLERS = ("vboc",)


def _threads() -> int:
    """This process's threads (Linux: its /proc task folder), 1 where that cannot be read."""
    try:
        return len(os.listdir("/proc/self/task"))
    except OSError:
        return 1


def warm_up() -> None:
    """Plan and track the warm-up case in this process (its rows dropped); errors are dropped too."""
    try:
        from jumpcli.batch import Case, run_cases
        from jumpcli.plan.motion import bundled_motions

        path = bundled_motions()[WARM_UP_MOTION]
        text = path.read_text(encoding="utf-8")
        run_cases([Case(case_id=f"warm-up-{c}", label=WARM_UP_MOTION, controller=c, motion_text=text,
                        motion_source=str(path)) for c in WARM_UP_CONTROLLERS])
    except Exception:  # noqa: BLE001 - an optimisation only: a case meets the same error and records it
        pass


def _serve() -> None:
    parent = os.getppid()
    if not any(os.environ.get(name) for name in _BLAS_THREAD_VARIABLES):
        os.environ["OPENBLAS_NUM_THREADS"] = "1"         # before numpy loads (jumpcli.batch imports it)
    from jumpcli.batch import DEFAULT_CASE_TIMEOUT_S, die_with_parent

    die_with_parent()
    # A stuck warm-up ends the server (SIGALRM's default action) after the limit of a case, which it is (the
    # numba kernels' first compile, ~14 s here, included when their cache is cold).
    signal.alarm(int(DEFAULT_CASE_TIMEOUT_S))
    warm_up()
    signal.alarm(0)
    if os.getppid() != parent or _threads() != 1:      # the batch is gone, or forking would be unsafe
        os._exit(1)


_serve()
