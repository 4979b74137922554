"""Stand-ins for jumpcli.batch._pool_worker that stop at a known point of a case (tests/ is on the path of the
worker processes the tests spawn), for the local pool's time-limit rules."""

from __future__ import annotations

import time


def stuck_planning(conn, parent_pid, death_signal, keep_dir) -> None:
    """Takes a group, says its first case started and is planning the group's motion, and never goes on."""
    conn.recv()
    conn.send(("started", {"motion": "stuck", "robot": "mini_cheetah"}))
    conn.send(("planning", {}))
    while True:
        time.sleep(3600.0)


def stuck_after_planning(conn, parent_pid, death_signal, keep_dir) -> None:
    """The same, but stuck once the plan is made (in the simulation)."""
    conn.recv()
    conn.send(("started", {"motion": "stuck", "robot": "mini_cheetah"}))
    conn.send(("planning", {}))
    conn.send(("planned", {}))
    while True:
        time.sleep(3600.0)


def where_it_ran(case, keep_dir, plans, on_progress=None) -> dict:
    """A case runner (``run_batch(case_runner=...)``) that runs nothing: its row says what its worker process had
    loaded before it (the libraries of a case, a kernel compiled), whose child it is, how many threads that
    parent has, and the environment variable ``JUMPCLI_TEST_FORK_ENV``."""
    import os
    import sys

    kernels = sys.modules.get("jumpcli.control.kernels")
    compiled = kernels is not None and any(getattr(getattr(kernels, name), "signatures", None) for name in dir(kernels))
    try:
        parent_threads = len(os.listdir(f"/proc/{os.getppid()}/task"))
    except OSError:
        parent_threads = None
    return {"case_id": case.case_id, "label": case.label, "controller": case.controller, "variant": case.variant,
            "status": "ok", "success": True, "wall_time_s": 0.0,
            "loaded": sorted(m for m in ("casadi", "mujoco", "osqp", "scipy", "numba") if m in sys.modules),
            "kernel_compiled": compiled, "parent_pid": os.getppid(), "parent_threads": parent_threads,
            "env": os.environ.get("JUMPCLI_TEST_FORK_ENV")}
