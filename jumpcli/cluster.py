"""A batch's cases on a Dask distributed cluster (``jumpcli batch SWEEP --scheduler tcp://HOST:PORT``).

The only module that imports Dask (``distributed``, the optional extra ``jumpcli[dask]``). The
cluster runs :func:`jumpcli.batch.run_case` through ``Client.get_executor()``, a
``concurrent.futures`` executor, so :func:`jumpcli.batch.run_batch` streams, resumes, records failed
cases and applies the thresholds exactly as with local worker processes: the results file stays
on this machine, written as rows arrive.

Every worker needs jumpcli (the same version: each row's ``provenance`` records the worker's)
and any plugin controller the sweep names, importable. When a worker dies mid-case, Dask runs
the case again on another worker (up to its ``distributed.scheduler.allowed-failures``, 3 by
default); past that the case is lost (``KilledWorker``): it gets no row, the others go on, and
``--resume`` runs it again. ``--keep-rollouts`` writes where each worker runs, so it needs a
folder all of them share.
"""

from __future__ import annotations

import contextlib
import re
from typing import Any, Iterator

from jumpcli.errors import InputError

__all__ = ["check_scheduler_address", "dask_executor"]

_ADDRESS = re.compile(r"^(tcp|tls|ws|wss)://[^\s/:]+(:\d{1,5})?$")
CONNECT_TIMEOUT_S: float = 10.0


def check_scheduler_address(address: str) -> str:
    """``address`` if it looks like a Dask scheduler's (``tcp://HOST:PORT``; also tls, ws, wss)."""
    if not _ADDRESS.match(address):
        raise InputError(f"--scheduler: expected a Dask scheduler address like tcp://HOST:8786, got {address!r}")
    return address


def _distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise InputError("--scheduler: needs Dask's distributed package, the dask extra: "
                         "pip install 'jumpcli[dask]'") from None
    return distributed


@contextlib.contextmanager
def dask_executor(address: str, timeout_s: float | None = None) -> Iterator[tuple[Any, int]]:
    """A ``concurrent.futures`` view of the Dask cluster at ``address``, and how many cases it runs at
    once (its workers' threads).

    The client is closed on leaving the block (the cluster and its workers keep running).

    Raises:
        InputError: a malformed address, Dask not installed, or no scheduler answering there within
            ``timeout_s`` (default :data:`CONNECT_TIMEOUT_S`).
    """
    check_scheduler_address(address)
    distributed = _distributed()
    try:
        client = distributed.Client(address, timeout=CONNECT_TIMEOUT_S if timeout_s is None else timeout_s,
                                    set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise InputError(f"--scheduler: no Dask scheduler answers at {address} ({type(exc).__name__}: {exc})") \
            from None
    try:
        workers = sum(client.nthreads().values())
        # pure=False: every case is its own task, never merged with an equal one by Dask.
        yield client.get_executor(pure=False), workers
    finally:
        client.close()
