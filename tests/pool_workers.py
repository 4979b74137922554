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
