"""Running sweep points on a Dask distributed cluster (``--scheduler ADDRESS``).

The same picklable point function the local process pool runs goes to the cluster's workers;
results come back as they finish, so the caller can store each one at once (resumable
sweeps, :mod:`studies.sweep_store`). ``"local"`` starts a ``LocalCluster`` of worker
processes on this machine (one thread each: the plant's kernel holds the GIL), which runs the
same path as a remote cluster without one.
"""

from __future__ import annotations

import argparse
import atexit
import os
from collections.abc import Callable, Sequence
from typing import Any

LOCAL = "local"
SCHEDULER_ENV = "PLANT_SIM_SCHEDULER"


def add_scheduler_argument(parser: argparse.ArgumentParser, what: str = "the points") -> None:
    """``--scheduler ADDRESS``, the same on every command that runs many simulations; read
    it with :func:`scheduler_of` (which falls back to the environment)."""
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help=f"run {what} on a Dask distributed cluster: a scheduler address such as "
        "tcp://10.0.0.5:8786, or 'local' for a local cluster of --workers processes "
        f"(default: ${SCHEDULER_ENV}, else local processes without Dask)",
    )


def scheduler_of(value: str | None) -> str | None:
    """The ``--scheduler`` value, else ``$PLANT_SIM_SCHEDULER``, else None (no Dask)."""
    return value or os.environ.get(SCHEDULER_ENV) or None


class ClusterError(RuntimeError):
    """The cluster cannot be used (library missing, scheduler unreachable)."""


# one client per scheduler for the life of the process: a fit or a tuning runs many batches,
# and starting a LocalCluster (or connecting) per batch would cost seconds each time
_CLIENTS: dict[tuple[str, int], tuple[Any, Any]] = {}


def _close_clients() -> None:
    for client, cluster in _CLIENTS.values():
        client.close()
        if cluster is not None:
            cluster.close()
    _CLIENTS.clear()


def _client(address: str, workers: int, connect_timeout_s: float) -> Any:
    key = (address, max(1, workers) if address == LOCAL else 0)
    if key in _CLIENTS:
        return _CLIENTS[key][0]
    try:
        from distributed import Client, LocalCluster
    except ImportError:  # pragma: no cover - a declared dependency
        raise ClusterError("--scheduler needs dask.distributed (pip install distributed)") from None
    cluster = None
    try:
        if address == LOCAL:
            cluster = LocalCluster(
                n_workers=key[1], threads_per_worker=1, processes=True, dashboard_address=None
            )
            client = Client(cluster)
        else:
            client = Client(address, timeout=connect_timeout_s)
    except (OSError, TimeoutError, ValueError) as exc:
        if cluster is not None:
            cluster.close()
        raise ClusterError(f"cannot reach the Dask scheduler at {address!r}: {exc}") from None
    if not _CLIENTS:
        atexit.register(_close_clients)
    _CLIENTS[key] = (client, cluster)
    return client


def run_on_dask(
    fn: Callable[[Any], Any],
    items: Sequence[Any],
    address: str,
    workers: int,
    on_result: Callable[[int, Any], None],
    connect_timeout_s: float = 10.0,
) -> None:
    """Call ``fn`` on every item on the cluster at ``address``; ``on_result(index, result)``
    in completion order. An exception raised by ``fn`` on a worker is raised here. The
    client (and a ``"local"`` cluster) stays open for later calls until the process ends."""
    client = _client(address, workers, connect_timeout_s)
    from distributed import as_completed

    # pure=False: two equal points are two tasks (each gets its own result slot)
    futures = client.map(fn, list(items), pure=False)
    index = {future.key: i for i, future in enumerate(futures)}
    try:
        for future in as_completed(futures):
            on_result(index[future.key], future.result())
    finally:
        client.cancel(futures)
